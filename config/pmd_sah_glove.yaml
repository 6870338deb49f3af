# PMDs fitted from glove recordings (28000 postures), 7 kept.
# command: hand-arm-plan pmd fit ../shared/data/glove/cyberglove_reach_to_grasp.csv.gz --mapping config/glove_mapping_cyberglove.yaml --variance 0.95 --out config/pmd_sah_glove.yaml
# data: ../shared/data/glove/cyberglove_reach_to_grasp.csv.gz (sha256 23c9ae7b0c078c0c50de62b0e9e5d9705182f7a674958a00868724c2ee591c3a)
# mapping: config/glove_mapping_cyberglove.yaml
# ../shared/data/glove/cyberglove_reach_to_grasp.csv.gz: 28000 rows read, 0 dropped for missing/NaN values, 28000 used; 6146 mapped values clipped to the joint limits (sah_thumb_roll 550, sah_thumb_base 550, sah_thumb_proximal 542, sah_thumb_medium 653, sah_index_base 276, sah_index_proximal 698, sah_index_medium 426, sah_middle_proximal 599, sah_middle_medium 585, sah_ring_base 350, sah_ring_proximal 422, sah_ring_medium 495)
# Directions are unit column vectors of E' (one per PMD, sorted by variance, largest
# component positive); theta = E' e + b with e_i in [-lambda_i, lambda_i] (radians).
#
#   PMD  variance  cumulative  lambda [rad]
#     1    34.60%      34.60%        1.5846 *
#     2    19.77%      54.37%        1.1978 *
#     3    12.50%      66.87%        0.9523 *
#     4    11.89%      78.75%        0.9287 *
#     5     8.40%      87.15%        0.7807 *
#     6     6.04%      93.19%        0.6619 *
#     7     3.68%      96.87%        0.5169 *
#     8     1.63%      98.49%             -
#     9     1.23%      99.72%             -
#    10     0.23%      99.95%             -
#    11     0.05%     100.00%             -
#    12     0.00%     100.00%             -
#    13     0.00%     100.00%             -
#   kept k = 7 (*), 96.87% of the variance
#   sampling box holds 95.00% of the samples (requested 95.0%)
format: hand_arm_planning/pmd-v1
name: sah_glove
source: "cyberglove_reach_to_grasp.csv.gz (sha256 23c9ae7b0c078c0c) mapped by glove_mapping_cyberglove.yaml"
joint_names: [sah_thumb_roll, sah_thumb_base, sah_thumb_proximal, sah_thumb_medium, sah_index_base, sah_index_proximal, sah_index_medium, sah_middle_base, sah_middle_proximal, sah_middle_medium, sah_ring_base, sah_ring_proximal, sah_ring_medium]
mean: [0.906186851, -0.040262896, 0.618997387, 0.631642601, -0.052561023, 0.685050250, 0.795745256, 0.000000000, 0.789232325, 0.925836454, 0.115294117, 0.739407167, 0.864162595]
directions:
  - [0.045770171, -0.015256724, 0.228144932, 0.062431555, -0.057066508, 0.225700505, 0.413384101, 0.000000000, 0.412057788, 0.381740944, 0.056814372, 0.506020485, 0.376614421]  # PMD 1
  - [0.680613588, -0.226871196, 0.372598788, -0.315097577, 0.031306825, 0.413256962, -0.160187961, -0.000000000, 0.058655978, -0.156859320, -0.046738817, -0.096191961, -0.101360089]  # PMD 2
  - [0.494213457, -0.164737819, -0.422759581, 0.310255282, 0.026884409, -0.032754296, 0.216221211, 0.000000000, -0.269077649, 0.386975917, -0.028740141, -0.328583076, 0.272281664]  # PMD 3
  - [0.186183338, -0.062061113, -0.344271071, 0.570378437, 0.010288954, 0.195117970, 0.058803536, 0.000000000, 0.307371230, -0.414015537, -0.033288157, 0.271665474, -0.367694358]  # PMD 4
  - [-0.087379976, 0.029126659, 0.689916137, 0.597496657, 0.015686405, -0.003081011, 0.181137289, 0.000000000, -0.211804551, -0.016763659, -0.054289814, -0.263679995, -0.088582513]  # PMD 5
  - [-0.317147008, 0.105715669, -0.120049445, 0.184539370, 0.088511179, 0.701359989, -0.444866623, -0.000000000, 0.057661988, 0.142555479, -0.071612293, -0.215297046, 0.258845208]  # PMD 6
  - [-0.215450754, 0.071816918, -0.136956516, -0.289015528, 0.127450897, 0.370140211, 0.694745112, 0.000000000, -0.002729593, -0.070107188, -0.162688942, -0.320626905, -0.275728473]  # PMD 7
lambdas: [1.584582335, 1.197793703, 0.952343849, 0.928747150, 0.780711037, 0.661918824, 0.516903433]
explained_variance_ratio: [0.345990, 0.197696, 0.124975, 0.118858, 0.083988, 0.060373, 0.036817, 0.016252, 0.012262, 0.002280, 0.000508, 0.000000, 0.000000]
box_fraction: 0.95
box_coverage: 0.950000
n_samples: 28000
box_sigma_factor: 2.916092182340321
stddev: [0.5433924018869696, 0.41075303125300644, 0.3265822166547186, 0.31849032601989646, 0.2677250881578242, 0.22698830586606253, 0.17725894824355024]
