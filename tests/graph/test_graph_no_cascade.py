"""A vessel that dies, a role that changes, a simulator that restarts: nobody else stops.

Realtime case3: after a SIGKILL of the leader or of a mid-chain follower, every other vessel
still sends a command in every sample, at rate factors where the sample (0.2 s, 0.05 s) is
shorter than ``pair_timeout``.
In lockstep: a ``/formation/set_formation`` that makes a follower the leader switches both
vessels' actors, and the ranks behind the new leader fly its plan; a leader assignment
without a goal keeps the last one; a simulator killed and started again is answered from its
new step 0.
"""

import math
import signal

from graph_harness import call
from graph_harness import have_models
from graph_harness import ros_args
import pytest
from usv_formation import mdp

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(not have_models(), reason='models/*.pt not trained yet')]

FAR_GOAL = (250.0, 100000.0)
SIM = {'max_steps': 100000, 'lost_after': 3}
# Samples watched after a vessel was declared lost: the manager's re-attachment of its
# followers and their first samples behind their new vessel fall inside them.
AFTER_LOSS = 8


def start_policy(graph, name, executable, params):
    """Start one policy process; ``graph.alive()`` then covers it."""
    graph.policies[name] = graph.processes.start(
        ['ros2', 'run', 'usv_policy', executable]
        + ros_args({**graph.policy_params, **params}))
    return graph.policies[name]


def kill_and_watch(watcher, graph, vid, followers):
    """SIGKILL vid's process; wait until vid is lost, then AFTER_LOSS samples more; check.

    Every other active vessel answered every sample since the kill (its simulator counters
    gained a command per sample, no missing one); vid alone was lost. DDPG followers observe
    the plan in vid's commands, which stop at the kill: after one sample on the stale plan
    they send safe commands until they follow another vessel. (Classical ones observe vid's
    state, which the simulator publishes until vid is lost; the sample after, the stale
    state serves, and the manager has re-attached them by then.)
    """
    # A fresh status: the watcher did not spin while the test waited for log lines.
    seen = watcher.step
    watcher.spin_until(lambda: watcher.step > seen, graph)
    before_step, before = watcher.step, watcher.counters()
    victim = graph.policies.pop(vid)
    victim._signal_group(signal.SIGKILL)
    victim.wait()
    watcher.spin_until(lambda: not watcher.counters()[vid].active, graph)
    end = watcher.step + AFTER_LOSS
    watcher.spin_until(lambda: watcher.step >= end, graph)
    after = watcher.counters()
    alive = [v for v, c in before.items() if c.active and v != vid]
    lost = sorted(v for v in before if not after[v].active)
    summary = {v: (after[v].commands - before[v].commands, after[v].missing - before[v].missing,
                   after[v].safe_fallback - before[v].safe_fallback) for v in alive}
    report = (f'{vid} killed at step {before_step}: lost {lost}; (commands, missing, safe) '
              f'since: {summary} over {watcher.step - before_step} samples')
    print(report)
    assert lost == sorted({vid} | {v for v, c in before.items() if not c.active}), (
        f'{report}\n{graph.describe()}')
    for other in alive:
        assert after[other].missing == before[other].missing, f'{report}\n{graph.describe()}'
        assert (after[other].commands - before[other].commands
                == watcher.step - before_step), report
    for follower in followers if graph.controller == 'ddpg' else ():
        assert after[follower].safe_fallback > before[follower].safe_fallback, report


# The leader at 5 samples/s with DDPG: its followers wait for its plan (its state still comes
# until it is lost). A mid-chain follower at 20 with the classical law: its followers wait for
# its state, which stops when it is lost; the lighter law keeps two busy cores within a 50 ms
# sample.
@pytest.mark.parametrize('rate,controller,victim,followers', [
    (5.0, 'ddpg', 'usv0', ['usv1', 'usv2']), (20.0, 'classical', 'usv3', ['usv4', 'usv5'])],
    ids=['leader-ddpg-rate5', 'mid-chain-classical-rate20'])
def test_in_realtime_a_killed_vessel_leaves_every_other_vessel_commanding(
        launch, watch, rate, controller, victim, followers):
    graph = launch('case3', FAR_GOAL, controller=controller, mode='realtime',
                   sim_params={**SIM, 'rate_factor': rate})
    watcher = watch(graph.formation.ids)
    # The victim in a process of its own, the others in one fleet host.
    others = ','.join(v for v in graph.formation.ids if v != victim)
    executable = 'leader' if victim == 'usv0' else 'follower'
    start_policy(graph, victim, executable, {'vessel_id': victim})
    start_policy(graph, 'fleet', 'fleet', {'vessel_ids': f'[{others}]'})
    watcher.spin_until(lambda: watcher.step >= 10, graph)
    for process in graph.policies.values():
        process.wait_for_line(r'sample period .* waits at most')

    kill_and_watch(watcher, graph, victim, followers)
    if victim == 'usv0':
        # Succession in realtime: the manager made the lowest-id first-rank follower the
        # leader, and the simulator measures the goal distance from it.
        from usv_formation_msgs.msg import FormationAssignment

        assignments = watcher.assignments['usv1']
        assert assignments and assignments[-1][1].role == FormationAssignment.ROLE_LEADER, (
            assignments, graph.describe())
        assert math.isfinite(watcher.sim_status.goal_distance), watcher.sim_status
    assert graph.alive(), graph.describe()


def swapped_case3():
    """case3 with usv1 as the leader and usv0 in its left slot (YAML for set_formation)."""
    import yaml

    from graph_harness import FORMATIONS

    mapping = yaml.safe_load((FORMATIONS / 'case3.yaml').read_text())
    mapping['name'] = 'case3_usv1_leads'
    slot = {'distance': 30.0, 'angle_deg': 150.0}
    links = {'usv1': ('leader', None), 'usv0': ('left', 'usv1'), 'usv2': ('right', 'usv1'),
             'usv3': ('right', 'usv0')}
    for vessel in mapping['vessels']:
        if vessel['id'] in links:
            vessel['type'], follow = links[vessel['id']]
            vessel.pop('follow', None)
            vessel.pop('distance', None)
            vessel.pop('angle_deg', None)
            if follow:
                vessel.update(follow=follow, **slot)
    return yaml.safe_dump(mapping)


def test_in_lockstep_roles_switch_and_a_restarted_simulator_is_answered(
        launch, watch, ros_harness, processes):
    from usv_formation_msgs.msg import FormationAssignment
    from usv_formation_msgs.srv import SetFormation
    from usv_graph.qos import LATCHED_QOS

    graph = launch('case3', FAR_GOAL, controller='ddpg', sim_params=SIM)
    ids = graph.formation.ids
    watcher = watch(ids)
    for vid in ids:
        watcher.watch_commands(vid)
    fleet = graph.start_fleet('events')
    watcher.spin_until(lambda: watcher.step >= 10, graph)

    # usv1 leads, usv0 follows it: both switch actor; usv2 and usv3 re-subscribe.
    response = call(ros_harness, watcher.node, SetFormation, '/formation/set_formation',
                    SetFormation.Request(formation_yaml=swapped_case3()))
    assert response.accepted, response.reason
    switched = watcher.step
    commands = watcher.commands

    def leads(vid, k):
        # A leader sends a plan and no prediction of its own; a follower both, the safe
        # command neither.
        return (k in commands[vid] and len(commands[vid][k].leader_plan) > 0
                and not commands[vid][k].own_plan)
    watcher.spin_until(lambda: any(leads('usv1', k) for k in commands['usv1'] if k > switched),
                       graph)
    first = min(k for k in commands['usv1'] if k > switched and leads('usv1', k))
    end = first + 10
    watcher.spin_until(lambda: all(end in commands[v] for v in ids), graph)
    counters = watcher.counters()
    print(f'switch at step {first}: safe commands {[counters[v].safe_fallback for v in ids]}')
    for vid in ids:
        assert counters[vid].missing == 0, f'{counters[vid]}\n{graph.describe()}'
        # At most the sample of the switch and the next one on the safe command.
        assert counters[vid].safe_fallback <= 2, f'{counters[vid]}\n{fleet.describe()}'
    # The new leader sends its own plan, as long as the new roster is deep, and no own
    # prediction; the old one flies the left follower's actor (which predicts its turns) and
    # relays the new leader's plan of the step before, one rank behind it; usv3, two ranks
    # behind, relays the same plan one step later; each from its own step on.
    ranks = {'usv0': 1, 'usv2': 1, 'usv3': 2, 'usv4': 3, 'usv5': 3}
    for k in range(first + 3, end):
        assert leads('usv1', k) and commands['usv1'][k].leader_plan_step == k, k
        assert len(commands['usv1'][k].leader_plan) == mdp.PLAN_HORIZON + 3, k
        assert not leads('usv0', k) and len(commands['usv0'][k].own_plan) == mdp.PLAN_HORIZON
        for vid, rank in ranks.items():
            command = commands[vid][k]
            assert command.leader_plan_step == k, (vid, k, command.leader_plan_step)
            assert (list(command.leader_plan)
                    == list(commands['usv1'][k - rank].leader_plan)[rank:]), (vid, k)
            assert not command.safe_fallback, (vid, k)

    # A leader assignment without a goal (a manager that has none yet) keeps the last one.
    nan_goal = watcher.node.create_publisher(FormationAssignment, '/usv1/assignment',
                                             LATCHED_QOS)
    assignment = FormationAssignment(id='usv1', role=FormationAssignment.ROLE_LEADER)
    assignment.goal.x = assignment.goal.y = math.nan
    nan_goal.publish(assignment)
    fleet.wait_for_line(r'usv1: the assignment has no goal .* keeps the last goal '
                        r'\(250\.0, 100000\.0\)')
    end = watcher.step + 10
    watcher.spin_until(lambda: all(end in commands[v] for v in ids), graph)
    assert all(leads('usv1', k) for k in range(end - 5, end))

    # A new simulator: the policy nodes answer its states from step 0 on.
    graph.sim._signal_group(signal.SIGKILL)
    graph.sim.wait()
    watcher.sim_status = None
    graph.sim = processes.start(graph.sim.args)
    graph.sim.wait_for_line(r'simulator: mode=')
    watcher.spin_until(lambda: watcher.sim_status is not None and watcher.step >= 20, graph)
    for vid, counter in watcher.counters().items():
        assert (counter.active, counter.commands, counter.missing) == (True, watcher.step, 0), (
            f'{counter}\n{graph.describe()}')
    fleet.wait_for_line(r'usv0: state of step 0 after the command of step \d+: a new run')
    assert graph.alive(), graph.describe()
