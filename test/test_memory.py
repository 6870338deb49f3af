# SPDX-License-Identifier: BSD-3-Clause
"""Giving memory back (execution/memory.py, issue 31): message size estimates, malloc_trim
returning freed heap pages, the keeper after large messages and plans, and the node's hooks
in node_runtime.py (guarded callbacks, releasing, the Fast DDS profile). No DDS."""
import array
import sys
import threading
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hand_arm_planning.execution import memory
from hand_arm_planning.execution.jobs import JobQueue
from hand_arm_planning.execution.memory import MemoryKeeper, approx_size, can_trim, rss_mb, trim

LINUX = sys.platform.startswith("linux")


class _Msg:
    """A ROS-style message: fields in __slots__."""

    __slots__ = ("_name", "_position", "_items")

    def __init__(self, name="", position=(), items=()):
        self._name, self._position, self._items = name, array.array("d", position), list(items)


def test_approx_size_counts_strings_arrays_and_nested_messages():
    assert approx_size("x" * 1000) == 1000 and approx_size(b"\0" * 10) == 10
    assert approx_size(array.array("d", [0.0] * 100)) == 800
    assert approx_size(np.zeros((10, 10))) == 800
    msg = _Msg("j" * 50, [0.0] * 10, [_Msg("a" * 2000), _Msg("b" * 3000)])
    assert 50 + 80 + 5000 <= approx_size(msg) <= 50 + 80 + 5000 + 200
    big = _Msg(items=[_Msg("m" * 2_000_000)])  # the 50 MB mesh path of issue 31, smaller
    assert approx_size(big) >= 2_000_000


def test_approx_size_samples_long_sequences_and_stops_at_depth():
    names = [f"name_{i:06d}" for i in range(100_000)]  # 11 characters each
    assert approx_size(names) == pytest.approx(1_100_000, rel=0.01)
    deep = "x" * 100
    for _ in range(memory.MAX_DEPTH + 5):
        deep = [deep]
    assert approx_size(deep) == 8  # not followed past MAX_DEPTH
    assert approx_size(object()) == 8 and approx_size(None) == 8


@pytest.mark.skipif(not LINUX, reason="/proc")
def test_rss_of_this_process_and_of_no_process():
    assert rss_mb() > 1.0
    assert rss_mb(2**31 - 1) is None


@pytest.mark.skipif(not (LINUX and can_trim()), reason="glibc's malloc_trim")
def test_trim_gives_freed_heap_pages_back():
    """64 MB in 100 kB blocks (below glibc's mmap threshold: heap memory), each followed by a
    small block that stays, so freeing the big ones leaves holes free() cannot return."""
    def fragment(out):
        big, small = [], []
        for _ in range(640):
            big.append(bytearray(100_000))  # touched: resident
            small.append(bytearray(1024))
        out.append(small)
        del big

    kept = []
    t = threading.Thread(target=fragment, args=(kept,))  # a thread: a malloc arena of its own
    t.start()
    t.join()
    before = rss_mb()
    trim()
    after = rss_mb()
    assert before - after > 20.0, (before, after)  # most of the 64 MB (generous: >= 20)


def test_trim_is_a_no_op_without_malloc_trim(monkeypatch):
    monkeypatch.setattr(memory, "_trim", False)
    assert not can_trim() and trim() is False
    keeper = MemoryKeeper()
    assert not keeper.enabled
    assert keeper.after_message("x" * (2 << 20)) is None and keeper.after_plan() is None


@pytest.mark.skipif(not (LINUX and can_trim()), reason="glibc's malloc_trim")
def test_keeper_releases_after_large_messages_and_plans_only():
    lines = []
    keeper = MemoryKeeper(threshold=1 << 20, log=lines.append, log_mb=-1e9)
    assert keeper.after_message(_Msg("small")) is None and keeper.releases == 0
    done = keeper.after_message(_Msg(items=[_Msg("m" * (2 << 20))]))
    assert done is not None and done.before_mb > 0 and done.after_mb > 0 and done.ms >= 0
    assert "a message of about 2.1 MB" in done.why and keeper.releases == 1
    assert keeper.after_plan(object()).why == "a plan" and keeper.releases == 2  # job ignored
    assert len(lines) == 2 and lines[0].startswith("memory: ")
    # one release at a time: a call while another runs returns at once
    keeper._lock.acquire()
    try:
        assert keeper.after_plan() is None
    finally:
        keeper._lock.release()
    assert keeper.releases == 2


# ---------------------------------------------------------------------------- the node's hooks
def test_releasing_gives_memory_back_after_each_job(monkeypatch):
    pytest.importorskip("rclpy")
    from hand_arm_planning.ros import node_runtime

    calls = []
    monkeypatch.setattr(node_runtime.MEMORY, "after_plan", lambda job=None: calls.append(job))
    reported = []
    q = JobQueue(node_runtime.releasing(lambda job: (True, "ok", {})), reported.append)
    try:
        jobs = [q.submit("payload")]
        assert jobs[0].done.wait(10.0)
        assert _eventually(lambda: calls == jobs)  # after the job's report, in the worker
        jobs.append(q.submit("again"))
        assert jobs[1].done.wait(10.0) and _eventually(lambda: calls == jobs) and reported == jobs
    finally:
        q.shutdown()


def _eventually(pred, timeout=10.0):
    deadline = threading.Event()
    for _ in range(int(timeout / 0.01)):
        if pred():
            return True
        deadline.wait(0.01)
    return pred()


def test_guarded_callbacks_hand_their_message_to_the_keeper(monkeypatch):
    pytest.importorskip("rclpy")
    from hand_arm_planning.ros import node_runtime

    seen = []
    monkeypatch.setattr(node_runtime.MEMORY, "after_message", seen.append)

    class Node:
        inflight = node_runtime.Inflight()

        def get_logger(self):
            return type("L", (), {"error": staticmethod(lambda *a, **k: None)})()

        def publish_result(self, *args):
            pass

        @node_runtime.guarded()
        def on_msg(self, msg):
            raise ValueError("refused")  # a refused message is handed over too

        @node_runtime.guarded()
        def on_service(self, request, response):
            return response

    n = Node()
    n.on_msg("big")
    n.on_service("request", type("R", (), {})())
    assert seen == ["big"]  # messages, not service calls


def test_dds_memory_env_writes_a_dynamic_profile_unless_fast_dds_is_configured(tmp_path):
    pytest.importorskip("rclpy")
    from hand_arm_planning.ros.node_runtime import dds_memory_env

    env = dds_memory_env({}, str(tmp_path))
    assert env["RMW_FASTRTPS_USE_QOS_FROM_XML"] == "1"
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()
    ns = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
    policies = [e.text for e in root.iter(f"{ns}historyMemoryPolicy")]
    assert policies == ["DYNAMIC", "DYNAMIC"]  # the writers' and the readers'
    assert [e.text for e in root.iter(f"{ns}kind")][0] == "SYNCHRONOUS"  # rmw_fastrtps's default
    assert dds_memory_env({}, str(tmp_path)) == env  # the same file again
    asynchronous = dds_memory_env({"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}, str(tmp_path))
    assert "ASYNCHRONOUS" in open(asynchronous["FASTRTPS_DEFAULT_PROFILES_FILE"]).read()
    for own in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}, {"RMW_FASTRTPS_USE_QOS_FROM_XML": "1"},
                {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, {"HAND_ARM_PLANNING_DDS_MEMORY": "default"}):
        assert dds_memory_env(own, str(tmp_path)) == {}, own
    assert dds_memory_env({}, str(tmp_path / "missing" / "dir")) == {}  # not writable: rmw's defaults
