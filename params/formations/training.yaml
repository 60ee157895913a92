# The Table II training triangle (Section 4.1, Fig. 9). Note: the text of Section 4.1 gives
# USV 2 at (280, 200) m; Table II gives (280, 220) m. We use Table II, which is symmetric.
name: training
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
