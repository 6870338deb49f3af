# SPDX-License-Identifier: BSD-3-Clause
"""Processes the tests start never outlive them: a node process started by a test process that
is killed with SIGKILL (no teardown, no atexit) dies with it."""
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import ros_helpers as rh

HERE = Path(__file__).resolve().parent


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")  # a zombie has stopped running; its new parent reaps it


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_a_node_process_dies_with_the_process_that_started_it():
    rh.find_executable("planner_node")  # skips nothing: a missing install is an error here
    code = ("import sys, time; sys.path.insert(0, sys.argv[1]); import ros_helpers as rh; "
            "p = rh.NodeProcess('planner_node', rh.fresh_namespace()); print(p.proc.pid, flush=True); "
            "time.sleep(600)")
    parent = subprocess.Popen([sys.executable, "-c", code, str(HERE)], stdout=subprocess.PIPE, text=True,
                              stdin=subprocess.DEVNULL, preexec_fn=rh.die_with_parent)
    node_pid = None
    try:
        node_pid = int(parent.stdout.readline())
        assert not _gone(node_pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(30)
        assert rh.wait_until(lambda: _gone(node_pid), 30), f"node process {node_pid} outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(30)
        if node_pid is not None and not _gone(node_pid):
            os.kill(node_pid, signal.SIGKILL)
