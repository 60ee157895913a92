# Testing case 4, Section 4.5 of the paper: case 3 (Table V) with USV 3, 4 and 5 starting at
# (250, 220), (220, 190) and (280, 190) m, far from their slots.
name: case4
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: right, follow: usv1, position: [250.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: left, follow: usv3, position: [220.0, 190.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv5, type: right, follow: usv3, position: [280.0, 190.0], distance: 30.0, angle_deg: 150.0}
