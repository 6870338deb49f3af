# SPDX-License-Identifier: BSD-3-Clause
"""The ROS-free job queue (hand_arm_planning/execution/jobs.py) and joint-state monitor, without DDS.

The queue is generic: its `run` function here is a test double (`BlockingRun`, a job that
runs until cancelled or released) because these tests are about the queue's semantics, not
about planning; the planner itself is exercised through the node in test_ros_node.py.
"""
import math
import threading

import numpy as np
import pytest

from hand_arm_planning.execution.jobs import Busy, Closed, JobQueue
from hand_arm_planning.execution.joint_state_monitor import JointStateMonitor

WAIT = 30.0


class BlockingRun:
    """Test double for a job's work: blocks until the job is cancelled or `release()`d."""

    def __init__(self):
        self.started = []
        self.release_event = threading.Event()
        self._cv = threading.Condition()

    def __call__(self, job):
        with self._cv:
            self.started.append(job.id)
            self._cv.notify_all()
        while not (job.cancel.is_set() or self.release_event.is_set()):
            job.cancel.wait(0.01)
        if job.cancel.is_set():
            return False, f"job {job.id} {job.cancel_reason}", {"failure_reason": job.cancel_kind}
        return True, f"job {job.id} ok", {"value": job.payload}

    def wait_started(self, job_id):
        with self._cv:
            assert self._cv.wait_for(lambda: job_id in self.started, WAIT), self.started

    def release(self):
        self.release_event.set()


@pytest.fixture
def queue():
    run = BlockingRun()
    reports = []
    q = JobQueue(run, reports.append, max_waiting=2)
    q.run, q.reports = run, reports
    yield q
    run.release()
    q.shutdown(timeout=5.0)


def test_submit_runs_and_reports_once(queue):
    job = queue.submit("a", "goal")
    queue.run.wait_started(job.id)
    queue.run.release()
    assert job.done.wait(WAIT)
    assert job.success and job.message == "job 1 ok" and job.values == {"value": "a"}
    assert queue.reports == [job]


def test_preemption_running_and_queued(queue):
    j1 = queue.submit("a", "goal")
    queue.run.wait_started(1)
    j2 = queue.submit("b", "goal")  # queued behind j1, preempts j1
    j3 = queue.submit("c", "goal")  # preempts j2 before it ever starts
    assert j1.done.wait(WAIT) and j2.done.wait(WAIT)
    assert not j1.success and j1.values["failure_reason"] == "preempted" and "preempted by job 2" in j1.message
    assert not j2.success and j2.values["failure_reason"] == "preempted" and "preempted by job 3" in j2.message
    assert not j2.started
    queue.run.wait_started(3)
    queue.run.release()
    assert j3.done.wait(WAIT) and j3.success
    assert sorted(j.id for j in queue.reports) == [1, 2, 3]  # each job reported exactly once


def test_cancel(queue):
    assert queue.cancel("cancelled by test") == []
    job = queue.submit("a")
    queue.run.wait_started(job.id)
    cancelled = queue.cancel("cancelled by test")
    assert cancelled == [job]
    assert job.done.wait(WAIT) and not job.success
    assert job.values["failure_reason"] == "cancelled" and "cancelled by test" in job.message
    assert queue.cancel("again") == []


def test_request_attaches_to_the_same_payload_and_limits_waiters(queue):
    payload = object()
    job = queue.submit(payload, "goal")
    queue.run.wait_started(job.id)
    got, attached = queue.request(payload, "service")
    assert got is job and attached
    other, attached2 = queue.request(payload, "service")
    assert other is job and attached2
    with pytest.raises(Busy, match="2 requests are already waiting"):
        queue.request(payload, "service")
    answers = []
    waiters = [threading.Thread(target=lambda: answers.append(queue.wait(job))) for _ in range(2)]
    for t in waiters:
        t.start()
    queue.run.release()
    for t in waiters:
        t.join(WAIT)
    assert answers == [job, job] and job.success
    assert queue.waiting == 0
    new, attached3 = queue.request(object(), "service")  # a different payload: a new job
    assert not attached3 and new.id == job.id + 1
    queue.wait(new)


def test_on_done_tells_a_caller_that_does_not_block_and_release_frees_its_slot(queue):
    """What the node's ~/plan coroutine uses: told in the finishing thread, once, after `done`
    is set and the job reported; told at once for a job already finished."""
    job, _ = queue.request("a", "service")
    queue.run.wait_started(job.id)
    told, called = [], threading.Event()

    def tell(j):
        told.append((j, j.done.is_set(), list(queue.reports), threading.current_thread().name))
        called.set()
    job.on_done(tell)
    assert told == [] and queue.waiting == 1
    queue.run.release()
    assert called.wait(WAIT)  # not job.done: the callbacks run just after it is set
    assert told == [(job, True, [job], "job_worker")]
    job.on_done(lambda j: told.append("late"))  # already finished: at once, in this thread
    assert told[-1] == "late" and len(told) == 2
    assert queue.waiting == 1  # on_done frees nothing: the caller releases once it has answered
    queue.release(job)
    assert queue.waiting == 0


def test_shutdown_answers_every_waiter_and_refuses_new_jobs(queue):
    payload = "a"
    job = queue.submit(payload)
    queue.run.wait_started(job.id)
    answers = []

    def caller():
        j, _ = queue.request(payload)
        answers.append(queue.wait(j))

    callers = [threading.Thread(target=caller) for _ in range(2)]
    for t in callers:
        t.start()
    deadline = threading.Event()
    while queue.waiting < 2 and not deadline.wait(0.01):
        pass
    assert queue.shutdown("cancelled: shutting down", timeout=WAIT)
    for t in callers:
        t.join(WAIT)
    assert len(answers) == 2 and all(not j.success and "shutting down" in j.message for j in answers)
    assert job.values["failure_reason"] == "cancelled"
    with pytest.raises(Closed):
        queue.submit("b")
    with pytest.raises(Closed):
        queue.request("b")


def test_shutdown_finishes_a_job_that_ignores_cancel():
    stuck = threading.Event()

    def ignores_cancel(job):  # test double: a job that does not watch its cancel event
        stuck.wait(WAIT)
        return True, "late", {}

    q = JobQueue(ignores_cancel, max_waiting=1)
    job = q.submit("a")
    while not job.started:
        threading.Event().wait(0.01)
    assert q.shutdown("cancelled: shutting down", timeout=0.3) is False
    assert job.done.is_set() and not job.success and "shutting down" in job.message
    stuck.set()
    q._worker.join(WAIT)
    assert job.message.endswith("cancelled: shutting down")  # the late finish is ignored


def test_a_crashing_job_is_reported_and_the_worker_survives():
    calls = []

    def crashes_first(job):  # test double
        calls.append(job.id)
        if job.id == 1:
            raise RuntimeError("boom")
        return True, "fine", {}

    q = JobQueue(crashes_first)
    j1 = q.submit("a")
    assert j1.done.wait(WAIT) and not j1.success
    assert j1.values["failure_reason"] == "internal_error" and "RuntimeError: boom" in j1.message
    j2 = q.submit("b")
    assert j2.done.wait(WAIT) and j2.success
    q.shutdown(timeout=5.0)


def test_labels_name_the_jobs():
    run = BlockingRun()
    q = JobQueue(run, label=lambda job: f"plan {job.id} (goal {job.payload})")
    j1 = q.submit("g1")
    run.wait_started(1)
    q.submit("g2")
    assert j1.done.wait(WAIT)
    assert j1.message == "job 1 preempted by plan 2 (goal g2)"  # run's own message, the queue's reason
    run.release()
    q.shutdown(timeout=5.0)


# --------------------------------------------------------------------------- joint states
class FakeClock:
    """Test double for time: the monitor's staleness check without sleeping."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_joint_state_monitor():
    names = [f"j{i}" for i in range(8)]
    clock = FakeClock()
    mon = JointStateMonitor(names, lambda: (np.zeros(8), "scene configuration 'start'"), clock)
    q, source = mon.start(timeout=1.0)
    assert source == "scene configuration 'start' (no joint_states received)" and not q.any()
    mon.reject("joint_states: the JointState has no joint names")
    assert "latest joint_states ignored: joint_states: the JointState has no joint names" in mon.start(1.0)[1]

    assert not mon.update({"other_robot_joint": 1.0})
    with pytest.raises(ValueError, match="none has any of our joints"):
        mon.start(1.0)
    assert mon.update({n: 0.5 for n in names[:2]})  # the first with our joints
    with pytest.raises(ValueError, match=r"partial: no position for joint\(s\) \['j2', 'j3', 'j4', 'j5', "
                                         r"'j6'\] and 1 more \(6 in all\)"):
        mon.start(1.0)
    assert not mon.update({n: float(i) for i, n in enumerate(names)})
    q, source = mon.start(1.0)
    assert source == "joint_states" and list(q) == list(range(8))
    clock.t += 2.0
    with pytest.raises(ValueError, match="stale.*2.00 s ago"):
        mon.start(1.0)
    assert mon.start(0.0)[1] == "joint_states"  # timeout 0: never stale
    mon.update({"j3": math.nan})
    with pytest.raises(ValueError, match="non-finite position.*j3=nan"):
        mon.start(0.0)


def test_report_runs_once_when_shutdown_and_the_worker_finish_together():
    """Issue 20 point 7: _finish checked `done` and acted without a lock, so shutdown's forced
    finish and the worker's own could both report. A slow report keeps the window open."""
    import time

    reports, running = [], threading.Event()

    def run(job):
        running.set()
        job.cancel.wait(5.0)  # returns as soon as shutdown cancels, while shutdown's finish reports
        time.sleep(0.05)
        return False, "worker finished", {"failure_reason": "cancelled"}

    def report(job):
        reports.append((job.id, job.message))
        time.sleep(0.3)

    q = JobQueue(run, report, name="test_finish_race")
    job = q.submit("payload", "test")
    assert running.wait(5.0)
    q.shutdown("cancelled: test", timeout=0.0)  # the worker is still in run: forced finish
    assert job.done.wait(5.0)
    time.sleep(0.5)  # the worker's late finish has happened by now
    assert len(reports) == 1, reports
    assert job.message == reports[0][1]


def test_a_plan_request_never_preempts_a_newer_goal_with_an_older_one():
    """Issue 20 point 7: ~/plan read the latest goal under the lock and asked for its plan after
    releasing it, so a goal arriving in between was preempted by the older one. LatestGoal does
    both in one step: here the request is held inside its step while a newer goal arrives; the
    newer goal's plan must be the last one, not preempted by the request's."""
    from hand_arm_planning.execution.requests import LatestGoal

    started, hold = threading.Event(), threading.Event()
    first_request = []

    def freeze(goal):
        if goal == "A" and not first_request:  # the request's freeze: hold it inside its step
            first_request.append(True)
            started.set()
            hold.wait(5.0)
        return {"goal": goal}

    q = JobQueue(lambda job: (not job.cancel.wait(0.2), "ran", {}), name="test_latest_goal")
    latest = LatestGoal(q, freeze)
    latest.accept("A", False, "preempted")
    out = {}
    requester = threading.Thread(target=lambda: out.update(r=latest.request("service", lambda g: "")))
    requester.start()
    assert started.wait(5.0)
    arrival = threading.Thread(target=lambda: out.update(b=latest.accept("B", True, "preempted")))
    arrival.start()
    arrival.join(0.3)
    assert arrival.is_alive()  # B waits for the request's step to end
    hold.set()
    requester.join(5.0)
    arrival.join(5.0)
    job_a, job_b = out["r"][1], out["b"][0]
    assert latest.goal == "B" and job_b.payload == {"goal": "B"}
    assert job_a.cancel.is_set() and job_a.cancel_reason.startswith("preempted")
    assert not job_b.cancel.is_set()
    assert q.wait(job_a).done.is_set()
    q.shutdown(timeout=5.0)
