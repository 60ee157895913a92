"""Which plans a follower observes at a step, from the commands of the vessel ahead."""

import math
import os

import numpy as np
import pytest
from usv_formation import mdp
from usv_formation.formation import chain_formation
from usv_formation.kinematics import VesselLimits
from usv_policy.evaluate import model_follower_layout
from usv_policy.rollout import DdpgController, followed_own_plan, followed_plan, run_formation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

HORIZON = mdp.PLAN_HORIZON
LENGTH = mdp.plan_length(mdp.PLAN_RELAY)
PLAN = np.arange(LENGTH, dtype=float) / 100.0


def test_the_command_of_the_step_before_is_used_and_forwarded_from_this_step_on():
    # The vessel ahead answered step 6 with the leader's plan from step 5 on (a stale one).
    plans = {6: (5, PLAN), 7: (6, PLAN + 1.0)}
    forward, window = followed_plan(plans, 7, HORIZON, stale_after=1)
    assert window.tolist() == PLAN[2:2 + HORIZON].tolist()
    # No rank behind uses the entries before step 7: they are not sent on.
    assert forward[0] == 7 and forward[1].tolist() == PLAN[2:].tolist()


def test_the_first_step_uses_the_command_of_that_step():
    forward, window = followed_plan({0: (0, PLAN)}, 0, HORIZON, stale_after=1)
    assert forward[0] == 0 and forward[1].tolist() == PLAN.tolist()
    assert window.tolist() == PLAN[:HORIZON].tolist()


def test_without_a_command_of_this_step_or_the_one_before_it_waits_until_timed_out():
    plans = {3: (3, PLAN)}
    assert followed_plan(plans, 5, HORIZON, stale_after=1) == (None, None)
    # Timed out: one step older than the usual command is within stale_after = 1 ...
    received, window = followed_plan(plans, 5, HORIZON, stale_after=1, older=True)
    assert received[0] == 5 and window.tolist() == PLAN[2:2 + HORIZON].tolist()
    # ... two steps older is not.
    with pytest.raises(ValueError, match=r'stale \(newest: step 3\)'):
        followed_plan(plans, 6, HORIZON, stale_after=1, older=True)
    with pytest.raises(ValueError, match=r'stale \(newest: none\)'):
        followed_plan({}, 6, HORIZON, stale_after=1, older=True)


def test_an_unusable_plan_is_refused_with_the_reason():
    with pytest.raises(ValueError, match=r'0 entries, the model observes 10 \(does its node'):
        followed_plan({4: (4, np.zeros(0))}, 5, HORIZON, stale_after=1)
    with pytest.raises(ValueError, match='not finite'):
        followed_plan({4: (4, np.full(LENGTH, np.nan))}, 5, HORIZON, stale_after=1)
    with pytest.raises(ValueError, match='made at step 9, after step 5'):
        followed_plan({4: (9, PLAN)}, 5, HORIZON, stale_after=1)


def test_a_plan_too_short_for_the_step_holds_a_few_entries_then_falls_back():
    # A plan sized for PLAN_RELAY ranks, at rank PLAN_RELAY + 1 (the leader did not know the
    # formation's depth): one entry short, held; one rank deeper lacks two, more than
    # stale_after = 1.
    step = 30
    origin = step - (mdp.PLAN_RELAY + 1)
    forward, window = followed_plan({step - 1: (origin, PLAN)}, step, HORIZON, 1)
    assert window.tolist() == PLAN[mdp.PLAN_RELAY + 1:].tolist() + [PLAN[-1]]
    with pytest.raises(ValueError, match=r'lacks 2 of the 10 entries for step 30'):
        followed_plan({step - 1: (origin - 1, PLAN)}, step, HORIZON, 1)
    # A plan too short for the step is sent on as its last 10 entries, stamped with their
    # step, so that the rank behind counts what it lacks.
    forward, window = followed_plan({step - 1: (origin, PLAN)}, step, HORIZON, HORIZON)
    assert forward[0] == origin + LENGTH - HORIZON
    assert forward[1].tolist() == PLAN[-HORIZON:].tolist()


OWN = np.arange(HORIZON, dtype=float) / 50.0


def test_the_prediction_of_the_step_before_is_the_followed_vessels_plan():
    # Made at step 6, the prediction is for steps 7 to 16: exactly the window of step 7.
    own_plans = {6: OWN, 7: OWN + 1.0}
    assert followed_own_plan(own_plans, 7, HORIZON, stale_after=1).tolist() == OWN.tolist()
    # Timed out without the one of step 6: the one of step 5, a step later, its last held.
    window = followed_own_plan({5: OWN}, 7, HORIZON, stale_after=1, older=True)
    assert window.tolist() == OWN[1:].tolist() + [OWN[-1]]


def test_without_a_prediction_of_the_step_before_the_leader_plan_stands_in():
    # None: the caller observes the leader plan, as the evaluator does at the first step
    # and behind the leader, which sends no prediction of its own.
    assert followed_own_plan({0: OWN}, 0, HORIZON, stale_after=1) is None
    assert followed_own_plan({4: np.zeros(0)}, 5, HORIZON, stale_after=1) is None
    assert followed_own_plan({3: OWN}, 5, HORIZON, stale_after=1) is None
    assert followed_own_plan({2: OWN}, 5, HORIZON, stale_after=1, older=True) is None


def test_an_unusable_prediction_is_refused_with_the_reason():
    with pytest.raises(ValueError, match='own plan: not finite'):
        followed_own_plan({4: np.full(HORIZON, np.nan)}, 5, HORIZON, stale_after=1)
    with pytest.raises(ValueError, match='own plan: 3 entries, the model observes 10'):
        followed_own_plan({4: OWN[:3]}, 5, HORIZON, stale_after=1)


class RecordingController(DdpgController):
    """The evaluator's controller, keeping the plan each vessel's command carried."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.carried = []

    def act(self, state, goal, previous=None):
        """Act, then keep every vessel's ``(origin, entries)`` of this step."""
        commands = super().act(state, goal, previous)
        self.carried.append(dict(self._sent))
        return commands


def test_a_20_deep_chain_gives_every_rank_a_whole_window():
    limits = VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
    chain = chain_formation('chain20', 20, lambda rank: 'left' if rank % 2 else 'right', 24.0,
                            math.radians(150.0))
    models = os.path.join(ROOT, 'models')
    controller = RecordingController(chain, limits, models, model_follower_layout(models))
    states = run_formation(chain, (50.0, 450.0), controller, limits, 40)
    assert len(states) == 41 and controller.plan_entries_missing == 0
    # Each command of step k carries the leader's plan from step k on, one entry shorter per
    # rank: the deepest rank's still holds the window of step k + 1 for a joining vessel's
    # rank but one.
    for k, carried in enumerate(controller.carried):
        for rank, (origin, entries) in carried.items():
            assert origin == k and len(entries) == HORIZON + 20 - min(rank, k), (k, rank)
    # A plan sized for PLAN_RELAY ranks (the leader not knowing the depth) leaves the ranks
    # past it short.
    short = RecordingController(chain, limits, models, model_follower_layout(models),
                                plan_length=LENGTH)
    run_formation(chain, (50.0, 450.0), short, limits, 40)
    assert short.plan_entries_missing > 0
