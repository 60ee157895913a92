# Testing case 2, Table IV of the paper: five vessels, a larger triangle. USV 3 follows
# USV 1 on its left, USV 4 follows USV 2 on its right.
name: case2
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: left, follow: usv1, position: [190.0, 190.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: right, follow: usv2, position: [310.0, 190.0], distance: 30.0, angle_deg: 150.0}
