# SPDX-License-Identifier: BSD-3-Clause
"""The command line: --help everywhere, info, bench kernels, plan to palm poses and with extra obstacles."""
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from hand_arm_planning.cli.main import build_parser, main

SUBCOMMANDS = [[], ["info"], ["demo"], ["render"], ["plan"], ["bench"], ["bench", "kernels"],
               ["bench", "plan"], ["bench", "table2"], ["bench", "padding"], ["bench", "scenes"],
               ["check-trajectory"], ["bench", "trajectories"], ["pmd"], ["pmd", "fit"], ["pmd", "default"],
               ["pmd", "show"],
               ["warmup"], ["view"], ["bench", "viewer"], ["bench", "families"], ["grasps"],
               ["bench", "grasps"], ["bench", "reuse"], ["robot"], ["robot", "check"], ["robot", "pairs"]]


@pytest.mark.parametrize("words", SUBCOMMANDS, ids=lambda w: " ".join(w) or "top")
def test_help_on_every_subcommand(words, capsys):
    with pytest.raises(SystemExit) as info:
        main(words + ["--help"])
    assert info.value.code == 0
    assert "usage: hand-arm-plan" in capsys.readouterr().out


def test_every_subcommand_is_listed_above():
    parser = build_parser()
    found = []

    def walk(p, prefix):
        for action in p._actions:
            if hasattr(action, "choices") and isinstance(action.choices, dict):
                for name, sub in action.choices.items():
                    found.append(prefix + [name])
                    walk(sub, prefix + [name])
    walk(parser, [])
    assert sorted(found) == sorted(w for w in SUBCOMMANDS if w)


def test_warmup_leaves_a_cache_a_new_process_plans_from_without_compiling():
    """Issue 20 point 13: `make setup` runs `hand-arm-plan warmup`; after one run, a new process
    (the first demo, a node) compiles nothing. The first run here may compile (sources changed
    since the last warm-up); the run after it must not."""
    import re
    import subprocess
    import sys

    def run():
        res = subprocess.run([sys.executable, "-m", "hand_arm_planning", "warmup"], capture_output=True, text=True,
                             timeout=900)
        assert res.returncode == 0, res.stderr[-2000:]
        m = re.search(r"numba cache (\d+) kernels in .*, (\d+) compiled now", res.stdout)
        assert m, res.stdout
        return int(m.group(1)), int(m.group(2))
    kernels, compiled = run()
    if compiled:
        kernels, compiled = run()
    assert kernels >= 20 and compiled == 0


def test_info_checks_the_scene(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "19 actuated joints" in out and "configuration goal: valid" in out


def test_info_reports_bad_scene(tmp_path, capsys):
    bad = tmp_path / "s.yaml"
    bad.write_text("name: x\nobstacles: [{name: a, type: cone}]\n")
    assert main(["info", "--scene", str(bad)]) == 2
    assert "unknown obstacle type 'cone'" in capsys.readouterr().err


def test_module_entry_point_and_bench_kernels_json():
    """--no-cold-start: the cold compilation (18 s of one core idle; what `make setup`'s warmup
    does) is skipped, the warm start of a new process is still timed."""
    out = subprocess.run([sys.executable, "-m", "hand_arm_planning", "bench", "kernels", "--json", "--repeats", "1",
                          "--no-cold-start"], capture_output=True, text=True, check=True, timeout=600).stdout
    figures = json.loads(out)
    for key in ("fk_configs_per_s", "ik_us_per_pose", "collision_us_per_config", "kernels_warm_start_s"):
        assert figures[key] > 0
    assert "kernels_cold_start_s" not in figures


# ---------------------------------------------------------------------------- plan: pose goals, obstacles
def _goal_pose_argv(system, name="goal"):
    from scipy.spatial.transform import Rotation

    pose = system.palm_pose(system.scene.configuration(name))
    quat = Rotation.from_matrix(pose[:3, :3]).as_quat()  # x, y, z, w
    return [repr(float(x)) for x in list(pose[:3, 3]) + list(quat)], pose


def test_plan_to_a_palm_pose_reaches_it(system, tmp_path, capsys):
    """The scene goal's palm pose and hand as --goal-pose/--preshape: the plan ends at that
    pose (1e-6 m, 1e-6 rad) on the goal's IK branch."""
    values, pose = _goal_pose_argv(system)
    out = tmp_path / "pose.json"
    assert main(["plan", "--goal-pose", *values, "--preshape", "goal", "--max-time", "30", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "IK branch" in printed
    assert "target object goal_can (goal hand)" in printed  # issue 20 point 3: which object was taken
    data = json.loads(out.read_text())
    last = np.array(data["waypoints"][-1])
    reached = system.palm_pose(last)
    assert np.abs(reached[:3, 3] - pose[:3, 3]).max() < 1e-6
    rot_err = np.arccos(np.clip((np.trace(reached[:3, :3].T @ pose[:3, :3]) - 1) / 2, -1, 1))
    assert rot_err < 1e-6
    goal = system.scene.configuration("goal")
    assert data["goal_info"]["branch"] == system.kinematics.branch_of(goal)
    hand = system.hand_index
    assert np.allclose(last[hand], goal[hand])


def test_goal_pose_quaternion_is_normalised(system, tmp_path):
    """A quaternion given 3x too long plans to the same pose as the unit one."""
    values, pose = _goal_pose_argv(system)
    scaled = values[:3] + [repr(3 * float(v)) for v in values[3:]]
    out = tmp_path / "scaled.json"
    assert main(["plan", "--goal-pose", *scaled, "--preshape", "goal", "--max-time", "30", "--out", str(out)]) == 0
    reached = system.palm_pose(np.array(json.loads(out.read_text())["waypoints"][-1]))
    assert np.abs(reached - pose).max() < 1e-6


@pytest.mark.parametrize("pose, needle", [
    (["0.5", "0.5", "0.5", "0", "0", "0", "0"], "--goal-pose QX QY QZ QW: the quaternion is zero"),
    (["0.5", "0.5", "0.5", "0", "0", "nan", "1"], "--goal-pose QZ: not finite"),
    (["-1e-1", "-.5", "0.5", "-0e3", "0", "0", "0"], "is zero"),  # negative exponents are numbers, not options
    (["0.5", "0.5", "0.5", "0", "0", "-inf", "1"], "--goal-pose QZ: not finite"),
    (["0.5", "inf", "0.5", "0", "0", "0", "1"], "--goal-pose Y: not finite"),
    (["0.5", "0.5", "0.5", "0", "0", "0", "one"], "--goal-pose QW: not a number: 'one'"),
])
def test_goal_pose_errors(tmp_path, capsys, pose, needle):
    assert main(["plan", "--goal-pose", *pose, "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.json").exists()


def test_goal_pose_out_of_reach_is_a_planning_failure(tmp_path, capsys):
    out = tmp_path / "far.json"
    assert main(["plan", "--goal-pose", "5", "5", "5", "0", "0", "0", "1", "--out", str(out)]) == 1
    assert "failure (goal_unreachable)" in capsys.readouterr().err
    assert json.loads(out.read_text())["failure_reason"] == "goal_unreachable"


@pytest.mark.parametrize("preshape, needle", [
    ('{"sah_thumb_roll": 1.0}', "--preshape: missing hand joint(s)"),
    ('{"joint_1": 1.0}', "--preshape: unknown hand joint(s) ['joint_1']"),
    ("nowhere", "--preshape: 'nowhere' is neither 'default'"),
])
def test_preshape_errors(system, tmp_path, capsys, preshape, needle):
    values, _ = _goal_pose_argv(system)
    assert main(["plan", "--goal-pose", *values, "--preshape", preshape, "--out", str(tmp_path / "x.json")]) == 2
    assert needle in capsys.readouterr().err


def test_preshape_file_with_a_boolean(system, tmp_path, capsys):
    values, _ = _goal_pose_argv(system)
    goal = system.scene.configuration("goal")
    hand = {n: float(goal[i]) for n, i in zip(system.hand_joint_names, system.hand_index)}
    hand["sah_index_base"] = True
    f = tmp_path / "hand.yaml"
    f.write_text(yaml.safe_dump(hand))
    assert main(["plan", "--goal-pose", *values, "--preshape", str(f), "--out", str(tmp_path / "x.json")]) == 2
    assert "joint sah_index_base: expected a number, got True" in capsys.readouterr().err


def test_goal_and_goal_pose_together_are_refused(system, tmp_path, capsys):
    values, _ = _goal_pose_argv(system)
    assert main(["plan", "--goal", "goal", "--goal-pose", *values, "--out", str(tmp_path / "x.json")]) == 2
    assert "give one of --goal, --goal-pose and --object, not --goal and --goal-pose" in capsys.readouterr().err
    assert main(["plan", "--object", "goal_can", "--goal", "goal", "--out", str(tmp_path / "x.json")]) == 2
    assert "not --goal and --object" in capsys.readouterr().err
    assert main(["plan", "--object", "no_such_can", "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "--object: unknown object 'no_such_can'; the world's obstacles are" in err and "goal_can" in err, err
    assert main(["plan", "--preshape", "goal", "--out", str(tmp_path / "x.json")]) == 2
    assert "--preshape goes with --goal-pose" in capsys.readouterr().err


def test_plan_with_an_obstacles_file_avoids_them(system, tmp_path, capsys):
    """An obstacle across the first plan's path: the new plan avoids it (checked against the
    world with the obstacle by the independent verifier)."""
    from hand_arm_planning.method.verify import verify_plan
    from hand_arm_planning.robot.scene import parse_obstacles

    first = tmp_path / "first.json"
    assert main(["plan", "--seed", "1", "--max-time", "60", "--out", str(first)]) == 0
    path = np.array(json.loads(first.read_text())["path"])
    start, goal = system.scene.configuration("start"), system.scene.configuration("goal")
    # A 3 cm ball on the path at a link's origin, from the path's middle outwards, that leaves
    # the start and the goal free by more than twice the planner's padding (as test_goals.py).
    from hand_arm_planning.method.parameters import PlannerConfig

    model = system.model
    margin = 2 * PlannerConfig.from_yaml().padding
    others = tuple(o.name for o in system.obstacles)
    links = [model.link_index[name] for name in dict.fromkeys(system.checker.geometry_links)]
    for frac in (0.5, 0.4, 0.6, 0.3, 0.7):
        poses = model.fk(path[int(frac * (len(path) - 1))], system.scene.robot_base)
        found = False
        for li in links:
            entry = {"name": "in_the_way", "type": "sphere", "radius": 0.03,
                     "xyz": [float(x) for x in poses[li][:3, 3]]}
            world = system.with_obstacles(system.obstacles + parse_obstacles([entry], "test"))
            gap = world.checker.clearance(np.stack([start, goal]), exclude_obstacles=others).distance
            if gap.min() > margin and not world.checker.valid(path).all():
                found = True
                break
        if found:
            break
    else:
        pytest.fail("no ball on the path leaves the start and the goal free")
    assert not world.checker.valid(path).all()  # the first path goes through it
    f = tmp_path / "obstacles.yaml"
    f.write_text(yaml.safe_dump([entry]))
    second = tmp_path / "second.json"
    assert main(["plan", "--seed", "1", "--max-time", "60", "--obstacles", str(f), "--out", str(second)]) == 0
    from hand_arm_planning.method.planner import PlanResult

    data = json.loads(second.read_text())
    result = PlanResult(True, data["joint_names"], waypoints=np.array(data["waypoints"]),
                        path=np.array(data["path"]), waypoint_index=data["waypoint_index"],
                        edge_constrained=data["edge_constrained"], target_point=np.array(data["target_point"]),
                        constrained=data["constrained"], use_pmd=data["use_pmd"], config=data["config"])
    assert verify_plan(world, result, start, goal) == []


@pytest.mark.parametrize("content, needle", [
    ("{name: a, type: box}", "expected a YAML list of obstacles"),
    ("", "got an empty file"),
    ("- {name: a, type: box, size: [0.1, 0.1, .nan]}", "[0] (a).size[2]: not finite"),
    ("- {name: a, type: sphere, radius: true}", "[0] (a).radius: expected a positive number, got True"),
    ("- {name: table, type: sphere, radius: 0.1, xyz: [3, 3, 3]}", "obstacle name(s) ['table'] already in the world"),
    ("- {name: a, type: sphere, radius: 0.1}\n- {name: a, type: sphere, radius: 0.2}",
     "duplicate obstacle name(s) ['a']"),
])
def test_obstacles_file_errors(tmp_path, capsys, content, needle):
    f = tmp_path / "obstacles.yaml"
    f.write_text(content)
    assert main(["plan", "--obstacles", str(f), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.json").exists()


def test_an_obstacle_on_the_goal_names_the_pair(system, tmp_path, capsys):
    goal = system.scene.configuration("goal")
    palm = system.palm_pose(goal)[:3, 3]
    f = tmp_path / "obstacles.yaml"
    f.write_text(yaml.safe_dump([{"name": "on_palm", "type": "sphere", "radius": 0.02,
                                  "xyz": [float(x) for x in palm]}]))
    assert main(["plan", "--obstacles", str(f), "--out", str(tmp_path / "x.json")]) == 1
    err = capsys.readouterr().err
    assert "failure (goal_invalid)" in err and "on_palm" in err


def test_clearance_is_printed_only_when_the_stats_have_it():
    from hand_arm_planning.cli.main import _clearance_text

    assert _clearance_text({"nodes": 3}) == ""
    assert _clearance_text({"min_clearance": None}) == ""
    assert _clearance_text({"min_clearance": 0.01234, "min_clearance_link": "sah_palm",
                            "min_clearance_obstacle": "goal_can"}) == \
        ", min clearance 0.0123 m (sah_palm <-> goal_can)"
    assert _clearance_text({"min_clearance": 0.5}) == ", min clearance 0.5000 m"


def test_bench_table2_checks_its_folder_first(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert main(["bench", "table2", "--runs", "1", "--no-ompl", "--out", str(f)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err


def test_a_scene_without_a_goal_configuration_plans_a_pose_goal(system, tmp_path, capsys):
    """A scene file with only a start: --goal-pose plans (the hand a preshape file); a plan to
    the configuration goal names what the scene has."""
    from hand_arm_planning.resources import data_path

    scene = yaml.safe_load(data_path("config/scenes/two_cans.yaml").read_text())
    goal = scene["configurations"].pop("goal")
    path = tmp_path / "no_goal.yaml"
    path.write_text(yaml.safe_dump(scene))
    hand = tmp_path / "hand.json"
    hand.write_text(json.dumps({k: v for k, v in goal.items() if k.startswith("sah_")}))
    values, pose = _goal_pose_argv(system)
    out = tmp_path / "pose.json"
    assert main(["plan", "--scene", str(path), "--goal-pose", *values, "--preshape", str(hand), "--max-time", "30",
                 "--out", str(out)]) == 0, capsys.readouterr().err
    reached = system.palm_pose(np.array(json.loads(out.read_text())["waypoints"][-1]))
    assert np.abs(reached[:3, 3] - pose[:3, 3]).max() < 1e-6
    capsys.readouterr()
    assert main(["plan", "--scene", str(path), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert "has no 'goal' configuration (it has ['start']): give --goal or --goal-pose" in err, err
