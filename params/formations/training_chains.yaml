# A training formation tried for stage 4 in session 13 (run tc3 in models/TRAINING.md; worse
# than training_diamond on every set, not in the recipe): training_diamond plus a third rank
# on each outer chain, so that the shared left and right actors also learn same-side chains
# of three (left of left of left, right of right of right), which training_diamond lacks and
# vee6 and echelon4 have. At 30 m / 150 deg every slot holds in a steady 4 deg/s turn within
# the 9 m/s limit. Not a test case.
name: training_chains
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [235.0, 224.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [265.0, 224.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: right, follow: usv1, position: [250.0, 198.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: left, follow: usv1, position: [220.0, 198.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv5, type: right, follow: usv2, position: [280.0, 198.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv6, type: left, follow: usv3, position: [235.0, 172.1], distance: 30.0, angle_deg: 150.0}
  - {id: usv7, type: right, follow: usv3, position: [265.0, 172.1], distance: 30.0, angle_deg: 150.0}
  - {id: usv8, type: left, follow: usv4, position: [205.0, 172.1], distance: 30.0, angle_deg: 150.0}
  - {id: usv9, type: right, follow: usv5, position: [295.0, 172.1], distance: 30.0, angle_deg: 150.0}
