# The paper's two-can task (config/scenes/two_cans.yaml: the same floor, table and cans) for
# the KUKA LBR iiwa 14 R820 with the SAH hand (config/robots/iiwa14_sah.yaml), written by
# tools/make_iiwa_scene.py: the iiwa stands in front of the table facing it; the goal is the
# TX90 goal's palm pose and hand, the arm from the numeric IK (the collision-free solution
# farthest from its joint limits of 25: 65 degrees, 18.6 mm from the
# other obstacles); the start, the TX90 start's hand
# with the arm upright.
name: iiwa_two_cans
robot: ../robots/iiwa14_sah.yaml
robot_base: {xyz: [-0.42, 0.15, 0.0], rpy: [0.0, 0.0, 1.5707963267948966]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.10, 0.56], rpy: [0, 0, 0]}
  - {name: can_low, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.56], rpy: [0, 0, 0]}
  - {name: can_high, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.68], rpy: [0, 0, 0]}
configurations:
  start:
    iiwa_joint_1: 0.000000000
    iiwa_joint_2: -0.500000000
    iiwa_joint_3: 0.000000000
    iiwa_joint_4: 1.400000000
    iiwa_joint_5: 0.000000000
    iiwa_joint_6: -0.600000000
    iiwa_joint_7: 0.000000000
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
    iiwa_joint_1: -0.488055918
    iiwa_joint_2: 0.869699085
    iiwa_joint_3: 0.847731351
    iiwa_joint_4: -0.964359827
    iiwa_joint_5: 1.186266569
    iiwa_joint_6: 0.035583756
    iiwa_joint_7: -0.319046094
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
