# Diagnostic of session 27 (models/TRAINING.md, "A follower that sees only the vessel ahead"),
# not a training formation of the recipe: echelon4's right chain and vee6's left chain behind
# one leader, at their own slots and starts. Tuning on it makes those held-out chains tuned-on.
name: training_heldout_chains
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: right, follow: usv0, position: [281.9, 238.9], distance: 28.0, angle_deg: 125.0}
  - {id: usv2, type: right, follow: usv1, position: [288.9, 209.9], distance: 28.0, angle_deg: 125.0}
  - {id: usv3, type: right, follow: usv2, position: [328.8, 197.8], distance: 28.0, angle_deg: 125.0}
  - {id: usv4, type: left, follow: usv0, position: [228.3, 217.4], distance: 40.0, angle_deg: 160.0}
  - {id: usv5, type: left, follow: usv4, position: [228.6, 182.8], distance: 40.0, angle_deg: 160.0}
  - {id: usv6, type: left, follow: usv5, position: [217.0, 131.2], distance: 40.0, angle_deg: 160.0}
