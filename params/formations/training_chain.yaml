# Training formation of the option "formation" in params/training.yaml (a departure from the
# paper, which trains on the Table II triangle only; see models/TRAINING.md). The Table II
# triangle plus a second rank: usv3 right of the left follower usv1 and usv4 left of the
# right follower usv2, so the shared left and right actors also learn to follow a vessel
# whose speed and heading vary (the followers of case 2 to case 4 do). Not a test case.
name: training_chain
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: right, follow: usv1, position: [240.0, 185.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: left, follow: usv2, position: [260.0, 185.0], distance: 30.0, angle_deg: 150.0}
