#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Convert the paper authors' 5 PMDs of the SAH (Kautham TX90_RHand_5PMD) to this project.

Source: figures.md Sec. 5. Kautham normalises every hand joint to [0, 1] over its own
limits (flexion negative) and maps PMD coordinates c_j in [0, 1] by
    p_i = offset_i + sum_j eig_j v_ij (c_j - 0.5),   q_i = low_i + p_i (high_i - low_i).
This project uses radians with flexion positive (tools/generate_urdf.py): the thumb roll,
proximal and medium joints change sign, the base (abduction) joints keep theirs. So
    theta = b + sum_j d_j (c_j - 0.5),  b_i = s_i (low_i + offset_i w_i),  d_ij = s_i eig_j v_ij w_i
with w_i = high_i - low_i. We store unit directions u_j = d_j / |d_j| with coordinates
e_j = |d_j| (c_j - 0.5), so the box half-width is lambda_j = |d_j| / 2 (radians).

Usage: python tools/convert_paper_pmds.py [OUT]   (default config/pmd_sah_paper.yaml);
also prints the two-can query's hand postures (figures.md Sec. 4).
"""
import sys
from pathlib import Path

import numpy as np

JOINTS = ["sah_thumb_roll", "sah_thumb_base", "sah_thumb_proximal", "sah_thumb_medium",
          "sah_index_base", "sah_index_proximal", "sah_index_medium",
          "sah_middle_base", "sah_middle_proximal", "sah_middle_medium",
          "sah_ring_base", "sah_ring_proximal", "sah_ring_medium"]
# Kautham limits [deg], sign to this project's convention, offset, C1, C2, C3, C4, C8
TABLE = [
    ((-90, 0), -1, 0.3055, (-0.0683, -0.0144, 0.6638, -0.2879, 0.1692)),
    ((-15, 15), 1, 0.3055, (-0.0683, -0.0144, 0.6638, -0.2879, 0.1692)),
    ((-75, 4), -1, 0.6308, (0.2222, -0.1323, 0.6816, 0.2207, 0.0844)),
    ((-75, -4), -1, 0.5143, (0.3194, -0.2335, -0.0597, 0.5468, -0.0681)),
    ((-15, 15), 1, 0.5544, (0.2409, 0.2090, 0.0137, -0.4425, -0.2715)),
    ((-75, 4), -1, 0.5400, (-0.4246, -0.2023, 0.1785, 0.0076, -0.7987)),
    ((-75, -4), -1, 0.5075, (0.2125, -0.5050, -0.1633, 0.0258, -0.1197)),
    ((-15, 15), 1, 0.5, (0, 0, 0, 0, 0)),
    ((-75, 4), -1, 0.5579, (-0.4884, -0.2759, 0.0215, 0.0387, 0.0321)),
    ((-75, -4), -1, 0.4118, (0.2399, -0.4695, -0.0470, -0.3149, -0.0169)),
    ((-15, 15), 1, 0.4909, (-0.1741, -0.1258, 0.1078, 0.4037, 0.1239)),
    ((-75, 4), -1, 0.5407, (-0.4451, -0.2616, -0.1351, -0.1768, 0.4609)),
    ((-75, -4), -1, 0.4806, (0.1897, -0.4554, 0.0030, -0.2791, 0.0669)),
]
EIGENVALUES = np.array([1.6550, 1.4355, 0.8851, 0.7174, 0.3032])
NAMES = ["C1", "C2", "C3", "C4", "C8"]


def converted():
    low = np.array([t[0][0] for t in TABLE], float)
    high = np.array([t[0][1] for t in TABLE], float)
    sign = np.array([t[1] for t in TABLE], float)
    offset = np.array([t[2] for t in TABLE])
    v = np.array([t[3] for t in TABLE])  # 13 x 5
    w = high - low
    mean = np.radians(sign * (low + offset * w))
    d = np.radians(sign[:, None] * v * EIGENVALUES[None, :] * w[:, None])  # per unit (c - 0.5)
    norms = np.linalg.norm(d, axis=0)
    return mean, d / norms, norms


def posture_from_controls(c):
    """Hand posture [rad] for Kautham PMD controls c in [0, 1]^5."""
    mean, u, norms = converted()
    return mean + u @ (norms * (np.asarray(c, float) - 0.5))


def main(argv):
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "config" / "pmd_sah_paper.yaml"
    mean, u, norms = converted()
    lines = [
        "# The paper authors' 5 principal motion directions of the SAH hand (Kautham",
        "# TX90_RHand_5PMD, vectors C1 C2 C3 C4 C8), converted to this project's conventions",
        "# (radians, flexion positive) by tools/convert_paper_pmds.py. Directions are unit",
        "# vectors; coordinates e_j = |d_j| (c_j - 0.5) for Kautham's controls c_j in [0, 1], so",
        "# lambda_j = |d_j| / 2 spans Kautham's full control range. The directions are not",
        "# orthogonal (the thumb roll row repeats the thumb base row): projection uses least squares.",
        "format: hand_arm_planning/pmd-v1",
        "name: sah_paper",
        "source: Rosell et al., Kautham model TX90_RHand_5PMD (figures.md Sec. 5)",
        "joint_names: [" + ", ".join(JOINTS) + "]",
        "mean: [" + ", ".join(f"{x:.9f}" for x in mean) + "]",
        "directions:",
    ]
    for j in range(u.shape[1]):
        lines.append("  - [" + ", ".join(f"{x:.9f}" for x in u[:, j]) + f"]  # {NAMES[j]}")
    lines.append("lambdas: [" + ", ".join(f"{x:.9f}" for x in norms / 2) + "]")
    lines.append("kautham_eigenvalues: [" + ", ".join(f"{x:.4f}" for x in EIGENVALUES) + "]")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")
    for label, c in (("init", (0.708, 0.5, 0, 0.5, 0.5)), ("goal", (0.097, 0.5, 0.24, 1, 0.5))):
        q = posture_from_controls(c)
        print(label, "deg:", " ".join(f"{x:.3f}" for x in np.degrees(q)))
        print(label, "rad:", " ".join(f"{x:.9f}" for x in q))
    print("mean deg:", " ".join(f"{x:.1f}" for x in np.degrees(mean)))


if __name__ == "__main__":
    main(sys.argv)
