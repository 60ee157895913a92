# A chain-tuning formation tried in session 48 (`alternate_formations`; models/TRAINING.md):
# training_echelons4.yaml at the shortest distance of chain tuning's drawn slots (25 m, the
# low end of slot_distance_range), at the same 160 deg, every follower in its slot. Chains of
# four in their slots behind a first rank started 10 m off leave more followers outside at
# 26 m than at 30 m with the shipped actors, and the fixed formations of the recipe are all at
# 30 m. Not a test case, and not in the recipe: in turn with the three others it scored as the
# recipe on two seeds (431 and 429 past the corners).
name: training_short_echelons4
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [241.4, 226.5], distance: 25.0, angle_deg: 160.0}
  - {id: usv2, type: right, follow: usv0, position: [258.6, 226.5], distance: 25.0, angle_deg: 160.0}
  - {id: usv3, type: left, follow: usv1, position: [232.9, 203.0], distance: 25.0, angle_deg: 160.0}
  - {id: usv4, type: right, follow: usv2, position: [267.1, 203.0], distance: 25.0, angle_deg: 160.0}
  - {id: usv5, type: left, follow: usv3, position: [224.3, 179.5], distance: 25.0, angle_deg: 160.0}
  - {id: usv6, type: right, follow: usv4, position: [275.7, 179.5], distance: 25.0, angle_deg: 160.0}
  - {id: usv7, type: left, follow: usv5, position: [215.8, 156.0], distance: 25.0, angle_deg: 160.0}
  - {id: usv8, type: right, follow: usv6, position: [284.2, 156.0], distance: 25.0, angle_deg: 160.0}
