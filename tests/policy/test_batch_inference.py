"""Batched inference equals the single-vessel path bit for bit (no rclpy).

A fleet host answers its followers of one role with one observation array and one actor
call (``rollout.follower_actions`` on ``(B, 4)`` states, through
``VesselController.follower_commands``); a policy node alone answers with
``rollout.vessel_command``. Both must give the same bits, and a single row must give what
the shipped TorchScript file's own ``forward`` gives, so that the offline evaluator's
results stay what they were.
"""

import json
import os

import numpy as np
import torch
from usv_formation import kinematics, mdp
from usv_policy.actor import load_actors, ROLES
from usv_policy.rollout import follower_actions, vessel_command

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, 'models')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
# Batch sizes around BLAS's blocking (rows of 4, 8, 16) and a 48-vessel fleet's.
SIZES = (1, 2, 3, 5, 8, 13, 16, 17, 31, 48)


def shipped_layout():
    with open(os.path.join(MODELS, 'left.json'), encoding='utf-8') as stream:
        return json.load(stream)['observation_layout']['name']


def test_a_batch_gives_each_row_the_bits_of_the_row_alone_and_of_the_shipped_file():
    actors = load_actors(MODELS, shipped_layout(), LIMITS)
    rng = np.random.default_rng(7)
    for role in ROLES:
        actor = actors[role]
        planning = actor.layout.followed_plan_horizon > 0
        for size in SIZES:
            obs = rng.normal(scale=2.0, size=(size, actor.layout.size))
            action, plan = actor.evaluate(obs, plan=planning)
            rows = torch.from_numpy(obs.astype(np.float32))
            for i in range(size):
                alone, alone_plan = actor.evaluate(obs[i], plan=planning)
                assert np.array_equal(action[i], alone), (role, size, i)
                with torch.no_grad():
                    shipped = actor.module(rows[i]).numpy().astype(np.float64)
                assert np.array_equal(alone, shipped), (role, size, i)
                if planning:
                    assert np.array_equal(plan[i], alone_plan), (role, size, i)
                    with torch.no_grad():
                        shipped = actor.module.plan(rows[i]).numpy().astype(np.float64)
                    assert np.array_equal(alone_plan, shipped), (role, size, i)


def test_batched_follower_actions_equal_the_policy_node_path():
    layout = shipped_layout()
    actors = load_actors(MODELS, layout, LIMITS)
    planning = mdp.follower_layout(layout).followed_plan_horizon > 0
    turns = mdp.follower_layout(layout).plan_horizon or mdp.PLAN_HORIZON
    rng = np.random.default_rng(11)
    for role in ('left', 'right'):
        for size in SIZES:
            own = np.column_stack([rng.uniform(0, 500, (size, 2)), rng.uniform(1, 9, size),
                                   rng.uniform(-4, 4, size)])
            followed = own + np.column_stack([rng.normal(0, 30, (size, 2)),
                                              rng.normal(0, 0.5, size),
                                              rng.normal(0, 1, size)])
            distance, angle = rng.uniform(10, 80, size), rng.uniform(0.2, 3.1, size)
            plans = rng.uniform(-0.07, 0.07, (size, turns))
            ahead = rng.uniform(-0.1, 0.1, (size, turns))
            action, plan = follower_actions(actors[role], role, own, followed, distance, angle,
                                            LIMITS, layout, plans, ahead, planning)
            for i in range(size):
                own_plan = [] if planning else None
                alone = vessel_command(actors[role], role, own[i], followed[i],
                                       slot=(float(distance[i]), float(angle[i])),
                                       limits=LIMITS, follower_layout=layout,
                                       leader_plan=plans[i], followed_own_plan=ahead[i],
                                       own_plan=own_plan)
                assert (float(action[i, 0]), float(action[i, 1])) == alone, (role, size, i)
                if planning:
                    assert np.array_equal(plan[i], own_plan[0]), (role, size, i)


def test_a_batch_of_observations_equals_the_observations_alone():
    rng = np.random.default_rng(3)
    for name in mdp.FOLLOWER_LAYOUTS:
        layout = mdp.follower_layout(name)
        count = 13
        own = rng.normal(scale=100.0, size=(count, 4))
        followed = rng.normal(scale=100.0, size=(count, 4))
        distance, angle = rng.uniform(10, 80, count), rng.uniform(-3.1, 3.1, count)
        plans = rng.normal(size=(count, mdp.PLAN_HORIZON))
        ahead = rng.normal(size=(count, mdp.PLAN_HORIZON))
        extra = {}
        if layout.plan_horizon:
            extra['leader_plan'] = plans
        if layout.followed_plan_horizon:
            extra['followed_own_plan'] = ahead
        batch = mdp.follower_observation(own, followed, 1.0, distance, angle, 5.0, name,
                                         **extra)
        assert batch.shape == (count, layout.size)
        for i in range(count):
            alone = mdp.follower_observation(own[i], followed[i], 1.0, float(distance[i]),
                                             float(angle[i]), 5.0, name,
                                             **{key: value[i] for key, value in extra.items()})
            assert np.array_equal(batch[i], alone), (name, i)
