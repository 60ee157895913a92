# Untuned test formation (not used in training): a shallow echelon of five vessels, 35 m and
# 120 deg (the slots are much further abeam than the training shape's 150 deg).
name: echelon5
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 235.0], distance: 35.0, angle_deg: 120.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 235.0], distance: 35.0, angle_deg: 120.0}
  - {id: usv3, type: left, follow: usv1, position: [190.0, 220.0], distance: 35.0, angle_deg: 120.0}
  - {id: usv4, type: right, follow: usv2, position: [310.0, 220.0], distance: 35.0, angle_deg: 120.0}
