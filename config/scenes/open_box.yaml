# An open box (made by tools/make_scenes.py): a can lying in an open box on the table (inner
# 0.30 m x 0.30 m, walls 0.20 m high, 1.5 cm thick), grasped from above. The goal is the
# two-can goal's hand and can rotated rigidly together about the can's centre (line of sight
# tilted down by 60 deg, turned 15 deg about the vertical, the most clearance among tilts
# 60-80 deg and yaws -90..90 deg) and moved (horizontally by [0, 0, 0] m) so the can rests on the
# box floor; the arm joints from the closed-form IK (the solution nearest the two-can
# goal's arm), the fingers are the two-can goal's preshape unchanged. The hand reaches below
# the box's rim. Start: the two-can scene's. Both checked: valid, >= 12 mm from every
# obstacle but the goal can.
name: open_box
robot_base: {xyz: [-0.2005, 0.2301, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.1, 0.5796], rpy: [-0.909726, -0.619132, 0.57214]}
  - {name: box_floor, type: box, size: [0.33, 0.33, 0.02], xyz: [-0.47, 1.1, 0.51], rpy: [0, 0, 0]}
  - {name: box_wall_near, type: box, size: [0.33, 0.015, 0.2], xyz: [-0.47, 0.9425, 0.6], rpy: [0, 0, 0]}
  - {name: box_wall_far, type: box, size: [0.33, 0.015, 0.2], xyz: [-0.47, 1.2575, 0.6], rpy: [0, 0, 0]}
  - {name: box_wall_left, type: box, size: [0.015, 0.3, 0.2], xyz: [-0.6275, 1.1, 0.6], rpy: [0, 0, 0]}
  - {name: box_wall_right, type: box, size: [0.015, 0.3, 0.2], xyz: [-0.3125, 1.1, 0.6], rpy: [0, 0, 0]}
configurations:
  start:
    joint_1: -1.532399083
    joint_2: -0.656243799
    joint_3: 2.373647783
    joint_4: -0.357792497
    joint_5: 0.071558499
    joint_6: 1.912880860
    sah_thumb_roll: 1.570796327
    sah_thumb_base: -0.261799388
    sah_thumb_proximal: 0.187421328
    sah_thumb_medium: 0.125674157
    sah_index_base: 0.068729922
    sah_index_proximal: 0.874891646
    sah_index_medium: 0.499909798
    sah_middle_base: 0.000000000
    sah_middle_proximal: 0.784692870
    sah_middle_medium: 0.670590495
    sah_ring_base: -0.061124436
    sah_ring_proximal: 0.692300290
    sah_ring_medium: 0.634168837
  goal:
    joint_1: -1.334899859
    joint_2: 0.878802227
    joint_3: 0.484508114
    joint_4: -0.098399541
    joint_5: 1.092224016
    joint_6: 0.886475765
    sah_thumb_roll: 1.334159058
    sah_thumb_base: -0.182920298
    sah_thumb_proximal: 0.740573718
    sah_thumb_medium: 0.742645945
    sah_index_base: -0.141145616
    sah_index_proximal: 0.142045820
    sah_index_medium: 0.816062549
    sah_middle_base: 0.000000000
    sah_middle_proximal: 0.007603610
    sah_middle_medium: 1.117733641
    sah_ring_base: 0.120427123
    sah_ring_proximal: 0.135893763
    sah_ring_medium: 0.984077451
