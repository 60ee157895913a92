# Training formation for a curriculum stage (a departure from the paper, which trains on the
# Table II triangle only; see models/TRAINING.md): the Table II triangle, a second rank
# (as training_chain.yaml) and a third rank behind it, so the shared left and right actors
# also learn to follow a vessel that itself follows a follower. Not a test case.
name: training_deep
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: right, follow: usv1, position: [240.0, 185.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: left, follow: usv2, position: [260.0, 185.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv5, type: left, follow: usv3, position: [222.0, 150.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv6, type: right, follow: usv4, position: [278.0, 150.0], distance: 30.0, angle_deg: 150.0}
