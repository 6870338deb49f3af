#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Write urdf/iiwa14_sah.urdf: a KUKA LBR iiwa 14 R820 carrying the SAH hand of tools/generate_urdf.py.

As for the TX90, the URDF is generated so that every number in it can be traced to one line
below: the arm's dimensions and axis data (KUKA's specification, quoted with each table) and
the collision primitives (sized here, with the reasoning stated). The hand is the TX90 model's
(`generate_urdf.sah_xml`), mounted on the flange frame `iiwa_link_ee` with the identity, as on
the TX90's link_6: the palm frame is the flange frame. Run it after changing a number;
`test/test_iiwa_model.py` checks that the committed URDF matches this script.

Conventions of the generated model:
- at q = 0 the arm stands straight up along the base's z axis and every link frame is parallel
  to the base frame; link i's frame sits on joint i (iiwa_link_0, the base, at the mounting face);
- joint axes in those frames: A1 z, A2 y, A3 z, A4 -y, A5 z, A6 y, A7 z (A2 and A6 tilt the arm
  towards +x for positive angles, A4 towards -x), which are the axes the common ROS descriptions
  of the iiwa 14 (iiwa_stack's iiwa14.xacro) have at q = 0;
- collision and visual geometry are the same primitives (cylinders, spheres): only the URDF
  specification's shapes, so that urdfdom (robot_state_publisher, RViz) and yourdfpy (the
  browser viewer) read the file; neither takes the `<capsule>` extension.

Usage: python tools/generate_iiwa_urdf.py [OUT]   (default: urdf/iiwa14_sah.urdf)
"""
import sys

import generate_urdf as sah  # the SAH hand and the XML helpers (this script's folder is on sys.path)

DEG = sah.DEG

# --- Dimensions [m]: KUKA Roboter GmbH, "LBR iiwa 7 R800, LBR iiwa 14 R820 Specifications",
# dimension drawing of the LBR iiwa 14 R820: mounting face to A2 360 mm, A2 to A4 420 mm,
# A4 to A6 400 mm, A6 to the flange face 126 mm (reach 820 mm = 420 + 400).
BASE_TO_A2, A2_TO_A4, A4_TO_A6, A6_TO_FLANGE = 0.360, 0.420, 0.400, 0.126
# Where the roll joints' frames (A1, A3, A5, A7) sit, as a height above the pitch axis below
# them (above the mounting face for A1). Not on the spec sheet: the placement of the common
# ROS descriptions of the iiwa 14 (iiwa_stack's iiwa14.xacro: 0.1575 | 0.2025, 0.2045 | 0.2155,
# 0.1845 | 0.2155, 0.081 | 0.045), where the links' housings meet. A roll joint's frame can
# slide along its own axis without changing any motion, so these place the link frames (and the
# collision shapes' ends) only; the flange's kinematics are the four distances above.
A1_HEIGHT, A3_HEIGHT, A5_HEIGHT, A7_HEIGHT = 0.1575, 0.2045, 0.1845, 0.081

# --- Axis data: the same specification, table "Axis data" for the LBR iiwa 14 R820:
# range of motion +-[deg], speed with rated payload [deg/s], maximum torque [N m].
# name, parent, child, height above the parent's frame [m], axis, range, speed, torque
ARM_JOINTS = [
    ("iiwa_joint_1", "iiwa_link_0", "iiwa_link_1", A1_HEIGHT, (0, 0, 1), 170, 85, 320),
    ("iiwa_joint_2", "iiwa_link_1", "iiwa_link_2", BASE_TO_A2 - A1_HEIGHT, (0, 1, 0), 120, 85, 320),
    ("iiwa_joint_3", "iiwa_link_2", "iiwa_link_3", A3_HEIGHT, (0, 0, 1), 170, 100, 176),
    ("iiwa_joint_4", "iiwa_link_3", "iiwa_link_4", A2_TO_A4 - A3_HEIGHT, (0, -1, 0), 120, 75, 176),
    ("iiwa_joint_5", "iiwa_link_4", "iiwa_link_5", A5_HEIGHT, (0, 0, 1), 170, 130, 110),
    ("iiwa_joint_6", "iiwa_link_5", "iiwa_link_6", A4_TO_A6 - A5_HEIGHT, (0, 1, 0), 120, 135, 40),
    ("iiwa_joint_7", "iiwa_link_6", "iiwa_link_7", A7_HEIGHT, (0, 0, 1), 175, 135, 40),
]
FLANGE_HEIGHT = A6_TO_FLANGE - A7_HEIGHT  # the flange face above A7's frame (fixed joint to iiwa_link_ee)

# --- Collision primitives [m]. Estimates, not published figures: the spec sheet gives no link
# diameters. The LBR's links are round housings of radius about 0.065-0.075 m, the larger
# along the upper arm, rounded around the pitch axes A2, A4, A6; the base a round foot of
# radius about 0.12 m. Each radius below is the upper end of that range for its part. A link from a roll
# interface (flat, where it meets the link below) up to a pitch axis is a cylinder over that
# span and a sphere on the pitch axis; a link from a pitch axis up to a roll interface is a
# sphere there and a cylinder up to the interface. The flat ends at the roll interfaces keep
# links two joints apart separate at q = 0 (the gap is smallest between link 5's A6 sphere and
# link 7: A7_HEIGHT - R_FORE = 11 mm). The price of shapes this full: link 7 meets link 5's
# cylinder where |A6| > 99.5 deg (the range is 120 deg), whatever the other joints.
R_BASE = 0.12  # iiwa_link_0, mounting face up to A1
R_UPPER = 0.075  # iiwa_link_1 .. iiwa_link_3 and the A2, A4 housings
R_FORE = 0.07  # iiwa_link_4, iiwa_link_5 and the A6 housing
R_WRIST = 0.065  # iiwa_link_6 above A6
R_FLANGE = 0.06  # iiwa_link_7: the A7 drive and the flange
# link: (cylinder radius, from z, to z) and (sphere radius, at z), in the link's frame
ARM_SHAPES = {
    "iiwa_link_0": [("cylinder", R_BASE, 0.0, A1_HEIGHT)],
    "iiwa_link_1": [("cylinder", R_UPPER, 0.0, BASE_TO_A2 - A1_HEIGHT), ("sphere", R_UPPER, BASE_TO_A2 - A1_HEIGHT)],
    "iiwa_link_2": [("sphere", R_UPPER, 0.0), ("cylinder", R_UPPER, 0.0, A3_HEIGHT)],
    "iiwa_link_3": [("cylinder", R_UPPER, 0.0, A2_TO_A4 - A3_HEIGHT), ("sphere", R_UPPER, A2_TO_A4 - A3_HEIGHT)],
    "iiwa_link_4": [("sphere", R_UPPER, 0.0), ("cylinder", R_FORE, 0.0, A5_HEIGHT)],
    "iiwa_link_5": [("cylinder", R_FORE, 0.0, A4_TO_A6 - A5_HEIGHT), ("sphere", R_FORE, A4_TO_A6 - A5_HEIGHT)],
    "iiwa_link_6": [("sphere", R_FORE, 0.0), ("cylinder", R_WRIST, 0.0, A7_HEIGHT)],
    "iiwa_link_7": [("cylinder", R_FLANGE, 0.0, FLANGE_HEIGHT)],
}
IIWA_MATERIAL = '  <material name="iiwa_white"><color rgba="0.9 0.9 0.88 1"/></material>\n'


def shapes(link):
    """The link_xml shapes of `link` from ARM_SHAPES (cylinders along the link's z)."""
    out = []
    for shape in ARM_SHAPES[link]:
        if shape[0] == "cylinder":
            _, radius, z0, z1 = shape
            out.append(("cylinder", radius, z1 - z0, (0.0, 0.0, (z0 + z1) / 2.0), (0.0, 0.0, 0.0)))
        else:
            _, radius, z = shape
            out.append(("sphere", radius, (0.0, 0.0, z)))
    return out


def build():
    s = ['<?xml version="1.0"?>\n',
         "<!-- KUKA LBR iiwa 14 R820 with a Schunk SAH hand. GENERATED by tools/generate_iiwa_urdf.py\n"
         "     from KUKA's published figures and the hand of tools/generate_urdf.py; edit the scripts,\n"
         "     not this file. -->\n",
         '<robot name="iiwa14_sah">\n',
         IIWA_MATERIAL,
         sah.SAH_MATERIAL]
    s.append(sah.link_xml("iiwa_link_0", shapes("iiwa_link_0"), "iiwa_white"))
    for name, parent, child, height, axis, limit, speed, torque in ARM_JOINTS:
        s.append(sah.joint_xml(name, "revolute", parent, child, xyz=(0, 0, height), axis=axis,
                               limits=(-limit, limit), velocity=speed * DEG, effort=torque))
        s.append(sah.link_xml(child, shapes(child), "iiwa_white"))
    s.append(sah.joint_xml("iiwa_joint_ee", "fixed", "iiwa_link_7", "iiwa_link_ee", xyz=(0, 0, FLANGE_HEIGHT)))
    s.append(sah.link_xml("iiwa_link_ee"))
    s.append(sah.sah_xml("iiwa_link_ee"))
    s.append("</robot>\n")
    return "".join(s)


def main(argv):
    sah.write(argv, build, "iiwa14_sah.urdf")


if __name__ == "__main__":
    main(sys.argv)
