# Control command for one vessel, the answer of its policy node to one VesselState sample.
# Units and frames as in VesselState.msg.

# stamp: simulated time of the state sample this answers; frame_id: 'map'.
std_msgs/Header header

# Vessel id the command is for, for example 'usv2'.
string id

# Index k of the VesselState sample this command answers.
uint32 step

# Commanded longitudinal acceleration [m/s^2] (negative = slow down).
float64 acceleration

# Commanded turn rate, i.e. heading rate [rad/s], positive = counter-clockwise.
float64 turn_rate

# True when the node could not compute a policy command and sent the safe one instead:
# hold heading (turn_rate 0) and keep the formation speed.
bool safe_fallback

# The formation leader's turn-rate commands [rad/s] for steps leader_plan_step,
# leader_plan_step + 1, ...: the leader sends its own (its law rolled forward, from this step
# on, 10 + the formation's depth of them); a follower whose model observes the plan forwards
# the one it used, which came with the followed vessel's command of the step before, from this
# step on (one entry fewer per rank; at least its last 10, stamped with their step).
# Empty: no plan (other followers, or the safe command).
float64[] leader_plan
uint32 leader_plan_step

# The sender's prediction of its own turn-rate commands [rad/s] for steps step + 1,
# step + 2, ...: a follower whose model predicts them (layout
# 'relative_plan_slot_followed_plan') sends it for the vessel behind, which observes it as
# the followed vessel's plan. Empty: no prediction (the leader, whose leader_plan is its
# own, other models, or the safe command).
float64[] own_plan
