# Clutter (made by tools/make_scenes.py, seed 7): the two-can table with 22 more objects (cans,
# boxes, balls of 1.5-3 cm radius) dropped at random on the table around the goal can,
# rejected where they overlap or come closer than 17 mm to the start or goal configuration.
# Start and goal: the two-can scene's (checked: valid, >= 12 mm from every obstacle but the
# goal can).
name: clutter
robot_base: {xyz: [-0.2005, 0.2301, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.1, 0.56], rpy: [0, 0, 0]}
  - {name: can_low, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.56], rpy: [0, 0, 0]}
  - {name: can_high, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.68], rpy: [0, 0, 0]}
  - {name: clutter_00, type: cylinder, radius: 0.0195, length: 0.0845, xyz: [-0.5977, 1.0419, 0.5423], rpy: [0, 0, 0]}
  - {name: clutter_01, type: box, size: [0.0316, 0.0316, 0.0855], xyz: [-0.4767, 1.3655, 0.5427], rpy: [0, 0, 1.9546]}
  - {name: clutter_02, type: box, size: [0.0255, 0.0255, 0.0331], xyz: [-0.6507, 1.1999, 0.5165], rpy: [0, 0, 0.1121]}
  - {name: clutter_03, type: sphere, radius: 0.0227, xyz: [-0.5014, 1.0403, 0.5227], rpy: [0, 0, 0]}
  - {name: clutter_04, type: sphere, radius: 0.0205, xyz: [-0.7178, 1.2949, 0.5205], rpy: [0, 0, 0]}
  - {name: clutter_05, type: cylinder, radius: 0.0173, length: 0.091, xyz: [-0.6035, 1.3194, 0.5455], rpy: [0, 0, 0]}
  - {name: clutter_06, type: sphere, radius: 0.0231, xyz: [-0.4966, 1.3111, 0.5231], rpy: [0, 0, 0]}
  - {name: clutter_07, type: sphere, radius: 0.024, xyz: [-0.6904, 1.1015, 0.524], rpy: [0, 0, 0]}
  - {name: clutter_08, type: box, size: [0.0278, 0.0278, 0.0566], xyz: [-0.654, 1.2893, 0.5283], rpy: [0, 0, 3.0748]}
  - {name: clutter_09, type: box, size: [0.0337, 0.0337, 0.0406], xyz: [-0.4404, 1.2262, 0.5203], rpy: [0, 0, 1.3833]}
  - {name: clutter_10, type: box, size: [0.026, 0.026, 0.0977], xyz: [-0.5432, 0.9714, 0.5488], rpy: [0, 0, 0.6755]}
  - {name: clutter_11, type: sphere, radius: 0.017, xyz: [-0.3461, 1.3485, 0.517], rpy: [0, 0, 0]}
  - {name: clutter_12, type: box, size: [0.033, 0.033, 0.095], xyz: [-0.6535, 1.0169, 0.5475], rpy: [0, 0, 1.7352]}
  - {name: clutter_13, type: box, size: [0.0288, 0.0288, 0.0977], xyz: [-0.7061, 0.9845, 0.5488], rpy: [0, 0, 2.0664]}
  - {name: clutter_14, type: sphere, radius: 0.0152, xyz: [-0.4422, 1.2817, 0.5152], rpy: [0, 0, 0]}
  - {name: clutter_15, type: cylinder, radius: 0.0228, length: 0.0981, xyz: [-0.3278, 1.2554, 0.549], rpy: [0, 0, 0]}
  - {name: clutter_16, type: box, size: [0.03, 0.03, 0.0946], xyz: [-0.3347, 1.1114, 0.5473], rpy: [0, 0, 0.2159]}
  - {name: clutter_17, type: cylinder, radius: 0.0228, length: 0.1206, xyz: [-0.3041, 1.0418, 0.5603], rpy: [0, 0, 0]}
  - {name: clutter_18, type: sphere, radius: 0.0157, xyz: [-0.7107, 0.9348, 0.5157], rpy: [0, 0, 0]}
  - {name: clutter_19, type: sphere, radius: 0.0156, xyz: [-0.4594, 1.0001, 0.5156], rpy: [0, 0, 0]}
  - {name: clutter_20, type: sphere, radius: 0.0207, xyz: [-0.5563, 1.1673, 0.5207], rpy: [0, 0, 0]}
  - {name: clutter_21, type: sphere, radius: 0.0243, xyz: [-0.635, 1.1219, 0.5243], rpy: [0, 0, 0]}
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
    joint_1: -1.420698011
    joint_2: 0.563741348
    joint_3: 1.569050998
    joint_4: -0.122173048
    joint_5: -0.525344105
    joint_6: 1.583013632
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
