# SPDX-License-Identifier: BSD-3-Clause
"""The 3-D viewer (viser): reading plan files, the scene it serves, `hand-arm-plan view`, the
live viewer the node uses, and the page in a real browser (Chromium driven by playwright)."""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hand_arm_planning.cli.main import main
from hand_arm_planning.method.planner import HandArmPlanner, PlannerConfig
from hand_arm_planning.method.timed_plan import plan_and_time
from hand_arm_planning.viewer.plan_file import PlanView, read_plan_file

viser = pytest.importorskip("viser", reason="the viewer needs viser: pip install -e '.[viewer]' (make setup does)")
from hand_arm_planning.viewer.live import LiveViewer  # noqa: E402
from hand_arm_planning.viewer.scene_view import PlanViewer  # noqa: E402

from ros_helpers import wait_until  # noqa: E402
from viewer_browser import CHROMIUM, NO_CHROMIUM, client_scene_tree, free_port, launch, steady_screenshot  # noqa: E402

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


@pytest.fixture(scope="module")
def planned(system):
    """A real timed plan of the two-can task (seed 0) as the JSON `plan` writes."""
    planner = HandArmPlanner(system, PlannerConfig.from_yaml())
    timed = plan_and_time(planner, system.scene.configuration("start"), system.scene.configuration("goal"), seed=0)
    assert timed.success, timed.result.message
    return timed.to_json_dict()


def write(path: Path, data) -> Path:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def with_phases(data: dict) -> dict:
    n = len(data["points"])
    return {**data, "phases": [{"name": "reach", "start": 0, "end": n // 2},
                               {"name": "approach", "start": n // 2, "end": n - 1}]}


# ---------------------------------------------------------------------------- the file
def test_plan_file_gives_the_timed_points_and_phases(planned, system, tmp_path):
    view = read_plan_file(write(tmp_path / "p.json", with_phases(planned)), system.model)
    pts = planned["points"]
    assert view.positions.shape == (len(pts), system.model.dof)
    np.testing.assert_allclose(view.positions[-1], pts[-1]["positions"])
    assert view.duration == pytest.approx(pts[-1]["time_from_start"])
    np.testing.assert_allclose(view.configuration_at(0.0), pts[0]["positions"])
    np.testing.assert_allclose(view.configuration_at(view.duration + 1), pts[-1]["positions"])
    mid = 0.5 * (view.times[10] + view.times[11])
    np.testing.assert_allclose(view.configuration_at(mid), 0.5 * (view.positions[10] + view.positions[11]))
    np.testing.assert_allclose(view.target_point, planned["target_point"])
    assert [p.name for p in view.phases] == ["reach", "approach"]
    assert view.roadmap_palm_positions.shape == (len(planned["roadmap_palm_positions"]), 3)  # `plan` writes them
    assert view.phase_at(0.0).name == "reach" and view.phase_at(view.duration).name == "approach"
    # Without phases, and a file with only the path: timed here, start and goal kept.
    bare = {k: v for k, v in planned.items() if k != "phases"}
    assert read_plan_file(write(tmp_path / "q.json", bare), system.model).phases == []
    # The planner's own phases (timed_plan.py): their trajectory points are used.
    own = read_plan_file(write(tmp_path / "o.json", planned), system.model).phases
    assert [(p.name, p.start, p.end) for p in own] == [(p["name"], p["start_point"], p["end_point"])
                                                       for p in planned["phases"]]
    path_only = {k: v for k, v in bare.items() if k not in ("points", "duration")}
    view = read_plan_file(write(tmp_path / "r.json", path_only), system.model)
    np.testing.assert_allclose(view.positions[0], planned["path"][0], atol=1e-9)
    np.testing.assert_allclose(view.positions[-1], planned["path"][-1], atol=1e-9)
    assert view.duration > 0 and np.all(np.diff(view.times) >= 0)


def bad_files(planned):
    names = list(planned["joint_names"])
    swapped = names[1:] + names[:1]
    point = planned["points"][0]
    yield "missing.json", None, "cannot be read"
    yield "broken.json", "{not json", "result file"
    yield "list.json", [1, 2], "expected a JSON object"
    yield "names.json", {**planned, "joint_names": swapped}, "do not match the robot's"
    yield "unknown.json", {**planned, "joint_names": names[:-1] + ["elbow_9"]}, \
        "not in the URDF: ['elbow_9']; missing: ['sah_ring_medium']"
    yield "failed.json", {"success": False, "failure_reason": "timeout", "joint_names": names, "points": []}, \
        "the plan failed ('timeout')"
    yield "point.json", {**planned, "points": [point, {"positions": [0.0] * 3, "time_from_start": 1.0}]}, \
        "points[1].positions"
    yield "time.json", {**planned, "points": [{**point, "time_from_start": 1.0}, point]}, \
        "points[1].time_from_start"
    yield "phase.json", {**planned, "phases": [{"name": "reach", "start": 0, "end": 10 ** 6}]}, "phases[0].end"
    yield "phase2.json", {**planned, "phases": [{"name": "reach", "start": 5, "end": 2}]}, "end 2 is before start 5"
    yield "phase3.json", {**planned, "phases": [{"start": 0, "end": 1}]}, "phases[0]: missing ['name']"


def test_bad_input_is_one_line_naming_the_problem(planned, tmp_path, capsys):
    port = free_port()
    for name, content, expected in bad_files(planned):
        path = tmp_path / name
        if content is not None:
            write(path, content)
        assert main(["view", str(path), "--port", str(port)]) == 2, name
        err = capsys.readouterr().err
        assert err.startswith("error: ") and expected in err and name in err, (name, err)
    good = write(tmp_path / "good.json", planned)
    assert main(["view", str(good), "--port", str(port), "--time", "1e6"]) == 2
    assert "--time 1e+06: must be in [0," in capsys.readouterr().err
    assert main(["view", str(good), "--port", "70000"]) == 2
    assert "--port: 70000 is not a port number" in capsys.readouterr().err


def test_view_serves_the_page_and_stops_on_ctrl_c(planned, tmp_path):
    """The installed command as a process: a taken port is refused in one line, no traceback."""
    good = write(tmp_path / "good.json", with_phases(planned))
    port = free_port()
    cmd = [sys.executable, "-m", "hand_arm_planning", "view", str(good), "--port", str(port), "--time", "0.5"]
    # SIGINT's default restored in the child: a shell's background job (and `make test` started
    # from one) hands its children SIGINT ignored, and Python then installs no Ctrl-C handler.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            text=True, preexec_fn=_default_sigint)
    try:
        line = proc.stdout.readline()
        assert f"at http://127.0.0.1:{port}" in line and "paused at 0.5 s" in line, line
        import urllib.request

        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read()
        assert b"<html" in page.lower()[:200]
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert f"--port {port}: port {port} on 127.0.0.1 is in use" in second.stderr
        assert "Traceback" not in second.stderr + second.stdout
        # Ctrl-C as the kernel may deliver it: to one of the process's other threads (viser's),
        # not the main one; `view` then slept on (up to an hour) before it saw the signal
        _signal_a_thread_other_than_main(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        _reap(proc)  # whatever failed above: the process does not outlive the test
    assert proc.returncode == 0, out
    assert "Traceback" not in out


def _default_sigint():
    """In the child before exec: SIGINT's default disposition, whatever the test run inherited."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _reap(proc: subprocess.Popen) -> None:
    """Kill `proc` if it still runs, and wait for it."""
    if proc.poll() is None:
        proc.kill()
    try:
        proc.communicate(timeout=30)
    except (ValueError, OSError):  # its pipes already read to the end and closed
        proc.wait(30)


def _signal_a_thread_other_than_main(pid: int, sig: int) -> None:
    """tgkill(2) to a thread of process `pid` other than its main thread (Linux)."""
    import ctypes

    others = sorted(int(t) for t in os.listdir(f"/proc/{pid}/task") if int(t) != pid)
    assert others, "the process has no thread but its main one"
    number = {"x86_64": 234, "aarch64": 131}.get(os.uname().machine)  # SYS_tgkill
    if number is None:
        os.kill(pid, sig)  # elsewhere: to the process, whichever thread takes it
        return
    libc = ctypes.CDLL(None, use_errno=True)
    assert libc.syscall(number, pid, others[0], sig) == 0, os.strerror(ctypes.get_errno())


# ---------------------------------------------------------------------------- the scene
@pytest.fixture
def viewer(system):
    v = PlanViewer(system, port=free_port())
    yield v
    v.close()


def link_nodes(system):
    return {f"/robot/{g.link}" for g in system.model.geometries}


def test_scene_has_every_link_and_obstacle_and_follows_the_plan(viewer, system, planned, tmp_path):
    names = set(viewer.scene_node_names())
    assert link_nodes(system) <= names
    assert {f"/world/obstacles/{o.name}" for o in system.scene.obstacles} <= names
    plan = read_plan_file(write(tmp_path / "p.json", with_phases(planned)), system.model)
    viewer.set_plan(plan, time_s=0.7)
    names = set(viewer.scene_node_names())
    assert {"/plan/palm_path", "/goal/target", "/goal/sight", "/goal/sight_now"} <= names
    assert not viewer.playing and viewer.time == pytest.approx(0.7)
    # The links' frames are where FK puts them at that time.
    poses = system.model.fk(plan.configuration_at(0.7), system.scene.robot_base)
    palm = viewer.server.scene._handle_from_node_name["/robot/sah_palm"]
    np.testing.assert_allclose(palm.position, poses[system.model.link_index["sah_palm"], :3, 3], atol=1e-6)
    # The palm path is coloured by phase: the first segment the first phase's colour.
    path = viewer.server.scene._handle_from_node_name["/plan/palm_path"]
    from hand_arm_planning.viewer.scene_view import PHASE_COLOURS

    assert tuple(np.asarray(path.colors)[0, 0]) == PHASE_COLOURS[0]
    assert tuple(np.asarray(path.colors)[-1, 0]) == PHASE_COLOURS[1]
    # The world changes: one obstacle gone, one new.
    from hand_arm_planning.robot.scene import Obstacle

    world = [o for o in system.scene.obstacles if o.name != "can_low"] + [
        Obstacle("crate", "box", np.eye(4), (0.1, 0.2, 0.3))]
    viewer.set_world(world)
    names = set(viewer.scene_node_names())
    assert "/world/obstacles/crate" in names and "/world/obstacles/can_low" not in names
    # Candidates and roadmap palm positions, when given.
    extra = PlanView(plan.joint_names, plan.times, plan.positions, plan.target_point,
                     roadmap_palm_positions=np.random.default_rng(0).uniform(-1, 1, (50, 3)),
                     candidate_poses=np.stack([np.eye(4)] * 3))
    viewer.set_plan(extra)
    assert {"/plan/roadmap", "/goal/candidates"} <= set(viewer.scene_node_names())
    assert viewer.playing


def test_live_viewer_draws_the_newest_and_survives_bad_data(system, planned):
    """The node's viewer process: a burst of worlds (the newest drawn), a plan, bad data logged."""
    from hand_arm_planning.execution.trajectory import TimedTrajectory
    from hand_arm_planning.method.planner import PlanResult
    from hand_arm_planning.robot.scene import Obstacle

    logs = []
    live = LiveViewer(port=free_port(), log=logs.append)
    try:
        assert live.state()["names"]  # the scene is up
        os.kill(live._process.pid, signal.SIGINT)  # Ctrl-C in a terminal reaches it too: the node stops it
        assert live.state()["names"] and live._process.is_alive()
        for i in range(20):
            live.show_world([Obstacle(f"box_{i}", "box", np.eye(4), (0.1, 0.1, 0.1))])
        state = live.state()
        assert "/world/obstacles/box_19" in state["names"]
        assert not any(n.startswith("/world/obstacles/") and n != "/world/obstacles/box_19" for n in state["names"])
        times = np.array([p["time_from_start"] for p in planned["points"]])
        positions = np.array([p["positions"] for p in planned["points"]])
        traj = TimedTrajectory(list(planned["joint_names"]), times, positions, np.zeros_like(positions),
                               np.zeros_like(positions), "toppra")
        bad = PlanResult(True, ["a", "b"], target_point=np.array(planned["target_point"]))
        live.show_result(bad, traj)
        state = live.state()
        assert logs and "cannot show the plan" in logs[-1] and "joint names" in logs[-1], logs
        assert "/plan/palm_path" not in state["names"]
    finally:
        live.close()
    assert not live._process.is_alive()


def test_live_viewer_refuses_a_taken_port(system):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ValueError, match=f"viewer_port {port}: port {port} on 127.0.0.1 is in use"):
            LiveViewer(port=port)


def test_an_unknown_lighting_is_refused_naming_it(system, capsys):
    with pytest.raises(ValueError, match="--lighting 'dark': must be one of environment, plain"):
        PlanViewer(system, port=free_port(), lighting="dark")
    with pytest.raises(ValueError, match="viewer_lighting 'dark': must be one of environment, plain"):
        LiveViewer(port=free_port(), lighting="dark")
    with pytest.raises(SystemExit):
        main(["view", "plan.json", "--lighting", "dark"])
    assert "--lighting: invalid choice: 'dark'" in capsys.readouterr().err


# ---------------------------------------------------------------------------- a real browser
def changed_pixels(a: Path, b: Path) -> float:
    from PIL import Image

    x = np.asarray(Image.open(a).convert("RGB"), int)
    y = np.asarray(Image.open(b).convert("RGB"), int)
    return float(np.mean(np.abs(x - y).sum(axis=2) > 30))


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_page_in_a_real_browser(system, planned, tmp_path):
    playwright = pytest.importorskip("playwright.sync_api", reason="playwright is in the test extra: "
                                     "pip install -e '.[test]'")
    plan = read_plan_file(write(tmp_path / "p.json", with_phases(planned)), system.model)
    docs = bool(os.environ.get("HAND_ARM_PLANNING_UPDATE_DOCS"))
    # plain lighting (`view --lighting plain`): software WebGL takes 4-5 s of the page's main
    # thread to prefilter the environment map; the docs' picture has the default lighting
    viewer = PlanViewer(system, port=free_port(), lighting="environment" if docs else "plain")
    viewer.set_plan(plan, time_s=0.0)  # as `view --time 0`: paused at the start
    out = ARTIFACTS / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    requests, failed = [], []
    try:
        with playwright.sync_playwright() as p:
            # software GL (swiftshader) draws on the CPU: a small window, but the docs' picture's size
            size = (1100, 720) if docs else (800, 520)
            browser = launch(p, tmp_path / "profile", viewport={"width": size[0], "height": size[1]})
            try:
                page = browser.new_page()
                page.on("request", lambda r: requests.append(r.url))
                page.on("requestfailed", lambda r: failed.append(f"{r.url} {r.failure}"))
                page.goto(viewer.url, wait_until="load", timeout=60_000)
                page.wait_for_selector("canvas", timeout=60_000)
                assert wait_until(lambda: viewer.client_count() >= 1, 60, 0.05), "the page never connected"
                page.get_by_text("phases: reach, approach").wait_for(timeout=60_000)  # the GUI arrived
                expected = link_nodes(system) | {f"/world/obstacles/{o.name}" for o in system.scene.obstacles}
                missing = expected - set(viewer.scene_node_names())
                assert not missing, f"not in the server's scene tree: {sorted(missing)}"
                missing = expected - client_scene_tree(page)
                assert not missing, f"not in the page's scene tree: {sorted(missing)}"
                for button in page.locator(".mantine-Notification-closeButton").all():
                    button.click()  # "software WebGL rendering detected": true here, not for the picture
                first, second = out / "start.png", out / "end.png"
                steady_screenshot(page, first)  # software GL: the scene drawn
                slider = page.locator("[role=slider]").first
                slider.focus()
                slider.press("End")  # the time slider to the end, as a user would
                assert wait_until(lambda: abs(viewer.time - round(plan.duration, 2)) < 0.011, 90, 0.05), viewer.time
                assert not viewer.playing
                page.get_by_text("phase: approach").wait_for(timeout=90_000)
                steady_screenshot(page, second)
            finally:
                browser.close()
    finally:
        viewer.close()
    shutil.copy(first, tmp_path / first.name)
    shutil.copy(second, tmp_path / second.name)
    assert changed_pixels(first, second) > 0.002, "moving the slider did not change the picture"
    offsite = [u for u in requests if not u.startswith((viewer.url, "blob:", "data:"))]
    assert not offsite and not failed, (offsite, failed)
    if docs:  # the docs' screenshot: the start, path and P_W in view
        shutil.copy(first, Path(__file__).resolve().parent.parent / "docs" / "viewer.png")


def test_live_viewer_shows_the_nodes_goals_and_results(system):
    """What the node posts: a configuration goal, grasp candidates, a result with its trajectory."""
    from hand_arm_planning.method.goals import GraspGoal

    planner = HandArmPlanner(system, PlannerConfig.from_yaml())
    goal = system.scene.configuration("goal")
    timed = plan_and_time(planner, system.scene.configuration("start"), goal, seed=1)
    assert timed.success
    logs = []
    live = LiveViewer(port=free_port(), log=logs.append)
    try:
        live.show_request(goal)
        assert {"/goal/target", "/goal/sight_now"} <= set(live.state()["names"])
        palms = system.palm_pose(np.stack([goal, goal]))
        live.show_request([GraspGoal(palms[0]), GraspGoal(palms[1])])
        live.show_result(timed.result, timed.trajectory, timed.phases)
        state = live.state()
        assert {"/goal/candidates", "/goal/sight", "/plan/palm_path", "/plan/roadmap"} <= set(state["names"])
        assert state["phases"] == [p["name"] for p in timed.phases]
        assert state["duration"] == pytest.approx(timed.trajectory.duration)
        assert not logs
    finally:
        live.close()


def test_visual_meshes_of_the_urdf_are_shown(tmp_path):
    """A URDF with a visual mesh (an STL next to it) gets it drawn on its link."""
    import trimesh

    from hand_arm_planning.resources import DEFAULT_URDF, data_path
    from hand_arm_planning.robot.system import load_system

    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "cover.stl")
    text = Path(data_path(DEFAULT_URDF)).read_text()
    visual = '<visual><geometry><mesh filename="cover.stl" scale="2 2 2"/></geometry></visual>'
    head, tail = text.split('<link name="link_1">', 1)
    (tmp_path / "robot.urdf").write_text(head + '<link name="link_1">' + visual + tail)
    v = PlanViewer(load_system(urdf=tmp_path / "robot.urdf"), port=free_port())
    try:
        meshes = [n for n in v.scene_node_names() if n.startswith("/robot/link_1/visual_")]
        assert len(meshes) == 1
        handle = v.server.scene._handle_from_node_name[meshes[0]]
        assert np.ptp(np.asarray(handle.vertices), axis=0) == pytest.approx([0.2, 0.2, 0.2])
    finally:
        v.close()


def test_an_object_goals_grasps_are_shown_coloured_by_quality(viewer, system, planned, tmp_path):
    """A plan of an object goal carries the grasps it tried (grasp.candidates): the viewer shows
    their palm poses and a dot each, coloured by rank: green the highest quality (then
    opposition), red the lowest."""
    poses = np.stack([np.eye(4)] * 4)
    poses[:, :3, 3] = [[-0.5, 1.0, 0.7], [-0.45, 1.0, 0.7], [-0.4, 1.0, 0.7], [-0.35, 1.0, 0.7]]
    data = dict(with_phases(planned), grasp={"object": "goal_can", "candidates": [
        {"palm_pose": p.tolist(), "quality": q, "opposition": o}
        for p, q, o in zip(poses, (0.2, 0.0, 0.1, 0.0), (0.5, 0.9, 0.3, 0.2))]})
    plan = read_plan_file(write(tmp_path / "object.json", data), system.model)
    np.testing.assert_allclose(plan.candidate_qualities, [[0.2, 0.5], [0.0, 0.9], [0.1, 0.3], [0.0, 0.2]])
    viewer.set_plan(plan, time_s=0.0)
    assert {"/goal/candidates", "/goal/candidate_quality"} <= set(viewer.scene_node_names())
    dots = viewer.server.scene._handle_from_node_name["/goal/candidate_quality"]
    colours = np.asarray(dots.colors, float)
    colours = colours / colours.max() if colours.max() > 1 else colours
    green = colours[:, 1] - colours[:, 0]
    assert list(np.argsort(-green)) == [0, 2, 1, 3]  # by quality, quality ties by opposition
    bad = dict(data, grasp={"candidates": [{"palm_pose": [1, 2], "quality": 0.1}]})
    with pytest.raises(ValueError, match="grasp.candidates palm_pose"):
        read_plan_file(write(tmp_path / "bad.json", bad), system.model)


def test_the_iiwa_is_drawn_and_follows_its_plan(tmp_path):
    """Another robot (the iiwa's robot file, named by its scene): every link drawn, the plan file
    `plan` writes read against its 20 joints, the palm where FK puts it."""
    from hand_arm_planning.resources import data_path
    from hand_arm_planning.robot.system import load_system

    iiwa = load_system(scene=data_path("config/scenes/iiwa_two_cans.yaml"))
    timed = plan_and_time(HandArmPlanner(iiwa), iiwa.scene.configuration("start"), iiwa.scene.configuration("goal"),
                          seed=1)
    assert timed.success, timed.result.message
    viewer = PlanViewer(iiwa, port=free_port())
    try:
        assert link_nodes(iiwa) <= set(viewer.scene_node_names())
        plan = read_plan_file(write(tmp_path / "iiwa.json", timed.to_json_dict()), iiwa.model)
        assert list(plan.joint_names) == iiwa.model.joint_names and len(plan.joint_names) == 20
        viewer.set_plan(plan, time_s=plan.duration / 2)
        poses = iiwa.model.fk(plan.configuration_at(plan.duration / 2), iiwa.scene.robot_base)
        palm = viewer.server.scene._handle_from_node_name["/robot/sah_palm"]
        np.testing.assert_allclose(palm.position, poses[iiwa.model.link_index["sah_palm"], :3, 3], atol=1e-6)
        assert "/goal/sight_now" in set(viewer.scene_node_names())
    finally:
        viewer.close()
