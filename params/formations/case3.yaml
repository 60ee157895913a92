# Testing case 3, Table V of the paper: the double triangle of Fig. 15. USV 3 is the right
# follower of USV 1; USV 4 and USV 5 are the left and right followers of USV 3.
name: case3
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv3, type: right, follow: usv1, position: [250.0, 190.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv4, type: left, follow: usv3, position: [220.0, 160.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv5, type: right, follow: usv3, position: [280.0, 160.0], distance: 30.0, angle_deg: 150.0}
