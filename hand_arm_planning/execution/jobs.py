# SPDX-License-Identifier: BSD-3-Clause
"""A one-worker job queue with preemption, cancel, bounded waiting callers and an orderly
shutdown. It knows nothing of ROS or of planning: the node (ros/planner_node.py) gives it a
`run(job)` function and a `report(job)` function and wires its methods to topics and
services.

Semantics (what docs/ros.md promises for the node):

- `submit(payload, trigger)` queues a job and preempts every earlier one: the running job's
  cancel event is set (reason "preempted by <label of the new job>"), a queued job that never started is
  finished at once as preempted. At most one job runs and at most one waits to run, so a flood
  of submissions ends with one job, the last.
- `request(payload, trigger, same=...)` is what a caller that waits for the answer uses: it
  attaches to the queued or running job whose payload is `same` as this one (no second job),
  else submits one; at most `max_waiting` callers wait at once, more get `Busy`.
  `wait(job)` then blocks until the job is finished (always: shutdown finishes every job); a
  caller that must not block registers `job.on_done(callback)` and calls `release(job)` when
  it has its answer.
- `cancel(reason)` cancels the queued and the running job; returns the jobs cancelled.
- `shutdown(reason, timeout)`: stop accepting (`Closed` from submit/request), cancel
  everything, let the running job end, finish any job still unfinished after `timeout` as
  cancelled, join the worker, and wait until every waiting caller has been given its answer.

`run(job)` returns (success, message, values) and should watch `job.cancel`; an exception in
it finishes the job as failed with failure_reason 'internal_error'. `report(job)` is called
exactly once per job, after `job.success/message/values` are set and before `job.done`.
"""
from __future__ import annotations

import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable


class Busy(Exception):
    """Too many callers are already waiting."""


class Closed(Exception):
    """The queue is shutting down: no new jobs."""


@dataclass
class Job:
    id: int
    payload: Any
    trigger: str
    cancel: threading.Event = field(default_factory=threading.Event)
    cancel_reason: str = ""
    done: threading.Event = field(default_factory=threading.Event)
    started: bool = False
    finishing: bool = False  # claimed by the first _finish (under the queue's finish lock)
    success: bool = False
    message: str = ""
    values: dict = field(default_factory=dict)
    _done_callbacks: list = field(default_factory=list, repr=False)
    _callbacks_lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def on_done(self, callback: Callable[[Job], None]) -> None:
        """Call `callback(job)` once the job is finished (at once, in this thread, if it is
        already); otherwise in the thread that finishes it, after `done` is set."""
        with self._callbacks_lock:
            if not self.done.is_set():
                self._done_callbacks.append(callback)
                return
        callback(self)

    def _set_done(self) -> None:
        with self._callbacks_lock:
            self.done.set()
            callbacks, self._done_callbacks = self._done_callbacks, []
        for callback in callbacks:  # each one whatever the others do: a waiter must always hear
            try:
                callback(self)
            except Exception:  # noqa: BLE001
                traceback.print_exc()

    @property
    def cancel_kind(self) -> str:
        """'preempted' or 'cancelled' (the failure_reason a cancelled job reports)."""
        return "preempted" if self.cancel_reason.startswith("preempted") else "cancelled"


class JobQueue:
    def __init__(self, run: Callable[[Job], tuple], report: Callable[[Job], None] | None = None,
                 max_waiting: int = 4, name: str = "job_worker", log: Callable[[str], None] | None = None,
                 label: Callable[[Job], str] | None = None):
        if max_waiting < 0:
            raise ValueError(f"max_waiting must be >= 0, got {max_waiting}")
        self._run, self._report = run, report
        self.max_waiting = max_waiting
        self._log = log or (lambda text: None)
        self.label = label or (lambda job: f"job {job.id}")
        self._cv = threading.Condition()
        self._finish_lock = threading.Lock()  # not _cv: report() may publish while submitters wait
        self._seq = 0
        self._pending: Job | None = None
        self._running: Job | None = None
        self._waiting = 0
        self._closed = False
        self._worker = threading.Thread(target=self._work, name=name, daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ state
    @property
    def waiting(self) -> int:
        with self._cv:
            return self._waiting

    @property
    def closed(self) -> bool:
        return self._closed

    def publish_unless_cancelled(self, job: Job, publish: Callable[[], None]) -> bool:
        """Run `publish()` (a finished job's outcome: its trajectory, the world after it) unless
        `job` was cancelled meanwhile, as one step with respect to preemption (under the
        queue's lock): a goal arriving now either cancels the job before it publishes or comes
        after the publication. True when published; False when the job went stale (its
        cancel_reason says why) and nothing was published."""
        with self._cv:
            if job.cancel.is_set():
                return False
            publish()
            return True

    def active(self) -> list[Job]:
        """The queued and running jobs not yet cancelled."""
        with self._cv:
            return [j for j in (self._pending, self._running) if j is not None and not j.cancel.is_set()]

    # ------------------------------------------------------------------ submitting
    def submit(self, payload, trigger: str = "") -> Job:
        with self._cv:
            return self._submit(payload, trigger)

    def _submit(self, payload, trigger) -> Job:
        if self._closed:
            raise Closed("shutting down: no new jobs")
        self._seq += 1
        job = Job(self._seq, payload, trigger)
        self._cancel(f"preempted by {self.label(job)}")
        old, self._pending = self._pending, job
        self._cv.notify_all()
        if old is not None:  # never started: finish it here
            self._finish(old, False, f"{self.label(old)} {old.cancel_reason}", {"failure_reason": "preempted"})
        return job

    def request(self, payload, trigger: str = "", same: Callable[[Any, Any], bool] | None = None):
        """(job, attached) for a caller that will `wait(job)`; Busy or Closed otherwise."""
        same = same or (lambda a, b: a is b)
        with self._cv:
            if self._closed:
                raise Closed("shutting down: no new jobs")
            if self._waiting >= self.max_waiting:
                raise Busy(f"busy: {self._waiting} requests are already waiting (at most "
                           f"{self.max_waiting}); try again later")
            job = None
            for j in (self._pending, self._running):
                if j is not None and not j.cancel.is_set() and same(j.payload, payload):
                    job = j
            attached = job is not None
            if job is None:
                job = self._submit(payload, trigger)
            self._waiting += 1
            return job, attached

    def wait(self, job: Job) -> Job:
        """Block until `job` is finished (after `request`); frees the caller's waiting slot."""
        try:
            job.done.wait()
        finally:
            self.release(job)
        return job

    def release(self, job: Job) -> None:
        """Free the waiting slot `request` gave: for a caller that does not block in `wait`
        but is told by `job.on_done` (e.g. a coroutine), once it has its answer."""
        with self._cv:
            self._waiting -= 1
            self._cv.notify_all()

    # ------------------------------------------------------------------ cancelling
    def cancel(self, reason: str) -> list[Job]:
        with self._cv:
            return self._cancel(reason)

    def _cancel(self, reason) -> list[Job]:
        out = []
        for job in (self._pending, self._running):
            if job is not None and not job.cancel.is_set():
                job.cancel_reason = reason
                job.cancel.set()
                out.append(job)
        return out

    # ------------------------------------------------------------------ the worker
    def _finish(self, job: Job, ok: bool, message: str, values: dict):
        """First finish wins (a job force-finished at shutdown ignores the worker's late one):
        the check and the claim are one step under the finish lock, so `report` runs exactly
        once even when shutdown's forced finish and the worker's race."""
        with self._finish_lock:
            if job.finishing:
                return
            job.finishing = True
        job.success, job.message, job.values = ok, message, dict(values)
        try:
            if self._report is not None:
                self._report(job)
        except Exception as exc:  # noqa: BLE001 - reporting must not leave a caller waiting
            self._log(f"report of job {job.id} failed: {type(exc).__name__}: {exc}")
        finally:
            job._set_done()

    def _work(self):
        while True:
            with self._cv:
                while self._pending is None and not self._closed:
                    self._cv.wait()
                if self._pending is None:  # closed and nothing left
                    return
                job, self._pending = self._pending, None
                self._running = job
                job.started = True
            try:
                if job.cancel.is_set():
                    ok, message, values = (False, f"{self.label(job)} {job.cancel_reason}",
                                           {"failure_reason": job.cancel_kind})
                else:
                    ok, message, values = self._run(job)
            except Exception as exc:  # noqa: BLE001 - the worker survives any bug in a job
                self._log(f"job {job.id} crashed: {exc}\n{traceback.format_exc()}")
                ok, message, values = (False, f"{self.label(job)}: internal error: {type(exc).__name__}: {exc}",
                                       {"failure_reason": "internal_error"})
            with self._cv:
                self._running = None
            self._finish(job, ok, message, values)

    # ------------------------------------------------------------------ shutdown
    def shutdown(self, reason: str = "cancelled: shutting down", timeout: float = 10.0) -> bool:
        """Stop accepting, cancel, let the running job end (at most `timeout` s), finish what is
        left as cancelled, join the worker and wait for the waiting callers to be answered.
        True when the worker stopped in time."""
        deadline = time.monotonic() + timeout
        with self._cv:
            self._closed = True
            left = self._cancel(reason)
            self._cv.notify_all()
        self._worker.join(max(0.0, deadline - time.monotonic()))
        stopped = not self._worker.is_alive()
        for job in left:  # whatever the worker did not finish in time
            self._finish(job, False, f"{self.label(job)} {reason}", {"failure_reason": "cancelled"})
        with self._cv:
            while self._waiting and time.monotonic() < deadline + 5.0:
                self._cv.wait(0.1)
        return stopped
