# SPDX-License-Identifier: BSD-3-Clause
"""Where the package's data files (urdf/, config/) are, however it was installed.

Looked up in this order: $HAND_ARM_PLANNING_SHARE; the source tree (a checkout or an
editable install); <prefix>/share/hand_arm_planning for a colcon install (prefix found from
this file's site-packages) or a pip install into a venv (sys.prefix); the ament index.
"""
from __future__ import annotations

import os
import sys
from functools import lru_cache
from pathlib import Path

PACKAGE = "hand_arm_planning"
DEFAULT_URDF = "urdf/tx90_sah.urdf"
DEFAULT_SCENE = "config/scenes/two_cans.yaml"
DEFAULT_PLANNER_CONFIG = "config/planner.yaml"
DEFAULT_COLLISION_CONFIG = "config/collision.yaml"
DEFAULT_ROBOT = "config/robots/tx90_sah.yaml"


def _candidates():
    env = os.environ.get("HAND_ARM_PLANNING_SHARE")
    if env:
        yield Path(env)
    here = Path(__file__).resolve().parent
    yield here.parent  # source tree: <repo>/hand_arm_planning/resources.py
    # colcon: <prefix>/lib/python3.X/site-packages/hand_arm_planning/resources.py
    if len(here.parents) >= 4:
        yield here.parents[3] / "share" / PACKAGE
    yield Path(sys.prefix) / "share" / PACKAGE
    try:
        from ament_index_python.packages import get_package_share_directory
        yield Path(get_package_share_directory(PACKAGE))
    except Exception:  # not a ROS environment, or the package is not in the index
        return


@lru_cache(maxsize=None)
def share_dir() -> Path:
    for c in _candidates():
        if (c / DEFAULT_URDF).is_file():
            return c
    raise FileNotFoundError(
        f"cannot find the {PACKAGE} data files (urdf/, config/); set HAND_ARM_PLANNING_SHARE "
        "to the folder that holds them")


def data_path(relative: str) -> Path:
    """Absolute path of an installed data file, e.g. data_path('config/planner.yaml')."""
    return share_dir() / relative
