"""The leader plan travels down the chains: leader -> first rank -> second rank.

Plan actors from a short chain-tuning run of the shipped ones (widened to the layout of
params/chain_tuning.yaml if they lack it; a large learning rate, so that the plan steers
them) fly case2 in lockstep, one process per vessel: the graph equals the offline evaluator,
which relays the plan the same way, each rank taking its plan from the previous step's
commands; every command carries the leader's coming turns, and every follower's its own
predicted ones, which the vessel behind it observes (layout
'relative_plan_slot_followed_plan'). A plan follower behind a node that forwards no plan falls
back.
"""

import math

from graph_harness import evaluator_states
from graph_harness import have_models
from graph_harness import MODELS
from graph_harness import REPO_ROOT
import numpy as np
import pytest
from usv_formation import mdp
from usv_policy.rollout import DdpgController

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(not have_models(), reason='models/*.pt not trained yet')]

GOAL = (450.0, 50.0)


@pytest.fixture(scope='module')
def plan_models(tmp_path_factory):
    from usv_policy import chain_tuning

    out = tmp_path_factory.mktemp('plan')
    assert chain_tuning.main([
        '--config', str(REPO_ROOT / 'params' / 'chain_tuning.yaml'),
        '--set', f'init_from={MODELS}', '--set', f'export_dir={out / "models"}',
        '--set', f'checkpoint_dir={out / "checkpoints"}', '--set', 'run_name=plan',
        '--set', 'lr=0.003',
        '--set', 'num_envs=4', '--set', 'max_steps=20', '--set', 'iterations=3']) == 0
    return out / 'models'


def test_case2_with_plan_actors_equals_the_offline_evaluator(launch, watch, plan_models):
    graph = launch('case2', GOAL, controller='ddpg',
                   policy_params={'models_dir': str(plan_models)})
    ids = graph.formation.ids
    watcher = watch(ids)
    for vid in ids:
        watcher.watch_commands(vid)
    graph.start_policies()
    watcher.spin_until(lambda: watcher.done, graph)

    expected = evaluator_states(graph.formation, GOAL, 'ddpg', models=plan_models)
    steps = watcher.step
    assert watcher.sim_status.reason == 'goal', graph.describe()
    assert steps == len(expected) - 1, (steps, len(expected) - 1)
    watcher.spin_until(lambda: all(steps in watcher.states[v] for v in ids)
                       and all(steps - 1 in watcher.commands[v] for v in ids), graph)
    for column, vid in enumerate(ids):
        np.testing.assert_allclose(watcher.trajectory(vid, steps)[:, :2],
                                   expected[:, column, :2], rtol=0, atol=1e-6, err_msg=vid)
    for counters in watcher.sim_status.vessels:
        assert (counters.commands, counters.safe_fallback) == (steps, 0), counters
    # The leader's plan of a step is what it then sends, as long as the formation is deep
    # (the roster's depth); a follower r ranks behind forwards, from its step k on, the
    # leader's plan of step k - r, which came down the chain one step per rank.
    leader = watcher.commands['usv0']
    turns = [leader[k].turn_rate for k in range(steps)]
    assert max(map(abs, turns)) == pytest.approx(math.radians(4.0))
    length = mdp.PLAN_HORIZON + graph.formation.depth
    for k in range(steps):
        plan = list(leader[k].leader_plan)
        assert (leader[k].leader_plan_step, len(plan)) == (k, length)
        known = min(length, steps - k)
        assert plan[:known] == pytest.approx(turns[k:k + known], rel=0, abs=1e-7), k
    for vid in ids[1:]:
        rank = rank_of(graph.formation, vid)
        for k in range(steps):
            command = watcher.commands[vid][k]
            origin = max(0, k - rank)
            assert command.leader_plan_step == k, (vid, rank, k)
            assert (list(command.leader_plan)
                    == list(leader[origin].leader_plan)[k - origin:]), (vid, k)
    # Every follower sends its prediction of its own next turns, which the vessel behind it
    # observes: without them (the leader's plan in their place) the second rank flies
    # another path, so the graph above used them.
    assert all(len(leader[k].own_plan) == 0 for k in range(steps))
    assert all(len(watcher.commands[vid][k].own_plan) == mdp.PLAN_HORIZON
               for vid in ids[1:] for k in range(steps))
    without = evaluator_states(graph.formation, GOAL, 'ddpg', models=plan_models,
                               controller_class=LeaderPlanOnly)
    assert np.abs(without[:, :, :2] - expected[:, :, :2]).max() > 1e-3
    assert graph.alive(), graph.describe()


class LeaderPlanOnly(DdpgController):
    """The evaluator's controller with the leader's plan in place of every follower's own."""

    def act(self, state, goal, previous=None):
        """Forget the followers' predictions: the leader's plan stands in for them."""
        self._own_plans = {}
        return super().act(state, goal, previous)


def rank_of(formation, vessel_id):
    """Return the number of follow links from ``vessel_id`` up to the leader."""
    rank, vessel = 0, formation.vessel(vessel_id)
    while vessel.follow:
        rank, vessel = rank + 1, formation.vessel(vessel.follow)
    return rank


def test_a_plan_follower_behind_a_node_without_the_plan_falls_back(launch, watch,
                                                                   plan_models):
    # case2: usv3 follows usv1, which flies the classical law and so forwards no plan.
    graph = launch('case2', GOAL, controller='ddpg',
                   policy_params={'models_dir': str(plan_models)})
    watcher = watch(graph.formation.ids)
    graph.start_policies(['usv0', 'usv2', 'usv3', 'usv4'])
    graph.policy_params['controller'] = 'classical'
    graph.start_policies(['usv1'])
    watcher.spin_until(lambda: watcher.step >= 5, graph)
    usv3 = graph.policies['usv3']
    usv3.wait_for_line(r'leader plan from usv1: 0 entries, the model observes 10')
    counters = watcher.counters()
    assert counters['usv3'].safe_fallback >= 1
    assert counters['usv4'].safe_fallback == 0 and counters['usv1'].safe_fallback == 0
    assert graph.alive(), graph.describe()
