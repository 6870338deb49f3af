# SPDX-License-Identifier: BSD-3-Clause
import sys

from hand_arm_planning.cli.main import main

sys.exit(main())
