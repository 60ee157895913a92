# The whole formation: every vessel's assignment. Published latched (transient local
# durability, depth 1) on every change, so a late subscriber gets the current roster.

# stamp: simulated time of the change; frame_id: 'map'.
std_msgs/Header header

# Increments by one on every change of the roster (join, leave, set formation, set slot).
uint32 revision

# Every vessel of the formation, the leader included.
FormationAssignment[] assignments
