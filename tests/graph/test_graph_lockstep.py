"""(a) case1 in lockstep, one process per vessel, equals the offline evaluator to 1e-6 m.

So do case1 and a four-rank tree (DDPG, its followers' commands batched) on the fleet host.
"""

import importlib.util

from graph_harness import evaluator_states
from graph_harness import have_models
from graph_harness import REPO_ROOT
import numpy as np
import pytest

pytestmark = pytest.mark.ros

GOAL = (450.0, 450.0)


@pytest.mark.parametrize('controller', [
    'classical',
    pytest.param('ddpg', marks=pytest.mark.skipif(not have_models(),
                                                  reason='models/*.pt not trained yet')),
])
def test_case1_lockstep_equals_the_offline_evaluator(launch, watch, controller):
    graph = launch('case1', GOAL, controller=controller)
    ids = graph.formation.ids
    watcher = watch(ids)
    graph.start_policies()
    watcher.spin_until(lambda: watcher.done, graph)

    expected = evaluator_states(graph.formation, GOAL, controller)
    steps = watcher.step
    assert watcher.sim_status.reason == 'goal', graph.describe()
    assert steps == len(expected) - 1, (steps, len(expected) - 1)
    watcher.spin_until(lambda: all(steps in watcher.states[v] for v in ids), graph)
    for column, vid in enumerate(ids):
        np.testing.assert_allclose(watcher.trajectory(vid, steps)[:, :2],
                                   expected[:, column, :2], rtol=0, atol=1e-6, err_msg=vid)
    for counters in watcher.sim_status.vessels:
        assert (counters.commands, counters.missing, counters.rejected_step,
                counters.rejected_nonfinite, counters.safe_fallback) == (steps, 0, 0, 0, 0)
    assert graph.alive(), graph.describe()


def test_case1_with_the_fleet_host_equals_the_offline_evaluator(launch, watch):
    graph = launch('case1', GOAL)
    watcher = watch(graph.formation.ids)
    # The other tests run every node on the default EventsExecutor; this one covers the other.
    graph.start_fleet(executor='single')
    watcher.spin_until(lambda: watcher.done, graph)
    expected = evaluator_states(graph.formation, GOAL, 'classical')
    steps = watcher.step
    assert steps == len(expected) - 1
    watcher.spin_until(lambda: all(steps in watcher.states[v] for v in graph.formation.ids),
                       graph)
    for column, vid in enumerate(graph.formation.ids):
        np.testing.assert_allclose(watcher.trajectory(vid, steps)[:, :2],
                                   expected[:, column, :2], rtol=0, atol=1e-6, err_msg=vid)
    # The hosted nodes share the fleet node's readers: one per state topic (the leader's
    # state is wanted by three nodes) and one of /clock.
    topics = ['/clock', *(f'/{vid}/state' for vid in graph.formation.ids)]

    def readers(topic):
        return [info.node_name for info in watcher.node.get_subscriptions_info_by_topic(topic)]

    # A reader's node is named once its participant's entity list has reached this one,
    # which can come after the reader itself (rmw_fastrtps reports '_NODE_NAME_UNKNOWN_').
    watcher.spin_until(lambda: not any('_NODE_NAME_UNKNOWN_' in readers(t) for t in topics),
                       graph)
    for topic in topics:
        assert readers(topic).count('fleet') == 1, (topic, readers(topic))
        assert not {'leader', 'follower'} & set(readers(topic)), (topic, readers(topic))


def tree_formation(count, path):
    """Write benchmarks/bench_graph.py's ``count``-vessel binary tree to ``path``."""
    spec = importlib.util.spec_from_file_location(
        'bench_graph', REPO_ROOT / 'benchmarks' / 'bench_graph.py')
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench.tree_formation(count, path)


@pytest.mark.skipif(not have_models(), reason='models/*.pt not trained yet')
def test_a_ddpg_tree_on_the_fleet_host_batches_and_equals_the_offline_evaluator(
        launch, watch, tmp_path):
    """15 vessels in 4 ranks: the hosted followers of a step are answered in batches."""
    from diagnostic_msgs.msg import DiagnosticArray
    from usv_graph.topics import DIAGNOSTICS_TOPIC

    steps = 25
    graph = launch(tree_formation(15, tmp_path / 'tree15.yaml'), (250.0, 1000.0),
                   controller='ddpg', sim_params={'max_steps': steps})
    ids = graph.formation.ids
    watcher = watch(ids)
    hosts = []
    watcher.node.create_subscription(
        DiagnosticArray, DIAGNOSTICS_TOPIC,
        lambda msg: hosts.extend({v.key: v.value for v in status.values}
                                 for status in msg.status if status.name == 'fleet: host'),
        10)
    graph.start_fleet(executor='events')
    watcher.spin_until(lambda: watcher.done, graph)
    expected = evaluator_states(graph.formation, graph.goal, 'ddpg', max_steps=steps)
    assert watcher.step == len(expected) - 1 == steps, (watcher.step, len(expected))
    watcher.spin_until(lambda: all(steps in watcher.states[v] for v in ids), graph)
    for column, vid in enumerate(ids):
        np.testing.assert_allclose(watcher.trajectory(vid, steps)[:, :2],
                                   expected[:, column, :2], rtol=0, atol=1e-6, err_msg=vid)
    for counters in watcher.sim_status.vessels:
        assert (counters.commands, counters.missing, counters.safe_fallback) == (steps, 0, 0)
    # Every follower command went through the batcher (those of the last state, which ends
    # the run, too), in fewer batches.
    followers = steps * (len(ids) - 1)
    watcher.spin_until(lambda: hosts and int(hosts[-1]['batched_commands']) >= followers,
                       graph)
    assert int(hosts[-1]['batches']) < int(hosts[-1]['batched_commands']), hosts[-1]


def test_a_held_simulator_waits_at_step_0_until_sim_start(launch, watch, ros_harness):
    """hold:=true: all step-0 commands arrive, yet step 1 comes only after /sim/start.

    Meanwhile the states of step 0 go on (a recorder that the state writer matches late must
    still get one before the start).
    """
    from graph_harness import call
    from std_srvs.srv import Trigger
    from usv_formation_msgs.msg import VesselCommand
    from usv_formation_msgs.msg import VesselState
    from usv_graph.qos import COMMAND_PUBLISHER_QOS
    from usv_graph.qos import STATE_QOS

    graph = launch('case1', GOAL, sim_params={'hold': True})
    ids = graph.formation.ids
    watcher = watch(ids)
    answered = set()
    for vid in ids:
        watcher.node.create_subscription(
            VesselCommand, f'/{vid}/cmd', lambda msg, v=vid: answered.add((v, msg.step)),
            COMMAND_PUBLISHER_QOS)
    leader_states = []
    watcher.node.create_subscription(VesselState, f'/{ids[0]}/state',
                                     lambda msg: leader_states.append(msg.step), STATE_QOS)
    graph.start_policies()
    watcher.spin_until(lambda: all((v, 0) in answered for v in ids), graph)
    # Not held, the simulator would advance on the last of these commands at once.
    states_when_answered = len(leader_states)
    watcher.spin_until(lambda: len(leader_states) >= states_when_answered + 3, graph)
    assert watcher.step == 0
    assert set(leader_states) == {0}
    assert not any(1 in watcher.states[v] for v in ids)
    assert {step for _, step in answered} == {0}

    response = call(ros_harness, watcher.node, Trigger, '/sim/start', Trigger.Request())
    assert (response.success, response.message) == (True, 'started')
    watcher.spin_until(lambda: watcher.done, graph)
    assert watcher.sim_status.reason == 'goal'
    steps = watcher.step
    assert steps == len(evaluator_states(graph.formation, GOAL, 'classical')) - 1
    for counters in watcher.sim_status.vessels:
        assert (counters.commands, counters.missing) == (steps, 0)
    again = call(ros_harness, watcher.node, Trigger, '/sim/start', Trigger.Request())
    assert (again.success, again.message) == (True, f'already running (step {steps})')
