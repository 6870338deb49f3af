# CyberGlove (22 sensors; the West & Hogan reach-to-grasp recordings in
# ../shared/data/glove/, 23 joint columns, radians, flexion NEGATIVE) -> SAH joints,
# following the paper's Table I (docs/pmd.md).
#
# Per SAH joint: value = to[0] + (sign * x - from[0]) * (to[1] - to[0]) / (from[1] - from[0]),
# then clipped to the SAH joint's limits (the `to` interval; counted and reported).
# - sign -1 on every flexion sensor turns the glove's flexion-negative into the SAH's
#   flexion-positive; sign -1 on thumb_rot makes opposition positive (thumb_rot falls as the
#   fingers close: corr(thumb_rot, index_mcp) = +0.39 in the data).
# - `from` = the 1st and 99th percentiles of sign * x over all 28,000 rows (7 subjects), so
#   each human joint's observed range fills the SAH joint's full range; about 2 % of each
#   joint's values fall outside and are clipped. Abduction joints instead keep 0 at 0:
#   from = [-m, m] with m the larger of |1st| and |99th| percentile, so a straight human
#   finger stays straight and the spread keeps its side (the SAH uses part of its range).
# - Table I: the thumb roll sensor (c) drives both sah_thumb_roll and sah_thumb_base. More
#   roll (opposition) goes with a smaller thumb base angle (to: [+15, -15] deg), the coupling
#   of the paper authors' PMDs (their thumb roll and thumb base rows are equal in Kautham's
#   normalised units, whose roll axis is reversed with respect to ours).
# - Thumb inner (e) / outer (f) = thumb_mcp / thumb_ip (the CyberGlove's thumb MCP and IP
#   flexion sensors); finger inner / middle = *_mcp / *_pip; the DIP sensors are unused (the
#   SAH's distal joints follow the medium ones).
# - Abduction: in this data the index and ring abduction sensors move in opposite directions
#   (corr -0.85), i.e. they share one lateral axis, positive towards the little finger
#   (index mostly negative, ring mostly positive when spread). A positive SAH base angle moves
#   every finger towards -y (away from the thumb), so sign +1 for both.
# - The middle finger's abduction is fixed at 0 (Table I: no sensor); thumb_abd, the little
#   finger, palm_arch and the wrist are not used.
format: hand_arm_planning/glove-mapping-v1
name: cyberglove_west_hogan_r2g
units: rad
joints:
  sah_thumb_roll:      {column: thumb_rot,  sign: -1, from: [-0.0801, 2.2903], to: [0.0, 1.570796327]}
  sah_thumb_base:      {column: thumb_rot,  sign: -1, from: [-0.0801, 2.2903], to: [0.2617993878, -0.2617993878]}
  sah_thumb_proximal:  {column: thumb_mcp,  sign: -1, from: [-0.2033, 0.8316], to: [-0.06981317008, 1.308996939]}
  sah_thumb_medium:    {column: thumb_ip,   sign: -1, from: [-0.7381, 0.5602], to: [0.06981317008, 1.308996939]}
  sah_index_base:      {column: index_abd,  sign: 1,  from: [-0.4898, 0.4898], to: [-0.2617993878, 0.2617993878]}
  sah_index_proximal:  {column: index_mcp,  sign: -1, from: [-0.0946, 1.7400], to: [-0.06981317008, 1.308996939]}
  sah_index_medium:    {column: index_pip,  sign: -1, from: [-0.0481, 1.4784], to: [0.06981317008, 1.308996939]}
  sah_middle_base:     {constant: 0.0}
  sah_middle_proximal: {column: middle_mcp, sign: -1, from: [-0.3812, 2.1215], to: [-0.06981317008, 1.308996939]}
  sah_middle_medium:   {column: middle_pip, sign: -1, from: [-0.1095, 1.5134], to: [0.06981317008, 1.308996939]}
  sah_ring_base:       {column: ring_abd,   sign: 1,  from: [-0.5241, 0.5241], to: [-0.2617993878, 0.2617993878]}
  sah_ring_proximal:   {column: ring_mcp,   sign: -1, from: [-0.3075, 2.3773], to: [-0.06981317008, 1.308996939]}
  sah_ring_medium:     {column: ring_pip,   sign: -1, from: [0.0360, 1.8527], to: [0.06981317008, 1.308996939]}
