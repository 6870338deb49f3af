# Stacks and a stick (made by tools/make_scenes.py; issue 17): the paper authors' cluttered
# table in small: three stacks of two cans (the goal can with a can standing on it, the
# two-can scene's stack, a third one behind the goal can) and a stick (2 cm square) lying across
# the tops of the other two stacks. The goal is the two-can goal with the thumb opened just
# enough to clear the can above (as in can_under_can, off the PMD subspace). Start: the two-can
# scene's (>= 12 mm from everything); goal >= 7 mm from every obstacle but the goal can.
name: stacks_and_stick
robot_base: {xyz: [-0.2005, 0.2301, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.1, 0.56], rpy: [0, 0, 0]}
  - {name: can_low, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.56], rpy: [0, 0, 0]}
  - {name: can_high, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.68], rpy: [0, 0, 0]}
  - {name: can_above, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.1, 0.6816], rpy: [0, 0, 0]}
  - {name: stack_low, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.59, 1.18, 0.56], rpy: [0, 0, 0]}
  - {name: stack_high, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.59, 1.18, 0.68], rpy: [0, 0, 0]}
  - {name: stick, type: box, size: [0.34, 0.02, 0.02], xyz: [-0.47, 1.18, 0.7503], rpy: [0, 0, 0]}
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
    sah_thumb_roll: 1.374446786
    sah_thumb_base: -0.196349541
    sah_thumb_proximal: -0.069813170
    sah_thumb_medium: 0.689405055
    sah_index_base: -0.141145616
    sah_index_proximal: 0.142045820
    sah_index_medium: 0.816062549
    sah_middle_base: 0.000000000
    sah_middle_proximal: 0.007603610
    sah_middle_medium: 1.117733641
    sah_ring_base: 0.120427123
    sah_ring_proximal: 0.135893763
    sah_ring_medium: 0.984077451
