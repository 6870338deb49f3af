"""The hand-arm planner: the paper's PRM with its samplers and local planner plugged in.

    planner = HandArmPlanner.from_files(scene="two_cans.yaml")
    result = planner.plan(start, goal, max_time=5.0, seed=1)

`plan` never raises for a bad request: it returns a PlanResult with success=False and a
failure reason from FAILURE_REASONS, with a message that names the offending field.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_arm_planning.method.constraint import SIGHT_DISTANCE, PalmConstraint
from hand_arm_planning.method.local_planner import HandArmLocalPlanner
from hand_arm_planning.method.palm_sampling import PalmSampler
from hand_arm_planning.method.search import PLANNERS, arm_on_branch, ik_branch_label, search, smooth
from hand_arm_planning.resources import DEFAULT_PLANNER_CONFIG, data_path
from hand_arm_planning.robot.system import HandArmSystem, load_system

FAILURE_REASONS = ("invalid_request", "start_invalid", "goal_invalid", "goal_unreachable",
                   "target_invalid", "sampling_failed", "timeout", "cancelled")


@dataclass
class PlannerConfig:
    cloudsize: int = 3
    k_neighbors: int = 10
    max_time: float = 10.0
    resolution: float = 0.005
    max_joint_step: float = 0.2
    rho_x: tuple = (0.05, 0.20)
    rho_alpha: tuple = (np.pi / 4, np.pi / 4)
    goal_sample_fraction: float = 0.5
    endpoint_probability: float = 0.1
    min_target_distance: float = 0.05
    hand_weight: float = 0.5
    subspace_tolerance: float = 1e-6
    smoothing: bool = True
    constrained: bool = True
    use_pmd: bool = True
    pmd_file: str = "config/pmd_sah_paper.yaml"
    seed: int = 0
    target_point: tuple | None = None
    planner: str = "prm"  # prm | rrt_connect (method/search.py)
    lazy: bool = True  # prm: check only the candidate path's edges (false: the paper's eager PRM)
    goal_neighbors: int = 0  # > k_neighbors: a new node among the goal's this many nearest tries the goal
    rrt_range: float = 1.0  # rrt_connect: the longest step (weighted joint-space distance)
    defer_interpolation: bool = False  # lazy prm: interpolate an edge only when a candidate path needs it
    same_branch_neighbors: bool = True  # prm: neighbours only among nodes on the same arm IK branch
    lazy_cycles: bool = False  # lazy prm: join all K neighbours, also those already in the node's component
    defer_smoothing: bool = True  # lazy: smoothing shortcuts interpolated only when the shortened path uses them
    goal_branch_only: bool = False  # constrained samples take the goal's arm IK branch
    goal_finger_blend: float = 0.0  # chance that a goal-region sample's fingers blend towards the goal's

    _RANGES = {"cloudsize": (1, 1000), "k_neighbors": (1, 1000), "max_time": (0.0, 3600.0),
               "resolution": (1e-4, 0.5), "max_joint_step": (1e-3, np.pi),
               "goal_sample_fraction": (0.0, 1.0), "endpoint_probability": (0.0, 1.0),
               "min_target_distance": (0.0, 1.0), "hand_weight": (0.0, 100.0),
               "subspace_tolerance": (0.0, 1.0), "goal_neighbors": (0, 1000), "rrt_range": (1e-3, 100.0),
               "goal_finger_blend": (0.0, 1.0)}

    def updated(self, **overrides) -> "PlannerConfig":
        """A copy with overrides applied and every value checked; ValueError names the key."""
        known = set(self.__dataclass_fields__)
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"unknown planner parameter(s) {sorted(unknown)}; known: {sorted(known)}")
        values = {k: getattr(self, k) for k in known}
        values.update(overrides)
        for key in ("cloudsize", "k_neighbors", "seed", "goal_neighbors"):
            v = values[key]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                if isinstance(v, float) and v.is_integer():
                    values[key] = int(v)
                else:
                    raise ValueError(f"planner parameter {key} must be an integer, got {v!r}")
        if values["seed"] < 0 or values["seed"] >= 2 ** 63:
            raise ValueError(f"planner parameter seed must be in [0, 2^63), got {values['seed']!r}")
        for key, (lo, hi) in self._RANGES.items():
            v = values[key]
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"planner parameter {key} must be a number, got {v!r}") from None
            if not np.isfinite(fv) or fv < lo or fv > hi or (key in ("max_time", "resolution") and fv <= 0):
                bound = f"in ({lo}, {hi}]" if key in ("max_time", "resolution") else f"in [{lo}, {hi}]"
                raise ValueError(f"planner parameter {key} must be {bound}, got {v!r}")
        for key in ("rho_x", "rho_alpha"):
            v = values[key]
            try:
                pair = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"planner parameter {key} must be two numbers [base, per_k], got {v!r}") from None
            if len(pair) != 2 or not all(np.isfinite(pair)) or min(pair) < 0 or pair[0] <= 0:
                raise ValueError(f"planner parameter {key} must be two numbers [base > 0, per_k >= 0], got {v!r}")
            values[key] = pair
        if values["planner"] not in PLANNERS:
            raise ValueError(f"planner parameter planner must be one of {list(PLANNERS)}, got {values['planner']!r}")
        for key in ("smoothing", "constrained", "use_pmd", "lazy", "defer_interpolation", "same_branch_neighbors",
                    "goal_branch_only", "defer_smoothing", "lazy_cycles"):
            if not isinstance(values[key], (bool, np.bool_)):
                raise ValueError(f"planner parameter {key} must be true or false, got {values[key]!r}")
        if values["target_point"] is not None:
            tp = np.asarray(values["target_point"], float) if not isinstance(values["target_point"], str) else None
            if tp is None or tp.shape != (3,) or not np.all(np.isfinite(tp)):
                raise ValueError(f"target_point must be 3 finite numbers, got {values['target_point']!r}")
            values["target_point"] = tuple(tp)
        if not isinstance(values["pmd_file"], str):
            raise ValueError(f"planner parameter pmd_file must be a path, got {values['pmd_file']!r}")
        return PlannerConfig(**values)

    @classmethod
    def from_yaml(cls, path=None) -> "PlannerConfig":
        """Planner keys of a ROS parameters file (`hand_arm_planner: ros__parameters:` or
        `/**: ros__parameters:`); other keys there (the node's own) are ignored."""
        from hand_arm_planning.yamlio import read_yaml_mapping

        path = Path(path) if path else data_path(DEFAULT_PLANNER_CONFIG)
        data = read_yaml_mapping(path, "planner config")
        # Node keys as ROS writes them: hand_arm_planner, /ns/hand_arm_planner, /**/hand_arm_planner, /**
        section = {}
        for key in sorted(data, key=lambda k: k != "/**"):  # the wildcard first, specific keys win
            if str(key) == "/**" or str(key).rstrip("/").split("/")[-1] == "hand_arm_planner":
                params = data[key].get("ros__parameters") if isinstance(data[key], dict) else None
                if isinstance(params, dict):
                    section.update(params)
        if not section:
            raise ValueError(f"planner config {path}: expected a '/**/hand_arm_planner: ros__parameters:' mapping")
        known = set(cls.__dataclass_fields__)
        try:
            return cls().updated(**{k: v for k, v in section.items() if k in known})
        except ValueError as exc:
            raise ValueError(f"planner config {path}: {exc}") from None


@dataclass
class Node:
    q: np.ndarray
    palm: np.ndarray | None  # (x, y, z, alpha) for nodes on the constraint
    kind: str = "sample"  # start, goal or sample


@dataclass
class PlanResult:
    success: bool
    joint_names: list
    failure_reason: str | None = None
    message: str = ""
    waypoints: np.ndarray | None = None  # (W, dof): start, path nodes, goal
    path: np.ndarray | None = None  # (P, dof): every densified configuration along the path
    waypoint_index: list = field(default_factory=list)  # index of each waypoint in `path`
    edge_constrained: list = field(default_factory=list)  # per waypoint edge
    target_point: np.ndarray | None = None
    constrained: bool = True
    use_pmd: bool = True
    goal_on_subspace: bool = True
    goal_subspace_residual: float = 0.0
    stats: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    roadmap_palm_positions: np.ndarray | None = None  # (N, 3) world palm origins of all nodes

    def to_json_dict(self) -> dict:
        arr = lambda a: None if a is None else np.asarray(a).tolist()
        return {"success": self.success, "failure_reason": self.failure_reason, "message": self.message,
                "joint_names": list(self.joint_names), "waypoints": arr(self.waypoints),
                "path": arr(self.path), "waypoint_index": list(self.waypoint_index),
                "edge_constrained": list(self.edge_constrained), "target_point": arr(self.target_point),
                "constrained": self.constrained, "use_pmd": self.use_pmd,
                "goal_on_subspace": self.goal_on_subspace,
                "goal_subspace_residual": self.goal_subspace_residual, "stats": self.stats,
                "config": self.config}


class PlanningFailure(Exception):
    def __init__(self, reason, message):
        super().__init__(message)
        self.reason = reason


class HandArmPlanner:
    def __init__(self, system: HandArmSystem, config: PlannerConfig | None = None):
        self.system = system
        self.config = config or PlannerConfig.from_yaml()
        self._pmd_cache = {}
        palm0 = system.model.fk(np.clip(np.zeros(system.model.dof), system.model.lower, system.model.upper))
        li = system.model.link_index
        self.palm_to_sight = np.linalg.inv(palm0[li["sah_palm"]]) @ palm0[li["sah_sight"]]

    @classmethod
    def from_files(cls, urdf=None, scene=None, config=None, collision_config=None) -> "HandArmPlanner":
        return cls(load_system(urdf, scene, collision_config), PlannerConfig.from_yaml(config))

    # ---------------------------------------------------------------- helpers
    def _pmd(self, path: str):
        from hand_arm_planning.hand.pmd import load_pmd

        full = Path(path)
        if not full.is_absolute() and not full.is_file():
            full = data_path(path)
        if full not in self._pmd_cache:
            pmd = load_pmd(full)
            self._pmd_cache[full] = pmd.reorder(self.system.hand_joint_names)
        return self._pmd_cache[full]

    def _finger_sampler(self, cfg: PlannerConfig, pmd):
        from hand_arm_planning.hand.pmd import FingerSampler, UniformFingerSampler

        m, checker = self.system.model, self.system.checker
        if cfg.use_pmd:
            return FingerSampler.from_robot(pmd, m, checker)
        return UniformFingerSampler.from_robot(self.system.hand_joint_names, m, checker)

    def _configuration(self, q, what: str, reason: str) -> np.ndarray:
        m = self.system.model
        try:
            if isinstance(q, dict):
                q = m.configuration_from_dict(q, what)
            return m.check_configuration(q, what)
        except ValueError as exc:
            raise PlanningFailure(reason, str(exc)) from None

    def _check_valid(self, q, what, reason):
        problem = self.system.checker.describe(q)
        if problem:
            raise PlanningFailure(reason, f"{what} is invalid: {problem}")

    # ---------------------------------------------------------------- planning
    def plan(self, start, goal, cancel=None, **overrides) -> PlanResult:
        """Plan from start to goal (19-vectors or {joint: value} dicts); see PlanResult.

        cancel: an optional threading.Event; once set, planning stops within one roadmap
        iteration and returns failure_reason 'cancelled'."""
        t0 = time.perf_counter()
        names = list(self.system.model.joint_names)
        try:
            cfg = self.config.updated(**overrides)
        except ValueError as exc:
            return PlanResult(False, names, "invalid_request", str(exc))
        from hand_arm_planning.hand.pmd import SamplingError

        try:
            return self._plan(start, goal, cfg, t0, cancel)
        except SamplingError as exc:  # e.g. a user's PMD box that holds no posture within limits
            return PlanResult(False, names, "sampling_failed", str(exc), constrained=cfg.constrained,
                              use_pmd=cfg.use_pmd, stats={"total_time": time.perf_counter() - t0},
                              config=_config_dict(cfg))
        except PlanningFailure as f:
            return PlanResult(False, names, f.reason, str(f), constrained=cfg.constrained, use_pmd=cfg.use_pmd,
                              stats={"total_time": time.perf_counter() - t0}, config=_config_dict(cfg))

    def _plan(self, start, goal, cfg: PlannerConfig, t0: float, cancel=None) -> PlanResult:
        sys_, m = self.system, self.system.model
        qs = self._configuration(start, "start", "start_invalid")
        qg = self._configuration(goal, "goal", "goal_invalid")
        self._check_valid(qs, "start", "start_invalid")
        self._check_valid(qg, "goal", "goal_invalid")
        try:
            pmd = self._pmd(cfg.pmd_file)
        except (ValueError, OSError) as exc:
            raise PlanningFailure("invalid_request", f"pmd_file: {exc}") from None
        rng = np.random.default_rng(cfg.seed)
        deadline = t0 + cfg.max_time

        goal_palm_pose = sys_.palm_pose(qg)
        goal_sight = sys_.sight_pose(qg)
        if cfg.target_point is not None:
            target = np.array(cfg.target_point)
        elif sys_.scene.target_point is not None:
            target = sys_.scene.target_point.copy()
        else:
            target = goal_sight[:3, 3] + SIGHT_DISTANCE * goal_sight[:3, 0]
        constraint = PalmConstraint(target, self.palm_to_sight, goal_sight, cfg.min_target_distance)
        gap = float(constraint.distance_to_target(goal_sight[:3, 3])[0])
        if gap < max(cfg.min_target_distance, 1e-6):
            raise PlanningFailure("target_invalid", f"target_point {target.tolist()} is {gap:.4f} m from the goal's "
                                  f"palm origin (minimum min_target_distance={cfg.min_target_distance} m)")
        goal_error = float(constraint.pointing_error(goal_sight))
        if cfg.constrained and goal_error > 1e-6:
            raise PlanningFailure("target_invalid", f"target_point {target.tolist()} is not on the goal's line of sight "
                                  f"(pointing error {goal_error:.3g} rad): the goal cannot satisfy the constraint")
        sols = sys_.arm_solutions(goal_palm_pose, qg)
        if len(sols) == 0 or np.abs(sols[0] - qg[sys_.arm_index]).max() > 1e-6:
            raise PlanningFailure("goal_unreachable", "the IK finds no arm solution for the goal's palm pose")

        # A goal off the PMD subspace (a user's own preshape) needs nothing special: every
        # edge moves the fingers linearly in joint space (on the subspace that is the same as
        # linear in PMD coordinates), and the palm stays on the constraint. The residual is reported.
        _, residual = pmd.project(qg[sys_.hand_index])
        residual = float(np.max(np.abs(residual)))
        on_subspace = residual <= cfg.subspace_tolerance

        use_constraint = cfg.constrained
        start_node = Node(qs, None, "start")
        goal_node = Node(qg, constraint.coordinates(goal_palm_pose) if use_constraint else None, "goal")
        local = HandArmLocalPlanner(sys_, constraint if use_constraint else None, cfg.resolution,
                                    cfg.max_joint_step, cfg.hand_weight)
        fingers = self._finger_sampler(cfg, pmd)
        palms = PalmSampler(sys_, constraint if use_constraint else None, qg[sys_.hand_index],
                            cfg.rho_x, cfg.rho_alpha)
        start_palm = constraint.coordinates(sys_.palm_pose(qs))
        goal_palm = constraint.coordinates(goal_palm_pose)
        timers = {"sampling": 0.0, "local": 0.0}
        goal_branch = (ik_branch_label(sys_, True)(goal_node)
                       if use_constraint and cfg.goal_branch_only else None)
        samples = {"palm": 0, "nodes": 0}

        def sample():
            ts = time.perf_counter()
            try:
                if rng.random() < cfg.goal_sample_fraction:
                    k = 0.0
                else:
                    k = float(rng.random())
                # INTERPOLATE(c_goal, c_ini): k = 0 at the goal, 1 at the start.
                ref = goal_palm + k * (start_palm - goal_palm)
                arm_ref = qg[sys_.arm_index] + k * (qs[sys_.arm_index] - qg[sys_.arm_index])
                ps = palms.sample(rng, ref[:3], ref[3], k, arm_ref)
                if ps is None:
                    return []
                if goal_branch is not None:
                    # One IK branch for every constrained node (the goal's): the constrained local
                    # planner cannot change branch, so nodes on others reach the goal only
                    # through the start's joint-space edges.
                    arm = arm_on_branch(sys_, ps.pose, arm_ref, goal_branch)
                    if arm is None:
                        return []
                    ps.arm = arm
                samples["palm"] += 1
                hands = fingers.sample(rng, cfg.cloudsize)
                categories = ("environment", "arm", "hand_arm")  # the samplers rejected hand self-collisions
                if k == 0.0 and cfg.goal_finger_blend > 0 and rng.random() < cfg.goal_finger_blend:
                    # Goal-region connectivity: fingers between the goal's preshape and the sampled
                    # postures (on the PMD subspace when the goal is: it is affine), so samples
                    # around the goal look like it and connect to it more often.
                    u = rng.random((len(hands), 1))
                    hands = qg[sys_.hand_index] + u * (hands - qg[sys_.hand_index])
                    categories = categories + ("hand",)
                q = np.empty((len(hands), m.dof))
                q[:, sys_.arm_index] = ps.arm
                q[:, sys_.hand_index] = hands
                ok = sys_.checker.valid(q, categories=categories)
                nodes = [Node(qi, ps.palm, "sample") for qi in q[ok]]
                samples["nodes"] += len(nodes)
                return nodes
            finally:
                timers["sampling"] += time.perf_counter() - ts

        def connect(a, b):
            tl = time.perf_counter()
            try:
                return local.connect(a, b)
            finally:
                timers["local"] += time.perf_counter() - tl

        def should_stop():
            return time.perf_counter() > deadline or (cancel is not None and cancel.is_set())

        outcome = search(cfg, start_node, goal_node, sample=sample, local=local, connect=connect,
                         distance=local.distance, should_stop=should_stop, rng=rng, node_type=Node,
                         system=sys_, timers=timers)
        rm = outcome.roadmap
        roadmap_palms = sys_.palm_pose(np.stack([n.q for n in rm.nodes]))[:, :3, 3]
        stats = {"nodes": getattr(outcome, "tree_nodes", len(rm.nodes)), "edges": len(rm.edges),
                 "iterations": outcome.iterations, "palm_samples": samples["palm"], "local_plans": local.local_plans,
                 "planner": cfg.planner, "lazy": cfg.lazy}

        def edge_counts():
            split = getattr(outcome, "split", None)
            if split is None:  # eager: every connect call interpolates and checks
                return {"edges_created": local.local_plans, "edges_checked": local.local_plans}
            return {"edges_created": split.interpolations, "edges_checked": split.validations,
                    "interpolation_time": timers.get("interpolate", 0.0),
                    "validation_time": timers.get("validate", 0.0)}

        if not outcome.success:
            stats.update(edge_counts())
            stats.update(collision_checks=local.collision_checks, sampling_time=timers["sampling"],
                         local_planning_time=timers["local"] + timers.get("interpolate", 0.0) + timers.get("validate", 0.0), total_time=time.perf_counter() - t0)
            if cancel is not None and cancel.is_set():
                reason, message = "cancelled", f"cancelled after {stats['total_time']:.2f} s"
            else:
                reason, message = "timeout", (f"no path within max_time={cfg.max_time} s "
                                              f"({len(rm.nodes)} nodes, {len(rm.edges)} edges)")
            return PlanResult(False, list(m.joint_names), reason, message, target_point=target,
                              constrained=cfg.constrained, use_pmd=cfg.use_pmd, goal_on_subspace=on_subspace,
                              goal_subspace_residual=residual, stats=stats, config=_config_dict(cfg),
                              roadmap_palm_positions=roadmap_palms)
        path = outcome.path
        raw_nodes = len(path)
        added = 0
        first_path_time = time.perf_counter() - t0
        if cfg.smoothing:
            # Smoothing only shortens a path already found: it stops at max_time or cancel too.
            path, added, _ = smooth(cfg, outcome, local.distance, connect, should_stop)
        # Assemble the densified path.
        dense, index, edge_c = [rm.nodes[path[0]].q[None]], [0], []
        for a, b in zip(path, path[1:]):
            e = rm.edge(a, b)
            pts = e.oriented(rm.nodes[a].q)
            dense.append(pts[1:])
            index.append(index[-1] + len(pts) - 1)
            edge_c.append(bool(e.constrained))
        dense = np.concatenate(dense)
        waypoints = np.stack([rm.nodes[i].q for i in path])
        palm_xyz = sys_.palm_pose(dense)[:, :3, 3]
        stats.update(edge_counts())
        stats.update(
            collision_checks=local.collision_checks, local_plans=local.local_plans,
            sampling_time=timers["sampling"], local_planning_time=timers["local"] + timers.get("interpolate", 0.0) + timers.get("validate", 0.0),
            total_time=time.perf_counter() - t0, first_path_time=first_path_time,
            path_nodes_before_smoothing=raw_nodes,
            path_nodes=len(path), smoothing_edges_added=added,
            path_length=local.path_cost(dense),
            joint_path_length=float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()),
            palm_path_length=float(np.linalg.norm(np.diff(palm_xyz, axis=0), axis=1).sum()),
            max_pointing_error=float(constraint.pointing_error(sys_.sight_pose(dense[index[1]:])).max())
            if len(index) > 1 else 0.0)
        return PlanResult(True, list(m.joint_names), None, "ok", waypoints, dense, index, edge_c, target,
                          cfg.constrained, cfg.use_pmd, on_subspace, residual, stats, _config_dict(cfg),
                          roadmap_palms)


def _config_dict(cfg: PlannerConfig) -> dict:
    d = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
