# The paper authors' 5 principal motion directions of the SAH hand (Kautham
# TX90_RHand_5PMD, vectors C1 C2 C3 C4 C8), converted to this project's conventions
# (radians, flexion positive) by tools/convert_paper_pmds.py. Directions are unit
# vectors; coordinates e_j = |d_j| (c_j - 0.5) for Kautham's controls c_j in [0, 1], so
# lambda_j = |d_j| / 2 spans Kautham's full control range. The directions are not
# orthogonal (the thumb roll row repeats the thumb base row): projection uses least squares.
format: hand_arm_planning/pmd-v1
name: sah_paper
source: Rosell et al., Kautham model TX90_RHand_5PMD (figures.md Sec. 5)
joint_names: [sah_thumb_roll, sah_thumb_base, sah_thumb_proximal, sah_thumb_medium, sah_index_base, sah_index_proximal, sah_index_medium, sah_middle_base, sah_middle_proximal, sah_middle_medium, sah_ring_base, sah_ring_proximal, sah_ring_medium]
mean: [1.090918049, -0.101839962, 0.439243522, 0.671684727, 0.028483773, 0.564439480, 0.680111176, 0.000000000, 0.539758779, 0.798701063, -0.004764749, 0.563474313, 0.713445220]
directions:
  - [0.082936396, -0.027645465, -0.236838932, -0.305967437, 0.097507945, 0.452573404, -0.203563182, 0.000000000, 0.520576662, -0.229810858, -0.070469627, 0.474423981, -0.181722050]  # C1
  - [0.018256581, -0.006085527, 0.147231719, 0.233539142, 0.088324663, 0.225132099, 0.505084653, 0.000000000, 0.307038784, 0.469578702, -0.053163840, 0.291124849, 0.455476339]  # C2
  - [-0.696609845, 0.232203282, -0.627865360, 0.049424528, 0.004792385, -0.164427768, 0.135193055, 0.000000000, -0.019805025, 0.038910432, 0.037709421, 0.124449252, -0.002483645]  # C3
  - [0.410676806, -0.136892269, -0.276341064, -0.615322584, -0.210402323, -0.009516049, -0.029033143, 0.000000000, -0.048456725, 0.354361891, 0.191953487, 0.221373358, 0.314075591]  # C4
  - [-0.199689411, 0.066563137, -0.087434273, 0.063404142, -0.106807870, 0.827414148, 0.111446046, 0.000000000, -0.033254030, 0.015734655, 0.048742155, -0.477469865, -0.062286888]  # C8
lambdas: [1.070442694, 0.889275081, 0.662414549, 0.394996042, 0.201773628]
kautham_eigenvalues: [1.6550, 1.4355, 0.8851, 0.7174, 0.3032]
