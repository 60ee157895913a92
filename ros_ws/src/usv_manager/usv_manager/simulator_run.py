"""Which vessels the simulator simulates, as the manager reads its ``/sim/status``: ROS-free.

The manager needs two answers from every status: which members the simulator has lost (to
re-attach their followers or promote a successor), and whether the simulator was restarted
(a new run, whose lacking members it must spawn again). Both must ignore statuses older than
a spawn: the status of the step a vessel is spawned at went out before the spawn, and after a
rejoin the statuses queued from before it still carry the old, inactive counters.
"""


class SimulatorRun:
    """The simulator's newest step and, per vessel, the step from which it is simulated."""

    def __init__(self):
        self.step = -1
        self._simulated_from = {}  # from a status that lists it, or from a spawn
        self._spawned_at = {}
        self.to_spawn = {}  # members a new run lacks -> pending spawn request (or None)

    def spawned(self, vessel_id, step):
        """Record that the simulator spawned ``vessel_id`` at ``step``."""
        self._simulated_from[vessel_id] = self._spawned_at[vessel_id] = step
        self.to_spawn.pop(vessel_id, None)

    def observe(self, step, counters, members):
        """Read one status; return ``(lost ids, new-run description or None)``.

        ``counters``: ``(id, active)`` of every vessel the status lists; ``members``: the
        roster's ids. A new run is a step that goes back, or members the simulator simulated
        that it no longer lists; those are queued in :attr:`to_spawn`.
        """
        listed = {vid for vid, _active in counters}
        went_back = step < self.step
        absent = [vid for vid in members if vid in self._simulated_from and vid not in listed
                  and (went_back or step > self._simulated_from[vid])]
        new_run = None
        if went_back or absent:
            new_run = f'step {step} after {self.step}; it lacks {absent}'
            self._simulated_from = {}
            self._spawned_at = {}
            self.to_spawn.update(dict.fromkeys(absent))
        self.step = step
        for vid in listed:
            self._simulated_from.setdefault(vid, step)
        lost = [vid for vid, active in counters if not active and vid in members
                and step > self._spawned_at.get(vid, -1)]
        return lost, new_run
