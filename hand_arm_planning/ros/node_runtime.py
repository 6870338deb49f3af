# SPDX-License-Identifier: BSD-3-Clause
"""Running a node as a process: signals, the executor thread, an orderly shutdown and exit
codes; callbacks that survive any message; publishing that stops once the node closes.

    raise SystemExit(run(PlannerNode, "hand_arm_planner"))

`run` installs its own SIGINT / SIGTERM handlers (rclpy's are off), spins a
SingleThreadedExecutor in a thread and, on the first signal (a second one only logs), calls
`node.shutdown()` while the executor still runs (so waiting service callers are answered),
then stops the executor, calls `node.close()` and restores the previous handlers. Exit code
0; 2 for a StartupError or a parameter refused at declaration (logged FATAL, no traceback); 1
for anything else.

One executor thread: every callback returns at once, and one that has to wait (the ~/plan
service until its plan ends) is a coroutine that awaits, so the thread goes on with the other
callbacks meanwhile. rclpy's MultiThreadedExecutor was tried first: its thread polls again
while a worker has yet to take a ready message, and with joint_states at 100 Hz the node took
14-99 % of a core doing nothing, slowing the planner in the same interpreter.
"""
from __future__ import annotations

import functools
import inspect
import signal
import threading
import time
import traceback

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from hand_arm_planning.ros import results


class StartupError(Exception):
    """The node cannot start (bad parameter, robot or scene): logged FATAL, exit code 2."""


def startup_check(step):
    """step(); a ValueError (a parameter refused) stops the start-up naming the parameter."""
    try:
        return step()
    except ValueError as exc:
        raise StartupError(f"invalid parameter: {exc}") from None


class Inflight:
    """How many callbacks are running now: shutdown waits until they have all returned."""

    def __init__(self):
        self._lock = threading.Lock()
        self._count = 0

    def __enter__(self):
        with self._lock:
            self._count += 1
        return self

    def __exit__(self, *exc):
        with self._lock:
            self._count -= 1

    @property
    def count(self) -> int:
        with self._lock:
            return self._count

    def wait_idle(self, timeout: float) -> bool:
        """Wait until no callback runs (True) or `timeout` s have passed (False)."""
        deadline = time.monotonic() + timeout
        while self.count:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)
        return True


def guarded(topic: str = results.PLAN):
    """A node callback that logs (and, for a service, answers) instead of letting an unexpected
    exception end the executor's spin: the node never dies from a message. The node has
    `inflight` (an Inflight) and `publish_result(ok, text, values, topic)`; the error is
    reported on ~/result under `topic` (failure_reason internal_error)."""
    def decorate(callback):
        def failed(node, args, exc):
            text, log, values = results.internal_error(callback.__name__, exc, traceback.format_exc())
            node.get_logger().error(log)
            node.publish_result(False, text, values, topic)
            if len(args) == 2:  # a service: (request, response)
                args[1].success, args[1].message = False, text
                return args[1]
            return None

        if inspect.iscoroutinefunction(callback):  # the executor awaits it
            @functools.wraps(callback)
            async def awaited(node, *args):
                with node.inflight:
                    try:
                        return await callback(node, *args)
                    except Exception as exc:  # noqa: BLE001
                        return failed(node, args, exc)
            return awaited

        @functools.wraps(callback)
        def wrapper(node, *args):
            with node.inflight:
                try:
                    return callback(node, *args)
                except Exception as exc:  # noqa: BLE001
                    return failed(node, args, exc)
        return wrapper
    return decorate


class Outbox:
    """Publishing that stops when the node closes: after `close()` a message is dropped (no
    traceback from a publisher whose context is gone); a failed publish is logged."""

    def __init__(self, log):
        self._lock = threading.Lock()
        self._closed = False
        self._log = log

    def publish(self, pub, msg) -> bool:
        with self._lock:
            if self._closed:
                return False
            try:
                pub.publish(msg)
                return True
            except Exception as exc:  # noqa: BLE001 - e.g. the context was shut down under us
                try:
                    topic = pub.topic_name
                except Exception:  # noqa: BLE001 - a destroyed publisher cannot say its topic either
                    topic = "a destroyed publisher"
                self._log(f"cannot publish on {topic}: {type(exc).__name__}: {exc}")
                return False

    def close(self):
        with self._lock:
            self._closed = True


def run(make_node, name: str, args=None) -> int:
    """Run `make_node()` until SIGINT / SIGTERM (see the module's docstring); the exit code.
    The node has shutdown() (executor still running) and close() (after it stopped)."""
    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(name)

    def on_signal(signum, frame):
        if stop.is_set():
            logger.warning(f"{signal.Signals(signum).name} again: still shutting down")
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node, executor, spinner, code = None, None, None, 0
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor, stop, logger), name="executor", daemon=True)
        spinner.start()
        while not stop.wait(0.2):
            pass
        logger.info("shutting down: refusing new requests, cancelling the running plan")
    except StartupError as exc:
        logger.fatal(str(exc))
        code = 2
    except Exception as exc:  # noqa: BLE001 - e.g. a parameter refused at declaration
        if type(exc).__name__.startswith(("InvalidParameter", "ParameterException")):
            logger.fatal(f"invalid parameter: {exc}")
            code = 2
        else:
            logger.fatal(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            code = 1
    finally:
        if node is not None:
            node.shutdown()
            time.sleep(0.2)  # let the executor send the last service responses
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(5.0)
        if node is not None:
            node.close()
            logger.info("shut down")
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


def _spin(executor, stop, logger):
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except Exception as exc:  # noqa: BLE001 - never expected: stop the node cleanly
        logger.error(f"executor stopped: {type(exc).__name__}: {exc}")
    finally:
        stop.set()
