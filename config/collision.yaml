# Link pairs never checked against each other, beyond those adjacent in the kinematic
# tree (directly or through links without geometry), which the checker adds itself.
allowed_pairs:
  # link_4's box is the bounding box of the forearm with its wrist fork, which holds link_5
  # and the flange (link_6) inside it; the real parts cannot touch within joint_5's range.
  - [link_4, link_6]
