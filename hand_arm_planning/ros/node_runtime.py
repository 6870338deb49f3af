# SPDX-License-Identifier: BSD-3-Clause
"""Running a node as a process: signals, the executor thread, an orderly shutdown and exit
codes; callbacks that survive any message; publishing that stops once the node closes.

    raise SystemExit(run(PlannerNode, "hand_arm_planner"))

`run` installs its own SIGINT / SIGTERM handlers (rclpy's are off), spins a
SingleThreadedExecutor in a thread and, on the first signal (later ones are counted), calls
`node.shutdown()` while the executor still runs (so waiting service callers are answered),
then stops the executor, calls `node.close()` and restores the previous handlers. Exit code
0; 2 for a StartupError or a parameter refused at declaration (logged FATAL, no traceback); 1
for anything else.

One executor thread: every callback returns at once, and one that has to wait (the ~/plan
service until its plan ends) is a coroutine that awaits, so the thread goes on with the other
callbacks meanwhile. rclpy's MultiThreadedExecutor was tried first: its thread polls again
while a worker has yet to take a ready message, and with joint_states at 100 Hz the node took
14-99 % of a core doing nothing, slowing the planner in the same interpreter.

Memory (issue 31): every guarded callback hands its message to `MEMORY` (execution/memory.py),
which gives freed memory back to the system after a large one; `releasing(run)` does the same
after each plan. `run` also makes Fast DDS free a message's buffer once it has been taken
(`dds_memory_env`: history memory policy DYNAMIC instead of rmw_fastrtps's
PREALLOCATED_WITH_REALLOC, whose pool keeps every buffer at the largest size it ever held: a
50 MB message on ~/obstacles stayed 48 MB of the node's RSS).
"""
from __future__ import annotations

import functools
import hashlib
import inspect
import os
import signal
import tempfile
import threading
import time
import traceback
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from hand_arm_planning.execution.memory import MemoryKeeper
from hand_arm_planning.ros import results

MEMORY = MemoryKeeper()  # the process's: after large messages (guarded) and plans (releasing)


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
                finally:
                    if len(args) == 1:  # a message: large ones are followed by a trim
                        _release_after(node, args[0])
        return wrapper
    return decorate


def _release_after(node, msg):
    """MEMORY.after_message, never raising out of a callback (the guard's promise)."""
    try:
        MEMORY.after_message(msg)
    except Exception as exc:  # noqa: BLE001 - giving memory back is best effort
        node.get_logger().warning(f"memory not given back after a message: {type(exc).__name__}: {exc}")


def releasing(run_job):
    """A job queue's run(job) that gives memory back once each job is finished (in the thread
    that finished it, after the callbacks registered while it ran, e.g. ~/plan's waiters: the
    plan's roadmap and temporaries are gone)."""
    @functools.wraps(run_job)
    def run_then_release(job):
        try:
            return run_job(job)
        finally:
            job.on_done(MEMORY.after_plan)
    return run_then_release


# Fast DDS profiles as rmw_fastrtps sets them (synchronous publishing, no data sharing,
# reallocating discovery histories), but DYNAMIC history memory for topics and services.
_DDS_PROFILES = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hand_arm_planning_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>  <!-- a 2 s lease (DDS_LEASE_DURATION; docs/ros.md, "Restarts") -->
          <leaseDuration><sec>2</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
        <readerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</readerHistoryMemoryPolicy>
        <writerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</writerHistoryMemoryPolicy>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="hand_arm_planning_writer" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos><publishMode><kind>{mode}</kind></publishMode><data_sharing><kind>OFF</kind></data_sharing></qos>
  </data_writer>
  <data_reader profile_name="hand_arm_planning_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
  </data_reader>
</profiles>
"""
# Restarts (docs/ros.md, "Restarts"): the participant lease the node announces in the profile
# above (Fast DDS's default is 20 s, during which every other process keeps a kill -9'd node's
# endpoints matched, so an old client's wait_for_service is true at once and its request goes to
# the dead node only). config/fastdds_profile.xml has the same lease for a user's own profile.
DDS_LEASE_DURATION = 2.0
RESTART_PROFILE = "config/fastdds_profile.xml"
_LEASE_MARGIN = 0.5  # s on top of the lease: the peers' lease timers fire late under load
_endpoints_after = [0.0]  # monotonic time from which the node may create its endpoints (run)
_marker = [None]  # this process's live-node marker (wait_out_predecessor), removed when run() ends


def live_marker(fully_qualified_name: str, domain: str | None = None) -> Path:
    """The file a running node of this name and ROS domain keeps (its pid): left behind by a
    node that was killed (no clean stop removed it), so its successor knows to wait."""
    domain = os.environ.get("ROS_DOMAIN_ID", "0") if domain is None else domain
    key = hashlib.sha256(f"{domain}:{fully_qualified_name}".encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"hand_arm_planning_node_{key}.pid"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def wait_out_predecessor(fully_qualified_name: str, log=None) -> float:
    """Before a node's topics and services: when a node of the same name was killed (its live
    marker is still there and its process gone), sleep until every peer has dropped it (the
    lease plus a margin since run() began), so no client still matched with its dead endpoints
    sees our service as the old one; a clean stop removed its marker and nothing is waited.
    Only when run() gave Fast DDS the short lease. Writes this node's marker; the seconds slept."""
    path = live_marker(fully_qualified_name)
    try:
        before = int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        before = None
    try:
        path.write_text(f"{os.getpid()}\n")
        _marker[0] = path
    except OSError:  # no writable temp dir: every start waits, as if a predecessor was killed
        before = -1
    killed = before is not None and before != os.getpid() and (before < 0 or not _pid_alive(before))
    left = _endpoints_after[0] - time.monotonic()
    if left <= 0 or not killed:
        return 0.0
    if log is not None:
        log(f"waiting {left:.1f} s for the peers to drop a killed predecessor (lease {DDS_LEASE_DURATION:g} s)")
    time.sleep(left)
    return left


def _remove_marker():
    path, _marker[0] = _marker[0], None
    try:
        if path is not None and path.read_text().split()[0] == str(os.getpid()):
            path.unlink()
    except (OSError, IndexError):
        pass


def _short_lease(env) -> bool:
    """Fast DDS runs with DDS_LEASE_DURATION: our generated profile, or the installed one."""
    path = env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or env.get("FASTDDS_DEFAULT_PROFILES_FILE")
    if not path:
        return False
    if Path(path).name.startswith("hand_arm_planning_fastdds_"):
        return True
    try:
        from hand_arm_planning.resources import data_path

        return Path(path).resolve() == data_path(RESTART_PROFILE).resolve()
    except (OSError, LookupError):
        return False


_DDS_OWN = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "RMW_FASTRTPS_USE_QOS_FROM_XML")


def dds_memory_env(environ=None, directory: str | None = None) -> dict:
    """The environment that makes Fast DDS free each message's buffer once it is taken (see
    the module's docstring): FASTRTPS_DEFAULT_PROFILES_FILE (written to `directory`, the temp
    dir by default) and RMW_FASTRTPS_USE_QOS_FROM_XML=1. {} when the user configures Fast DDS
    (any of _DDS_OWN set), the middleware is not Fast DDS, or
    HAND_ARM_PLANNING_DDS_MEMORY=default."""
    env = os.environ if environ is None else environ
    rmw = env.get("RMW_IMPLEMENTATION", "") or "rmw_fastrtps_cpp"
    if (env.get("HAND_ARM_PLANNING_DDS_MEMORY", "") == "default" or any(env.get(k) for k in _DDS_OWN)
            or not rmw.startswith("rmw_fastrtps")):
        return {}
    mode = "ASYNCHRONOUS" if env.get("RMW_FASTRTPS_PUBLICATION_MODE") == "ASYNCHRONOUS" else "SYNCHRONOUS"
    text = _DDS_PROFILES.format(mode=mode)
    path = Path(directory or tempfile.gettempdir()) / (
        f"hand_arm_planning_fastdds_{hashlib.sha256(text.encode()).hexdigest()[:12]}.xml")
    try:
        if not path.is_file() or path.read_text() != text:
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, path)  # atomic: another node starting now reads a whole file
    except OSError:
        return {}  # no writable temp dir: rmw's defaults
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(path), "RMW_FASTRTPS_USE_QOS_FROM_XML": "1"}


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


def run(make_node, name: str, args=None, dds_memory: bool = False) -> int:
    """Run `make_node()` until SIGINT / SIGTERM (see the module's docstring); the exit code.
    The node has shutdown() (executor still running) and close() (after it stopped).
    `dds_memory`: Fast DDS frees message buffers (dds_memory_env); only for a process's first
    ROS context (Fast DDS reads its profiles once per process), i.e. from a node's main()."""
    stop = _StopRequest()
    dds = dds_memory_env() if dds_memory else {}
    saved = {k: os.environ.get(k) for k in dds}
    os.environ.update(dds)  # before rclpy.init and the node: Fast DDS reads it for the participant
    if _short_lease(os.environ):  # the node's endpoints only once a killed predecessor is forgotten
        _endpoints_after[0] = time.monotonic() + DDS_LEASE_DURATION + _LEASE_MARGIN
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(name)
    MEMORY.log = logger.info
    if dds:
        logger.debug(f"Fast DDS history memory DYNAMIC ({dds['FASTRTPS_DEFAULT_PROFILES_FILE']})")

    def on_signal(signum, frame):  # a few bytecodes, no lock: a handler may interrupt another one
        stop.signals += 1
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node, executor, spinner, code = None, None, None, 0
    try:
        node = make_node()
        _restore_env(saved)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor, stop, logger), name="executor", daemon=True)
        spinner.start()
        while not stop.is_set():
            time.sleep(0.05)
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
            if stop.signals > 1:
                logger.warning(f"{stop.signals - 1} more signal(s) while shutting down: the shutdown went on")
            logger.info("shut down")
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
        _restore_env(saved)
        _remove_marker()  # a clean stop: a successor need not wait
    return code


def _restore_env(saved: dict):
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


class _StopRequest:
    """The node's stop request, set by SIGINT / SIGTERM and by the executor thread's end. A
    plain flag: a threading.Event's lock, taken in a signal handler, deadlocked when a second
    signal's handler interrupted the first inside Event.set (the node then never exited)."""

    def __init__(self):
        self.requested, self.signals = False, 0

    def set(self):
        self.requested = True

    def is_set(self) -> bool:
        return self.requested


def _spin(executor, stop, logger):
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    except Exception as exc:  # noqa: BLE001 - never expected: stop the node cleanly
        logger.error(f"executor stopped: {type(exc).__name__}: {exc}")
    finally:
        stop.set()
