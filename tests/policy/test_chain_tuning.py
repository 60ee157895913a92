"""Chain tuning against the core, the evaluator and itself.

Its torch eq. (1) and observations equal the core's, its rollout equals the evaluator's, and
a short run descends, exports loadable actors and resumes exactly.
"""

import dataclasses
import filecmp
import json
import math
import multiprocessing
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest
import torch
from usv_formation import kinematics, mdp, metrics
from usv_formation.formation import load_formation
from usv_policy import chain_tuning, report
from usv_policy.actor import (Actor, ExportedActor, load_actor, load_actors, PlanPredictor,
                              split_state_dict)
from usv_policy.rollout import DdpgController, run_formation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, 'models')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))


def random_states(rng, shape):
    state = np.empty(shape + (4,))
    state[..., :2] = rng.uniform(-300.0, 300.0, shape + (2,))
    state[..., 2] = rng.uniform(1.0, 9.0, shape)
    state[..., 3] = rng.uniform(-np.pi, np.pi, shape)
    return state


def test_torch_step_is_the_cores_eq_1():
    rng = np.random.default_rng(0)
    state = random_states(rng, (64, 3))
    accel = rng.uniform(-3.0, 3.0, (64, 3))
    turn_rate = rng.uniform(-0.3, 0.3, (64, 3))
    bounds = kinematics.action_bounds([True, False, False], LIMITS)
    expected = kinematics.step(state, accel, turn_rate, bounds, LIMITS.sample_time)
    tensors = {name: torch.as_tensor(np.minimum(getattr(bounds, name), 1e30))
               for name in ('accel_max', 'turn_rate_max', 'speed_min', 'speed_max')}
    got = chain_tuning.step(torch.as_tensor(state), torch.as_tensor(accel),
                            torch.as_tensor(turn_rate), type('B', (), tensors),
                            LIMITS.sample_time)
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize('layout', sorted(mdp.FOLLOWER_LAYOUTS))
def test_torch_observation_is_the_cores(layout):
    rng = np.random.default_rng(1)
    own, followed, previous = (random_states(rng, (200,)) for _ in range(3))
    side = rng.choice([-1.0, 1.0], 200)
    distance = rng.uniform(20.0, 50.0, 200)
    angle = rng.uniform(2.0, 3.0, 200)
    plan, ahead = rng.uniform(-0.1, 0.1, (2, 200, mdp.PLAN_HORIZON))
    expected = mdp.follower_observation(own, followed, side, distance, angle,
                                        LIMITS.formation_speed, layout, previous,
                                        LIMITS.sample_time, plan, ahead)
    got = chain_tuning.follower_observation(
        *(torch.as_tensor(a) for a in (own, followed, side, distance, angle)),
        LIMITS.formation_speed, layout, torch.as_tensor(previous), LIMITS.sample_time,
        torch.as_tensor(plan), torch.as_tensor(ahead))
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=1e-9)


def shipped_rollout(formation, dtype=torch.float64):
    layout = chain_tuning.model_follower_layout(MODELS)
    leader = load_actor(MODELS, 'leader', layout, LIMITS)
    sources = {role: load_actor(MODELS, role, layout, LIMITS)
               for role in chain_tuning.FOLLOWER_ROLES}
    followers = {role: chain_tuning.trainable_actor(source) for role, source in sources.items()}
    predictors = {role: chain_tuning.trainable_predictor(
        source, followers[role].obs_scale, mdp.PLAN_HORIZON, LIMITS.follower_turn_rate_max)
        for role, source in sources.items()}
    return chain_tuning.ChainRollout(formation, LIMITS, leader.module, followers, layout, dtype,
                                     predictors=predictors, leader_ease_out_s=leader.ease_out_s)


def roll_as_the_evaluator(rollout, formation, goal, models):
    """Run ``rollout`` and the evaluator on one run; check the states agree; return both."""
    controller = DdpgController(formation, LIMITS, models,
                                chain_tuning.model_follower_layout(models))
    expected = run_formation(formation, goal, controller, LIMITS, 300)
    with torch.no_grad():
        states, active = rollout.run(
            torch.as_tensor(formation.initial_state())[None],
            torch.as_tensor(formation.topology().distance[1:])[None],
            torch.as_tensor(formation.topology().angle[1:])[None],
            torch.tensor([goal], dtype=torch.float64), len(expected) + 5, 5.0)
    counted = int(active[:, 0].sum())
    assert counted == len(expected)
    np.testing.assert_allclose(states[:counted, 0].numpy(), expected, rtol=0, atol=1e-4)
    return expected, states[:counted], active[:counted]


def test_rollout_is_the_evaluators_run():
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case2.yaml'))
    goal = (480.0, 300.0)
    rollout = shipped_rollout(formation)
    expected, states, active = roll_as_the_evaluator(rollout, formation, goal, MODELS)
    counted = len(expected)
    distance_error, angle_error = rollout.errors(
        states[:counted, 0], torch.as_tensor(formation.topology().distance[1:]),
        torch.as_tensor(formation.topology().angle[1:]))
    core_distance, core_angle = metrics.follower_errors(formation, expected)
    np.testing.assert_allclose(distance_error.numpy(), core_distance, atol=1e-4)
    np.testing.assert_allclose(angle_error.numpy(), core_angle, atol=1e-6)
    # The 'bar' objective is the evaluator's score of the run.
    config = chain_tuning.ChainTuningConfig(objective='bar', angle_scale_deg=2.0)
    followers = metrics.summarize_run(formation, expected, goal, LIMITS)['followers'].values()
    score = np.mean([f['mean_abs_distance_error_m'] ** 2
                     + (f['mean_abs_angle_error_deg'] / 2.0) ** 2 for f in followers])
    loss = chain_tuning.chain_loss(distance_error[:, None], angle_error[:, None],
                                   active[:counted, :1], config, smooth=0.0)
    assert float(loss) == pytest.approx(score, rel=1e-5)


FOLLOWED_PLAN = 'relative_plan_slot_followed_plan'


def planning_followers(source_models, seed=0):
    """Both follower actors of ``source_models`` widened to FOLLOWED_PLAN, with predictors.

    Random weights on the followed vessel's plan and in the predictors' last layer make the
    plans steer the vessels behind.
    """
    torch.manual_seed(seed)
    source_layout = chain_tuning.model_follower_layout(source_models)
    followers, predictors = {}, {}
    for role in chain_tuning.FOLLOWER_ROLES:
        widened = chain_tuning.trainable_actor(
            load_actor(source_models, role, source_layout, LIMITS), FOLLOWED_PLAN, 10.0)
        predictor = PlanPredictor(widened.obs_scale, mdp.PLAN_HORIZON,
                                  LIMITS.follower_turn_rate_max)
        with torch.no_grad():
            widened.net[0].weight[:, -mdp.PLAN_HORIZON:] = torch.randn(
                widened.net[0].out_features, mdp.PLAN_HORIZON) * 0.2
            predictor.net[-1].weight.normal_(0.0, 0.3)
        followers[role], predictors[role] = widened, predictor
    return followers, predictors


def test_a_followed_plan_rollout_is_the_evaluators_run(tmp_path):
    # Every follower predicts its own next turns and the vessel behind observes them: the
    # torch rollout and the evaluator (the exported files' plan method) must agree.
    followers, predictors = planning_followers(MODELS)
    chain_tuning.export(followers, MODELS, str(tmp_path), {'test': True}, FOLLOWED_PLAN,
                        predictors)
    meta = json.loads((tmp_path / 'right.json').read_text())
    assert meta['observation_layout']['name'] == FOLLOWED_PLAN
    assert meta['plan_output']['horizon'] == mdp.PLAN_HORIZON
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case3.yaml'))
    goal = (50.0, 50.0)
    leader = load_actor(MODELS, 'leader', FOLLOWED_PLAN, LIMITS).module
    rollout = chain_tuning.ChainRollout(formation, LIMITS, leader, followers, FOLLOWED_PLAN,
                                        torch.float64, predictors=predictors)
    expected = roll_as_the_evaluator(rollout, formation, goal, str(tmp_path))[0]
    # The same actors seeing the leader's plan in place of every follower's own move apart.
    leaders_only = chain_tuning.ChainRollout(formation, LIMITS, leader, followers,
                                             FOLLOWED_PLAN, torch.float64,
                                             predictors=predictors)
    leaders_only.followed_is_leader = torch.ones_like(leaders_only.followed_is_leader)
    with torch.no_grad():
        states, _ = leaders_only.run(
            torch.as_tensor(formation.initial_state())[None],
            torch.as_tensor(formation.topology().distance[1:])[None],
            torch.as_tensor(formation.topology().angle[1:])[None],
            torch.tensor([goal], dtype=torch.float64), len(expected) - 1, 5.0)
    assert np.abs(states[-1, 0, 3:].numpy() - expected[-1, 3:]).max() > 1.0


def test_the_plan_loss_scores_each_prediction_against_the_later_commands():
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case2.yaml'))
    followers, predictors = planning_followers(MODELS)
    leader = load_actor(MODELS, 'leader', FOLLOWED_PLAN, LIMITS).module
    rollout = chain_tuning.ChainRollout(formation, LIMITS, leader, followers, FOLLOWED_PLAN,
                                        torch.float64, predictors=predictors)
    rng = np.random.default_rng(3)
    samples, copies, count = 12, 3, 4
    horizon = mdp.PLAN_HORIZON
    turn = torch.as_tensor(rng.uniform(-0.1, 0.1, (samples, copies, count)), dtype=torch.float32)
    stepped = torch.ones(samples, copies)
    stepped[8:, 1] = 0.0
    # Perfect predictions: the commands of the next samples (beyond the run: anything).
    perfect = torch.zeros(samples, copies, count, horizon)
    for k in range(samples):
        for j in range(horizon):
            if k + 1 + j < samples:
                perfect[k, :, :, j] = turn[k + 1 + j]
    rollout.plan_records = list(zip(perfect, turn, stepped))
    assert float(rollout.plan_loss()) == 0.0
    # One wrong entry, by the bound, in a sample the copy still steps: one error of 1.
    wrong = perfect.clone()
    bound = LIMITS.follower_turn_rate_max
    wrong[2, 0, 1, 3] += bound
    rollout.plan_records = list(zip(wrong, turn, stepped))
    scored = count * sum(float(stepped[k + 1 + j, c]) for k in range(samples)
                         for j in range(horizon) for c in range(copies) if k + 1 + j < samples)
    assert float(rollout.plan_loss()) == pytest.approx(1.0 / scored, rel=1e-6)
    # ... and one about a sample the copy no longer steps costs nothing.
    unscored = perfect.clone()
    unscored[7, 1, 0, 2] += bound
    rollout.plan_records = list(zip(unscored, turn, stepped))
    assert float(rollout.plan_loss()) == 0.0


@pytest.fixture(scope='module')
def relative_models(tmp_path_factory):
    """Return a 'relative' actor set: the shipped one, or it without its plan inputs."""
    if chain_tuning.model_follower_layout(MODELS) == 'relative':
        return MODELS
    out = tmp_path_factory.mktemp('relative')
    layout = mdp.follower_layout('relative')
    for role in ('leader', 'left', 'right'):
        meta = json.loads(open(os.path.join(MODELS, f'{role}.json'), encoding='utf-8').read())
        module = torch.jit.load(os.path.join(MODELS, f'{role}.pt'))
        if role != 'leader':
            state = state_of(MODELS, role)
            state['net.0.weight'] = state['net.0.weight'][:, :layout.size]
            state['obs_scale'] = state['obs_scale'][:layout.size]
            module = torch.jit.script(ExportedActor.from_state_dict(state))
            meta['observation_layout'] = layout.as_dict()
            meta.pop('plan_output', None)
        module.save(str(out / f'{role}.pt'))
        (out / f'{role}.json').write_text(json.dumps(meta))
    return str(out)


def test_the_leader_leaves_its_turning_circle_in_the_rollout_as_in_the_evaluator():
    # At case1's start (303, 196) lies inside the leader's right turning circle: turning
    # towards it at once would circle it (tests/core), holding course first reaches it.
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case1.yaml'))
    goal = (303.0, 196.0)
    assert mdp.goal_inside_turning_circle(formation.initial_state()[0], *goal,
                                          LIMITS.leader_turn_rate_max, LIMITS.sample_time)
    expected = roll_as_the_evaluator(shipped_rollout(formation), formation, goal, MODELS)[0]
    assert mdp.goal_distance(expected[-1, 0], *goal) <= 5.0
    assert len(expected) < 300


def test_a_rollout_behind_a_leader_that_eases_out_is_the_evaluators_run(tmp_path):
    # The export records the ease-out time in leader.json, where the evaluator's leader (the
    # nodes') reads it; chain tuning passes the same time to its rollouts.
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case2.yaml'))
    goal = (480.0, 300.0)
    rollout = shipped_rollout(formation)
    layout = chain_tuning.model_follower_layout(MODELS)
    leader_paths = {}
    for ease in (0.0, 24.0):
        out = str(tmp_path / f'ease{ease:g}')
        chain_tuning.export(rollout.followers, MODELS, out, {'test': True}, layout,
                            rollout.predictors, ease)
        assert load_actor(out, 'leader', layout, LIMITS).ease_out_s == ease
        rollout.leader_ease_out_s = ease
        leader_paths[ease] = roll_as_the_evaluator(rollout, formation, goal, out)[0][:, 0]
    # Eased, the leader leaves its turn towards 480,300 on another path.
    common = min(len(path) for path in leader_paths.values())
    assert np.abs(leader_paths[24.0][:common, :2] - leader_paths[0.0][:common, :2]).max() > 1.0


def test_a_plan_layout_rollout_is_the_evaluators_run(tmp_path, relative_models):
    # 'relative' actors widened to the leader plan, with random weights on the plan inputs
    # so that the plan steers them: torch rollout and evaluator must see the same plan.
    torch.manual_seed(0)
    leader = load_actor(relative_models, 'leader', 'relative', LIMITS).module
    followers = {}
    for role in chain_tuning.FOLLOWER_ROLES:
        source = load_actor(relative_models, role, 'relative', LIMITS)
        widened = chain_tuning.trainable_actor(source, 'relative_plan', 10.0)
        observation = torch.randn(5, 7)
        with torch.no_grad():
            plan = torch.randn(5, mdp.PLAN_HORIZON) * 0.05
            np.testing.assert_array_equal(
                widened(torch.cat([observation, plan], 1)).numpy(),
                source.module(observation).numpy())
            widened.net[0].weight[:, 7:] = torch.randn(widened.net[0].out_features,
                                                       mdp.PLAN_HORIZON) * 0.2
        followers[role] = widened
    chain_tuning.export(followers, relative_models, str(tmp_path), {'test': True},
                        'relative_plan')
    meta = json.loads((tmp_path / 'left.json').read_text())
    assert meta['observation_layout']['name'] == 'relative_plan'
    assert meta['widened_inputs'] == list(mdp.follower_layout('relative_plan').fields[7:])
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case3.yaml'))
    goal = (50.0, 50.0)
    rollout = chain_tuning.ChainRollout(formation, LIMITS, leader, followers, 'relative_plan',
                                        torch.float64)
    expected = roll_as_the_evaluator(rollout, formation, goal, str(tmp_path))[0]
    unplanned = run_formation(formation, goal, DdpgController(
        formation, LIMITS, relative_models, 'relative'), LIMITS, 300)
    # Over the run, not at its end: followers that hold their slots converge to the same
    # end state whatever steered them on the way.
    common = min(len(expected), len(unplanned))
    assert np.abs(expected[:common, 1:] - unplanned[:common, 1:]).max() > 1.0


def test_widened_slot_inputs_start_silent_at_order_one_gains(relative_models):
    source = load_actor(relative_models, 'left', 'relative', LIMITS)
    widened = chain_tuning.trainable_actor(source, 'relative_plan_slot', 10.0)
    added = widened.obs_scale[7:].tolist()
    assert added[:mdp.PLAN_HORIZON] == [10.0] * mdp.PLAN_HORIZON
    assert added[mdp.PLAN_HORIZON:] == pytest.approx([1 / 30.0, 1 / math.pi])
    observation = torch.randn(5, 7)
    inputs = torch.cat([observation, torch.randn(5, mdp.PLAN_HORIZON) * 0.05,
                        torch.tensor([[35.0, 2.6]]).expand(5, 2)], 1)
    with torch.no_grad():
        np.testing.assert_array_equal(widened(inputs).numpy(),
                                      source.module(observation).numpy())


def test_a_slot_input_gain_keeps_the_function_and_scales_the_slot_inputs(relative_models):
    source = load_actor(relative_models, 'left', 'relative', LIMITS)
    plain = chain_tuning.trainable_actor(source, 'relative_plan_slot', 10.0)
    with torch.no_grad():
        # Slot weights of a tuned actor, so that the division has something to divide.
        plain.net[0].weight[:, -2:] = torch.randn(plain.net[0].weight.shape[0], 2)
    tuned = Actor(source.path, source.metadata, mdp.follower_layout('relative_plan_slot'),
                  plain)
    gained = chain_tuning.trainable_actor(tuned, None, 10.0, slot_input_gain=10.0)
    assert gained.obs_scale[-2:].tolist() == pytest.approx([1 / 3.0, 10 / math.pi])
    assert torch.equal(gained.obs_scale[:-2], plain.obs_scale[:-2])
    inputs = torch.cat([torch.randn(5, 7), torch.randn(5, mdp.PLAN_HORIZON) * 0.05,
                        torch.tensor([[35.0, 2.6]]).expand(5, 2)], 1)
    with torch.no_grad():
        np.testing.assert_allclose(gained(inputs).numpy(), plain(inputs).numpy(), atol=1e-6)
        assert not torch.equal(gained.net[0].weight, plain.net[0].weight)


def training_batch(config, num_envs, seed):
    """Return ``config``'s training formation and one batch of its episodes."""
    formation = load_formation(os.path.join(ROOT, config.formation))
    envs = chain_tuning.TrainingFormation(
        chain_tuning.episode_options(dataclasses.replace(config, num_envs=num_envs),
                                     'relative'),
        formation, LIMITS, np.random.default_rng(seed))
    return formation, chain_tuning.draw_episodes(envs)


def test_a_batch_rolls_every_copy_as_alone_while_it_counts():
    # Copies stop being stepped where their leaders arrive, at different samples: the rows
    # still stepped must stay each copy's own, and a stopped copy must keep its state. (The
    # actors compute in float32, whose rounding depends a little on the batch's size.)
    config = chain_tuning.ChainTuningConfig(max_steps=60)
    formation, (state, distance, angle, goal) = training_batch(config, 6, 7)
    goal[:3] = state[:3, 0, :2] + torch.tensor([[60.0, 0.0], [0.0, 120.0], [-90.0, -90.0]])
    rollout = shipped_rollout(formation, torch.float64)
    batch = [t.double() for t in (state, distance, angle, goal)]
    with torch.no_grad():
        states, active = rollout.run(*batch, config.max_steps, config.goal_tolerance)
        lengths = active.sum(0).long()
        assert len(set(lengths.tolist())) >= 3 and int(lengths.min()) < config.max_steps
        for copy in range(len(goal)):
            alone, alone_active = rollout.run(*(t[copy:copy + 1] for t in batch),
                                              config.max_steps, config.goal_tolerance)
            counted = int(lengths[copy])
            assert int(alone_active.sum()) == counted
            np.testing.assert_allclose(states[:counted, copy].numpy(),
                                       alone[:counted, 0].numpy(), rtol=0, atol=1e-4)
            if counted <= config.max_steps:
                # One sample past the last counted one, the copy stops moving.
                assert not torch.equal(states[counted, copy], states[counted - 1, copy])
                assert torch.equal(states[counted:, copy],
                                   states[counted:counted + 1, copy].expand_as(
                                       states[counted:, copy]))


def test_a_layout_that_does_not_extend_the_source_is_refused(relative_models):
    source = load_actor(relative_models, 'left', 'relative', LIMITS)
    with pytest.raises(ValueError, match="cannot be widened to 'paper'"):
        chain_tuning.trainable_actor(source, 'paper')


def test_the_state_gradient_clip_bounds_what_flows_back_through_time():
    config = chain_tuning.ChainTuningConfig(max_steps=30)
    formation, batch = training_batch(config, 4, 4)

    def gradient(clip):
        rollout = shipped_rollout(formation, torch.float32)
        rollout.state_grad_clip = clip
        chain_tuning.batch_loss(rollout, batch, config)[0].backward()
        return torch.cat([p.grad.flatten() for module in rollout.followers.values()
                          for p in module.parameters()])

    unclipped = gradient(0.0)
    assert torch.equal(gradient(1e30), unclipped)
    assert float(gradient(1e-6).norm()) < 1e-3 * float(unclipped.norm())


def test_the_chain_gradient_scale_scales_what_a_follower_passes_to_the_vessel_ahead():
    config = chain_tuning.ChainTuningConfig(
        formation='params/formations/training_echelons.yaml', max_steps=20)
    formation, batch = training_batch(config, 3, 5)
    topology = formation.topology()
    columns = list(topology.follower_index)
    first_rank = [n for n in columns if topology.followed[n] == 0]
    behind = [columns.index(n) for n in columns if topology.followed[n] in first_rank]
    batch = [t.double() for t in batch]

    def run(scale):
        # The first rank's start states, whose only way into the ranks behind is as the
        # vessels they follow.
        start = batch[0].clone().requires_grad_(True)
        rollout = shipped_rollout(formation, torch.float64)
        rollout.chain_gradient_scale = scale
        states, _ = rollout.run(start, *batch[1:], config.max_steps, config.goal_tolerance)
        distance_error, angle_error = rollout.errors(states, batch[1], batch[2])
        (distance_error[:, :, behind].sum() + angle_error[:, :, behind].sum()).backward()
        return states.detach(), start.grad[:, first_rank]

    states, whole = run(1.0)
    assert float(whole.abs().max()) > 1e-3
    for scale in (0.5, 0.0):
        scaled_states, scaled = run(scale)
        assert torch.equal(scaled_states, states)
        torch.testing.assert_close(scaled, scale * whole, rtol=1e-9, atol=1e-12)


def test_gradient_steps_lower_the_loss_of_a_batch():
    config = chain_tuning.ChainTuningConfig(max_steps=30, loss_start=5)
    formation, batch = training_batch(config, 8, 4)
    rollout = shipped_rollout(formation, torch.float32)
    parameters = [p for module in rollout.followers.values() for p in module.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=1e-4)
    losses = []
    for _ in range(15):
        states, active = rollout.run(*batch, config.max_steps, config.goal_tolerance)
        loss = chain_tuning.chain_loss(*rollout.errors(states, batch[1], batch[2]), active,
                                       config)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.9 * losses[0]


def tune(tmp_path, name, *overrides):
    return chain_tuning.main([
        '--config', os.path.join(ROOT, 'params', 'chain_tuning.yaml'),
        '--set', f'init_from={MODELS}', '--set', f'export_dir={tmp_path / name}',
        '--set', f'checkpoint_dir={tmp_path / "checkpoints"}', '--set', f'run_name={name}',
        '--set', 'num_envs=4', '--set', 'max_steps=20', '--set', 'iterations=4',
        '--set', 'checkpoint_every=2', '--set', 'workers=1', *overrides])


def state_of(directory, role):
    """Return the actor's tensors (without a plan predictor's) of a file in ``directory``."""
    layout = chain_tuning.model_follower_layout(str(directory))
    module = load_actor(str(directory), role, layout, LIMITS).module
    return split_state_dict(module.state_dict())[0]


def test_short_run_exports_tuned_followers_and_the_same_leader(tmp_path):
    # Without selection: the last iteration's followers.
    assert tune(tmp_path, 'smoke', '--set', 'validation_envs=0') == 0
    out = tmp_path / 'smoke'
    actors = load_actors(str(out), chain_tuning.model_follower_layout(MODELS), LIMITS)
    assert set(actors) == {'leader', 'left', 'right'}
    assert filecmp.cmp(out / 'leader.pt', os.path.join(MODELS, 'leader.pt'), shallow=False)
    for role in chain_tuning.FOLLOWER_ROLES:
        tuned, source = state_of(out, role), state_of(MODELS, role)
        assert not torch.equal(tuned['net.4.weight'], source['net.4.weight'])
        torch.testing.assert_close(tuned['obs_scale'], source['obs_scale'])
        meta = json.loads((out / f'{role}.json').read_text())
        assert meta['chain_tuning']['iterations'] == 4
        assert meta['chain_tuning']['source'] == MODELS
        assert 'evaluation' not in meta and meta['training_config']['seed'] == 3
    history = np.load(tmp_path / 'checkpoints' / 'smoke' / 'history.npy')
    # The plan loss follows the three columns where the followers predict their own turns.
    planned = mdp.follower_layout(chain_tuning.model_follower_layout(MODELS))
    assert history.shape == (4, 4 if planned.followed_plan_horizon else 3)
    assert np.isfinite(history).all()
    written = report.plot_chain_runs([str(tmp_path / 'checkpoints' / 'smoke')],
                                     str(tmp_path / 'figures'), window=2)
    assert [os.path.basename(p) for p in written] == ['stage4_chain.png']
    assert os.path.getsize(written[0]) > 0


def test_selection_exports_the_followers_of_the_best_validation_score(tmp_path):
    # A learning rate far too large makes every step worse than the source actors.
    assert tune(tmp_path, 'wild', '--set', 'lr=0.05', '--set', 'validation_envs=8',
                '--set', 'validate_every=2') == 0
    record = json.loads((tmp_path / 'wild' / 'left.json').read_text())['chain_tuning']
    scores = dict(record['validation']['scores'])
    assert sorted(scores) == [0, 2, 4]
    assert record['validation']['exported_iteration'] == min(scores, key=scores.get) == 0
    layout = chain_tuning.model_follower_layout(MODELS)
    for role in chain_tuning.FOLLOWER_ROLES:
        # The whole file, a plan predictor's tensors too: those of the selected iteration.
        tuned, source = (load_actor(str(directory), role, layout, LIMITS).module.state_dict()
                         for directory in (tmp_path / 'wild', MODELS))
        assert tuned.keys() == source.keys()
        for key in source:
            torch.testing.assert_close(tuned[key], source[key], rtol=0, atol=0)


@pytest.mark.parametrize('layout', ['relative_plan', 'relative_plan_slot'])
def test_a_run_widened_from_relative_actors_exports_actors_of_the_wider_layout(
        tmp_path, relative_models, layout):
    assert tune(tmp_path, 'plan', '--set', f'init_from={relative_models}',
                '--set', f'follower_layout={layout}') == 0
    actors = load_actors(str(tmp_path / 'plan'), layout, LIMITS)
    slot_scales = [1 / 30.0, 1 / math.pi] if layout == 'relative_plan_slot' else []
    for role in chain_tuning.FOLLOWER_ROLES:
        scale = actors[role].module.state_dict()['obs_scale']
        assert scale.tolist() == pytest.approx([5.0] * 7 + [10.0] * mdp.PLAN_HORIZON
                                               + slot_scales)
        assert actors[role].metadata['chain_tuning']['config']['follower_layout'] == layout
        assert actors[role].metadata['widened_inputs'] == list(
            mdp.follower_layout(layout).fields[7:])
    with pytest.raises(ValueError, match=layout):
        load_actors(str(tmp_path / 'plan'), 'relative', LIMITS)


def tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, name, *overrides):
    """Run :func:`tune` with Ctrl-C pressed in its third iteration; return its exit code."""
    summarize = chain_tuning.summarize_batch
    calls = []

    def interrupt_at_the_third_iteration(*args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return summarize(*args)

    monkeypatch.setattr(chain_tuning, 'summarize_batch', interrupt_at_the_third_iteration)
    try:
        return tune(tmp_path, name, *overrides)
    finally:
        monkeypatch.setattr(chain_tuning, 'summarize_batch', summarize)


ECHELONS = os.path.join(ROOT, 'params', 'formations', 'training_echelons.yaml')


def test_alternate_formations_are_rolled_out_in_turn(tmp_path, monkeypatch):
    run = chain_tuning.ChainRollout.run
    followers_rolled = []

    def counting_run(rollout, state, *args):
        followers_rolled.append(state.shape[1] - 1)
        return run(rollout, state, *args)

    monkeypatch.setattr(chain_tuning.ChainRollout, 'run', counting_run)
    # training_diamond has 7 followers, training_echelons 6.
    assert tune(tmp_path, 'turns', '--set', f'alternate_formations=[{ECHELONS}]',
                '--set', 'validation_envs=0') == 0
    assert followers_rolled == [7, 6, 7, 6]


def assert_same_followers(expected, actual):
    """Assert that the follower actors exported to two directories are equal to the bit."""
    for role in chain_tuning.FOLLOWER_ROLES:
        want, got = state_of(expected, role), state_of(actual, role)
        for key in want:
            torch.testing.assert_close(got[key], want[key], rtol=0, atol=0)


@pytest.mark.parametrize('overrides', [
    (), ('--set', 'alternate_formations=[]'),
    # Stopped at iteration 2, the mean of two iterates goes on with two more.
    ('--set', 'weight_average_start=1', '--set', 'weight_average_every=1'),
    # The stored hard episodes, and the draws that replay them, go on from the checkpoint.
    ('--set', 'hard_replay_fraction=0.5', '--set', 'alternate_formations=[]')])
def test_resume_after_ctrl_c_continues_exactly(tmp_path, monkeypatch, overrides):
    assert tune(tmp_path, 'whole', *overrides) == 0
    whole = torch.load(tmp_path / 'checkpoints' / 'whole' / 'latest.pt', weights_only=False)
    stored = sum(0 if state['episodes'] is None else len(state['episodes'][0])
                 for state in whole['hard_replays'])
    # Short runs from the shipped actors leave followers outside: there is something to replay.
    assert (stored > 0) == ('hard_replay_fraction=0.5' in overrides)
    assert tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, 'split',
                                                   *overrides) == 130
    checkpoint = tmp_path / 'checkpoints' / 'split' / 'latest.pt'
    assert torch.load(checkpoint, weights_only=False)['iteration'] == 2
    assert chain_tuning.main(['--resume', str(checkpoint),
                              '--set', f'export_dir={tmp_path / "resumed"}']) == 0
    assert_same_followers(tmp_path / 'whole', tmp_path / 'resumed')


def test_weight_averaging_exports_the_mean_of_the_iterates_from_its_start(
        tmp_path, monkeypatch):
    # Every checkpoint holds its iteration's followers and plan predictors: record them.
    save = torch.save
    iterates = {}

    def recording_save(state, path, *args, **kwargs):
        if isinstance(state, dict) and 'iteration' in state:
            iterates[state['iteration']] = {
                role: {'actor': {k: v.clone() for k, v in state[role].items()},
                       'predictor': {k: v.clone() for k, v in
                                     (state.get('predictors') or {}).get(role, {}).items()}}
                for role in chain_tuning.FOLLOWER_ROLES}
        return save(state, path, *args, **kwargs)

    monkeypatch.setattr(torch, 'save', recording_save)
    assert tune(tmp_path, 'mean', '--set', 'checkpoint_every=1',
                '--set', 'weight_average_start=2', '--set', 'weight_average_every=1') == 0
    monkeypatch.setattr(torch, 'save', save)
    assert sorted(iterates) == [1, 2, 3, 4]
    layout = chain_tuning.model_follower_layout(MODELS)
    for role in chain_tuning.FOLLOWER_ROLES:
        actor, predictor = split_state_dict(
            load_actor(str(tmp_path / 'mean'), role, layout, LIMITS).module.state_dict())
        for part, exported in (('actor', actor), ('predictor', predictor)):
            assert exported.keys() == iterates[4][role][part].keys()
            for key, value in exported.items():
                mean = sum(iterates[i][role][part][key].double() for i in (2, 3, 4)) / 3
                torch.testing.assert_close(value.double(), mean, rtol=0, atol=1e-6)
        assert not torch.equal(actor['net.4.weight'], iterates[4][role]['actor']['net.4.weight'])
        record = json.loads((tmp_path / 'mean' / f'{role}.json').read_text())['chain_tuning']
        assert record['weight_average'] == {'start': 2, 'every': 1, 'iterates': 3}


def test_weight_averaging_of_the_last_iterate_alone_exports_it(tmp_path):
    assert tune(tmp_path, 'last') == 0
    assert tune(tmp_path, 'alone', '--set', 'weight_average_start=4',
                '--set', 'weight_average_every=2') == 0
    assert_same_followers(tmp_path / 'last', tmp_path / 'alone')


def worker_gradient(group, objective):
    """Return the loss and summed gradients of ``group``'s part of a batch of 5 episodes."""
    config = chain_tuning.ChainTuningConfig(max_steps=30, separation_m=12.0,
                                            objective=objective)
    formation, batch = training_batch(config, 5, 4)
    rollout = shipped_rollout(formation)
    rows = group.rows(5)
    loss = chain_tuning.batch_loss(rollout, tuple(tensor[rows].double() for tensor in batch),
                                   config, group.total)[0]
    parameters = [p for module in rollout.followers.values() for p in module.parameters()]
    loss.backward()
    group.sum_gradients(parameters)
    return float(group.total(loss.detach())), [p.grad for p in parameters]


WORKER_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
import torch
import test_chain_tuning
from usv_policy.chain_tuning import WorkerGroup
rank, rendezvous, objective, out = int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
group = WorkerGroup.join(rank, 2, rendezvous)
result = test_chain_tuning.worker_gradient(group, objective)
group.leave()
if rank == 0:
    torch.save(result, out)
"""


@pytest.mark.parametrize('objective', ['bar', 'samples'])
def test_two_workers_take_the_gradient_of_the_whole_batch(tmp_path, objective):
    # Worker processes of 3 and 2 of 5 episodes, joined as chain_tune joins them.
    script = tmp_path / 'worker.py'
    script.write_text(WORKER_SCRIPT)
    out = tmp_path / 'result.pt'
    workers = [subprocess.Popen([sys.executable, str(script), os.path.dirname(__file__),
                                 str(rank), str(tmp_path), objective, str(out)])
               for rank in range(2)]
    try:
        assert [worker.wait(timeout=300) for worker in workers] == [0, 0]
    finally:
        for worker in workers:
            worker.kill()
    loss, gradients = torch.load(out)
    expected_loss, expected = worker_gradient(chain_tuning.WorkerGroup(), objective)
    # The actors compute in float32, whose rounding depends a little on the batch's size.
    assert loss == pytest.approx(expected_loss, rel=1e-6)
    for got, want in zip(gradients, expected):
        assert float((got - want).norm()) <= 1e-4 * float(want.norm()) + 1e-9


def rendezvous_directories():
    return {name for name in os.listdir(tempfile.gettempdir()) if name.startswith('chain_tune-')}


def test_a_run_of_two_workers_resumes_exactly_and_stops_its_helper_on_ctrl_c(
        tmp_path, monkeypatch):
    before = rendezvous_directories()
    assert tune(tmp_path, 'whole2', '--set', 'workers=2') == 0
    assert tune(tmp_path, 'whole1') == 0
    histories = [np.load(tmp_path / 'checkpoints' / name / 'history.npy')
                 for name in ('whole1', 'whole2')]
    # The first step's loss is the same batch's, before either run has moved.
    assert histories[1][0, 0] == pytest.approx(histories[0][0, 0], rel=1e-5)
    assert tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, 'split2',
                                                   '--set', 'workers=2') == 130
    assert multiprocessing.active_children() == []
    checkpoint = tmp_path / 'checkpoints' / 'split2' / 'latest.pt'
    assert chain_tuning.main(['--resume', str(checkpoint),
                              '--set', f'export_dir={tmp_path / "resumed2"}']) == 0
    assert_same_followers(tmp_path / 'whole2', tmp_path / 'resumed2')
    assert rendezvous_directories() <= before


@pytest.mark.parametrize('override, named', [
    ('loss_start=50', 'loss_start'),
    ('init_from=/nonexistent/models', '/nonexistent/models'),
    ('angle_scale_deg=0', 'angle_scale_deg'),
    ('no_such_option=1', 'no_such_option'),
    ('follower_layout=planned', 'follower_layout'),
    ('follower_layout=paper', 'paper'),
    ('workers=0', 'workers'),
    ('workers=5', 'workers'),
    ('alternate_formations=[/nonexistent/chains.yaml]', '/nonexistent/chains.yaml'),
    ('infeasible_slot_weight=2', 'infeasible_slot_weight'),
    ('infeasible_slot_angle_share=-0.5', 'infeasible_slot_angle_share'),
    ('chain_gradient_scale=1.5', 'chain_gradient_scale'),
    ('bar_count_width=0', 'bar_count_width'),
    ('bar_window_start=1', 'bar_window_start'),
    (('objective=samples', 'bar_count_weight=0', 'bar_window_start=0.4'), 'bar_window_start'),
    # The recipe's count weight means nothing to the per-sample objective.
    ('objective=samples', 'bar_count_weight'),
    (('objective=samples', 'bar_count_weight=0', 'outlier_cap=2'), 'outlier_cap'),
    ('weight_average_start=5', 'weight_average_start'),
    ('hard_replay_fraction=1', 'hard_replay_fraction'),
    ('hard_replay_capacity=0', 'hard_replay_capacity'),
    ('slot_input_gain=0', 'slot_input_gain'),
    ('goal_band_fraction=1.5', 'goal_band_fraction'),
    ('goal_band_distance_m=[300.0, 150.0]', 'goal_band_distance_m'),
    ('goal_band_distance_m=200', 'goal_band_distance_m'),
    ('goal_band_bearing_deg=[30.0, 200.0]', 'goal_band_bearing_deg'),
    ('weight_average_every=0', 'weight_average_every'),
    # With the default of every 25th iteration no iterate of a 4-iteration run is averaged.
    ('weight_average_start=3', 'weight_average_every'),
])
def test_bad_options_are_refused_by_name(tmp_path, capsys, override, named):
    overrides = (override,) if isinstance(override, str) else override
    assert tune(tmp_path, 'bad', *(arg for o in overrides for arg in ('--set', o))) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / 'bad').exists()


def test_weight_averaging_and_validation_selection_are_refused_together(tmp_path, capsys):
    assert tune(tmp_path, 'bad', '--set', 'weight_average_start=2',
                '--set', 'weight_average_every=1', '--set', 'validation_envs=8') == 2
    assert 'weight_average_start' in capsys.readouterr().err
    assert not (tmp_path / 'bad').exists()


def test_a_missing_source_is_reported_once_before_helpers_start(tmp_path, capsys):
    assert tune(tmp_path, 'bad', '--set', 'workers=2',
                '--set', 'init_from=/nonexistent/models') == 2
    error = capsys.readouterr().err
    assert error.count('/nonexistent/models') == 1 and 'Traceback' not in error
    assert multiprocessing.active_children() == []


def test_the_outlier_cap_makes_errors_beyond_it_count_linearly():
    active = torch.ones(5, 1)
    # Followers 3 m and 1 m off at every sample; angles on their slots.
    distance = torch.tensor([3.0, 1.0]).expand(5, 1, 2)
    angle = torch.zeros(5, 1, 2)
    squared = chain_tuning.ChainTuningConfig(objective='bar')
    capped = dataclasses.replace(squared, outlier_cap=2.0)
    assert float(chain_tuning.chain_loss(distance, angle, active, squared, 0.0)) == (
        pytest.approx((9.0 + 1.0) / 2))
    assert float(chain_tuning.chain_loss(distance, angle, active, capped, 0.0)) == (
        pytest.approx((2 * 2.0 * 3.0 - 4.0 + 1.0) / 2))


def test_the_bar_count_adds_a_smooth_count_of_the_followers_outside_the_bar():
    active = torch.ones(5, 1)
    # Followers 0.2 m, 1 m and 3 m off at every sample; angles on their slots.
    distance = torch.tensor([0.2, 1.0, 3.0]).expand(5, 1, 3)
    angle = torch.zeros(5, 1, 3)
    squared = chain_tuning.ChainTuningConfig(objective='bar')
    counted = dataclasses.replace(squared, bar_count_weight=2.0, bar_count_width=0.1)
    count = (float(chain_tuning.chain_loss(distance, angle, active, counted, 0.0))
             - float(chain_tuning.chain_loss(distance, angle, active, squared, 0.0))) * 3 / 2.0
    # Inside on the angle (sigmoid(10) each): nearly 0, one half and nearly 1 outside.
    assert count == pytest.approx(0.5 + 1.0, abs=1e-3)
    # The count's gradient is at the bar's edge: next to none inside, none far outside.
    means = torch.tensor([[0.2, 1.0, 3.0], [0.0, 0.0, 0.0]], requires_grad=True)
    chain_tuning.soft_outside(means[:, None], 0.1).sum().backward()
    assert means.grad[0, 1] == pytest.approx(2.5, rel=1e-3)
    assert abs(float(means.grad[0, 0])) < 1e-2 and abs(float(means.grad[0, 2])) < 1e-6


def runs_of_8_and_4_steps():
    """``(active, distance, angle)`` of two copies, one follower each, off by the sample.

    One copy counts all 9 samples (its half starts at sample 4), the other 5 (at 2); each
    follower's distance error is the sample's number, its angle error 0.
    """
    active = torch.ones(9, 2)
    active[5:, 1] = 0.0
    distance = torch.arange(9.0)[:, None, None].expand(9, 2, 1)
    return active, distance, torch.zeros(9, 2, 1)


def test_a_window_start_replaces_the_half_of_each_run():
    active, distance, angle = runs_of_8_and_4_steps()
    config = chain_tuning.ChainTuningConfig(objective='bar')
    halves = torch.tensor([[4, 2]])
    assert float(chain_tuning.chain_loss(distance, angle, active, config, 0.0,
                                         window_start=halves)) == pytest.approx(
        float(chain_tuning.chain_loss(distance, angle, active, config, 0.0)))
    # From sample 1: means of 1..8 and of 1..4.
    assert float(chain_tuning.chain_loss(distance, angle, active, config, 0.0,
                                         window_start=1)) == pytest.approx(
        (4.5 ** 2 + 2.5 ** 2) / 2)


def test_the_bar_window_start_moves_where_each_runs_window_begins():
    active, distance, angle = runs_of_8_and_4_steps()
    config = chain_tuning.ChainTuningConfig(objective='bar', bar_window_start=0.25)
    # A quarter of 8 and of 4 steps in: means of 2..8 and of 1..4.
    assert float(chain_tuning.chain_loss(distance, angle, active, config, 0.0)) == (
        pytest.approx((5.0 ** 2 + 2.5 ** 2) / 2))
    half = dataclasses.replace(config, bar_window_start=0.5)
    assert float(chain_tuning.chain_loss(distance, angle, active, half, 0.0)) == (
        pytest.approx((6.0 ** 2 + 3.0 ** 2) / 2))


def episodes(rows, first=0):
    """Return a batch ``(state, distance, angle, goal)``, row ``i`` filled with ``first + i``."""
    number = torch.arange(float(first), float(first + rows))
    return (number[:, None, None].expand(rows, 3, 4), number[:, None].expand(rows, 2),
            number[:, None].expand(rows, 2), number[:, None].expand(rows, 2))


def test_hard_episodes_replay_the_last_stored_rows_in_place_of_the_first_drawn():
    store = chain_tuning.HardEpisodes(capacity=3)
    rng = np.random.default_rng(0)
    drawn = episodes(4)
    batch, fresh = store.mix(drawn, 0.5, rng)
    assert batch is drawn and fresh.tolist() == [True] * 4
    store.add(episodes(4, first=10), torch.tensor([True, False, True, True]))
    store.add(episodes(2, first=20), torch.tensor([False, True]))
    # Capacity 3: rows 12, 13 and 21 are kept, 10 pushed out.
    assert len(store) == 3 and store.episodes[3][:, 0].tolist() == [12.0, 13.0, 21.0]
    batch, fresh = store.mix(episodes(4, first=30), 0.5, rng)
    assert fresh.tolist() == [False, False, True, True]
    assert set(batch[0][:2, 0, 0].tolist()) <= {12.0, 13.0, 21.0}
    assert batch[1][2:, 0].tolist() == [32.0, 33.0]
    # Never more replayed than stored.
    assert store.mix(episodes(8), 0.75, rng)[1].tolist() == [False] * 3 + [True] * 5


def test_an_episode_is_hard_where_a_follower_in_a_holdable_slot_ends_outside_the_bar():
    # training_echelons: followers 5 and 6 (third ranks) fail the check at 45 m / 120 deg.
    rollout, distance, angle = echelon_slots(copies=4)
    active = torch.ones(11, 4)
    distance_error, angle_error = torch.zeros(11, 4, 6), torch.zeros(11, 4, 6)
    angle_error[5:, 0, 1] = math.radians(2.5)   # copy 0: outside over the second half
    angle_error[:5, 1, 1] = math.radians(30.0)  # copy 1: only before it
    distance_error[5:, 2, 0] = 0.9              # copy 2: inside
    distance_error[5:, 3, 5] = 3.0              # copy 3: in a slot no controller holds
    batch = (None, distance, angle, None)
    hard = chain_tuning.episodes_outside_bar(rollout, batch, distance_error, angle_error,
                                             active)
    assert hard.tolist() == [True, False, False, False]


def test_separation_penalty_counts_close_pairs_only():
    config = chain_tuning.ChainTuningConfig(separation_m=10.0, separation_weight=2.0)
    states = torch.zeros(2, 1, 3, 4)
    states[:, 0, 1, 0] = torch.tensor([5.0, 20.0])    # vessel 1: 5 m, then 20 m from vessel 0
    states[:, 0, 2, 0] = 100.0
    active = torch.ones(2, 1)
    penalty = chain_tuning.separation_penalty(states, active, config)
    assert float(penalty) == pytest.approx(2.0 * 0.25 / 2, rel=1e-4)
    off = chain_tuning.separation_penalty(states, active,
                                          dataclasses.replace(config, separation_m=0.0))
    assert float(off) == 0.0


def random_errors(objective, seed):
    """Return a config of ``objective`` and errors ``(6, 3, 2)``: 3 rollouts, 2 followers."""
    generator = torch.Generator().manual_seed(seed)
    distance, angle = (torch.rand(6, 3, 2, generator=generator) for _ in range(2))
    return (chain_tuning.ChainTuningConfig(objective=objective, loss_start=1), distance, angle,
            torch.ones(6, 3))


@pytest.mark.parametrize('objective', ['bar', 'samples'])
def test_a_follower_of_weight_zero_leaves_the_loss(objective):
    config, distance, angle, active = random_errors(objective, 0)
    loss = chain_tuning.chain_loss(distance, angle, active, config)
    ones = chain_tuning.chain_loss(distance, angle, active, config, weight=torch.ones(3, 2))
    assert float(ones) == pytest.approx(float(loss), rel=1e-6)
    weight = torch.tensor([[1.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    # Follower 1 of rollout 0 left out, in the 'bar' objective's count and the window alike.
    kept = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1)]
    alone = [chain_tuning.chain_loss(distance[:, k:k + 1, f:f + 1], angle[:, k:k + 1, f:f + 1],
                                     active[:, k:k + 1], config) for k, f in kept]
    weighted = chain_tuning.chain_loss(distance, angle, active, config, weight=weight)
    assert float(weighted) == pytest.approx(float(sum(alone)) / len(kept), rel=1e-5)


@pytest.mark.parametrize('objective', ['bar', 'samples'])
def test_a_follower_of_angle_weight_zero_counts_by_its_distance_error_alone(objective):
    config, distance, angle, active = random_errors(objective, 1)
    both = torch.ones(3, 2)
    assert float(chain_tuning.chain_loss(distance, angle, active, config,
                                         weight=torch.stack([both, both]))) == pytest.approx(
        float(chain_tuning.chain_loss(distance, angle, active, config, weight=both)), rel=1e-6)
    angle_weight = both.clone()
    angle_weight[0, 1] = 0.0
    weight = torch.stack([both, angle_weight])
    loss = chain_tuning.chain_loss(distance, angle, active, config, weight=weight)
    other_angle, other_distance = angle.clone(), distance.clone()
    other_angle[:, 0, 1] += 0.5
    other_distance[:, 0, 1] += 0.5
    assert float(chain_tuning.chain_loss(distance, other_angle, active, config,
                                         weight=weight)) == pytest.approx(float(loss), rel=1e-6)
    assert float(chain_tuning.chain_loss(other_distance, angle, active, config,
                                         weight=weight)) > float(loss)
    # Its angle error left out, it still counts in full in the divisor: the loss is below
    # the loss of every error (by that error's share), not the mean of the others.
    assert float(loss) < float(chain_tuning.chain_loss(distance, angle, active, config))


def echelon_slots(copies):
    """Return a rollout of training_echelons and its slots, the last copy's third ranks wide.

    Every follower is at 30 m / 150 deg, but the last copy's two third ranks at 45 m / 120 deg.
    """
    rollout = shipped_rollout(load_formation(ECHELONS))
    distance = torch.full((copies, 6), 30.0)
    angle = torch.full((copies, 6), math.radians(150.0))
    distance[-1, 4:], angle[-1, 4:] = 45.0, math.radians(120.0)
    return rollout, distance, angle


def test_infeasible_slots_are_the_steady_turn_checks():
    # training_echelons' third ranks need 8.8 m/s at 30 m / 150 deg, under the 9 m/s limit;
    # at 45 m / 120 deg they need more, and every other slot stays inside.
    rollout, distance, angle = echelon_slots(copies=2)
    within = rollout.slots_within_limits(distance, angle)
    assert within.tolist() == [[True] * 6, [True] * 4 + [False] * 2]


def test_a_checkpoint_of_one_formation_from_before_alternation_resumes_exactly(
        tmp_path, monkeypatch):
    # What the recipe ran until session 29: one formation, every follower weighed alike.
    before = ('--set', 'alternate_formations=[]', '--set', 'infeasible_slot_weight=1.0')
    assert tune(tmp_path, 'whole', *before) == 0
    assert tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, 'split', *before) == 130
    checkpoint = torch.load(tmp_path / 'checkpoints' / 'split' / 'latest.pt', weights_only=False)
    # The layout chain_tune wrote until session 28: one env's state, no alternate formations.
    checkpoint['env_rng'], = checkpoint.pop('env_rngs')
    del checkpoint['config']['alternate_formations']
    del checkpoint['config']['infeasible_slot_weight']
    old = tmp_path / 'old.pt'
    torch.save(checkpoint, old)
    assert chain_tuning.main(['--resume', str(old),
                              '--set', f'export_dir={tmp_path / "resumed"}']) == 0
    assert_same_followers(tmp_path / 'whole', tmp_path / 'resumed')
