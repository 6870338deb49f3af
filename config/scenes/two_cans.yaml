# The paper's example (Rosell et al., Sec. VI; Kautham problem
# TX90_RHand_ICRA10_5PMD_TwoCanb_new, figures.md Sec. 4), converted from mm to m.
# Grasp the can at (-0.47, 1.10, 0.56) on a table, next to a stack of two cans.
name: two_cans
robot_base: {xyz: [-0.2005, 0.2301, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
obstacles:
  - {name: floor, type: box, size: [1.5, 2.5, 0.01], xyz: [-0.75, 1.25, -0.011], rpy: [0, 0, 0]}
  - {name: table, type: box, size: [0.5, 0.5, 0.5], xyz: [-0.5, 1.15, 0.25], rpy: [0, 0, 0]}
  - {name: goal_can, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.47, 1.10, 0.56], rpy: [0, 0, 0]}
  - {name: can_low, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.56], rpy: [0, 0, 0]}
  - {name: can_high, type: cylinder, radius: 0.0317, length: 0.1206, xyz: [-0.35, 1.18, 0.68], rpy: [0, 0, 0]}
# Kautham's query. Arm: normalised controls -> degrees (figures.md Sec. 4) -> radians.
# Hand: PMD controls through the paper's PMDs (tools/convert_paper_pmds.py prints them),
# adjusted (fingers only, never the arm) where this project's collision primitives need it:
# - start: controls (0.708 0.5 0 0.5 0.5), then the thumb roll and thumb base clamped to
#   their limits (90 and -15 deg; the map puts both ~1 % past them), and the thumb's
#   proximal and medium flexion scaled by 0.25 (to 10.7 and 7.2 deg): as given, the thumb
#   tip sits inside the middle finger's cylinders. Off the PMD subspace, as a start may be.
# - goal: controls (0.0414 0.4811 0.3006 0.9274 0.4680) instead of (0.097 0.5 0.24 1 0.5):
#   the nearest controls found (random search, distance 0.116) for which the hand is free
#   of the goal can (as given, the thumb and ring fingertip touch it). On the subspace.
configurations:
  start:
    joint_1: -1.532399083   # -87.8 deg
    joint_2: -0.656243799   # -37.6 deg
    joint_3: 2.373647783   # 136.0 deg
    joint_4: -0.357792497   # -20.5 deg
    joint_5: 0.071558499   # 4.1 deg
    joint_6: 1.912880860   # 109.6 deg
    sah_thumb_roll: 1.570796327
    sah_thumb_base: -0.261799388
    sah_thumb_proximal: 0.187421328
    sah_thumb_medium: 0.125674157
    sah_index_base: 0.068729922
    sah_index_proximal: 0.874891646
    sah_index_medium: 0.499909798
    sah_middle_base: 0.0
    sah_middle_proximal: 0.784692870
    sah_middle_medium: 0.670590495
    sah_ring_base: -0.061124436
    sah_ring_proximal: 0.692300290
    sah_ring_medium: 0.634168837
  goal:
    joint_1: -1.420698011   # -81.4 deg
    joint_2: 0.563741348   # 32.3 deg
    joint_3: 1.569050998   # 89.9 deg
    joint_4: -0.122173048   # -7.0 deg
    joint_5: -0.525344105   # -30.1 deg
    joint_6: 1.583013632   # 90.7 deg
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
