# The reference robot of Rosell et al.: a Staubli TX90 (6 DOF) carrying a Schunk SAH hand
# (13 actuated joints; the distal joints are mimics of the medium ones). The default robot
# file: every command and the node use it when no --robot / robot_file is given.
# The format is described in docs/robots.md.
format: hand_arm_planning/robot-v1
name: tx90_sah
urdf: ../../urdf/tx90_sah.urdf
arm:
  joints: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
  ik: tx90  # the closed form (robot/ik.py): 8 branches, every turn of joints 4 and 6
hand:
  joints: [sah_thumb_roll, sah_thumb_base, sah_thumb_proximal, sah_thumb_medium,
           sah_index_base, sah_index_proximal, sah_index_medium,
           sah_middle_base, sah_middle_proximal, sah_middle_medium,
           sah_ring_base, sah_ring_proximal, sah_ring_medium]
  palm_link: sah_palm
  sight_frame: sah_sight  # +x: the paper's x_p, 60 degrees from the palm normal
  thumb: sah_thumb_roll
  # The paper's two-can grasp preshape (config/scenes/two_cans.yaml, `goal`), half open
  # around a 6.5 cm can; within the limits, free of self-collision and on the PMD subspace of
  # pmd_sah_paper.yaml (test_goals.py checks all three).
  default_preshape:
    sah_thumb_roll: 1.334159058
    sah_thumb_base: -0.182920298
    sah_thumb_proximal: 0.740573718
    sah_thumb_medium: 0.742645945
    sah_index_base: -0.141145616
    sah_index_proximal: 0.142045820
    sah_index_medium: 0.816062549
    sah_middle_base: 0.0
    sah_middle_proximal: 0.007603610
    sah_middle_medium: 1.117733641
    sah_ring_base: 0.120427123
    sah_ring_proximal: 0.135893763
    sah_ring_medium: 0.984077451
pmd_file: ../pmd_sah_paper.yaml
allowed_pairs: ../collision.yaml
controller:
  arm_acceleration: 5.0   # rad/s^2, every arm joint
  hand_acceleration: 10.0
