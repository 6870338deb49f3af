# SPDX-License-Identifier: BSD-3-Clause
"""Every parameter of the planner and of its ROS node, declared once.

A `Parameter` holds a key's name, type, default, range and description. From these tables
come `PlannerConfig` (its fields, defaults and checks), the check of parameter files
(`read_parameters_file`, `PlannerConfig.from_yaml`), the node's ROS parameters and their
descriptors (`hand_arm_planning/ros/node_parameters.py`; this module imports no ROS) and the help text
(`describe_parameters`). A new planner key is one line in PLANNER_PARAMETERS.

Types: 'bool', 'int', 'float', 'str', 'float_list' (with a `length`). `low`/`high` bound a
number (each element of a float_list); `low_open` makes the lower bound exclusive.
`optional` allows None (not set). `node_only` marks the node's own keys (NODE_PARAMETERS);
`read_only` the node keys that can only be set at start-up.
"""
from __future__ import annotations

import copy
import math
import textwrap
from dataclasses import dataclass, field, make_dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hand_arm_planning.resources import DEFAULT_PLANNER_CONFIG, data_path
from hand_arm_planning.yamlio import excerpt, listing, read_yaml_mapping

SEED_MAX = 2 ** 63 - 1  # one range for the API, the node and the files


@dataclass(frozen=True)
class Parameter:
    name: str
    type: str  # 'bool' | 'int' | 'float' | 'str' | 'float_list'
    default: object
    low: float | None = None
    high: float | None = None
    description: str = ""
    length: int | None = None  # float_list
    optional: bool = False  # None allowed (not set)
    node_only: bool = False
    low_open: bool = False  # the lower bound itself is not allowed
    read_only: bool = False  # node: set at start-up only
    check_extra: Callable | None = field(default=None, compare=False, repr=False)  # value -> error text or ''

    def range_text(self) -> str:
        if self.low is None and self.high is None:
            return ""
        lo = "-inf" if self.low is None else _num(self.low)
        hi = "inf" if self.high is None else _num(self.high)
        return f"{'(' if self.low_open else '['}{lo}, {hi}]"

    def check(self, value, where: str = "planner parameter"):
        """The value normalised (int, float, bool, str, tuple of floats or None); ValueError
        naming `where` and the key otherwise."""
        name = f"{where} {self.name}"
        if value is None:
            if self.optional:
                return None
            raise ValueError(f"{name} must be set (got null)")
        t = self.type
        if t == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} must be true or false, got {excerpt(value)}")
            out = bool(value)
        elif t == "int":
            if isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} must be an integer, got {excerpt(value)}")
            if isinstance(value, (int, np.integer)):
                out = int(value)
            elif isinstance(value, (float, np.floating)) and float(value).is_integer():
                out = int(value)
            else:
                raise ValueError(f"{name} must be an integer, got {excerpt(value)}")
            self._check_range(out, name)
        elif t == "float":
            if isinstance(value, (bool, np.bool_)) or isinstance(value, str):
                raise ValueError(f"{name} must be a number, got {excerpt(value)}")
            try:
                out = float(value)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"{name} must be a number, got {excerpt(value)}") from None
            self._check_range(out, name)
        elif t == "str":
            if not isinstance(value, str):
                raise ValueError(f"{name} must be a string, got {excerpt(value)}")
            out = value
        elif t == "float_list":
            what = f"{self.length} numbers" if self.length else "a list of numbers"
            if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
                raise ValueError(f"{name} must be {what}, got {excerpt(value)}")
            try:
                items = list(value)
                if any(isinstance(x, (bool, np.bool_, str)) for x in items):
                    raise TypeError
                out = tuple(float(x) for x in items)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"{name} must be {what}, got {excerpt(value)}") from None
            if self.length is not None and len(out) != self.length:
                raise ValueError(f"{name} must be {what}, got {len(out)}: {excerpt(value)}")
            for x in out:
                self._check_range(x, name, value)
        else:  # a schema error, not a user's
            raise TypeError(f"parameter {self.name}: unknown type {t!r}")
        if self.check_extra is not None:
            problem = self.check_extra(out)
            if problem:
                raise ValueError(f"{name} {problem}, got {excerpt(value)}")
        return out

    def _check_range(self, x, name, shown=None):
        shown = x if shown is None else shown
        if isinstance(x, float) and not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {excerpt(shown)}")
        lo_bad = self.low is not None and (x <= self.low if self.low_open else x < self.low)
        hi_bad = self.high is not None and x > self.high
        if lo_bad or hi_bad:
            raise ValueError(f"{name} must be in {self.range_text()}, got {excerpt(shown)}")


def _num(x) -> str:
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e6:
        return str(int(x)) if x != 0 else "0"
    return f"{x:g}" if isinstance(x, float) else str(x)


def _base_positive(v) -> str:
    return "" if v[0] > 0 else "must be [base > 0, per_k >= 0]"


def _nonzero(v) -> str:
    return "" if float(np.linalg.norm(v)) > 1e-9 else "must not be the zero vector"


# The viewer's page lighting (viewer/scene_view.py): the node's viewer_lighting, `view --lighting`.
VIEWER_LIGHTINGS = ("environment", "plain")


def _not_empty(v) -> str:
    return "" if v else "must not be empty"


P = Parameter
PLANNER_PARAMETERS: tuple[Parameter, ...] = (
    P("cloudsize", "int", 3, 1, 1000, "finger samples per palm sample (paper: 3)"),
    P("sample_batch", "int", 16, 1, 1024, "palm samples (each with its finger cloud) drawn and checked in one "
      "batch, then handed to the roadmap one at a time (the same draws as one by one, at a fraction of the calls)"),
    P("finger_pool", "int", 16384, 0, 10_000_000, "valid finger postures kept per process for each hand and "
      "PMD set (drawn once, in chunks of 256 from a fixed seed: the planner's own sampler's pool of at most 65536 "
      "when the planner is made or its configuration set, about 0.1 s for 16384, others each chunk when a plan "
      "first reads it; a plan reads on from an entry its own seed draws: postures as fresh draws would give "
      "them, without their self-collision checks; hand/posture_pool.py); 0: every plan rejects afresh"),
    P("k_neighbors", "int", 10, 1, 1000, "K nearest neighbours tried per new roadmap node"),
    P("max_time", "float", 10.0, 0.0, 3600.0, "s; a plan fails with 'timeout' after this (paper: 300)",
      low_open=True),
    P("resolution", "float", 0.005, 1e-4, 0.5, "m; no collision primitive moves more than this between checks"),
    P("max_joint_step", "float", 0.2, 1e-3, math.pi,
      "rad; an arm joint jumping more between checks invalidates an edge"),
    P("rho_x", "float_list", (0.05, 0.20), 0.0, None,
      "m; [base, per_k]: palm cube half-size rho_x[0] + k rho_x[1] (paper: 5 + 20k cm)", length=2,
      check_extra=_base_positive),
    P("rho_alpha", "float_list", (math.pi / 4, math.pi / 4), 0.0, None,
      "rad; [base, per_k]: palm roll interval half-width (paper: pi/4 + k pi/4)", length=2,
      check_extra=_base_positive),
    P("goal_sample_fraction", "float", 0.5, 0.0, 1.0, "share of palm samples drawn around the goal (k = 0)"),
    P("endpoint_probability", "float", 0.5, 0.0, 1.0, "chance of also trying the start and goal as neighbours "
      "(0.5 against 0.1: the same medians, a third lower means and p95s on the harder scenes; docs/benchmarks.md)"),
    P("min_target_distance", "float", 0.05, 0.0, 1.0, "m; palm origins closer to P_W are rejected"),
    P("hand_weight", "float", 0.5, 0.0, 100.0, "weight of the hand joints in the joint-space distance"),
    P("subspace_tolerance", "float", 1e-6, 0.0, 1.0,
      "rad; a goal posture farther from the PMD subspace is off it"),
    P("smoothing", "bool", True, description="smooth the path after the search"),
    P("constrained", "bool", True,
      description="keep the palm's line of sight on P_W (false: the unconstrained baseline)"),
    P("use_pmd", "bool", True,
      description="sample fingers on the PMD subspace (false: uniform in the hand joints' limits)"),
    P("pmd_file", "str", "",
      description="PMD file; empty: the robot file's pmd_file; relative paths are resolved in the package's "
      "share directory"),
    P("planner", "str", "prm", description="the search: prm (the paper's roadmap) or rrt_connect (two trees on "
      "the same chart: (x, y, z, alpha) + fingers)", check_extra=lambda v: "" if v in ("prm", "rrt_connect")
      else "must be prm or rrt_connect"),
    P("lazy", "bool", True, description="prm: join neighbours without collision checks and certify only the "
      "candidate path's edges (false: the paper's eager PRM, Table II)"),
    P("defer_interpolation", "bool", True, description="lazy prm: an edge is interpolated only when a "
      "candidate path needs it and a probe of 7 of its points passed (its cost until then: the nodes' distance)"),
    P("lazy_cycles", "bool", True, description="lazy prm: join all K neighbours, also those already in the "
      "new node's component (alternatives when an edge is refuted)"),
    P("lazy_edge_order", "str", "longest", description="lazy prm: which candidate-path edge is certified "
      "first: longest, shortest or goal_first",
      check_extra=lambda v: "" if v in ("longest", "shortest", "goal_first")
      else "must be longest, shortest or goal_first"),
    P("defer_smoothing", "bool", True, description="lazy: smoothing shortcuts are interpolated and certified "
      "only when the shortened path uses them"),
    P("same_branch_neighbors", "bool", True, description="prm: neighbours only among nodes on the same arm IK "
      "branch (the constrained local planner cannot change branch)"),
    P("goal_branch_only", "bool", False, description="constrained samples take the goal's arm IK branch"),
    P("goal_neighbors", "int", 0, 0, 1000, "> k_neighbors: a new node among the goal's this many nearest "
      "nodes also tries the goal (0: off)"),
    P("reuse_roadmap", "bool", True, description="prm (lazy): keep the reach's roadmap between plans and start "
      "the next plan from it where its constraint, margins and parameters are the same (another world: its nodes "
      "checked again, its edges certified again as used; method/roadmap_memory.py)"),
    P("roadmap_max_nodes", "int", 5000, 1, 1000000, "reuse_roadmap: the kept roadmap's nodes at most (the "
      "oldest dropped first)"),
    P("restart_after", "float", 1.0, 0.0, 3600.0, "s; prm: a roadmap without a path after this long is thrown "
      "away and built again (the random stream going on), each next one given twice as long (0: never)"),
    P("pocket_threshold", "float", 0.01, 0.0, 1.0, "the goal is in a pocket when fewer than this share of "
      "palm samples within pocket_radius of its palm, with PMD box fingers, are valid nodes; then slides from the "
      "goal along the obstacles (palm, roll and fingers together) find the way out and the roadmap is planned to "
      "its exit (method/pocket.py; 0: never)"),
    P("pocket_radius", "float", 0.04, 0.0, 0.5, "m; half-size of the pocket test's palm cube in (x, y, z) "
      "(alpha: x rho_alpha[0] / rho_x[0]); a slide's exit is at least this far from the goal's palm",
      low_open=True),
    P("pocket_step", "float", 0.03, 0.0, 0.5, "m; the length of a slide's step out of a pocket: the palm's "
      "(x, y, z), alpha x rho_x[0] / rho_alpha[0] and 0.05 m per radian of the hand's joints, together",
      low_open=True),
    P("pocket_time_share", "float", 0.5, 0.0, 1.0, "the longest share of the time left that the slides out "
      "of a pocket may take (without an exit by then the roadmap is planned to the goal itself)", low_open=True),
    P("approach_distance", "float", 0.0, 0.0, 1.0, "m; a grasp's approach: plan to the pre-grasp, this far back "
      "along the goal's line of sight, then move the palm straight in (0: the paper's direct reach); a "
      "GraspGoal's own approach_distance wins"),
    P("pregrasp_open", "float", 0.5, 0.0, 1.0, "approach: the default pre-grasp hand, the goal's preshape "
      "moved this share of the way to the PMD box's open end (0: the preshape itself)"),
    P("approach_finger_share", "float", 0.5, 0.0, 1.0, "approach: the fingers move from the pre-grasp to the "
      "preshape during this last share of the approach (1: along all of it)", low_open=True),
    P("close", "bool", False, description="pick (method/pick.py): after the approach, close the fingers on the "
      "target object (each until it touches within contact_tolerance or reaches its limit), attach the object "
      "to the palm and lift it by lift_distance"),
    P("contact_tolerance", "float", 0.001, 0.0, 0.01, "m; close: a finger touches the object when its distance "
      "to it is at most this (and never 0: no penetration)", low_open=True),
    P("lift_distance", "float", 0.10, 0.0, 1.0, "m; close: the palm moves straight this far along lift_direction "
      "with the object attached, its orientation held (0: no lift)"),
    P("lift_direction", "float_list", (0.0, 0.0, 1.0), description="close: the lift's direction in the world "
      "frame (normalised; default world +z)", length=3, check_extra=_nonzero),
    P("grasp_posture", "float_list", None, description="close: the closing motion goes straight in joint space "
      "to these hand joint values (rad, one per hand joint in the hand joints' order: 13 on the SAH); not set: "
      "to the PMD box's closing end", optional=True),
    P("grasp_friction", "float", 0.5, 0.0, 10.0, "an object goal: the contacts' Coulomb friction coefficient of "
      "the grasp quality measure (Ferrari-Canny epsilon, friction cones linearised)"),
    P("grasp_count", "int", 10, 1, 1000, "an object goal: the best this many generated grasps are tried, in "
      "rank order (quality, then opposition)"),
    P("place_pose", "float_list", None, description="close: after the lift, carry the object to this world pose "
      "[x, y, z, qx, qy, qz, qw] (m; the quaternion is normalised), put it down, open the fingers back to the "
      "pre-grasp and retreat along the line of sight (method/place.py); not set: no place", length=7,
      optional=True),
    P("carry_constrained", "bool", False, description="place: the carry keeps the palm's line of sight on a "
      "point 0.14 m along the pre-place's line of sight (false: joint-space carry)"),
    P("rrt_range", "float", 1.0, 1e-3, 100.0, "rrt_connect: the longest step, in the weighted joint-space "
      "distance", low_open=True),
    P("seed", "int", 0, 0, SEED_MAX, "random seed (the same seed gives the same path unless max_time is hit)"),
    P("target_point", "float_list", None, description="[x, y, z] m, P_W in the world frame; not set: the "
      "scene's target_point, else 0.14 m along the goal's line of sight", length=3, optional=True),
    P("padding", "float", 0.005, 0.0, 0.1, "m; safety margin kept between the robot and every obstacle "
      "along the whole path, certified between the path's points (docs/safety.md)"),
    P("target_padding", "float", 0.0, 0.0, 0.1, "m; margin between the hand and the target object (the "
      "arm keeps `padding` from it); where the goal is closer, half the goal's distance"),
    P("target_object", "str", "", description="name of the obstacle being grasped ('': the scene's "
      "target_object, else the obstacle the goal's hand grasps: nearest to the hand's primitives, "
      "none when the hand is 2 cm or more from every obstacle)"),
)

NODE_PARAMETERS: tuple[Parameter, ...] = (
    P("robot_file", "str", "", description="robot file YAML (docs/robots.md; '' = the scene's robot, else the "
      "installed config/robots/tx90_sah.yaml)", node_only=True, read_only=True),
    P("urdf", "str", "", description="robot URDF instead of the robot file's ('' = the robot file's urdf)",
      node_only=True, read_only=True),
    P("scene", "str", "", description="scene YAML ('' = the installed config/scenes/two_cans.yaml)",
      node_only=True, read_only=True),
    P("collision_config", "str", "", description="allowed collision pairs instead of the robot file's ('' = the "
      "robot file's allowed_pairs)", node_only=True, read_only=True),
    P("roadmap_file", "str", "", description="a static cell's roadmap: loaded at start-up where it matches "
      "(method/roadmap_file.py; else a warning says what differs), saved after each plan ('' = none)",
      node_only=True, read_only=True),
    P("start_configuration", "str", "start", description="scene configuration used as the start while no "
      "joint_states has been received", node_only=True, check_extra=_not_empty),
    P("plan_on_goal", "bool", True, description="every goal (~/grasp_goal, ~/grasp_pose, ~/grasp_poses) "
      "starts a plan (false: only ~/plan does)", node_only=True),
    P("joint_states_timeout", "float", 1.0, 0.0, 3600.0, "s; joint_states older than this are stale and "
      "refused as a start (0: never stale)", node_only=True),
    P("velocity_scaling", "float", 1.0, 0.0, 1.0, "share of the URDF velocity limits used by the "
      "trajectory", node_only=True, low_open=True),
    P("acceleration_scaling", "float", 1.0, 0.0, 1.0, "share of the default acceleration limits (arm 5, "
      "hand 10 rad/s^2) used by the trajectory", node_only=True, low_open=True),
    P("max_jerk", "float", 0.0, 0.0, 1e6, "rad/s^3; every joint's jerk limit for the trajectory, held by the "
      "controller's cubic and quintic interpolation between the points (0: no jerk limit)", node_only=True),
    P("publish_markers", "bool", True, description="publish ~/markers for RViz", node_only=True),
    P("publish_robot_description", "bool", True, description="publish the URDF on robot_description "
      "(false when robot_state_publisher already does)", node_only=True, read_only=True),
    P("frame_id", "str", "world", description="the scene's world frame: frame of ~/markers and of ~/obstacles "
      "markers; poses may be given in it or in the robot's base frame", node_only=True, check_extra=_not_empty),
    P("viewer_port", "int", 0, 0, 65535, "port of a 3-D page in the browser (viser) of the live state: the "
      "world, the latest goal or candidates, the last plan with playback (0 = no viewer)", node_only=True,
      read_only=True),
    P("viewer_host", "str", "127.0.0.1", description="address the viewer serves on (0.0.0.0: every "
      "interface)", node_only=True, read_only=True, check_extra=_not_empty),
    P("viewer_lighting", "str", "environment", description="how the viewer's page lights the scene: environment "
      "(an environment map) or plain (the default lights alone: for a browser without a GPU, where software "
      "WebGL spends seconds on the map)", node_only=True, read_only=True,
      check_extra=lambda v: "" if v in VIEWER_LIGHTINGS else f"must be {' or '.join(VIEWER_LIGHTINGS)}"),
)
del P

PARAMETERS = {p.name: p for p in PLANNER_PARAMETERS + NODE_PARAMETERS}
assert len(PARAMETERS) == len(PLANNER_PARAMETERS) + len(NODE_PARAMETERS), "a key is declared twice"

# The sections of the configuration, each the keys of one concern (a stage or the search), for
# the Python API (`cfg.roadmap.k_neighbors`, `plan(..., grasp={"lift_distance": 0.05})`), the
# sectioned YAML files (`planner: {roadmap: {...}}`) and the docs; the ROS names stay flat.
SECTIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "roadmap": ("the paper's roadmap: sampling, neighbours, the local planner, the search and its smoothing",
                ("cloudsize", "sample_batch", "finger_pool", "k_neighbors", "max_time", "resolution",
                 "max_joint_step", "rho_x", "rho_alpha", "goal_sample_fraction", "endpoint_probability",
                 "hand_weight", "subspace_tolerance", "smoothing", "constrained", "use_pmd", "pmd_file", "planner",
                 "lazy", "defer_interpolation", "lazy_cycles", "lazy_edge_order", "defer_smoothing",
                 "same_branch_neighbors", "goal_branch_only", "goal_neighbors", "restart_after", "reuse_roadmap",
                 "roadmap_max_nodes", "rrt_range", "seed")),
    "margins": ("the safety margins, the target object and P_W",
                ("padding", "target_padding", "target_object", "target_point", "min_target_distance")),
    "pocket": ("the way out of a goal in a pocket (method/pocket.py)",
               ("pocket_threshold", "pocket_radius", "pocket_step", "pocket_time_share")),
    "approach": ("the approach along the line of sight (method/approach.py)",
                 ("approach_distance", "pregrasp_open", "approach_finger_share")),
    "grasp": ("the close and the lift of a pick (method/pick.py), grasps generated for an object (method/grasps.py)",
              ("close", "contact_tolerance", "lift_distance", "lift_direction", "grasp_posture", "grasp_friction",
               "grasp_count")),
    "place": ("the carry and the put-down of a place (method/place.py)", ("place_pose", "carry_constrained")),
    "timing": ("the node's timing of a plan for the controller",
               ("velocity_scaling", "acceleration_scaling", "max_jerk")),
    "node": ("the node's robot, start, outputs and viewer",
             ("robot_file", "urdf", "scene", "collision_config", "roadmap_file", "start_configuration", "plan_on_goal",
              "joint_states_timeout",
              "publish_markers", "publish_robot_description", "frame_id", "viewer_port", "viewer_host",
              "viewer_lighting")),
}
SECTION_OF = {key: name for name, (_, keys) in SECTIONS.items() for key in keys}
assert sorted(SECTION_OF) == sorted(PARAMETERS) and len(SECTION_OF) == len(PARAMETERS), \
    "every parameter in exactly one section"
PLANNER_SECTIONS = tuple(n for n, (_, keys) in SECTIONS.items() if not PARAMETERS[keys[0]].node_only)
assert all(PARAMETERS[k].node_only == (n not in PLANNER_SECTIONS) for n, (_, ks) in SECTIONS.items() for k in ks)


class ConfigSection:
    """A read-only view of one section of a PlannerConfig: `cfg.grasp.lift_distance`."""

    def __init__(self, name: str, values: dict):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, key):
        try:
            return self._values[key]
        except KeyError:
            raise AttributeError(f"section {self._name!r} has no parameter {key!r}; it has "
                                 f"{sorted(self._values)}") from None

    def __setattr__(self, key, value):
        raise AttributeError(f"section {self._name!r} is read-only: PlannerConfig.updated({self._name}={{...}})")

    def as_dict(self) -> dict:
        return dict(self._values)

    def __repr__(self) -> str:
        return f"{self._name}({', '.join(f'{k}={v!r}' for k, v in self._values.items())})"


def flatten_sections(values: dict, where: str) -> dict:
    """Keys and sections ({section: {key: value}}) as flat keys; ValueError names a key that is
    not in its section, an unknown section, or a key given twice."""
    flat = {}
    for k, v in values.items():
        if k in PLANNER_SECTIONS and isinstance(v, dict):
            for key, value in v.items():
                if SECTION_OF.get(key) != k:
                    raise ValueError(f"{where}: {excerpt(key)} is not a parameter of section {k!r} (its keys: "
                                     f"{list(SECTIONS[k][1])})")
                if key in flat:
                    raise ValueError(f"{where}: {key!r} is given twice")
                flat[key] = value
        elif k in flat:
            raise ValueError(f"{where}: {k!r} is given twice")
        else:
            flat[k] = v
    return flat


# Parameters every ROS node has; allowed in a parameters file, not checked here.
ROS_BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service", "qos_overrides")


def describe_parameters(node: bool = True, width: int = 100) -> str:
    """Help text: one block per key (name, type, default, range, description); the CLI
    (`hand-arm-plan ... --help` epilogs) and docs use it."""
    groups = [("planner parameters (any of them can be overridden per request)", PLANNER_PARAMETERS)]
    if node:
        groups.append(("node-only parameters (the ROS node; ignored by the Python API)", NODE_PARAMETERS))
    lines = []
    for title, params in groups:
        lines.append(title + ":")
        for p in params:
            default = "not set" if p.default is None else _shown(p.default)
            meta = [p.type + (f"[{p.length}]" if p.length else ""), f"default {default}"]
            if p.range_text():
                meta.append(f"range {p.range_text()}" + (" (each)" if p.type == "float_list" else ""))
            if p.read_only:
                meta.append("read-only")
            head = f"  {p.name} ({', '.join(meta)})"
            lines.append(head)
            lines.extend(textwrap.wrap(p.description, width, initial_indent="      ", subsequent_indent="      "))
    return "\n".join(lines)


def sectioned_yaml() -> str:
    """config/planner_sections.yaml: every planner default in its section, each key's
    description as a comment (tools/ros_param_tables.py writes it; a test keeps it in step)."""
    out = ["# Every planner default in the schema's sections (hand_arm_planning/method/parameters.py",
           "# SECTIONS), as PlannerConfig.from_yaml reads a sectioned file; written by",
           "# tools/ros_param_tables.py. Give only the keys you change: the rest keep their defaults.",
           "planner:"]
    for name in PLANNER_SECTIONS:
        out.append(f"  {name}:  # {SECTIONS[name][0]}")
        for key in SECTIONS[name][1]:
            p = PARAMETERS[key]
            text = textwrap.shorten(p.description, 90, placeholder=" ...")
            if p.default is None:
                out.append(f"    # {key}: not set  # {text}")
            else:
                out.append(f"    {key}: {_yaml_value(p.default)}  # {text}")
    return "\n".join(out) + "\n"


def _yaml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    if isinstance(v, str):
        return repr(v)
    return repr(v)


def _shown(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    if isinstance(v, str):
        return repr(v)
    return f"{v:g}" if isinstance(v, float) else str(v)


# ---------------------------------------------------------------------------- PlannerConfig
class _PlannerConfigMethods:
    """Methods of PlannerConfig (its fields come from PLANNER_PARAMETERS)."""

    def __post_init__(self):
        for p in PLANNER_PARAMETERS:
            object.__setattr__(self, p.name, p.check(getattr(self, p.name)))

    def updated(self, **overrides) -> "PlannerConfig":
        """A copy with overrides applied and every value checked; ValueError names the key.
        An override is a key (`lift_distance=0.05`) or a section of keys
        (`grasp={"lift_distance": 0.05}`)."""
        overrides = flatten_sections(overrides, "planner parameters")
        known = [p.name for p in PLANNER_PARAMETERS]
        unknown = set(overrides) - set(known)
        if unknown:
            raise ValueError(f"unknown planner parameter(s) {listing(sorted(unknown), 5)}{_near(unknown, known)} "
                             "(every parameter: docs/ros.md)")
        # The other values were checked when this config was made: only the overrides are
        # checked again (every plan call makes a copy; checking all ~70 keys was 0.1 ms of it).
        out = copy.copy(self)
        for k, v in overrides.items():
            object.__setattr__(out, k, PARAMETERS[k].check(v))
        return out

    def for_robot(self, robot) -> "PlannerConfig":
        """This config with the robot file's defaults where it leaves them to the robot
        (pmd_file empty: the robot file's pmd_file). robot: a robot_file.RobotSpec or None."""
        if self.pmd_file or robot is None or robot.pmd_file is None:
            return self
        return self.updated(pmd_file=str(robot.pmd_file))

    def section(self, name: str) -> ConfigSection:
        """The values of one section (SECTIONS): also `cfg.roadmap`, `cfg.grasp`, ..."""
        if name not in PLANNER_SECTIONS:
            raise ValueError(f"unknown planner section {excerpt(name)}; the sections are {list(PLANNER_SECTIONS)}")
        return ConfigSection(name, {k: getattr(self, k) for k in SECTIONS[name][1]})

    def as_sections(self) -> dict:
        """{section: {key: plain value}}: what a sectioned YAML file holds."""
        plain = self.as_dict()
        return {name: {k: plain[k] for k in SECTIONS[name][1]} for name in PLANNER_SECTIONS}

    def as_dict(self) -> dict:
        """Plain values (lists for tuples), as in PlanResult.config."""
        return {p.name: (list(v) if isinstance(v, tuple) else v)
                for p in PLANNER_PARAMETERS for v in [getattr(self, p.name)]}

    @classmethod
    def from_yaml(cls, path=None, node_name: str = "hand_arm_planner", namespace: str = "/") -> "PlannerConfig":
        """The planner keys of a YAML file: a sectioned file (`planner:` with the sections of
        SECTIONS, each a mapping of its keys; any left out keep their defaults), or a ROS
        parameters file, from the node sections that apply to `namespace/node_name` (see
        `read_parameters_file`; the node's own keys are checked there and left out here).
        None: the installed config/planner.yaml."""
        path = Path(path) if path else data_path(DEFAULT_PLANNER_CONFIG)
        data = read_yaml_mapping(path, "planner config")
        if isinstance(data.get("planner"), dict) and "ros__parameters" not in data["planner"]:
            return _from_sections(cls, path, data)  # not a ROS file's section of a node named 'planner'
        values = read_parameters_file(path, node_name, namespace)
        planner = {k: v for k, v in values.items() if k in _PLANNER_NAMES}
        try:
            return cls().updated(**planner)
        except ValueError as exc:
            raise ValueError(f"planner config {path}: {exc}") from None


_PLANNER_NAMES = {p.name for p in PLANNER_PARAMETERS}


def _from_sections(cls, path, data) -> "PlannerConfig":
    """A sectioned planner file: {planner: {section: {key: value}}}; ValueError names the file,
    the section and the key."""
    extra = sorted(str(k) for k in data if k != "planner")
    sections = data["planner"]
    if not sections:
        raise ValueError(f"planner config {path}: 'planner:' holds no section: a sectioned file names at least "
                         f"one of {list(PLANNER_SECTIONS)} (a ROS parameters file has '<node>: ros__parameters:')")
    if extra or not isinstance(sections, dict):
        raise ValueError(f"planner config {path}: a sectioned file holds one mapping 'planner:' of sections "
                         f"{list(PLANNER_SECTIONS)}" + (f"; also found {extra}" if extra else ""))
    for name, keys in sections.items():
        if name not in PLANNER_SECTIONS:
            raise ValueError(f"planner config {path}: unknown section planner.{excerpt(name)}; the sections are "
                             f"{list(PLANNER_SECTIONS)}")
        if not isinstance(keys, dict):
            raise ValueError(f"planner config {path}: section planner.{name} must be a mapping of its keys "
                             f"{list(SECTIONS[name][1])}")
    try:
        return cls().updated(**{name: dict(keys) for name, keys in sections.items()})
    except ValueError as exc:
        raise ValueError(f"planner config {path}: {exc}") from None


PlannerConfig = make_dataclass(
    "PlannerConfig", [(p.name, object, field(default=p.default)) for p in PLANNER_PARAMETERS],
    bases=(_PlannerConfigMethods,), namespace={"__module__": __name__})
for _name in PLANNER_SECTIONS:
    setattr(PlannerConfig, _name, property(lambda self, n=_name: self.section(n),
                                           doc=f"The {_name} section: {SECTIONS[_name][0]}."))
del _name
PlannerConfig.__doc__ = ("The planner's parameters (fields: PLANNER_PARAMETERS, checked on construction; "
                         "ValueError names the key).")


def _fully_qualified(namespace: str, node_name: str) -> str:
    ns = "/" + str(namespace).strip("/")
    return (ns.rstrip("/") + "/" + node_name) if ns != "/" else "/" + node_name


def applicable_sections(data: dict, node_name: str = "hand_arm_planner", namespace: str = "/") -> list[str]:
    """Keys of a parameters file's top level that apply to the node, least specific first:
    `/**`, then `/**/<node>` and `<node>`, then the exact `/<namespace>/<node>`. Sections of the
    same node in other namespaces (`/r2/<node>` for a node in /r1) do not apply."""
    exact = _fully_qualified(namespace, node_name)
    tiers = {0: [], 1: [], 2: []}
    for key in data:
        k = str(key)
        if k == "/**":
            tiers[0].append(key)
        elif k in (f"/**/{node_name}", node_name):
            tiers[1].append(key)
        elif k.rstrip("/") == exact:
            tiers[2].append(key)
    return tiers[0] + tiers[1] + tiers[2]


def _near(names, known) -> str:
    """'; did you mean ...' with the known parameters closest to `names` (or '')."""
    import difflib

    close = sorted({m for n in names for m in difflib.get_close_matches(str(n)[:100], list(known), 3, 0.6)})
    return f"; did you mean {listing(close, 5)}?" if close else ""


def read_parameters_file(path, node_name: str = "hand_arm_planner", namespace: str = "/") -> dict:
    """The parameter values of a ROS parameters file that apply to the node, checked.

    Sections are layered as ROS applies them (see `applicable_sections`; a more specific
    section's value wins). In the node's own sections every key must be a planner or node
    parameter (or a ROS built-in such as use_sim_time) with a valid value; in `/**`, which
    applies to every node, unknown keys are left alone. ValueError names the file and the key."""
    path = Path(path)
    data = read_yaml_mapping(path, "planner config")
    keys = applicable_sections(data, node_name, namespace)
    found = False
    values = {}
    for key in keys:
        section = data[key]
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ValueError(f"planner config {path}: section {excerpt(key)} needs a 'ros__parameters:' mapping")
        found = True
        for name, value in params.items():
            p = PARAMETERS.get(str(name))
            if p is None:
                if str(key) == "/**" or name in ROS_BUILTIN_PARAMETERS:
                    continue
                raise ValueError(f"planner config {path}: unknown parameter {excerpt(name)} (section {excerpt(key)})"
                                 f"{_near([str(name)], PARAMETERS)} (every parameter: docs/ros.md)")
            try:
                values[p.name] = p.check(value, "node parameter" if p.node_only else "planner parameter")
            except ValueError as exc:
                raise ValueError(f"planner config {path}: {exc} (section {excerpt(key)})") from None
    if not found:
        raise ValueError(f"planner config {path}: no section for node {_fully_qualified(namespace, node_name)} "
                         f"(expected a '/**/{node_name}: ros__parameters:' mapping)")
    return values
