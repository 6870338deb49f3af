# SPDX-License-Identifier: BSD-3-Clause
"""The planner node's viewer: `LiveViewer` runs a PlanViewer (scene_view.py) in a process of
its own; the node hands it the latest world, goal and plan and returns at once (only the
newest of each is shown), so the viewer never holds up planning. `start_live_viewer`: the
node's viewer_port."""
from __future__ import annotations

import threading
import time

import numpy as np

from hand_arm_planning.method.constraint import SIGHT_DISTANCE
from hand_arm_planning.viewer.plan_file import PlanView, plan_view_from_trajectory
from hand_arm_planning.viewer.scene_view import PlanViewer, check_lighting, check_port


class _LiveScene:
    """The child process's side: a PlanViewer drawing what the node posts."""

    def __init__(self, viewer: PlanViewer):
        self.viewer = viewer
        self.candidates = None  # the latest goal's grasp candidates (K, 4, 4), shown with its plan

    def draw(self, kind, value) -> None:
        if kind == "world":
            self.viewer.set_world(value)
        elif kind == "request":
            self._draw_request(value)
        elif kind == "plan":
            if value.candidate_poses is None and self.candidates is not None:
                value.candidate_poses = self.candidates
            self.viewer.set_plan(value)
        else:
            raise ValueError(f"unknown update {kind!r}")

    def _draw_request(self, goal) -> None:
        system = self.viewer.system
        if isinstance(goal, np.ndarray):
            sight = system.sight_pose(goal)
            self.candidates = None
            self.viewer.set_goal(sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0], None, goal)
            return
        goals = goal if isinstance(goal, (list, tuple)) else [goal]
        self.candidates = np.stack([np.asarray(g.palm_pose, float) for g in goals])
        sight = self.candidates[0] @ system.kinematics.palm_to_sight
        target = sight[:3, 3] + SIGHT_DISTANCE * sight[:3, 0] if len(goals) == 1 else None
        self.viewer.set_goal(target, self.candidates)

    def state(self) -> dict:
        v = self.viewer
        return {"names": v.scene_node_names(), "playing": v.playing, "time": v.time, "clients": v.client_count(),
                "duration": None if v._plan is None else v._plan.duration,
                "phases": [] if v._plan is None else [p.name for p in v._plan.phases]}


def _serve(updates, replies, files, host, port, port_flag, lighting="environment") -> None:
    """The viewer process: draw every update from `updates` until it closes (or the parent dies)."""
    import signal

    from hand_arm_planning.robot.system import load_system

    # Ctrl-C in a terminal reaches the whole process group: the node shuts this process down in
    # its own order (or it ends when the node's end of the pipe closes).
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    try:
        viewer = PlanViewer(load_system(*files), host, port, title="hand_arm_planner (live)", port_flag=port_flag,
                            lighting=lighting, lighting_flag="viewer_lighting")
    except Exception as exc:  # noqa: BLE001 - told to the parent, which raises it
        replies.send(("error", f"{exc}" if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"))
        return
    scene = _LiveScene(viewer)
    replies.send(("ready", viewer.url))
    try:
        while True:
            try:
                kind, value = updates.recv()
            except (EOFError, OSError):  # the node is gone
                break
            if kind == "close":
                break
            if kind == "state":
                replies.send(("state", scene.state()))
                continue
            try:
                scene.draw(kind, value)
            except Exception as exc:  # noqa: BLE001 - a view must not stop: say it, go on
                replies.send(("log", f"viewer: cannot show the {kind}: {type(exc).__name__}: {exc}"))
    finally:
        viewer.close()


class LiveViewer:
    """The node's viewer: a PlanViewer in a process of its own, fed without waiting.

    `show_world`, `show_request` and `show_result` store what they are given and return; a
    thread sends the newest of each to the viewer process (older ones not yet sent are
    dropped), which draws them: the viewer's work (drawing, playback, the clients' traffic)
    never takes the planner's interpreter. A drawing error comes back through `log` and the
    viewer goes on. files: (urdf, scene, collision_config, robot) as load_system takes them."""

    def __init__(self, files=(None, None, None, None), host: str = "127.0.0.1", port: int = 8080, log=print,
                 port_flag: str = "viewer_port", timeout: float = 120.0, lighting: str = "environment"):
        import multiprocessing

        check_lighting(lighting, "viewer_lighting")
        check_port(host, port, port_flag)
        ctx = multiprocessing.get_context("spawn")  # no fork of a process with ROS threads
        child_updates, self._updates = ctx.Pipe(duplex=False)  # (receiving end, sending end)
        self._replies, child_replies = ctx.Pipe(duplex=False)
        self._process = ctx.Process(target=_serve, name="hand_arm_planning_viewer", daemon=True,
                                    args=(child_updates, child_replies, tuple(files), host, port, port_flag, lighting))
        self._process.start()
        child_updates.close()
        child_replies.close()
        if not self._replies.poll(timeout):
            self._process.terminate()
            raise ValueError(f"{port_flag} {port}: the viewer did not start within {timeout:g} s")
        kind, value = self._replies.recv()
        if kind != "ready":
            self._process.join(5.0)
            raise ValueError(value)
        self.url = value
        self._log = log
        self._slots: dict = {}
        self._states = []
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._closed = False
        self._sender = threading.Thread(target=self._send_loop, name="viewer_updates", daemon=True)
        self._reader = threading.Thread(target=self._read_loop, name="viewer_replies", daemon=True)
        self._sender.start()
        self._reader.start()

    # ------------------------------------------------------------------ what the node posts
    def show_world(self, obstacles) -> None:
        """The world's obstacles now (scene.Obstacle)."""
        self._post("world", list(obstacles))

    def show_request(self, goal) -> None:
        """A goal as the node holds it: a configuration (dof,), a GraspGoal or a list of them."""
        self._post("request", goal)

    def show_result(self, result, trajectory, phases=None) -> None:
        """A planner result (method/planner.py PlanResult) with its TimedTrajectory and the timed
        phases (TimedPlan.phases: {"name", "start_point", "end_point", ...}) if any."""
        self._post("result", (result, trajectory, phases))

    def _post(self, kind, value) -> None:
        with self._cond:
            self._slots[kind] = value
            self._cond.notify_all()

    # ------------------------------------------------------------------ the threads
    def _send_loop(self) -> None:
        while True:
            with self._cond:
                while not self._slots and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                slots, self._slots = self._slots, {}
                self._busy = True
            for kind in ("world", "request", "result"):
                if kind not in slots:
                    continue
                value = slots[kind]
                try:
                    if kind == "result":
                        kind, value = "plan", _plan_of(*value)
                    self._send((kind, value))
                except Exception as exc:  # noqa: BLE001 - a view must not stop the node
                    self._log(f"viewer: cannot show the {kind}: {type(exc).__name__}: {exc}")
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    _busy = False

    def _send(self, message) -> None:
        with self._send_lock:
            try:
                self._updates.send(message)
            except (OSError, ValueError, BrokenPipeError):
                if not self._closed:
                    self._log("viewer: the viewer process has stopped; nothing more is shown")
                    self._closed = True

    def _read_loop(self) -> None:
        while True:
            try:
                kind, value = self._replies.recv()
            except (EOFError, OSError):
                return
            if kind == "log":
                self._log(value)
            elif kind == "state":
                with self._cond:
                    self._states.append(value)
                    self._cond.notify_all()

    # ------------------------------------------------------------------ tests, benchmarks, shutdown
    def state(self, timeout: float = 30.0) -> dict:
        """Once everything posted so far is drawn: {'names', 'playing', 'time', 'clients', 'duration', 'phases'}."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while (self._slots or self._busy) and time.monotonic() < deadline:
                self._cond.wait(0.05)
            self._states.clear()
        self._send(("state", None))
        with self._cond:
            while not self._states and time.monotonic() < deadline:
                self._cond.wait(0.05)
            if not self._states:
                raise TimeoutError(f"the viewer process did not answer within {timeout:g} s")
            return self._states.pop()

    def close(self) -> None:
        with self._cond:
            closed, self._closed = self._closed, True
            self._cond.notify_all()
        self._sender.join(2.0)
        if not closed:
            self._send_after_close(("close", None))
        self._process.join(5.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5.0)
        self._updates.close()

    def _send_after_close(self, message) -> None:
        with self._send_lock:
            try:
                self._updates.send(message)
            except (OSError, ValueError):
                pass


def _plan_of(result, trajectory, phases=None) -> PlanView:
    """The PlanView of the node's last plan (built in the sender thread: arrays only, no FK)."""
    return plan_view_from_trajectory(result.joint_names, trajectory, result.target_point,
                                     getattr(result, "roadmap_palm_positions", None), None, phases,
                                     source="the node's last plan", attachment=getattr(result, "attachment", None))


def start_live_viewer(files, host: str, port: int, log=print, lighting: str = "environment") -> LiveViewer | None:
    """The node's viewer: None when port is 0 (off); ValueError naming viewer_port when it cannot serve."""
    if port == 0:
        return None
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ValueError("viewer_port: the viewer needs viser (pip install -e '.[viewer]'; make setup "
                         "installs it)") from None
    return LiveViewer(files, host, port, log=log, port_flag="viewer_port", lighting=lighting)
