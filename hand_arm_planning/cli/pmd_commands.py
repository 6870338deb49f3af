# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan pmd fit|default|show`: fit PMDs from glove data or hand postures, make a
default set from the joint limits, draw a PMD set.

The main CLI calls add_pmd_commands(subparsers) and then args.func(args) -> exit code.
Standalone: python -m hand_arm_planning.cli.pmd_commands pmd fit ...
"""
from __future__ import annotations

import argparse
import hashlib
import shlex
import sys
from pathlib import Path

import numpy as np

from hand_arm_planning.cli.paths import check_output_file
from hand_arm_planning.cli.render import draw_robot, set_view
from hand_arm_planning.hand import glove, pmd as pmdmod
from hand_arm_planning.hand.postures import load_posture_csv
from hand_arm_planning.robot.transforms import invert
from hand_arm_planning.yamlio import listing, one_line


def _error(msg) -> int:
    print(f"error: {one_line(msg, 1000)}", file=sys.stderr)
    return 2


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ---------------------------------------------------------------------------- the hand of a robot
DEFAULT_PALM_LINK = "sah_palm"


def hand_of_robot(path, palm_link=None):
    """(names, lower, upper, fingers) of the hand of robot `path`.

    The one place that knows where a robot's hand joints come from. `path` is a robot file
    (.yaml, robot/robot_file.py: its hand.joints, below its hand.palm_link; `palm_link` must
    be None or that link) or a bare URDF (.urdf: its actuated, non-mimic joints below link
    `palm_link`, default sah_palm), in URDF order (RobotModel.joint_names); fingers lists them
    grouped by the joint on the palm above them (each joint whose parent is the palm link
    starts a finger: its subtree's hand joints), fingers without actuated joints left out.
    ValueError for another kind of file, an unknown palm link, no hand joints.
    """
    from hand_arm_planning.robot.model import RobotModel

    path = Path(path)
    suffix = path.suffix.lower()
    hand_joints = None
    if suffix in (".yaml", ".yml"):
        from hand_arm_planning.robot.system import load_robot

        spec, model = load_robot(path, missing_ok=("pmd_file", "allowed_pairs"))  # may be written next
        if palm_link not in (None, spec.palm_link):
            raise ValueError(f"--palm-link {palm_link}: robot file {path} names its palm {spec.palm_link} "
                             "(leave --palm-link out with a robot file)")
        palm_link, hand_joints = spec.palm_link, set(spec.hand_joints)
    elif suffix == ".urdf":
        model = RobotModel.from_urdf(path)
        palm_link = palm_link or DEFAULT_PALM_LINK
    else:
        raise ValueError(f"--robot {path}: expected a robot file (.yaml) or a URDF (.urdf)")
    if palm_link not in model.link_index:
        raise ValueError(f"URDF {path}: no link {palm_link!r} (--palm-link); its links are "
                         f"{listing(model.link_names, len(model.link_names))}")
    children = {}
    for j in model.joints:
        children.setdefault(j.parent, []).append(j)
    actuated = set(model.joint_names)
    finger_of = {}  # hand joint name -> index of its finger (the palm joint above it)
    for f, top in enumerate(children.get(palm_link, [])):
        stack = [top]
        while stack:
            j = stack.pop()
            if j.name in actuated:
                finger_of[j.name] = f
            stack.extend(children.get(j.child, []))
    names = [j for j in model.joint_names if j in finger_of and (hand_joints is None or j in hand_joints)]
    if not names:
        raise ValueError(f"URDF {path}: no actuated joints below link {palm_link!r} (--palm-link)")
    idx = [model.joint_index(j) for j in names]
    fingers = {}
    for j in names:
        fingers.setdefault(finger_of[j], []).append(j)
    return names, model.lower[idx].copy(), model.upper[idx].copy(), [fingers[f] for f in sorted(fingers)]


def hand_joints_of_robot(path, palm_link=None):
    """(names, lower, upper) of the hand joints of robot file `path` (see hand_of_robot)."""
    names, lower, upper, _ = hand_of_robot(path, palm_link)
    return names, lower, upper


# ---------------------------------------------------------------------------- pmd fit
def _fit_source(args):
    """Exactly one way to give the postures: 'glove' (DATA --mapping) or 'postures'
    (--robot --postures); ValueError otherwise."""
    glove_way = args.data is not None or args.mapping is not None
    postures_way = args.robot is not None or args.postures is not None
    if glove_way and postures_way:
        raise ValueError("give glove data (DATA --mapping MAP) or hand postures (--robot URDF --postures CSV), "
                         "not both")
    if not glove_way and not postures_way:
        raise ValueError("no postures to fit: give glove data (DATA --mapping MAP) or hand postures "
                         "(--robot URDF --postures CSV)")
    if glove_way and (args.data is None or args.mapping is None):
        raise ValueError("glove data needs both DATA (the glove CSV) and --mapping MAP")
    if postures_way and (args.robot is None or args.postures is None):
        raise ValueError("hand postures need both --robot URDF and --postures CSV")
    return "glove" if glove_way else "postures"


def _glove_postures(args):
    """(postures, joint names, source, header lines, printed summary) of DATA --mapping."""
    postures, stats = glove.load_glove_postures(args.data, args.mapping, joint_names=None,
                                                nan_policy=args.nan)
    mapping = glove.load_mapping(args.mapping)
    source = f"{Path(args.data).name} (sha256 {_sha256(args.data)[:16]}) mapped by {Path(args.mapping).name}"
    header = [f"PMDs fitted from glove recordings ({len(postures)} postures)",
              f"data: {args.data} (sha256 {_sha256(args.data)})",
              f"mapping: {args.mapping}",
              stats.summary()]
    return postures, mapping.joint_names, source, header, stats.summary()


def _hand_postures(args):
    """(postures, joint names, source, header lines, printed summary) of --robot --postures."""
    names, lower, upper = hand_joints_of_robot(args.robot, args.palm_link)
    postures = load_posture_csv(args.postures, names, lower, upper)
    digest = _sha256(args.postures)
    source = (f"{Path(args.postures).name} (sha256 {digest[:16]}) in the joints of "
              f"{Path(args.robot).name} below {_palm_name(args)}")
    summary = (f"{args.postures}: {len(postures)} postures of the {len(names)} joints below "
               f"{_palm_name(args)} in {args.robot}")
    header = [f"PMDs fitted from hand postures ({len(postures)} postures)",
              f"postures: {args.postures} (sha256 {digest})",
              f"robot: {args.robot}, palm link {_palm_name(args)}; joints {', '.join(names)}"]
    return postures, names, source, header, summary


def fit_command(args) -> int:
    try:
        check_output_file(args.out, "--out")
        way = _fit_source(args)
        if args.k is not None and args.variance is not None:
            raise ValueError("give --k or --variance, not both")
        variance = args.variance if args.k is None and args.variance is not None else (
            0.95 if args.k is None else None)
        postures, names, source, header_lines, summary = (
            _glove_postures(args) if way == "glove" else _hand_postures(args))
        name = args.name or Path(args.out).stem.removeprefix("pmd_")
        fitted = pmdmod.fit_pmds(postures, names, k=args.k, variance=variance,
                                 box_fraction=args.box_fraction, name=name, source=source)
    except (ValueError, OSError) as exc:
        return _error(exc)
    table = fitted.variance_table()
    print(summary)
    print(table)
    cmd = "hand-arm-plan pmd fit " + " ".join(shlex.quote(a) for a in _fit_argv(args, way))
    header = "\n".join([
        header_lines[0] + f", {fitted.k} kept.",
        f"command: {cmd}",
    ] + header_lines[1:] + [
        "Directions are unit column vectors of E' (one per PMD, sorted by variance, largest",
        "component positive); theta = E' e + b with e_i in [-lambda_i, lambda_i] (radians).",
        "",
    ] + table.splitlines())
    try:
        pmdmod.save_pmd(fitted, args.out, header=header)
    except OSError as exc:
        return _error(f"cannot write {args.out}: {exc}")
    print(f"wrote {args.out}")
    return 0


def _fit_argv(args, way="glove"):
    if way == "glove":
        out = [str(args.data), "--mapping", str(args.mapping)]
    else:
        out = ["--robot", str(args.robot)]
        if args.palm_link:
            out += ["--palm-link", args.palm_link]
        out += ["--postures", str(args.postures)]
    if args.k is not None:
        out += ["--k", str(args.k)]
    else:
        out += ["--variance", f"{args.variance if args.variance is not None else 0.95:g}"]
    if args.box_fraction != 0.95:
        out += ["--box-fraction", f"{args.box_fraction:g}"]
    if way == "glove" and args.nan != "drop":
        out += ["--nan", args.nan]
    if args.name:
        out += ["--name", args.name]
    out += ["--out", str(args.out)]
    return out


# ---------------------------------------------------------------------------- pmd default
def default_command(args) -> int:
    try:
        check_output_file(args.out, "--out")
        names, lower, upper, fingers = hand_of_robot(args.robot, args.palm_link)
        groups = [[names.index(j) for j in f] for f in fingers]
        name = args.name or Path(args.out).stem.removeprefix("pmd_")
        default = pmdmod.default_pmds_from_limits(
            names, lower, upper, groups, name=name,
            source=f"joint limits of {Path(args.robot).name} below {_palm_name(args)}")
    except (ValueError, OSError) as exc:
        return _error(exc)
    lines = [f"  PMD {i + 1}: lambda {default.lambdas[i]:.4f} rad, {', '.join(f)}" for i, f in enumerate(fingers)]
    cmd = "hand-arm-plan pmd default " + " ".join(shlex.quote(a) for a in _default_argv(args))
    header = "\n".join([
        f"Default PMDs from the joint limits (no posture data): one per finger, {default.k} in all.",
        f"command: {cmd}",
        f"robot: {args.robot}, palm link {_palm_name(args)}",
        "mean: the middle of each joint's range; PMD i: the unit vector from finger i's lower",
        "limits (e_i = -lambda_i, open) to its upper limits (e_i = +lambda_i, closed), lambda_i",
        "half that span's norm. No synergy between fingers; abduction/roll joints sweep with",
        "flexion (hand_arm_planning.hand.pmd.default_pmds_from_limits).",
        "",
    ] + lines)
    try:
        pmdmod.save_pmd(default, args.out, header=header)
    except OSError as exc:
        return _error(f"cannot write {args.out}: {exc}")
    print(f"{default.name}: {default.k} PMDs (one per finger below {_palm_name(args)}) from the joint limits")
    print("\n".join(lines))
    print(f"wrote {args.out}")
    return 0


def _default_argv(args):
    out = ["--robot", str(args.robot)]
    if args.palm_link:
        out += ["--palm-link", args.palm_link]
    if args.name:
        out += ["--name", args.name]
    return out + ["--out", str(args.out)]


def render_pmd(pmd_set, out, system=None, title=None, elev=12, azim=-65) -> list[str]:
    """Grid of 3-D renders in the palm frame: a row per PMD, columns -lambda, mean, +lambda.
    Returns notes on postures outside the joint limits."""
    # matplotlib and the planner stack only for the plots: the other pmd commands start without them.
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hand_arm_planning.robot.system import load_system

    system = system or load_system()
    model = system.model
    try:
        idx = np.array([model.joint_index(j) for j in pmd_set.joint_names])
    except ValueError as exc:
        raise ValueError(f"PMD set {pmd_set.name} does not fit the robot: {exc}") from None
    notes = []
    k = pmd_set.k
    fig = plt.figure(figsize=(3 * 2.4, k * 2.4 + 0.5))
    q0 = np.clip(np.zeros(model.dof), model.lower, model.upper)
    for i in range(k):
        for col, s in enumerate((-1, 0, 1)):
            e = np.zeros(k)
            e[i] = s * pmd_set.lambdas[i]
            theta = pmd_set.postures_from_coordinates(e)
            q = q0.copy()
            q[idx] = theta
            ax = fig.add_subplot(k, 3, 3 * i + col + 1, projection="3d")
            draw_robot(ax, system.checker, q, hand_only=True,
                       frame=invert(system.palm_pose(q)))
            # palm normal (+x, the side the fingers close towards) in red, fingers (+z) blue
            ax.quiver(0, 0, 0, 0.08, 0, 0, color="red", linewidth=1.2)
            ax.quiver(0, 0, 0, 0, 0, 0.05, color="blue", linewidth=1.0)
            set_view(ax, [0.0, 0.0, 0.1], 0.13, elev=elev, azim=azim)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_zticks([])
            bad = model.limit_violations(q, tol=1e-6)
            label = "mean" if s == 0 else f"PMD {i + 1} {'+' if s > 0 else '-'}lambda"
            ax.set_title(label + (" (limits!)" if bad else ""), fontsize=8,
                         color="red" if bad else "black")
            if bad:
                notes.append(f"{label}: " + "; ".join(bad))
    fig.suptitle(title or f"{pmd_set.name}: palm frame; red arrow +x (palm normal), blue +z "
                 f"(fingers); thumb on +y (behind)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (k * 2.4 + 0.5)))
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return notes


def show_command(args) -> int:
    try:
        check_output_file(args.out, "--out")
        pmd_set = pmdmod.load_pmd(args.pmd)
        system = None
        if args.robot:
            from hand_arm_planning.robot.scene import Scene
            from hand_arm_planning.robot.system import load_system

            system = load_system(robot=args.robot, scene=Scene(name="empty"))
        notes = render_pmd(pmd_set, args.out, system)
    except (ValueError, OSError) as exc:
        return _error(exc)
    print(f"{pmd_set.name}: {pmd_set.k} PMDs, lambdas {np.round(pmd_set.lambdas, 4).tolist()}")
    if pmd_set.explained_variance_ratio is not None:
        print(pmd_set.variance_table())
    for n in notes:
        print(f"note: outside the joint limits at {n}")
    print(f"wrote {args.out}")
    return 0


def _robot_arguments(parser, what, required=False):
    parser.add_argument("--robot", required=required, help=f"the robot: a robot file (.yaml, docs/robots.md: its "
                        f"hand joints) or a bare URDF (.urdf: the joints below --palm-link); {what}")
    parser.add_argument("--palm-link", default=None,
                        help="with a URDF: the hand's palm link, its actuated, non-mimic joints below it are "
                             f"the hand joints (default {DEFAULT_PALM_LINK}); a robot file names its own")


def _palm_name(args) -> str:
    """The palm link the command used (for its messages and the file's header)."""
    if args.palm_link:
        return args.palm_link
    if Path(args.robot).suffix.lower() in (".yaml", ".yml"):
        from hand_arm_planning.robot.robot_file import load_robot_file

        return load_robot_file(args.robot, missing_ok=("pmd_file", "allowed_pairs")).palm_link
    return DEFAULT_PALM_LINK


def add_pmd_commands(subparsers):
    p = subparsers.add_parser("pmd", help="principal motion directions of the hand",
                              description="Fit principal motion directions (PMDs) from glove "
                                          "recordings or from hand postures, make a default set "
                                          "from the joint limits, or draw a PMD set.")
    sub = p.add_subparsers(dest="pmd_command", metavar="{fit,default,show}")
    sub.required = True

    f = sub.add_parser("fit", help="fit PMDs from a glove CSV or a hand postures CSV", description=(
        "Fit PMDs (PCA) and the sampling box, print the variance table and write a pmd-v1 YAML. "
        "The postures come one of two ways: glove joint angles (DATA, CSV plain or .gz) mapped "
        "to the hand's joints by --mapping; or postures in the hand's own joints (--postures, "
        "a CSV whose header names every hand joint, radians) for the hand of --robot, checked "
        "against its joint limits."))
    f.add_argument("data", nargs="?", help="glove CSV with a header row of column names (with --mapping)")
    f.add_argument("--mapping", help="glove mapping YAML (glove-mapping-v1), with DATA")
    _robot_arguments(f, "its hand's joints and limits, with --postures")
    f.add_argument("--postures", help="hand postures CSV: a header row of the hand's joint names "
                                      "(any order, no other columns), one posture per row in radians")
    g = f.add_mutually_exclusive_group()
    g.add_argument("--k", type=int, help="number of PMDs to keep")
    g.add_argument("--variance", type=float,
                   help="keep the fewest PMDs reaching this variance fraction (default 0.95)")
    f.add_argument("--box-fraction", type=float, default=0.95,
                   help="fraction of the samples the sampling box must hold (default 0.95)")
    f.add_argument("--nan", choices=("drop", "refuse"), default="drop",
                   help="glove rows with missing/NaN values: drop them (counted) or refuse the file "
                        "(a postures CSV always refuses them)")
    f.add_argument("--name", help="name of the PMD set (default: from --out)")
    f.add_argument("--out", required=True, help="output PMD YAML")
    f.set_defaults(func=fit_command)

    d = sub.add_parser("default", help="a default PMD set from the joint limits", description=(
        "Without posture data: one PMD per finger of the hand of --robot (the joints below each "
        "joint on the palm link), from its joints' lower limits (open) to their upper limits "
        "(closed), the mean at the middle of the ranges and the box covering the ranges exactly. "
        "No synergy between fingers; abduction and roll joints sweep with flexion."))
    _robot_arguments(d, "its hand's joints and limits", required=True)
    d.add_argument("--name", help="name of the PMD set (default: from --out)")
    d.add_argument("--out", required=True, help="output PMD YAML")
    d.set_defaults(func=default_command)

    s = sub.add_parser("show", help="draw a PMD set", description=(
        "Draw the hand (palm frame) at the mean and at -lambda_i / +lambda_i along each PMD, "
        "as a PNG grid of small 3-D renders."))
    s.add_argument("pmd", help="PMD YAML (pmd-v1)")
    s.add_argument("--out", required=True, help="output PNG")
    s.add_argument("--robot", help="the hand's robot file (default: the installed config/robots/tx90_sah.yaml)")
    s.set_defaults(func=show_command)
    return p


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="hand-arm-plan")
    sub = parser.add_subparsers(dest="command", required=True)
    add_pmd_commands(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
