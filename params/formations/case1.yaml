# Testing case 1, Table III of the paper: the training triangle. No goal here: the evaluator
# runs each of usv_formation.formation.CORNER_GOALS (Section 4.2, four scenarios).
name: case1
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: left, follow: usv0, position: [220.0, 220.0], distance: 30.0, angle_deg: 150.0}
  - {id: usv2, type: right, follow: usv0, position: [280.0, 220.0], distance: 30.0, angle_deg: 150.0}
