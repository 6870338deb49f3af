# SPDX-License-Identifier: BSD-3-Clause
"""The 3-D page (viser): robot, obstacles, P_W and the line of sight, the palm path, playback.

`PlanViewer` owns a viser server and its scene: the robot's links (their collision primitives,
and the URDF's visual meshes where it has any) as frames posed by FK, the obstacles, the goal
(P_W, the goal's line of sight, grasp candidates) and the plan (palm path coloured by phase,
roadmap palm positions), with a time slider and play/pause. live.py runs one in a process of
its own for the planner node.

Scene node names (the tests look for them): /robot/<link> for every link with geometry,
/world/obstacles/<name> for every obstacle, /goal/target, /goal/sight, /goal/candidates,
/plan/palm_path, /plan/roadmap.
"""
from __future__ import annotations

import errno
import socket
import threading
import time
from pathlib import Path

import numpy as np

from hand_arm_planning.method.parameters import VIEWER_LIGHTINGS
from hand_arm_planning.viewer.plan_file import PlanView
from hand_arm_planning.yamlio import one_line_name

ARM_COLOUR = (200, 160, 32)  # Staubli yellow, as render.py draws it
HAND_COLOUR = (128, 144, 160)
OBSTACLE_COLOUR = (208, 80, 80)
FLOOR_COLOUR = (190, 190, 200)
TARGET_COLOUR = (32, 96, 208)
SIGHT_NOW_COLOUR = (90, 170, 255)
PATH_COLOUR = (40, 40, 40)
PHASE_COLOURS = ((230, 120, 20), (30, 150, 60), (150, 60, 190), (20, 150, 170), (200, 40, 90), (120, 110, 20))
ROADMAP_COLOUR = (120, 120, 120)
FRAME_RATE = 30.0  # playback updates per second while a client is connected
MAX_PATH_SEGMENTS = 2000  # palm path drawn with at most this many segments


def check_port(host: str, port: int, what: str = "--port") -> None:
    """ValueError naming the port when it is out of range, in use, or the host cannot be bound."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"{what}: {port!r} is not a port number (1-65535)")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ValueError(f"{what} {port}: host {one_line_name(host, 100)!r} cannot be resolved: {exc}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        try:
            probe.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ValueError(f"{what} {port}: port {port} on {host} is in use (another viewer or server? "
                                 "pick another port)") from None
            raise ValueError(f"{what} {port}: cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def _wxyz(rotations: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions w, x, y, z (batched Shepperd)."""
    R = np.asarray(rotations, float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    q = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    big = np.argmax(q, axis=-1)
    out = np.empty(R.shape[:-2] + (4,))
    s = np.sqrt(np.maximum(np.take_along_axis(q, big[..., None], -1)[..., 0], 1e-12)) * 2  # 4 * |component|
    d = {0: (R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]),
         1: (R[..., 2, 1] - R[..., 1, 2], R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]),
         2: (R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], R[..., 1, 2] + R[..., 2, 1]),
         3: (R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1])}
    for k, (a, b, c) in d.items():
        mask = big == k
        if not np.any(mask):
            continue
        sk = s[mask]
        comp = np.empty(sk.shape + (4,))
        others = [i for i in range(4) if i != k]
        comp[..., k] = sk / 4
        for i, v in zip(others, (a, b, c)):
            comp[..., i] = v[mask] / sk
        out[mask] = comp
    out *= np.where(out[..., :1] < 0, -1.0, 1.0)  # w >= 0
    return out


def _mesh_arrays(mesh_file, scale):
    """(vertices, faces) of a mesh file scaled; ValueError naming the file when it cannot be read."""
    import trimesh  # comes with yourdfpy

    try:
        mesh = trimesh.load(str(mesh_file), force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises assorted errors for bad files
        raise ValueError(f"mesh {one_line_name(mesh_file, 200)}: cannot be read: {exc}") from None
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ValueError(f"mesh {one_line_name(mesh_file, 200)}: no triangles")
    return np.asarray(mesh.vertices, float) * np.asarray(scale, float), np.asarray(mesh.faces, np.int32)


def visual_meshes(urdf_path) -> list[tuple[str, np.ndarray, str, tuple]]:
    """The URDF's visual meshes that exist as files: (link, origin 4x4, file, scale) each.

    Relative names are taken from the URDF's folder, file:// names as paths; package:// names
    are looked up in the folders above the URDF (<folder>/<package>/<rest>); others are skipped."""
    import yourdfpy

    from hand_arm_planning.robot.urdf import mesh_path

    urdf_path = Path(urdf_path)
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False,
                               build_collision_scene_graph=False, load_collision_meshes=False).robot
    out = []
    for link in robot.links:
        for v in link.visuals:
            if v.geometry is None or v.geometry.mesh is None:
                continue
            found = mesh_path(v.geometry.mesh.filename, urdf_path)
            if found is None:
                continue
            scale = v.geometry.mesh.scale if v.geometry.mesh.scale is not None else (1.0, 1.0, 1.0)
            origin = np.eye(4) if v.origin is None else np.asarray(v.origin, float)
            out.append((link.name, origin, str(found), tuple(np.broadcast_to(np.asarray(scale, float), (3,)))))
    return out


# How the page lights the scene: "environment" is viser's image-based lighting (an HDR environment
# map the browser prefilters once); "plain" is the default lights alone, for a browser without a GPU,
# where software WebGL takes seconds of the page's main thread to prefilter the map.
def check_lighting(lighting, flag: str = "--lighting") -> None:
    if lighting not in VIEWER_LIGHTINGS:
        raise ValueError(f"{flag} {lighting!r}: must be one of {', '.join(VIEWER_LIGHTINGS)}")


class PlanViewer:
    """A viser server showing one robot in its world and, once given, a plan to play back."""

    def __init__(self, system, host: str = "127.0.0.1", port: int = 8080, title: str = "hand_arm_planning",
                 port_flag: str = "--port", lighting: str = "environment", lighting_flag: str = "--lighting"):
        import rich
        import viser

        check_lighting(lighting, lighting_flag)
        check_port(host, port, port_flag)
        rich.get_console().quiet = True  # viser prints a banner and "Server stopped" through rich: the caller says
        self.system = system
        self.model = system.model
        self._sight_link = system.kinematics.sight_link
        self.base = np.asarray(system.scene.robot_base, float)
        self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        if self.server.get_port() != port:  # viser moves on to the next free port: taken in the meantime
            self.server.stop()
            raise ValueError(f"{port_flag} {port}: port {port} on {host} is in use (pick another port)")
        self.host, self.port = host, port
        self._lock = threading.RLock()
        self._plan: PlanView | None = None
        self._time = 0.0
        self._playing = False
        self._stop = threading.Event()
        self._last_tick = time.monotonic()
        self._obstacles = {}
        self._target = None
        self._sight_now = None
        self._goal_nodes = []
        self._plan_nodes = []
        scene = self.server.scene
        scene.set_up_direction("+z")
        if lighting == "plain":
            scene.configure_environment_map(None)
        scene.add_grid("/world/grid", width=4.0, height=4.0, cell_size=0.1, section_size=0.5)
        self._link_frames = self._add_robot()
        self._add_gui()
        self.set_world(system.scene.obstacles)
        self.set_goal(system.scene.target_point)
        self._pose_robot(self._rest_configuration())
        self._thread = threading.Thread(target=self._play_loop, name="viewer_playback", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ the page
    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host else f"[{self.host}]"
        return f"http://{host}:{self.port}"

    def scene_node_names(self) -> list[str]:
        """The names of the scene nodes on the server now (what every client is sent)."""
        return sorted(self.server.scene._handle_from_node_name)  # viser keeps no public listing

    def client_count(self) -> int:
        return len(self.server.get_clients())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.server.stop()

    # ------------------------------------------------------------------ robot
    def _add_robot(self) -> dict:
        scene, model = self.server.scene, self.model
        hand_links = set(self._hand_links())
        frames = {}
        for k, g in enumerate(model.geometries):
            name = f"/robot/{g.link}"
            if g.link not in frames:
                frames[g.link] = scene.add_frame(name, show_axes=False)
            colour = HAND_COLOUR if g.link in hand_links else ARM_COLOUR
            self._add_shape(f"{name}/collision_{k}", g.type, g.size, g.origin, colour, g.mesh_file, g.mesh_scale)
        if model.urdf_path is not None:
            for k, (link, origin, mesh_file, scale) in enumerate(visual_meshes(model.urdf_path)):
                if link not in frames:
                    frames[link] = scene.add_frame(f"/robot/{link}", show_axes=False)
                colour = HAND_COLOUR if link in hand_links else ARM_COLOUR
                self._add_shape(f"/robot/{link}/visual_{k}", "mesh", (), origin, colour, mesh_file, scale)
        return frames

    def _hand_links(self) -> list[str]:
        """Links below the flange's child joints that the hand's joints move, by the checker's flag."""
        checker = self.system.checker
        return [link for link, hand in zip(checker.geometry_links, checker.geometry_is_hand) if hand]

    def _add_shape(self, name, kind, size, pose, colour, mesh_file=None, mesh_scale=(1, 1, 1), opacity=None):
        scene = self.server.scene
        pose = np.asarray(pose, float)
        where = {"wxyz": _wxyz(pose[:3, :3]), "position": pose[:3, 3]}
        if kind == "box":
            return scene.add_box(name, colour, tuple(size), opacity=opacity, **where)
        if kind == "cylinder":
            return scene.add_cylinder(name, radius=size[0], height=size[1], color=colour, opacity=opacity, **where)
        if kind == "sphere":
            return scene.add_icosphere(name, radius=size[0], color=colour, opacity=opacity, **where)
        if kind == "capsule":  # a cylinder with its caps' extent: close enough for a view
            return scene.add_cylinder(name, radius=size[0], height=size[1] + 2 * size[0], color=colour,
                                      opacity=opacity, **where)
        if kind == "mesh":
            try:
                vertices, faces = _mesh_arrays(mesh_file, mesh_scale)
            except ValueError:
                return scene.add_frame(name, show_axes=False, **where)  # an unreadable mesh: its place only
            return scene.add_mesh_simple(name, vertices, faces, color=colour, opacity=opacity, **where)
        raise ValueError(f"{name}: unknown shape type {kind!r}")

    def _rest_configuration(self) -> np.ndarray:
        configs = self.system.scene.configurations
        if "start" in configs:
            return configs["start"]
        return np.clip(np.zeros(self.model.dof), self.model.lower, self.model.upper)

    def _pose_robot(self, q) -> None:
        poses = self.model.fk(np.asarray(q, float), self.base)
        index = self.model.link_index
        links = list(self._link_frames)
        chosen = poses[[index[n] for n in links]]
        quats = _wxyz(chosen[:, :3, :3])
        with self.server.atomic():
            for n, quat, pos in zip(links, quats, chosen[:, :3, 3]):
                frame = self._link_frames[n]
                frame.wxyz = quat
                frame.position = pos
            if self._sight_now is not None:
                self._show_sight_now(poses[index[self._sight_link]])

    # ------------------------------------------------------------------ world and goal
    def set_world(self, obstacles) -> None:
        """Show exactly these obstacles (scene.Obstacle): the others are removed."""
        with self._lock:
            for handle in self._obstacles.values():
                handle.remove()
            self._obstacles = {}
            self._world = list(obstacles)
            for o in obstacles:
                colour = FLOOR_COLOUR if o.name == "floor" else OBSTACLE_COLOUR
                self._obstacles[o.name] = self._add_shape(
                    f"/world/obstacles/{o.name}", o.type, o.size, o.pose, colour, o.mesh_file,
                    o.mesh_scale, opacity=0.6)

    def set_goal(self, target_point=None, candidate_poses=None, goal_configuration=None, qualities=None) -> None:
        """P_W, the goal's line of sight (from the sight frame of goal_configuration) and the
        grasp candidates' palm poses (K, 4, 4), each with a dot coloured by its rank when
        `qualities` (K, 2: quality, opposition) are given: green the best (the highest
        quality, then opposition), red the worst."""
        scene = self.server.scene
        with self._lock:
            for handle in self._goal_nodes:
                handle.remove()
            self._goal_nodes = []
            self._sight_now = None
            self._target = None if target_point is None else np.asarray(target_point, float).reshape(3)
            if self._target is not None:
                self._goal_nodes.append(scene.add_icosphere("/goal/target", radius=0.02, color=TARGET_COLOUR,
                                                            position=self._target))
                self._sight_now = scene.add_line_segments("/goal/sight_now", np.zeros((1, 2, 3)),
                                                          SIGHT_NOW_COLOUR, thickness=0.004)
                self._goal_nodes.append(self._sight_now)
                if goal_configuration is not None:
                    origin = self.system.sight_pose(np.asarray(goal_configuration, float))[:3, 3]
                    self._goal_nodes.append(scene.add_line_segments(
                        "/goal/sight", np.array([[origin, self._target]]), TARGET_COLOUR, thickness=0.008))
            if candidate_poses is not None and len(candidate_poses):
                poses = np.asarray(candidate_poses, float).reshape(-1, 4, 4)
                self._goal_nodes.append(scene.add_batched_axes(
                    "/goal/candidates", batched_wxyzs=_wxyz(poses[:, :3, :3]), batched_positions=poses[:, :3, 3],
                    axes_length=0.06, axes_radius=0.004))
                if qualities is not None and len(qualities) == len(poses):
                    q = np.asarray(qualities, float).reshape(len(poses), -1)
                    order = np.lexsort(q.T[::-1])  # ascending by quality, then opposition
                    share = np.empty(len(q))
                    share[order] = np.arange(len(q)) / max(len(q) - 1, 1)
                    colours = np.stack([1.0 - share, share, np.zeros_like(share)], axis=1)
                    self._goal_nodes.append(scene.add_point_cloud(
                        "/goal/candidate_quality", points=poses[:, :3, 3], colors=colours, point_size=0.015))

    def _show_sight_now(self, sight_pose) -> None:
        """The line of sight now: from the sight frame along its x_p, as far as P_W is."""
        origin = sight_pose[:3, 3]
        length = float(np.linalg.norm(self._target - origin))
        self._sight_now.points = np.array([[origin, origin + length * sight_pose[:3, 0]]])

    # ------------------------------------------------------------------ the plan
    def set_plan(self, plan: PlanView | None, time_s: float | None = None) -> None:
        """Show a plan: the palm path (by phase), roadmap palm positions, candidates, playback.

        time_s None: play it in a loop from the start; a number: paused at that time."""
        scene = self.server.scene
        if plan is not None and plan.joint_names != self.model.joint_names:
            raise ValueError(f"the plan's joint names {plan.joint_names[:3]}... do not match the robot's")
        with self._lock:
            for handle in self._plan_nodes:
                handle.remove()
            self._plan_nodes = []
            self._plan = plan
            if plan is None:
                self._playing = False
                self._update_controls()
                return
            self.set_goal(plan.target_point if plan.target_point is not None else self.system.scene.target_point,
                          plan.candidate_poses, plan.positions[-1], plan.candidate_qualities)
            palms = self.system.palm_pose(plan.positions)[:, :3, 3]
            self._plan_nodes.append(scene.add_line_segments("/plan/palm_path", *self._path_segments(plan, palms),
                                                            thickness=0.008))
            if plan.roadmap_palm_positions is not None:
                pts = plan.roadmap_palm_positions
                self._plan_nodes.append(scene.add_point_cloud("/plan/roadmap", pts, ROADMAP_COLOUR,
                                                              point_size=0.006, visible=self._roadmap_box.value))
            self._aim_camera(np.vstack([palms, [self._target]]) if self._target is not None else palms)
            self._playing = time_s is None
            self._time = 0.0 if time_s is None else float(time_s)
            self._last_tick = time.monotonic()
            self._update_controls()
            self._show_time(self._time)

    def _aim_camera(self, points: np.ndarray) -> None:
        """The camera new pages open with: looking at the middle of `points` from beside the
        reach (square to the line from the robot's base to them), a little beyond and above."""
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        reach = max(0.8, 1.5 * float(np.ptp(points, axis=0).max()))
        out = centre[:2] - self.base[:2, 3]
        out = out / np.linalg.norm(out) if np.linalg.norm(out) > 1e-6 else np.array([1.0, 0.0])
        side = np.array([out[1], -out[0]])
        camera = self.server.initial_camera
        camera.look_at = centre
        camera.position = centre + reach * np.array([*(1.2 * side + 0.5 * out), 0.8])

    @staticmethod
    def _path_segments(plan: PlanView, palms: np.ndarray):
        """(segments (S, 2, 3), colours (S, 2, 3)): the palm path, each segment coloured by its phase."""
        n = len(palms)
        if n < 2:
            palms = np.vstack([palms, palms])
            n = 2
        idx = np.unique(np.linspace(0, n - 1, min(n, MAX_PATH_SEGMENTS + 1)).round().astype(int))
        segments = np.stack([palms[idx[:-1]], palms[idx[1:]]], 1)
        colours = np.tile(np.array(PATH_COLOUR, np.uint8), (len(segments), 2, 1))
        for k, p in enumerate(plan.phases):
            inside = (idx[:-1] >= p.start) & (idx[1:] <= max(p.end, p.start + 1))
            colours[inside] = PHASE_COLOURS[k % len(PHASE_COLOURS)]
        return segments, colours

    # ------------------------------------------------------------------ playback
    def _add_gui(self) -> None:
        gui = self.server.gui
        self._info = gui.add_markdown("No plan yet: the robot at the scene's start configuration.")
        self._slider = gui.add_slider("time [s]", min=0.0, max=1.0, step=0.01, initial_value=0.0, disabled=True)
        self._play_button = gui.add_button("Play", disabled=True)
        self._speed = gui.add_slider("speed", min=0.1, max=2.0, step=0.1, initial_value=1.0)
        self._phase_text = gui.add_markdown("")
        self._roadmap_box = gui.add_checkbox("roadmap palm positions", True)

        @self._slider.on_update
        def _(event) -> None:
            if event.client is None:  # set here, by the playback
                return
            with self._lock:
                self._playing = False
                self._time = float(self._slider.value)
                self._update_controls()
                self._show_time(self._time)

        @self._play_button.on_click
        def _(event) -> None:
            self.play() if not self._playing else self.pause()

        @self._roadmap_box.on_update
        def _(event) -> None:
            with self._lock:
                for handle in self._plan_nodes:
                    if handle.name == "/plan/roadmap":
                        handle.visible = self._roadmap_box.value

    def play(self) -> None:
        with self._lock:
            if self._plan is None:
                return
            self._playing = True
            self._last_tick = time.monotonic()
            self._update_controls()

    def pause(self) -> None:
        with self._lock:
            self._playing = False
            self._update_controls()

    def seek(self, time_s: float) -> None:
        """Show the plan at time_s (paused)."""
        with self._lock:
            self._playing = False
            self._time = float(time_s)
            self._update_controls()
            self._show_time(self._time)

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def time(self) -> float:
        return self._time

    def _update_controls(self) -> None:
        plan = self._plan
        self._slider.disabled = plan is None
        self._play_button.disabled = plan is None
        self._play_button.label = "Pause" if self._playing else "Play"
        if plan is None:
            self._info.content = "No plan yet: the robot at the scene's start configuration."
            return
        self._slider.max = max(round(plan.duration, 2), 0.01)
        phases = ", ".join(p.name for p in plan.phases) or "none in the file"
        self._info.content = (f"**{one_line_name(Path(plan.source).name if plan.source else 'plan', 80)}**: "
                              f"{len(plan.times)} points, {plan.duration:.2f} s; phases: {phases}")

    def _show_time(self, t: float) -> None:
        plan = self._plan
        if plan is None:
            return
        t = min(max(t, 0.0), plan.duration)
        self._pose_robot(plan.configuration_at(t))
        self._pose_held(plan, t)
        self._slider.value = min(round(t, 2), self._slider.max)
        phase = plan.phase_at(t)
        self._phase_text.content = f"phase: **{phase.name}**" if phase else ("" if not plan.phases else "phase: -")

    def _pose_held(self, plan: PlanView, t: float) -> None:
        """A pick's held object where the palm carries it at t (where the scene has it before)."""
        if plan.held is None or plan.held.name not in self._obstacles:
            return
        pose = plan.held_pose(t, self.system.palm_pose)
        if pose is None:
            pose = next((o.pose for o in self._world if o.name == plan.held.name), None)
        if pose is not None:
            handle = self._obstacles[plan.held.name]
            handle.position, handle.wxyz = pose[:3, 3], _wxyz(pose[:3, :3])

    def _play_loop(self) -> None:
        period = 1.0 / FRAME_RATE
        while not self._stop.wait(period):
            with self._lock:
                now = time.monotonic()
                elapsed, self._last_tick = now - self._last_tick, now
                if not self._playing or self._plan is None or not self.server.get_clients():
                    continue  # nobody is watching: no work
                duration = self._plan.duration
                self._time = (self._time + elapsed * float(self._speed.value)) % duration if duration > 0 else 0.0
                self._show_time(self._time)
