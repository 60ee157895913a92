# A chain-tuning formation tried in session 47 (`alternate_formations`; models/TRAINING.md):
# a left and a right chain of four followers behind one leader, at 27 m and 150 deg, each
# follower started 8 to 20 m off the slot of the vessel ahead's start, in a random direction
# (numpy default_rng(47): radius uniform in [8, 20] m, direction uniform), as the unseen
# vee9.yaml's followers start 5 to 22 m off theirs. Not a test case, and not in the recipe: in
# turn with the three others it scored as the recipe on two seeds (432 and 428 past the corners).
name: training_offset_echelons4
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [236.9, 209.7], distance: 27.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [274.3, 234.9], distance: 27.0, angle_deg: 150.0}
  - {id: usv3, type: left, follow: usv1, position: [215.0, 204.0], distance: 27.0, angle_deg: 150.0}
  - {id: usv4, type: right, follow: usv2, position: [294.3, 203.4], distance: 27.0, angle_deg: 150.0}
  - {id: usv5, type: left, follow: usv3, position: [207.5, 193.4], distance: 27.0, angle_deg: 150.0}
  - {id: usv6, type: right, follow: usv4, position: [312.4, 163.6], distance: 27.0, angle_deg: 150.0}
  - {id: usv7, type: left, follow: usv5, position: [200.4, 156.9], distance: 27.0, angle_deg: 150.0}
  - {id: usv8, type: right, follow: usv6, position: [311.8, 146.4], distance: 27.0, angle_deg: 150.0}
