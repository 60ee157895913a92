# A chain-tuning formation tried in session 45 (`alternate_formations`; models/TRAINING.md):
# a left chain and a right chain of five followers each behind one leader, every follower on the
# same side as the vessel it follows (training_echelons4.yaml one rank deeper), at 28 m and 165
# deg, where the fifth ranks still pass the steady-turn check (8.8 m/s in a 4 deg/s turn; at
# training_echelons4's 30 m and 160 deg they would need 9.9). Not a test case, and not in the
# recipe: in turn with the three others it put 1 fewer follower inside on each of two seeds.
name: training_echelons5
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [242.8, 223.0], distance: 28.0, angle_deg: 165.0}
  - {id: usv2, type: right, follow: usv0, position: [257.2, 223.0], distance: 28.0, angle_deg: 165.0}
  - {id: usv3, type: left, follow: usv1, position: [235.5, 195.9], distance: 28.0, angle_deg: 165.0}
  - {id: usv4, type: right, follow: usv2, position: [264.5, 195.9], distance: 28.0, angle_deg: 165.0}
  - {id: usv5, type: left, follow: usv3, position: [228.3, 168.9], distance: 28.0, angle_deg: 165.0}
  - {id: usv6, type: right, follow: usv4, position: [271.7, 168.9], distance: 28.0, angle_deg: 165.0}
  - {id: usv7, type: left, follow: usv5, position: [221.0, 141.8], distance: 28.0, angle_deg: 165.0}
  - {id: usv8, type: right, follow: usv6, position: [279.0, 141.8], distance: 28.0, angle_deg: 165.0}
  - {id: usv9, type: left, follow: usv7, position: [213.8, 114.8], distance: 28.0, angle_deg: 165.0}
  - {id: usv10, type: right, follow: usv8, position: [286.2, 114.8], distance: 28.0, angle_deg: 165.0}
