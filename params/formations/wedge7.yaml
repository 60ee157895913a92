# Untuned test formation (not used in training): seven vessels in a wedge, 40 m and 135 deg
# (the training shape is 30 m and 150 deg), two ranks of followers on each side.
name: wedge7
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [215.0, 225.0], distance: 40.0, angle_deg: 135.0}
  - {id: usv2, type: right, follow: usv0, position: [285.0, 225.0], distance: 40.0, angle_deg: 135.0}
  - {id: usv3, type: left, follow: usv1, position: [180.0, 200.0], distance: 40.0, angle_deg: 135.0}
  - {id: usv4, type: right, follow: usv2, position: [320.0, 200.0], distance: 40.0, angle_deg: 135.0}
  - {id: usv5, type: left, follow: usv3, position: [145.0, 175.0], distance: 40.0, angle_deg: 135.0}
  - {id: usv6, type: right, follow: usv4, position: [355.0, 175.0], distance: 40.0, angle_deg: 135.0}
