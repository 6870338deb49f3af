# SPDX-License-Identifier: BSD-3-Clause
"""The fixtures every test module shares, and the run's DDS isolation.

Parallel runs
-------------
`python -m pytest test` (what `make test` runs) runs the tests in pytest-xdist worker
processes: setup.cfg's `addopts` give `-n auto --dist worksteal`, and
`pytest_xdist_auto_num_workers` below makes `auto` one worker per core and one more, at least
3 (the DDS, browser and subprocess tests wait more than they compute). `-n 0` runs everything in this one
process (for a debugger). Each worker imports the test
modules and builds session/module fixtures itself, so a module fixture may be built once per
worker that runs a test of the module; keep expensive work in session fixtures or cheap.

DDS isolation
-------------
`pytest_configure` runs in every worker before any test module is imported, and sets for the
worker and every process it starts (node processes inherit the environment):
`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` and `ROS_DOMAIN_ID` = the worker's own domain. The
controller draws a random base domain once per run and worker gwK gets base + K (within
1..101), so two workers of one run never see each other's nodes, and two runs on one machine
(two developers' suites) rarely share a domain. A new DDS test needs nothing more than:

* `import ros_helpers as rh` and create its rclpy Context only inside the test or a fixture
  (`rh.Client(namespace)` does), never at import time before pytest_configure has run;
* start node processes with the `ros_node` fixture (`from ros_helpers import ros_node`, or
  `ros_node = rh.ros_node` in the module): it puts them in a fresh namespace per test
  (`rh.fresh_namespace()`), so tests of one worker do not see each other's stale nodes either,
  and it checks at teardown that each process is alive and exits 0 on Ctrl-C;
* wait for conditions with `rh.wait_until(predicate, timeout)` / `client.wait_for(...)` and a
  generous timeout (`rh.WAIT`), never a fixed sleep or a timed assertion.

`rh.isolate_dds()` (the existing modules call it at import) keeps the domain set here; do not
set ROS_DOMAIN_ID anywhere else.

Shared fixtures
---------------
* `system` (session): the two-can system, loaded once per worker. Do not modify it:
  `system.with_obstacles(...)` gives a new one.
* `model` (session): `system.model`.
* `task` (module): (start, goal) of the two-can scene, a module's own copies.
* `two_can_plan(seed, **overrides)` (session): the default planner's result on the two-can task
  (`HandArmPlanner(system).plan(start, goal, seed=seed, max_time=60, **overrides)`), computed
  once per worker for each argument set and handed out as a deep copy (a test may modify it).
  Use it where several tests need the same seeded plan.

Files: every test writes into its own `tmp_path` (unique across workers too), never into a
fixed path under /tmp, demo_out/ or the checkout.
"""
import copy
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

import ros_helpers as rh  # noqa: E402  (test/ is on sys.path: pytest puts the conftest's folder there)


@pytest.hookimpl(optionalhook=True)  # a hook of xdist's: no error where xdist is missing
def pytest_xdist_auto_num_workers(config):
    """`-n auto`: a worker per core and one more, at least 3 (much of the suite waits on node
    processes and DDS round trips: on 2 cores, 3 workers took 2:37 against 3:27 with 2)."""
    return max(3, (os.cpu_count() or 1) + 1)


def pytest_configure(config):
    """This process's DDS domain (see the module docstring), before any test module is imported."""
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None:  # the xdist controller, or a run in one process
        config.ros_domain_base = rh.random_domain_id()
        index = 0
    else:
        config.ros_domain_base = workerinput["ros_domain_base"]
        index = int(workerinput["workerid"].lstrip("gw"))
    rh.isolate_dds(rh.worker_domain_id(config.ros_domain_base, index))


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """xdist (controller side): hand the run's base domain to each worker."""
    node.workerinput["ros_domain_base"] = node.config.ros_domain_base


# Modules with the longest single tests (a browser, node processes, DDS waits) run first, so no
# worker starts one of them when the others are nearly done; the rest keep their order.
LONG_FIRST = ("test_ros_reliability.py", "test_viewer_node.py", "test_viewer.py", "test_ros_node.py",
              "test_ros_pipeline.py", "test_cli.py")


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.path.name
        return LONG_FIRST.index(name) if name in LONG_FIRST else len(LONG_FIRST)

    items[:] = sorted(items, key=rank)  # stable: a module's tests stay in order


@pytest.fixture(scope="session")
def system():
    from hand_arm_planning.robot.system import load_system

    return load_system()


@pytest.fixture(scope="session")
def model(system):
    return system.model


@pytest.fixture(scope="module")
def task(system):
    """(start, goal) of the two-can scene (a module's own copy: tests may modify the arrays)."""
    return system.scene.configuration("start"), system.scene.configuration("goal")


@pytest.fixture(scope="session")
def two_can_plan(system):
    """plan(seed, **overrides): the default planner's seeded result on the two-can task with
    max_time 60 s, computed once per worker and argument set; each call returns a deep copy."""
    from hand_arm_planning.method.planner import HandArmPlanner

    planner = HandArmPlanner(system)
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    done = {}

    def plan(seed, **overrides):
        key = (seed, tuple(sorted(overrides.items())))
        if key not in done:
            done[key] = planner.plan(start, goal, seed=seed, max_time=60, **overrides)
        return copy.deepcopy(done[key])

    return plan
