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
from usv_policy import chain_dynamics, chain_rollout, chain_tuning, chain_workers, report
from usv_policy.actor import (ExportedActor, load_actor, load_actors, PlanPredictor,
                              split_state_dict)
from usv_policy.chain_loss import batch_loss, chain_loss, separation_penalty, soft_outside
from usv_policy.episodes import TrainingFormation
from usv_policy.evaluate import model_follower_layout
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
    got = chain_dynamics.step(torch.as_tensor(state), torch.as_tensor(accel),
                              torch.as_tensor(turn_rate), type('B', (), tensors),
                              LIMITS.sample_time)
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize('layout', sorted(mdp.FOLLOWER_LAYOUTS))
def test_torch_observation_is_the_cores(layout):
    rng = np.random.default_rng(1)
    own, followed = (random_states(rng, (200,)) for _ in range(2))
    side = rng.choice([-1.0, 1.0], 200)
    distance = rng.uniform(20.0, 50.0, 200)
    angle = rng.uniform(2.0, 3.0, 200)
    plan, ahead = rng.uniform(-0.1, 0.1, (2, 200, mdp.PLAN_HORIZON))
    expected = mdp.follower_observation(own, followed, side, distance, angle,
                                        LIMITS.formation_speed, layout, plan, ahead)
    got = chain_dynamics.follower_observation(
        *(torch.as_tensor(a) for a in (own, followed, side, distance, angle)),
        LIMITS.formation_speed, layout, torch.as_tensor(plan), torch.as_tensor(ahead))
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=1e-9)


def shipped_rollout(formation, dtype=torch.float64):
    layout = model_follower_layout(MODELS)
    leader = load_actor(MODELS, 'leader', layout, LIMITS)
    sources = {role: load_actor(MODELS, role, layout, LIMITS)
               for role in chain_tuning.FOLLOWER_ROLES}
    followers = {role: chain_rollout.trainable_actor(source) for role, source in sources.items()}
    predictors = {role: chain_rollout.trainable_predictor(
        source, followers[role].obs_scale, mdp.PLAN_HORIZON, LIMITS.follower_turn_rate_max)
        for role, source in sources.items()}
    return chain_rollout.ChainRollout(formation, LIMITS, leader.module, followers, layout, dtype,
                                      predictors=predictors, leader_ease_out_s=leader.ease_out_s)


def roll_as_the_evaluator(rollout, formation, goal, models):
    """Run ``rollout`` and the evaluator on one run; check the states agree; return both."""
    controller = DdpgController(formation, LIMITS, models,
                                model_follower_layout(models))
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
    # The loss without its bar count is the evaluator's score of the run.
    config = chain_tuning.ChainTuningConfig(bar_count_weight=0.0)
    followers = metrics.summarize_run(formation, expected, goal, LIMITS)['followers'].values()
    score = np.mean([f['mean_abs_distance_error_m'] ** 2
                     + (f['mean_abs_angle_error_deg'] / 2.0) ** 2 for f in followers])
    loss = chain_loss(distance_error[:, None], angle_error[:, None],
                      active[:counted, :1], config, smooth=0.0)
    assert float(loss) == pytest.approx(score, rel=1e-5)


FOLLOWED_PLAN = 'relative_plan_slot_followed_plan'


def planning_followers(source_models, seed=0):
    """Both follower actors of ``source_models`` widened to FOLLOWED_PLAN, with predictors.

    Random weights on the followed vessel's plan and in the predictors' last layer make the
    plans steer the vessels behind.
    """
    torch.manual_seed(seed)
    source_layout = model_follower_layout(source_models)
    followers, predictors = {}, {}
    for role in chain_tuning.FOLLOWER_ROLES:
        widened = chain_rollout.trainable_actor(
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
    rollout = chain_rollout.ChainRollout(formation, LIMITS, leader, followers, FOLLOWED_PLAN,
                                         torch.float64, predictors=predictors)
    expected = roll_as_the_evaluator(rollout, formation, goal, str(tmp_path))[0]
    # The same actors seeing the leader's plan in place of every follower's own move apart.
    leaders_only = chain_rollout.ChainRollout(formation, LIMITS, leader, followers,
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
    rollout = chain_rollout.ChainRollout(formation, LIMITS, leader, followers, FOLLOWED_PLAN,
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
    if model_follower_layout(MODELS) == 'relative':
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
    layout = model_follower_layout(MODELS)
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


def test_widened_inputs_start_silent_at_order_one_gains(relative_models):
    source = load_actor(relative_models, 'left', 'relative', LIMITS)
    widened = chain_rollout.trainable_actor(source, FOLLOWED_PLAN, 10.0)
    added = widened.obs_scale[7:].tolist()
    horizon = mdp.PLAN_HORIZON
    assert added[:horizon] == [10.0] * horizon and added[horizon + 2:] == [10.0] * horizon
    assert added[horizon:horizon + 2] == pytest.approx([1 / 30.0, 1 / math.pi])
    observation = torch.randn(5, 7)
    inputs = torch.cat([observation, torch.randn(5, horizon) * 0.05,
                        torch.tensor([[35.0, 2.6]]).expand(5, 2),
                        torch.randn(5, horizon) * 0.05], 1)
    with torch.no_grad():
        np.testing.assert_array_equal(widened(inputs).numpy(),
                                      source.module(observation).numpy())


def training_batch(config, num_envs, seed):
    """Return ``config``'s training formation and one batch of its episodes."""
    formation = load_formation(os.path.join(ROOT, config.episodes.formation))
    envs = TrainingFormation(config.episodes, formation, LIMITS, num_envs, config.max_steps,
                             np.random.default_rng(seed))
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
        states, active = rollout.run(*batch, config.max_steps,
                                     config.episodes.goal_tolerance)
        lengths = active.sum(0).long()
        assert len(set(lengths.tolist())) >= 3 and int(lengths.min()) < config.max_steps
        for copy in range(len(goal)):
            alone, alone_active = rollout.run(*(t[copy:copy + 1] for t in batch),
                                              config.max_steps,
                                              config.episodes.goal_tolerance)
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
        chain_rollout.trainable_actor(source, 'paper')


def test_the_state_gradient_clip_bounds_what_flows_back_through_time():
    config = chain_tuning.ChainTuningConfig(max_steps=30)
    formation, batch = training_batch(config, 4, 4)

    def gradient(clip):
        rollout = shipped_rollout(formation, torch.float32)
        rollout.state_grad_clip = clip
        batch_loss(rollout, batch, config)[0].backward()
        return torch.cat([p.grad.flatten() for module in rollout.followers.values()
                          for p in module.parameters()])

    unclipped = gradient(0.0)
    assert torch.equal(gradient(1e30), unclipped)
    assert float(gradient(1e-6).norm()) < 1e-3 * float(unclipped.norm())


def test_gradient_steps_lower_the_loss_of_a_batch():
    config = chain_tuning.ChainTuningConfig(max_steps=30)
    formation, batch = training_batch(config, 8, 4)
    rollout = shipped_rollout(formation, torch.float32)
    parameters = [p for module in rollout.followers.values() for p in module.parameters()]
    optimizer = torch.optim.Adam(parameters, lr=1e-4)
    losses = []
    for _ in range(15):
        states, active = rollout.run(*batch, config.max_steps,
                                     config.episodes.goal_tolerance)
        loss = chain_loss(*rollout.errors(states, batch[1], batch[2]), active,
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
    layout = model_follower_layout(str(directory))
    module = load_actor(str(directory), role, layout, LIMITS).module
    return split_state_dict(module.state_dict())[0]


def test_short_run_exports_tuned_followers_and_the_same_leader(tmp_path):
    assert tune(tmp_path, 'smoke') == 0
    out = tmp_path / 'smoke'
    actors = load_actors(str(out), model_follower_layout(MODELS), LIMITS)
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
    planned = mdp.follower_layout(model_follower_layout(MODELS))
    assert history.shape == (4, 4 if planned.followed_plan_horizon else 3)
    assert np.isfinite(history).all()
    written = report.plot_chain_runs([str(tmp_path / 'checkpoints' / 'smoke')],
                                     str(tmp_path / 'figures'), window=2)
    assert [os.path.basename(p) for p in written] == ['training_chain.png']
    assert os.path.getsize(written[0]) > 0


def test_a_run_widened_from_relative_actors_exports_actors_of_the_wider_layout(
        tmp_path, relative_models):
    # The recipe's own path: DDPG's 'relative' actors widened to the shipped layout.
    layout = FOLLOWED_PLAN
    assert tune(tmp_path, 'plan', '--set', f'init_from={relative_models}') == 0
    actors = load_actors(str(tmp_path / 'plan'), layout, LIMITS)
    for role in chain_tuning.FOLLOWER_ROLES:
        scale = split_state_dict(actors[role].module.state_dict())[0]['obs_scale']
        assert scale.tolist() == pytest.approx([5.0] * 7 + [10.0] * mdp.PLAN_HORIZON
                                               + [1 / 30.0, 1 / math.pi]
                                               + [10.0] * mdp.PLAN_HORIZON)
        assert actors[role].metadata['plan_output']['horizon'] == mdp.PLAN_HORIZON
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
    run = chain_rollout.ChainRollout.run
    followers_rolled = []

    def counting_run(rollout, state, *args):
        followers_rolled.append(state.shape[1] - 1)
        return run(rollout, state, *args)

    monkeypatch.setattr(chain_rollout.ChainRollout, 'run', counting_run)
    # training_diamond has 7 followers, training_echelons 6.
    assert tune(tmp_path, 'turns', '--set', f'alternate_formations=[{ECHELONS}]') == 0
    assert followers_rolled == [7, 6, 7, 6]


def assert_same_followers(expected, actual):
    """Assert that the follower actors exported to two directories are equal to the bit."""
    for role in chain_tuning.FOLLOWER_ROLES:
        want, got = state_of(expected, role), state_of(actual, role)
        for key in want:
            torch.testing.assert_close(got[key], want[key], rtol=0, atol=0)


@pytest.mark.parametrize('overrides', [(), ('--set', 'alternate_formations=[]')])
def test_resume_after_ctrl_c_continues_exactly(tmp_path, monkeypatch, overrides):
    assert tune(tmp_path, 'whole', *overrides) == 0
    assert tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, 'split',
                                                   *overrides) == 130
    checkpoint = tmp_path / 'checkpoints' / 'split' / 'latest.pt'
    assert torch.load(checkpoint, weights_only=False)['iteration'] == 2
    assert chain_tuning.main(['--resume', str(checkpoint),
                              '--set', f'export_dir={tmp_path / "resumed"}']) == 0
    assert_same_followers(tmp_path / 'whole', tmp_path / 'resumed')


def worker_gradient(group):
    """Return the loss and summed gradients of ``group``'s part of a batch of 5 episodes."""
    config = chain_tuning.ChainTuningConfig(max_steps=30)
    formation, batch = training_batch(config, 5, 4)
    rollout = shipped_rollout(formation)
    rows = group.rows(5)
    loss = batch_loss(rollout, tuple(tensor[rows].double() for tensor in batch),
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
from usv_policy.chain_workers import WorkerGroup
rank, rendezvous, out = int(sys.argv[2]), sys.argv[3], sys.argv[4]
group = WorkerGroup.join(rank, 2, rendezvous)
result = test_chain_tuning.worker_gradient(group)
group.leave()
if rank == 0:
    torch.save(result, out)
"""


def test_two_workers_take_the_gradient_of_the_whole_batch(tmp_path):
    # Worker processes of 3 and 2 of 5 episodes, joined as chain_tune joins them.
    script = tmp_path / 'worker.py'
    script.write_text(WORKER_SCRIPT)
    out = tmp_path / 'result.pt'
    workers = [subprocess.Popen([sys.executable, str(script), os.path.dirname(__file__),
                                 str(rank), str(tmp_path), str(out)])
               for rank in range(2)]
    try:
        assert [worker.wait(timeout=300) for worker in workers] == [0, 0]
    finally:
        for worker in workers:
            worker.kill()
    loss, gradients = torch.load(out)
    expected_loss, expected = worker_gradient(chain_workers.WorkerGroup())
    # The actors compute in float32, whose rounding depends a little on the batch's size.
    assert loss == pytest.approx(expected_loss, rel=1e-6)
    for got, want in zip(gradients, expected):
        assert float((got - want).norm()) <= 1e-4 * float(want.norm()) + 1e-9


def rendezvous_directories():
    return {name for name in os.listdir(tempfile.gettempdir()) if name.startswith('chain_tune-')}


def test_a_run_of_two_workers_resumes_exactly_and_stops_its_helper_on_ctrl_c(
        tmp_path, monkeypatch):
    before = rendezvous_directories()
    # That two workers take one worker's gradient is test_two_workers_take_the_gradient_...
    assert tune(tmp_path, 'whole2', '--set', 'workers=2') == 0
    assert tune_interrupted_at_the_third_iteration(tmp_path, monkeypatch, 'split2',
                                                   '--set', 'workers=2') == 130
    assert multiprocessing.active_children() == []
    checkpoint = tmp_path / 'checkpoints' / 'split2' / 'latest.pt'
    assert chain_tuning.main(['--resume', str(checkpoint),
                              '--set', f'export_dir={tmp_path / "resumed2"}']) == 0
    assert_same_followers(tmp_path / 'whole2', tmp_path / 'resumed2')
    assert rendezvous_directories() <= before


@pytest.mark.parametrize('override, named', [
    ('init_from=/nonexistent/models', '/nonexistent/models'),
    ('no_such_option=1', 'no_such_option'),
    ('episodes.no_such_option=1', 'episodes.no_such_option'),
    ('episodes=3', 'episodes'),
    ('max_steps=0', 'max_steps'),
    ('follower_layout=planned', 'follower_layout'),
    ('follower_layout=paper', 'paper'),
    ('workers=0', 'workers'),
    ('workers=5', 'workers'),
    ('alternate_formations=[/nonexistent/chains.yaml]', '/nonexistent/chains.yaml'),
    ('infeasible_slot_weight=2', 'infeasible_slot_weight'),
    ('bar_count_width=0', 'bar_count_width'),
    ('episodes.slot_fraction=-0.1', 'episodes.slot_fraction'),
    ('episodes.far_start_scale=0.5', 'episodes.far_start_scale'),
    ('episodes.goal_band_fraction=1.5', 'episodes.goal_band_fraction'),
    ('episodes.goal_band_distance_m=[300.0, 150.0]', 'episodes.goal_band_distance_m'),
    ('episodes.goal_band_distance_m=200', 'episodes.goal_band_distance_m'),
    ('episodes.goal_band_bearing_deg=[30.0, 200.0]', 'episodes.goal_band_bearing_deg'),
])
def test_bad_options_are_refused_by_name(tmp_path, capsys, override, named):
    overrides = (override,) if isinstance(override, str) else override
    assert tune(tmp_path, 'bad', *(arg for o in overrides for arg in ('--set', o))) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / 'bad').exists()


def test_a_missing_source_is_reported_once_before_helpers_start(tmp_path, capsys):
    assert tune(tmp_path, 'bad', '--set', 'workers=2',
                '--set', 'init_from=/nonexistent/models') == 2
    error = capsys.readouterr().err
    assert error.count('/nonexistent/models') == 1 and 'Traceback' not in error
    assert multiprocessing.active_children() == []


def test_the_bar_count_adds_a_smooth_count_of_the_followers_outside_the_bar():
    active = torch.ones(5, 1)
    # Followers 0.2 m, 1 m and 3 m off at every sample; angles on their slots.
    distance = torch.tensor([0.2, 1.0, 3.0]).expand(5, 1, 3)
    angle = torch.zeros(5, 1, 3)
    squared = chain_tuning.ChainTuningConfig(bar_count_weight=0.0)
    counted = dataclasses.replace(squared, bar_count_weight=2.0, bar_count_width=0.1)
    count = (float(chain_loss(distance, angle, active, counted, 0.0))
             - float(chain_loss(distance, angle, active, squared, 0.0))) * 3 / 2.0
    # Inside on the angle (sigmoid(10) each): nearly 0, one half and nearly 1 outside.
    assert count == pytest.approx(0.5 + 1.0, abs=1e-3)
    # The count's gradient is at the bar's edge: next to none inside, none far outside.
    means = torch.tensor([[0.2, 1.0, 3.0], [0.0, 0.0, 0.0]], requires_grad=True)
    soft_outside(means[:, None], 0.1).sum().backward()
    assert means.grad[0, 1] == pytest.approx(2.5, rel=1e-3)
    assert abs(float(means.grad[0, 0])) < 1e-2 and abs(float(means.grad[0, 2])) < 1e-6


def test_separation_penalty_counts_close_pairs_only():
    config = chain_tuning.ChainTuningConfig(separation_m=10.0, separation_weight=2.0)
    states = torch.zeros(2, 1, 3, 4)
    states[:, 0, 1, 0] = torch.tensor([5.0, 20.0])    # vessel 1: 5 m, then 20 m from vessel 0
    states[:, 0, 2, 0] = 100.0
    active = torch.ones(2, 1)
    penalty = separation_penalty(states, active, config)
    assert float(penalty) == pytest.approx(2.0 * 0.25 / 2, rel=1e-4)
    off = separation_penalty(states, active,
                             dataclasses.replace(config, separation_m=0.0))
    assert float(off) == 0.0


def test_a_follower_of_weight_zero_leaves_the_loss():
    generator = torch.Generator().manual_seed(0)
    distance, angle = (torch.rand(6, 3, 2, generator=generator) for _ in range(2))
    config, active = chain_tuning.ChainTuningConfig(), torch.ones(6, 3)
    loss = chain_loss(distance, angle, active, config)
    ones = chain_loss(distance, angle, active, config, weight=torch.ones(3, 2))
    assert float(ones) == pytest.approx(float(loss), rel=1e-6)
    weight = torch.tensor([[1.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    # Follower 1 of rollout 0 left out, in the bar count and the average alike.
    kept = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1)]
    alone = [chain_loss(distance[:, k:k + 1, f:f + 1], angle[:, k:k + 1, f:f + 1],
                        active[:, k:k + 1], config) for k, f in kept]
    weighted = chain_loss(distance, angle, active, config, weight=weight)
    assert float(weighted) == pytest.approx(float(sum(alone)) / len(kept), rel=1e-5)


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
