# SPDX-License-Identifier: BSD-3-Clause
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))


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
