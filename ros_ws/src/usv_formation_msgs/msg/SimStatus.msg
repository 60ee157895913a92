# Progress of the simulator, published after every sample and latched (transient local,
# depth 1) so that a late subscriber sees the last one, in particular the final one.

# stamp: simulated time of the sample (step * sample_time); frame_id: 'map'.
std_msgs/Header header

# Current sample index k (see VesselState.step).
uint32 step

# 'lockstep' or 'realtime'.
string mode

# True once the run ended (goal reached, step limit, or no vessel left active); the
# simulator then stops stepping and stays up until it is shut down.
bool done

# Why the run ended: 'goal', 'max_steps' or 'no_vessels' (every vessel lost or removed);
# empty while running.
string reason

# Leader's distance to the goal [m] at this sample (NaN without a leader).
float64 goal_distance

# Every vessel ever added, in array order (the leader first).
VesselCounters[] vessels

# Wall-clock latency from the publication of a state to the arrival of the command that
# answers it, over the whole run [ms]; NaN before the first command. The percentiles come
# from a log-spaced histogram and are exact to 0.5 %; the maximum is exact.
float64 latency_p50_ms
float64 latency_p99_ms
float64 latency_max_ms
