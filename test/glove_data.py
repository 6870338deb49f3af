# SPDX-License-Identifier: BSD-3-Clause
"""Where the glove recordings are: ../shared/data/glove beside the checkout, or
$HAND_ARM_PLANNING_GLOVE_DIR. Tests that need them skip with a reason when absent."""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GLOVE_DIR = Path(os.environ.get("HAND_ARM_PLANNING_GLOVE_DIR")
                 or REPO.parent / "shared/data/glove")
GLOVE_CSV = GLOVE_DIR / "cyberglove_reach_to_grasp.csv.gz"
needs_glove = pytest.mark.skipif(
    not GLOVE_CSV.is_file(),
    reason=f"glove recordings not found at {GLOVE_CSV} (set HAND_ARM_PLANNING_GLOVE_DIR)")
