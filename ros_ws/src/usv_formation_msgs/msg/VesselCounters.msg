# Command bookkeeping of one vessel in the simulator since the vessel was added.

# Vessel id, for example 'usv2'.
string id

# False once the vessel was declared lost (no command for `lost_after` samples) or removed;
# its state is then no longer published.
bool active

# Commands integrated (valid, for the current step, first one of that step).
uint32 commands

# Samples integrated without a command from this vessel: it held heading and speed.
uint32 missing

# Commands refused because their step was not the current one (late, early or duplicate).
uint32 rejected_step

# Commands refused because an action was NaN or infinite.
uint32 rejected_nonfinite

# Commands refused because another writer than the vessel's bound one (the writer of its
# first accepted command: its policy node) sent them on /<id>/cmd.
uint32 rejected_writer

# Integrated commands that had safe_fallback set.
uint32 safe_fallback
