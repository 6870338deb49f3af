# SPDX-License-Identifier: BSD-3-Clause
"""`hand-arm-plan pmd fit|show`: fit PMDs from glove data, draw a PMD set.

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
from hand_arm_planning.robot.transforms import invert
from hand_arm_planning.yamlio import one_line


def _error(msg) -> int:
    print(f"error: {one_line(msg, 1000)}", file=sys.stderr)
    return 2


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fit_command(args) -> int:
    try:
        check_output_file(args.out, "--out")
        if args.k is not None and args.variance is not None:
            raise ValueError("give --k or --variance, not both")
        variance = args.variance if args.k is None and args.variance is not None else (
            0.95 if args.k is None else None)
        postures, stats = glove.load_glove_postures(args.data, args.mapping, joint_names=None,
                                                    nan_policy=args.nan)
        mapping = glove.load_mapping(args.mapping)
        name = args.name or Path(args.out).stem.removeprefix("pmd_")
        fitted = pmdmod.fit_pmds(postures, mapping.joint_names, k=args.k, variance=variance,
                                 box_fraction=args.box_fraction, name=name,
                                 source=f"{Path(args.data).name} (sha256 {_sha256(args.data)[:16]}) "
                                        f"mapped by {Path(args.mapping).name}")
    except (ValueError, OSError) as exc:
        return _error(exc)
    table = fitted.variance_table()
    print(stats.summary())
    print(table)
    cmd = "hand-arm-plan pmd fit " + " ".join(shlex.quote(a) for a in _fit_argv(args))
    header = "\n".join([
        f"PMDs fitted from glove recordings ({fitted.n_samples} postures), {fitted.k} kept.",
        f"command: {cmd}",
        f"data: {args.data} (sha256 {_sha256(args.data)})",
        f"mapping: {args.mapping}",
        stats.summary(),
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


def _fit_argv(args):
    out = [str(args.data), "--mapping", str(args.mapping)]
    if args.k is not None:
        out += ["--k", str(args.k)]
    else:
        out += ["--variance", f"{args.variance if args.variance is not None else 0.95:g}"]
    if args.box_fraction != 0.95:
        out += ["--box-fraction", f"{args.box_fraction:g}"]
    if args.nan != "drop":
        out += ["--nan", args.nan]
    out += ["--out", str(args.out)]
    return out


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
        notes = render_pmd(pmd_set, args.out)
    except (ValueError, OSError) as exc:
        return _error(exc)
    print(f"{pmd_set.name}: {pmd_set.k} PMDs, lambdas {np.round(pmd_set.lambdas, 4).tolist()}")
    if pmd_set.explained_variance_ratio is not None:
        print(pmd_set.variance_table())
    for n in notes:
        print(f"note: outside the joint limits at {n}")
    print(f"wrote {args.out}")
    return 0


def add_pmd_commands(subparsers):
    p = subparsers.add_parser("pmd", help="principal motion directions of the hand",
                              description="Fit principal motion directions (PMDs) from glove "
                                          "recordings, or draw a PMD set.")
    sub = p.add_subparsers(dest="pmd_command", metavar="{fit,show}")
    sub.required = True

    f = sub.add_parser("fit", help="fit PMDs from a glove CSV", description=(
        "Read glove joint angles (CSV, plain or .gz), map them to the hand's joints with a "
        "mapping YAML, fit PMDs (PCA) and the sampling box, print the variance table and "
        "write a pmd-v1 YAML."))
    f.add_argument("data", help="glove CSV with a header row of column names")
    f.add_argument("--mapping", required=True, help="glove mapping YAML (glove-mapping-v1)")
    g = f.add_mutually_exclusive_group()
    g.add_argument("--k", type=int, help="number of PMDs to keep")
    g.add_argument("--variance", type=float,
                   help="keep the fewest PMDs reaching this variance fraction (default 0.95)")
    f.add_argument("--box-fraction", type=float, default=0.95,
                   help="fraction of the samples the sampling box must hold (default 0.95)")
    f.add_argument("--nan", choices=("drop", "refuse"), default="drop",
                   help="rows with missing/NaN values: drop them (counted) or refuse the file")
    f.add_argument("--name", help="name of the PMD set (default: from --out)")
    f.add_argument("--out", required=True, help="output PMD YAML")
    f.set_defaults(func=fit_command)

    s = sub.add_parser("show", help="draw a PMD set", description=(
        "Draw the hand (palm frame) at the mean and at -lambda_i / +lambda_i along each PMD, "
        "as a PNG grid of small 3-D renders."))
    s.add_argument("pmd", help="PMD YAML (pmd-v1)")
    s.add_argument("--out", required=True, help="output PNG")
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
