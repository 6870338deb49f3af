# SPDX-License-Identifier: BSD-3-Clause
"""The node's `roadmap_file`: a static cell's roadmap across restarts.

Loaded at start-up when the file exists (method/roadmap_file.py: refused, with a warning that
says what differs, when it was made for another robot or world, or is truncated or corrupt: the
planner then builds afresh); the P_W, margins and parameters are checked by the first plan that
asks for it. Saved after every successful plan, once its result is out. A file that is not a
roadmap (or is truncated or corrupt) is never overwritten. No planning here.
"""
from __future__ import annotations

from pathlib import Path

from hand_arm_planning.method.roadmap_file import RoadmapFileError
from hand_arm_planning.yamlio import one_line


class RoadmapKeeper:
    def __init__(self, planner, path: str, log):
        self.planner, self.path, self.log = planner, Path(path) if path else None, log
        self.writable = self.path is not None
        if self.path is not None and self.path.exists():
            try:
                loaded = planner.roadmaps.load(self.path, planner.system)
                log.info(f"roadmap_file {self.path}: {len(loaded.roadmap.nodes)} nodes, "
                         f"{len(loaded.roadmap.certified)} certified edges loaded")
            except RoadmapFileError as exc:
                self.writable = exc.mismatch  # a roadmap for something else is replaced; another file is kept
                log.warning(f"roadmap_file: {one_line(exc)}; the roadmap is built afresh"
                            + ("" if self.writable else " and the file is not overwritten"))

    def save(self) -> None:
        if not self.writable:
            return
        try:
            self.planner.roadmaps.save(self.path)
        except OSError as exc:
            self.log.warning(f"roadmap_file {self.path}: cannot be written: {one_line(exc)}")
