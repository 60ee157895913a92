# State of one vessel at one sample of the simulation.
#
# Conventions used by every usv_formation_msgs type:
# - Positions are metres in a local ENU (east-north-up) plane; x east, y north; frame_id 'map'.
# - Heading phi is radians counter-clockwise from +x (east), as in eq. (1) of the paper
#   (x[k+1] = x[k] + v[k+1] T cos(phi[k+1]), y[k+1] = y[k] + v[k+1] T sin(phi[k+1])),
#   wrapped to (-pi, pi].
# - Speeds are m/s, accelerations m/s^2, turn rates rad/s (positive = counter-clockwise).

# stamp: simulated time of this sample (not wall-clock time); frame_id: 'map'.
std_msgs/Header header

# Vessel id, for example 'usv1'.
string id

# Sample index k since the start of the run (0 for the first sample).
uint32 step

# Position east of the map origin [m].
float64 x

# Position north of the map origin [m].
float64 y

# Speed over ground along the heading [m/s], >= 0.
float64 speed

# Heading [rad], counter-clockwise from +x (east), wrapped to (-pi, pi].
float64 heading
