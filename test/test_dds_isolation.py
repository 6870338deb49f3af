# SPDX-License-Identifier: BSD-3-Clause
"""The test run's DDS isolation (test/conftest.py): each xdist worker on a domain of its own,
localhost-only discovery, inherited by the processes a test starts."""
import os
import subprocess
import sys

import ros_helpers as rh


def test_worker_domains_are_distinct_and_valid():
    for base in (1, 50, 100, 101):
        domains = [rh.worker_domain_id(base, k) for k in range(len(rh.DOMAIN_IDS))]
        assert domains[0] == base
        assert sorted(domains) == list(rh.DOMAIN_IDS)  # all distinct, all in 1..101


def test_this_worker_is_on_its_own_domain(pytestconfig):
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    expected = rh.worker_domain_id(pytestconfig.ros_domain_base, int(worker.lstrip("gw")))
    assert os.environ["ROS_DOMAIN_ID"] == str(expected)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    rh.isolate_dds()  # what the DDS modules call at import: keeps the worker's domain
    assert os.environ["ROS_DOMAIN_ID"] == str(expected)


def test_started_processes_inherit_the_domain():
    out = subprocess.run([sys.executable, "-c", "import os; print(os.environ['ROS_DOMAIN_ID'], "
                          "os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])"], capture_output=True, text=True, check=True,
                         timeout=60)
    assert out.stdout.split() == [os.environ["ROS_DOMAIN_ID"], "LOCALHOST"]
