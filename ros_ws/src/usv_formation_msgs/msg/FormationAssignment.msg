# The slot of one vessel in the formation. Units and frames as in VesselState.msg.

uint8 ROLE_LEADER=0
uint8 ROLE_LEFT=1
uint8 ROLE_RIGHT=2

# Vessel id, for example 'usv2'.
string id

# One of the ROLE_* constants.
uint8 role

# Id of the followed vessel; empty for the leader.
string follow

# Required formation distance to the followed vessel [m]; unused (0) for the leader.
float64 distance

# Required formation angle [rad] in (0, pi], measured from the followed vessel's heading:
# counter-clockwise for ROLE_LEFT, clockwise for ROLE_RIGHT; unused (0) for the leader.
float64 angle

# Goal position of the leader [m] in the 'map' ENU plane (z unused, 0); unused for followers.
geometry_msgs/Point goal
