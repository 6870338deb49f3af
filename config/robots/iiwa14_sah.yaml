# A KUKA LBR iiwa 14 R820 (7 DOF, urdf/iiwa14_sah.urdf from KUKA's published dimensions and
# limits: tools/generate_iiwa_urdf.py) carrying the same Schunk SAH hand on its flange. The
# second robot shipped: the paper's method on an arm without a closed-form IK.
# The format is described in docs/robots.md.
format: hand_arm_planning/robot-v1
name: iiwa14_sah
urdf: ../../urdf/iiwa14_sah.urdf
arm:
  joints: [iiwa_joint_1, iiwa_joint_2, iiwa_joint_3, iiwa_joint_4, iiwa_joint_5, iiwa_joint_6, iiwa_joint_7]
  ik: numeric               # Levenberg-Marquardt from the reference, then from 8 fixed seeds
  seeds: 8
  iterations: 60
  redundant_joint: iiwa_joint_3   # held at 7 values across its range for distinct solutions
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
allowed_pairs: ../collision_iiwa14_sah.yaml   # hand-arm-plan robot pairs --robot config/robots/iiwa14_sah.yaml
controller:
  arm_acceleration: 5.0   # rad/s^2, every arm joint
  hand_acceleration: 10.0
