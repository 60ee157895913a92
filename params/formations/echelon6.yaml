# Unseen formation (session 28), written before any run it judges: a right chain of five followers,
# 32 m / 135 deg, each following the one ahead; every follower starts 8-12 m off its slot. Its
# topology is in no training formation. A stress test, not a feasible shape: written without the
# steady-turn check, which it fails in left turns (at 4 deg/s its third to fifth ranks need 10.2,
# 11.9 and 13.6 m/s, above the 9 m/s limit), as echelon5 and wedge7 do; echelon6_tight is the
# feasible one. Not a training formation.
name: echelon6
vessels:
  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, speed: 5.0}
  - {id: usv1, type: right, follow: usv0, position: [268.8, 235.9], distance: 32.0, angle_deg: 135.0}
  - {id: usv2, type: right, follow: usv1, position: [285.1, 199.8], distance: 32.0, angle_deg: 135.0}
  - {id: usv3, type: right, follow: usv2, position: [324.5, 172.3], distance: 32.0, angle_deg: 135.0}
  - {id: usv4, type: right, follow: usv3, position: [349.2, 160.6], distance: 32.0, angle_deg: 135.0}
  - {id: usv5, type: right, follow: usv4, position: [352.7, 135.8], distance: 32.0, angle_deg: 135.0}
