# Formation error of every follower at one sample.

# stamp: simulated time of the sample; frame_id: 'map'.
std_msgs/Header header

# Sample index k the status was computed for (see VesselState.step).
uint32 step

# One entry per follower (the leader has none).
FollowerStatus[] followers
