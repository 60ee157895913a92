"""Leader succession, rejoin under the same id, manager restart, allow-list and slot bounds."""

import math
import signal

from graph_harness import call
from graph_harness import ros_args
import pytest

pytestmark = pytest.mark.ros

# A lost vessel costs the simulator lost_after lockstep timeouts; 0.5 s keeps that short.
FAST_LOSS = {'lost_after': 3, 'lockstep_timeout': 0.5}


class Recorder:
    """Every /sim/status, /formation/roster and /formation/alerts message, in order."""

    def __init__(self, node):
        from rclpy.qos import DurabilityPolicy
        from rclpy.qos import QoSProfile
        from rclpy.qos import ReliabilityPolicy
        from std_msgs.msg import String
        from usv_formation_msgs.msg import FormationRoster
        from usv_formation_msgs.msg import SimStatus

        latched = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.statuses, self.rosters, self.alerts = [], [], []
        node.create_subscription(SimStatus, '/sim/status', self.statuses.append, latched)
        node.create_subscription(FormationRoster, '/formation/roster', self.rosters.append,
                                 latched)
        node.create_subscription(String, '/formation/alerts',
                                 lambda msg: self.alerts.append(msg.data), latched)

    def first_inactive_step(self, vid):
        """Step of the first simulator status that marks ``vid`` inactive (None: none yet)."""
        for status in self.statuses:
            if any(c.id == vid and not c.active for c in status.vessels):
                return status.step
        return None

    def first_roster(self, predicate):
        """Return the first roster whose ``{id: assignment}`` satisfies predicate, or None."""
        return next((r for r in self.rosters
                     if predicate({a.id: a for a in r.assignments})), None)


def test_the_lost_leader_is_succeeded_and_the_run_reaches_its_goal(launch, watch, ros_harness):
    graph = launch('case2', (250.0, 600.0), sim_params=FAST_LOSS)
    watcher = watch(graph.formation.ids)
    record = Recorder(watcher.node)
    graph.start_policies()
    watcher.spin_until(lambda: watcher.step >= 10, graph)
    before = watcher.counters()
    leader = graph.policies.pop('usv0')
    leader._signal_group(signal.SIGKILL)
    leader.wait()

    def promoted(roster):
        return roster.get('usv1') is not None and roster['usv1'].role == 0
    watcher.spin_until(lambda: record.first_roster(promoted) and record.first_inactive_step(
        'usv0') is not None and any('LEADER usv0 LOST' in a for a in record.alerts), graph)
    lost_at = record.first_inactive_step('usv0')
    roster = record.first_roster(promoted)
    promoted_at = roster.header.stamp.sec
    print(f'leader lost at step {lost_at}, successor promoted at step {promoted_at}')
    assert promoted_at - lost_at <= 3, (lost_at, promoted_at, graph.describe())
    slots = {a.id: (a.role, a.follow) for a in roster.assignments}
    # usv1 (lowest first-rank id) leads; usv2 keeps its right side on it; the rest stay.
    assert slots == {'usv1': (0, ''), 'usv2': (2, 'usv1'), 'usv3': (1, 'usv1'),
                     'usv4': (2, 'usv2')}, slots
    goal = {a.id: a for a in roster.assignments}['usv1'].goal
    assert (goal.x, goal.y) == (250.0, 600.0)
    alert = next(a for a in record.alerts if 'LEADER usv0 LOST' in a)
    assert 'usv1 leads now' in alert and 'usv2 -> right of usv1' in alert, alert
    watcher.spin_until(lambda: watcher.done, graph)
    assert watcher.sim_status.reason == 'goal', graph.describe()
    counters = watcher.counters()
    fallbacks = {vid: counters[vid].safe_fallback - before[vid].safe_fallback
                 for vid in ('usv1', 'usv2', 'usv3', 'usv4')}
    print(f'safe fallbacks from the kill to the goal: {fallbacks}')
    # A follower whose followed vessel is gone falls back until its new assignment applies.
    assert all(count <= 3 + 3 for count in fallbacks.values()), fallbacks


def test_rejoin_restart_allow_list_and_bounds(launch, watch, ros_harness, processes, tmp_path):
    from usv_formation_msgs.srv import JoinFormation

    state = tmp_path / 'manager_state.yaml'
    manager_params = {'state_file': str(state),
                      'allowed_ids': '[usv0,usv1,usv2,usv3,usv5]'}
    graph = launch('case1', (250.0, 100000.0), sim_params={**FAST_LOSS, 'max_steps': 100000},
                   manager_params=manager_params)
    watcher = watch(graph.formation.ids + ['usv3'])
    record = Recorder(watcher.node)
    graph.start_policies()
    watcher.spin_until(lambda: watcher.step >= 5, graph)

    def join(**fields):
        return call(ros_harness, watcher.node, JoinFormation, '/formation/join',
                    JoinFormation.Request(**fields))
    refused = join(id='usv9', follow='usv1', role=255)
    assert not refused.accepted and "'usv9' is not in allowed_ids" in refused.reason
    refused = join(follow='usv1', role=255, distance=1e9, spawn=True)
    assert not refused.accepted and "field 'distance'" in refused.reason, refused.reason

    # A runtime joiner (automatic id: usv3) is killed and rejoins under its id.
    joiner = processes.start(['ros2', 'run', 'usv_policy', 'follower']
                             + ros_args({'follow': 'usv1', 'controller': 'classical'}))
    joiner.wait_for_line(r'usv3: joined: left follower of usv1')
    watcher.spin_until(lambda: 'usv3' in watcher.counters(), graph)
    joiner._signal_group(signal.SIGKILL)
    joiner.wait()
    watcher.spin_until(lambda: not watcher.counters()['usv3'].active and 'usv3' not in {
        a.id for a in record.rosters[-1].assignments}, graph)
    graph.policies['usv3'] = processes.start(
        ['ros2', 'run', 'usv_policy', 'follower']
        + ros_args({'vessel_id': 'usv3', 'controller': 'classical'}))
    graph.policies['usv3'].wait_for_line(r'usv3: joined: left follower of usv1')
    watcher.spin_until(lambda: watcher.counters()['usv3'].active
                       and watcher.counters()['usv3'].commands >= 10, graph)

    # The manager is killed mid-run and restarted from its state file.
    revision = record.rosters[-1].revision
    before = watcher.counters()
    graph.manager._signal_group(signal.SIGKILL)
    graph.manager.wait()
    graph.manager = processes.start(
        ['ros2', 'run', 'usv_manager', 'manager']
        + ros_args({'formation': 'params/formations/case1.yaml', **manager_params}))
    graph.manager.wait_for_line(r'resumed from')
    watcher.spin_until(lambda: record.rosters[-1].revision == revision + 1, graph)
    leader = {a.id: a for a in record.rosters[-1].assignments}['usv0']
    assert math.isfinite(leader.goal.x) and math.isfinite(leader.goal.y), leader
    end = watcher.step + 30
    watcher.spin_until(lambda: watcher.step >= end, graph)
    after = watcher.counters()
    fallbacks = {vid: after[vid].safe_fallback - before[vid].safe_fallback
                 for vid in ('usv1', 'usv2', 'usv3')}
    print(f'safe fallbacks across the manager restart: {fallbacks}')
    assert all(count <= 3 for count in fallbacks.values()), fallbacks
    # The next automatic id skips the runtime joiner's and usv4, which is not allowed.
    joined = join(follow='usv1', role=255)
    assert joined.accepted and joined.assignment.id == 'usv5', joined.reason
    assert joined.assignment.role == 2 and joined.assignment.follow == 'usv1'
