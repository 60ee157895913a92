# How well one follower holds its slot. Units and frames as in VesselState.msg.

# Follower id, for example 'usv2'.
string id

# Id of the vessel it follows.
string follow

# Actual distance to the followed vessel [m].
float64 distance

# Actual formation angle [rad], measured from the followed vessel's heading like
# FormationAssignment.angle (counter-clockwise for left, clockwise for right).
float64 angle

# distance - required distance [m].
float64 distance_error

# angle - required angle [rad], wrapped to (-pi, pi].
float64 angle_error
