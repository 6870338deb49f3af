# A can at the back of a low shelf (made by tools/make_scenes.py; issue 17): a shelf on the table
# around the goal can (1.5 cm boards), each part moved in mm by mm while the goal hand keeps
# 8 mm: the board over the can at z 0.675 (5 cm above the can), the back panel at
# y 1.263, the left panel at x -0.507, the right one at x -0.270 (where the arm
# comes in: it could not move in). Start and goal: the two-can scene's (the start >= 12 mm
# from everything, the goal >= 7 mm from every obstacle but the goal can).
name: low_shelf
robot_base: {xyz: [-0.2005, 0.2301, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.1, 0.56], rpy: [0, 0, 0]}
  - {name: shelf_board, type: box, size: [0.267, 0.315, 0.015], xyz: [-0.3885, 1.1205, 0.6825], rpy: [0, 0, 0]}
  - {name: shelf_back, type: box, size: [0.267, 0.015, 0.175], xyz: [-0.3885, 1.2705, 0.5875], rpy: [0, 0, 0]}
  - {name: shelf_left, type: box, size: [0.015, 0.3, 0.175], xyz: [-0.5145, 1.113, 0.5875], rpy: [0, 0, 0]}
  - {name: shelf_right, type: box, size: [0.015, 0.3, 0.175], xyz: [-0.2625, 1.113, 0.5875], rpy: [0, 0, 0]}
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
