# SPDX-License-Identifier: BSD-3-Clause
"""A 3-D page in the browser for a plan (viser): `hand-arm-plan view` and the node's `viewer_port`.

plan_file.py reads and checks what is shown (no viser import); scene_view.py serves it (PlanViewer),
live.py runs that in a process of its own for the node (LiveViewer).
"""
