#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Write urdf/tx90_sah.urdf from the published figures (shared docs/figures.md).

The URDF is generated rather than typed so that every number in it can be traced to
one line below: the TX90 joint table (Sec. 1), the SAH finger-base pre-transforms and
phalanx lengths (Sec. 2) and the palm line-of-sight frame (Sec. 3). Run it after changing
a number; `test/test_model.py` checks that the committed URDF matches this script.

Conventions of the generated model (the Kautham model stores flexion negative):
- every flexion joint (proximal, medium, distal, and the thumb roll) rotates about -z of
  its Kautham frame, so positive angles flex; angle = -angle_Kautham;
- base (abduction) joints keep Kautham's axis and sign;
- the distal joint is a <mimic> of the medium joint (multiplier 1).

The hand (`sah_xml`: everything from the `sah_mount` joint down, and its material
`SAH_MATERIAL`) can be put under any parent link; tools/generate_iiwa_urdf.py mounts it on
another arm.

Usage: python tools/generate_urdf.py [OUT]   (default: urdf/tx90_sah.urdf)
"""
import math
import sys
from pathlib import Path

import numpy as np

DEG = math.pi / 180.0
MM = 1e-3

# --- TX90 (figures.md Sec. 1): name, parent, child, xyz, axis, lower, upper [deg], vel [deg/s], effort
ARM_JOINTS = [
    ("joint_1", "base_link", "link_1", (0, 0, 0.478), (0, 0, 1), -180, 180, 400, 318),
    ("joint_2", "link_1", "link_2", (0.050, 0, 0), (0, 1, 0), -130, 147.5, 400, 166),
    ("joint_3", "link_2", "link_3", (0, 0.050, 0.425), (0, 1, 0), -145, 145, 430, 76),
    ("joint_4", "link_3", "link_4", (0, 0, 0), (0, 0, 1), -270, 270, 540, 34),
    ("joint_5", "link_4", "link_5", (0, 0, 0.425), (0, 1, 0), -115, 140, 475, 29),
    ("joint_6", "link_5", "link_6", (0, 0, 0.100), (0, 0, 1), -270, 270, 760, 11),
]
# Bounding boxes of the ROS-Industrial collision meshes (min, max) in each link frame [m]:
# boxes of exactly these extents are never smaller than the real part.
ARM_BOXES = {
    "base_link": ((-0.118, -0.13, 0.0), (0.162, 0.13, 0.245)),
    "link_1": ((-0.125, -0.125, -0.23), (0.172, 0.16, 0.12)),
    "link_2": ((-0.121, 0.161, -0.121), (0.121, 0.293, 0.518)),
    "link_3": ((-0.1, -0.099, -0.15), (0.1, 0.11, 0.156)),
    "link_4": ((-0.091, -0.082, 0.157), (0.071, 0.082, 0.484)),
    "link_5": ((-0.039, -0.039, -0.06), (0.039, 0.039, 0.089)),
    "link_6": ((-0.039, -0.039, -0.011), (0.039, 0.039, 0.0)),
}

# --- SAH (figures.md Sec. 2). Finger-base pre-transforms: position [mm], axis, angle [deg]
FINGER_BASES = {
    "index": ((-4.3, 40.165, 145.43), (0.707, 0.0125, 0.707), 178.56),
    "middle": ((-4.3, 0.0, 150.143), (0.707, 0.0, 0.707), 180.0),
    "ring": ((-4.3, -40.165, 145.43), (0.707, -0.0121, 0.707), 181.39),
}
THUMB_ROLL_XYZ = (-3.0, 27.1, 0.0)  # parent: palm, rotation about z by 0 deg
THUMB_BASE = ((-6.0, 86.9, 97.0), (0.419, -0.419, 0.805), 102.31)  # parent: thumb roll frame
PROXIMAL_LEN, MEDIUM_LEN, DISTAL_LEN = 67.8 * MM, 30.0 * MM, 29.5 * MM
ABDUCTION_LIMITS = (-15.0, 15.0)
PROXIMAL_LIMITS = (-4.0, 75.0)
MEDIUM_LIMITS = (4.0, 75.0)
THUMB_ROLL_LIMITS = (0.0, 90.0)
# Not in the figures: the SAH manual gives no per-joint speed here; 2 rad/s (115 deg/s) is a
# conservative figure for its finger drives. Used only for trajectory timing.
HAND_VELOCITY = 2.0
HAND_EFFORT = 2.0

# Collision primitives of the hand, sized from the figures and rounded up (never smaller).
PHALANX_WIDTH = 0.020  # "phalanges about 20 mm wide" (figures.md Sec. 2)
PALM_BOX = ((-0.0243, -0.055, 0.0), (0.0157, 0.055, 0.145))  # 40 mm thick, around x = -4.3 mm
# The thumb's rotating base module between the roll axis and the thumb base (roll frame).
THUMB_MODULE_BOX = ((-0.022, 0.02, 0.07), (0.012, 0.095, 0.112))

# Palm line-of-sight frame (Sec. 3): x_p = (0.5, 0, 0.866), i.e. the palm x axis turned by
# -60 deg about y.
SIGHT_RPY = (0.0, -60.0 * DEG, 0.0)


def axis_angle_matrix(axis, angle_deg):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    t = angle_deg * DEG
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * (k @ k)


def matrix_to_rpy(r):
    """URDF rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if abs(math.cos(pitch)) < 1e-12:
        return (math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0)
    return (math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0]))


def fmt(values):
    return " ".join(f"{v:.10g}" if abs(v) > 1e-15 else "0" for v in values)


def box_from_extents(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return (hi - lo), (hi + lo) / 2.0


def link_xml(name, boxes=(), colour=None):
    """A link whose geometry is a list of (size, centre) boxes, ('cylinder', r, l, centre, rpy)
    or ('sphere', r, centre)."""
    if not boxes:
        return f'  <link name="{name}"/>\n'
    parts = [f'  <link name="{name}">\n']
    for shape in boxes:
        if isinstance(shape[0], str) and shape[0] == "cylinder":
            _, radius, length, centre, rpy = shape
            geom = f'<geometry><cylinder radius="{radius:.10g}" length="{length:.10g}"/></geometry>'
            origin = f'<origin xyz="{fmt(centre)}" rpy="{fmt(rpy)}"/>'
        elif isinstance(shape[0], str) and shape[0] == "sphere":
            _, radius, centre = shape
            geom = f'<geometry><sphere radius="{radius:.10g}"/></geometry>'
            origin = f'<origin xyz="{fmt(centre)}" rpy="0 0 0"/>'
        else:
            size, centre = shape
            geom = f'<geometry><box size="{fmt(size)}"/></geometry>'
            origin = f'<origin xyz="{fmt(centre)}" rpy="0 0 0"/>'
        material = f'<material name="{colour}"/>' if colour else ""
        parts.append(f"    <visual>{origin}{geom}{material}</visual>\n")
        parts.append(f"    <collision>{origin}{geom}</collision>\n")
    parts.append("  </link>\n")
    return "".join(parts)


def joint_xml(name, jtype, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=None,
              limits=None, velocity=None, effort=None, mimic=None):
    s = f'  <joint name="{name}" type="{jtype}">\n'
    s += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    s += f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>\n'
    if axis is not None:
        s += f'    <axis xyz="{fmt(axis)}"/>\n'
    if limits is not None:
        s += (f'    <limit lower="{limits[0] * DEG:.10g}" upper="{limits[1] * DEG:.10g}" '
              f'velocity="{velocity:.10g}" effort="{effort:.10g}"/>\n')
    if mimic is not None:
        s += f'    <mimic joint="{mimic}" multiplier="1" offset="0"/>\n'
    return s + "  </joint>\n"


def phalanx_box(length):
    """A cylinder along the phalanx (x), 5 mm past each joint to cover the rounded joint.

    Cylinders rather than boxes: the phalanges are rounded, and box corners would report
    contacts between neighbouring fingers that the real hand does not have."""
    return ("cylinder", PHALANX_WIDTH / 2, length + 0.010, (length / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0))


def finger_xml(finger, parent, base_xyz_mm, base_axis, base_angle):
    """Base (abduction, about +z of the Kautham frame), proximal, medium, distal."""
    pre = f"sah_{finger}"
    rpy = matrix_to_rpy(axis_angle_matrix(base_axis, base_angle))
    flex = (0, 0, -1)  # flexion positive (Kautham stores it negative about +z)
    s = joint_xml(f"{pre}_base", "revolute", parent, f"{pre}_knuckle_link",
                  xyz=np.asarray(base_xyz_mm) * MM, rpy=rpy, axis=(0, 0, 1),
                  limits=ABDUCTION_LIMITS, velocity=HAND_VELOCITY, effort=HAND_EFFORT)
    s += link_xml(f"{pre}_knuckle_link")
    # Modified DH alpha = -90 deg between the base and the proximal joint.
    s += joint_xml(f"{pre}_proximal", "revolute", f"{pre}_knuckle_link", f"{pre}_proximal_link",
                   rpy=(-math.pi / 2, 0, 0), axis=flex, limits=PROXIMAL_LIMITS,
                   velocity=HAND_VELOCITY, effort=HAND_EFFORT)
    s += link_xml(f"{pre}_proximal_link", [phalanx_box(PROXIMAL_LEN)], "sah_grey")
    s += joint_xml(f"{pre}_medium", "revolute", f"{pre}_proximal_link", f"{pre}_medium_link",
                   xyz=(PROXIMAL_LEN, 0, 0), axis=flex, limits=MEDIUM_LIMITS,
                   velocity=HAND_VELOCITY, effort=HAND_EFFORT)
    s += link_xml(f"{pre}_medium_link", [phalanx_box(MEDIUM_LEN)], "sah_grey")
    s += joint_xml(f"{pre}_distal", "revolute", f"{pre}_medium_link", f"{pre}_distal_link",
                   xyz=(MEDIUM_LEN, 0, 0), axis=flex, limits=MEDIUM_LIMITS,
                   velocity=HAND_VELOCITY, effort=HAND_EFFORT, mimic=f"{pre}_medium")
    s += link_xml(f"{pre}_distal_link", [phalanx_box(DISTAL_LEN)], "sah_grey")
    return s


SAH_MATERIAL = '  <material name="sah_grey"><color rgba="0.6 0.6 0.65 1"/></material>\n'


def sah_xml(parent):
    """The SAH hand on link `parent`: the fixed `sah_mount` joint (identity: the palm frame is
    the flange frame, figures.md Sec. 1-2), the palm, its sight frame, thumb and fingers. Its
    links use the material SAH_MATERIAL, which the robot must define."""
    s = [joint_xml("sah_mount", "fixed", parent, "sah_palm")]
    s.append(link_xml("sah_palm", [box_from_extents(*PALM_BOX)], "sah_grey"))
    s.append(joint_xml("sah_sight_joint", "fixed", "sah_palm", "sah_sight", rpy=SIGHT_RPY))
    s.append(link_xml("sah_sight"))
    # Thumb: roll (opposition) about -z of the palm, then a finger like the others.
    s.append(joint_xml("sah_thumb_roll", "revolute", "sah_palm", "sah_thumb_module_link",
                       xyz=np.asarray(THUMB_ROLL_XYZ) * MM, axis=(0, 0, -1),
                       limits=THUMB_ROLL_LIMITS, velocity=HAND_VELOCITY, effort=HAND_EFFORT))
    s.append(link_xml("sah_thumb_module_link", [box_from_extents(*THUMB_MODULE_BOX)], "sah_grey"))
    s.append(finger_xml("thumb", "sah_thumb_module_link", *THUMB_BASE))
    for finger, (xyz, axis, angle) in FINGER_BASES.items():
        s.append(finger_xml(finger, "sah_palm", xyz, axis, angle))
    return "".join(s)


def build():
    s = ['<?xml version="1.0"?>\n',
         "<!-- Staubli TX90 with a Schunk SAH hand. GENERATED by tools/generate_urdf.py from\n"
         "     the figures in the project's docs; edit the script, not this file. -->\n",
         '<robot name="tx90_sah">\n',
         '  <material name="staubli_yellow"><color rgba="0.95 0.75 0.1 1"/></material>\n',
         SAH_MATERIAL]
    s.append(link_xml("base_link", [box_from_extents(*ARM_BOXES["base_link"])], "staubli_yellow"))
    for name, parent, child, xyz, axis, lo, hi, vel, eff in ARM_JOINTS:
        s.append(joint_xml(name, "revolute", parent, child, xyz=xyz, axis=axis, limits=(lo, hi),
                           velocity=vel * DEG, effort=eff))
        s.append(link_xml(child, [box_from_extents(*ARM_BOXES[child])], "staubli_yellow"))
    s.append(sah_xml("link_6"))
    s.append("</robot>\n")
    return "".join(s)


def write(argv, build, default_name: str) -> None:
    """Write build()'s URDF to argv[1], or urdf/<default_name> of the checkout."""
    out = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "urdf" / default_name
    out.write_text(build())
    print(f"wrote {out}")


def main(argv):
    write(argv, build, "tx90_sah.urdf")


if __name__ == "__main__":
    main(sys.argv)
