# Soak formation (benchmarks/soak.py): 24 vessels, 7 ranks deep. Every slot can be held
# through a steady turn at the leader's turn-rate limit (Formation.slots_beyond_limits is
# empty with params/vessels.yaml), no two slots are closer than 20 m, and every follower
# starts in its slot. Built by adding, rank by rank, the slot (30 m at 150 or 160 deg, on a
# free side of a vessel already placed) nearest the centre line that keeps both properties.
name: soak24
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [239.7, 221.8], distance: 30.0, angle_deg: 160.0}
  - {id: usv2, type: right, follow: usv0, position: [260.3, 221.8], distance: 30.0, angle_deg: 160.0}
  - {id: usv3, type: right, follow: usv1, position: [250.0, 193.6], distance: 30.0, angle_deg: 160.0}
  - {id: usv4, type: left, follow: usv1, position: [229.5, 193.6], distance: 30.0, angle_deg: 160.0}
  - {id: usv5, type: right, follow: usv2, position: [270.5, 193.6], distance: 30.0, angle_deg: 160.0}
  - {id: usv6, type: right, follow: usv4, position: [244.5, 167.6], distance: 30.0, angle_deg: 150.0}
  - {id: usv7, type: right, follow: usv3, position: [265.0, 167.6], distance: 30.0, angle_deg: 150.0}
  - {id: usv8, type: left, follow: usv4, position: [219.2, 165.4], distance: 30.0, angle_deg: 160.0}
  - {id: usv9, type: right, follow: usv5, position: [285.5, 167.6], distance: 30.0, angle_deg: 150.0}
  - {id: usv10, type: left, follow: usv7, position: [250.0, 141.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv11, type: right, follow: usv8, position: [229.5, 137.2], distance: 30.0, angle_deg: 160.0}
  - {id: usv12, type: left, follow: usv9, position: [270.5, 141.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv13, type: left, follow: usv8, position: [209.0, 137.2], distance: 30.0, angle_deg: 160.0}
  - {id: usv14, type: right, follow: usv11, position: [244.5, 111.3], distance: 30.0, angle_deg: 150.0}
  - {id: usv15, type: right, follow: usv10, position: [265.0, 115.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv16, type: right, follow: usv13, position: [224.0, 111.3], distance: 30.0, angle_deg: 150.0}
  - {id: usv17, type: right, follow: usv12, position: [285.5, 115.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv18, type: left, follow: usv15, position: [250.0, 89.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv19, type: left, follow: usv17, position: [270.5, 89.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv20, type: left, follow: usv14, position: [229.5, 85.3], distance: 30.0, angle_deg: 150.0}
  - {id: usv21, type: left, follow: usv19, position: [255.5, 63.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv22, type: left, follow: usv18, position: [235.0, 63.7], distance: 30.0, angle_deg: 150.0}
  - {id: usv23, type: right, follow: usv19, position: [280.8, 61.5], distance: 30.0, angle_deg: 160.0}
