"""Trainer smoke test, OU noise and the evaluator's JSON schema."""

import json
import math
import os

import numpy as np
import pytest
import torch
from usv_formation import kinematics
from usv_formation.angles import wrap_angle
from usv_policy import evaluate, report, train
from usv_policy.actor import load_actors

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))


def test_ou_noise_statistics_and_seeding():
    theta, sigma = 0.15, 0.2
    noise = train.OrnsteinUhlenbeck((64, 2), 0.0, theta, sigma, np.random.default_rng(3))
    raw = np.array([noise().copy() for _ in range(2000)])
    samples = raw[200:]
    stationary = sigma / math.sqrt(2 * theta - theta ** 2)
    assert abs(samples.mean()) < 0.05
    assert abs(samples.std() - stationary) < 0.05 * stationary
    lag1 = np.mean(samples[1:] * samples[:-1]) / samples.var()
    assert abs(lag1 - (1 - theta)) < 0.03
    again = train.OrnsteinUhlenbeck((64, 2), 0.0, theta, sigma, np.random.default_rng(3))
    np.testing.assert_array_equal(again(), raw[0])
    first = train.OrnsteinUhlenbeck((4,), 0.0, theta, sigma, np.random.default_rng(7))
    second = train.OrnsteinUhlenbeck((4,), 0.0, theta, sigma, np.random.default_rng(7))
    np.testing.assert_array_equal([first() for _ in range(5)], [second() for _ in range(5)])
    first.reset(np.array([True, False, True, False]))
    assert first.value[0] == 0.0 and first.value[2] == 0.0 and first.value[1] != 0.0


def test_config_overrides_and_unknown_keys(tmp_path):
    config = train.TrainConfig.from_yaml(None, ['num_envs=3', 'tau=0.01', 'hidden=[8, 8]'])
    assert config.num_envs == 3 and config.tau == 0.01 and config.hidden == [8, 8]
    # YAML 1.1 reads an exponent without a dot as a string; a float option still takes it.
    assert train.TrainConfig.from_yaml(None, ['actor_lr=1e-4']).actor_lr == 1e-4
    for bad in ('actor_lr=fast', 'actor_lr=true', 'num_envs=1e3'):
        with pytest.raises(ValueError, match=bad.partition('=')[0]):
            train.TrainConfig.from_yaml(None, [bad])
    try:
        train.TrainConfig.from_yaml(None, ['no_such_option=1'])
    except ValueError as error:
        assert 'no_such_option' in str(error)
    else:
        raise AssertionError('unknown option accepted')


def test_slot_option_draws_new_slots_that_the_rewards_use():
    from usv_formation.formation import load_formation

    config = train.TrainConfig.from_yaml(None, ['num_envs=64', 'slot_fraction=0.5'])
    formation = load_formation(os.path.join(ROOT, config.formation))
    envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
    envs.reset()
    changed = ~np.isclose(envs.env.distance, envs.paper_distance).all(axis=1)
    assert 16 < changed.sum() < 48
    low, high = config.slot_distance_range
    assert ((envs.env.distance[changed] >= low) & (envs.env.distance[changed] <= high)).all()
    degrees = np.degrees(envs.env.angle[changed])
    assert ((degrees >= 120.0) & (degrees <= 165.0)).all()
    np.testing.assert_allclose(envs.env.distance[~changed], envs.paper_distance[None].repeat(
        (~changed).sum(), 0))
    hold = np.zeros((64, len(formation.vessels)))
    transition = envs.step(hold, hold)
    # Same start, other slots: the distance errors (so the rewards) differ exactly there.
    paper = np.isclose(transition.distance_error, transition.distance_error[~changed][0])
    assert paper[~changed].all() and not paper[changed].all(axis=1).any()


def test_shared_slots_give_a_share_of_the_drawn_episodes_one_slot_for_every_follower():
    from usv_formation.formation import load_formation

    formation = load_formation(os.path.join(ROOT, 'params', 'formations',
                                            'training_echelons4.yaml'))
    drawn = {}
    for shared in ('0.0', '0.5'):
        config = train.TrainConfig.from_yaml(None, ['num_envs=200', 'slot_fraction=1.0',
                                                    f'slot_shared_fraction={shared}'])
        envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
        envs.reset()
        drawn[shared] = envs.env.distance.copy(), envs.env.angle.copy()
    distance, angle = drawn['0.5']
    one_slot = (np.ptp(distance, axis=1) == 0.0) & (np.ptp(angle, axis=1) == 0.0)
    assert 70 < one_slot.sum() < 130
    # The others draw a slot per follower, as without the option, whose draws it leaves.
    assert (np.ptp(drawn['0.0'][0], axis=1) > 0.0).all()
    np.testing.assert_array_equal(distance[~one_slot], drawn['0.0'][0][~one_slot])
    low, high = config.slot_distance_range
    assert ((distance >= low) & (distance <= high)).all()


def test_slot_starts_put_a_share_of_the_drawn_episodes_in_their_slots_rank_by_rank():
    from usv_formation.formation import load_formation
    from usv_formation.geometry import formation_angle, formation_distance

    formation = load_formation(os.path.join(ROOT, 'params', 'formations',
                                            'training_echelons4.yaml'))
    topology = formation.topology()
    followers = topology.follower_index
    config = train.TrainConfig.from_yaml(None, ['num_envs=200', 'slot_fraction=1.0',
                                                'slot_start_fraction=0.5'])
    envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
    envs.reset()
    state = envs.env.state
    own, ahead = state[:, followers], state[:, topology.followed[followers]]
    x, y, heading = kinematics.X, kinematics.Y, kinematics.HEADING
    distance = formation_distance(own[..., x], own[..., y], ahead[..., x], ahead[..., y])
    angle = formation_angle(own[..., x], own[..., y], ahead[..., x], ahead[..., y],
                            ahead[..., heading], topology.side[followers])
    in_slot = (np.isclose(distance, envs.env.distance, atol=1e-9).all(axis=1)
               & np.isclose(angle, envs.env.angle, atol=1e-9).all(axis=1))
    assert 70 < in_slot.sum() < 130
    # The others start where the file starts them, off the drawn slots.
    start = formation.initial_state()
    np.testing.assert_array_equal(state[~in_slot], np.broadcast_to(
        start, state[~in_slot].shape))
    np.testing.assert_array_equal(envs.env.previous_state, state)
    # The leader and the followers' headings and speeds are the file's in every copy.
    moved = [kinematics.HEADING, kinematics.SPEED]
    np.testing.assert_array_equal(state[..., moved],
                                  np.broadcast_to(start[:, moved], state[..., moved].shape))
    np.testing.assert_array_equal(state[:, 0], np.broadcast_to(start[0], state[:, 0].shape))


def test_chained_starts_move_each_follower_by_the_offsets_of_the_vessels_ahead_too():
    from usv_formation.formation import load_formation

    formation = load_formation(os.path.join(ROOT, 'params', 'formations',
                                            'training_echelons4.yaml'))
    followers = formation.topology().follower_index
    start = formation.initial_state()[followers, :2]
    moved = {}
    for chained in ('0.0', '1.0', '0.5'):
        config = train.TrainConfig.from_yaml(None, ['num_envs=100', 'start_jitter_fraction=1.0',
                                                    'start_jitter_m=10.0',
                                                    f'start_chained_fraction={chained}'])
        envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
        envs.reset()
        moved[chained] = envs.env.state[:, followers, :2] - start
    # The own offsets are drawn before the option's draw, so they are the unchained ones.
    own, total = moved['0.0'], moved['1.0']
    ahead = {'usv3': 'usv1', 'usv5': 'usv3', 'usv7': 'usv5', 'usv4': 'usv2', 'usv6': 'usv4',
             'usv8': 'usv6'}
    column = {formation.vessels[i].id: j for j, i in enumerate(followers)}
    for vessel_id in ('usv1', 'usv2'):
        np.testing.assert_allclose(total[:, column[vessel_id]], own[:, column[vessel_id]])
    for vessel_id, followed in ahead.items():
        np.testing.assert_allclose(total[:, column[vessel_id]],
                                   own[:, column[vessel_id]] + total[:, column[followed]])
    chained = ~np.isclose(moved['0.5'], own).all(axis=(1, 2))
    assert 30 < chained.sum() < 70
    np.testing.assert_allclose(moved['0.5'][chained], total[chained])
    # Far starts are not chained.
    config = train.TrainConfig.from_yaml(None, ['num_envs=100', 'start_jitter_fraction=1.0',
                                                'start_jitter_m=10.0', 'far_start_fraction=1.0',
                                                'far_start_scale=3.0',
                                                'start_chained_fraction=1.0'])
    envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
    envs.reset()
    far = envs.env.state[:, followers, :2] - start
    assert np.hypot(*np.moveaxis(far, -1, 0)).max() <= 30.0


def test_far_starts_move_a_share_of_the_jittered_followers_further():
    from usv_formation.formation import load_formation

    base = ['num_envs=400', 'start_jitter_fraction=1.0', 'start_jitter_m=10.0',
            'start_heading_jitter_deg=15.0']
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case1.yaml'))
    start = formation.initial_state()
    offset, heading = {}, {}
    for far in ('0.0', '0.25'):
        config = train.TrainConfig.from_yaml(None, base + [f'far_start_fraction={far}',
                                                           'far_start_scale=3.0'])
        envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
        envs.reset()
        moved = envs.env.state[:, envs.followers] - start[envs.followers]
        offset[far] = np.hypot(moved[..., 0], moved[..., 1]).max(axis=1)
        heading[far] = np.degrees(np.abs(moved[..., 3]).max(axis=1))
    assert offset['0.0'].max() <= 10.0 and heading['0.0'].max() <= 15.0
    assert offset['0.25'].max() <= 30.0 and heading['0.25'].max() <= 45.0
    # A quarter of the episodes may go three times as far, and most of those go past the
    # near radius and heading.
    assert 0.18 < (offset['0.25'] > 10.0).mean() < 0.32
    assert 0.18 < (heading['0.25'] > 15.0).mean() < 0.32


def test_goal_band_puts_a_share_of_the_goals_at_the_drawn_distance_and_bearing():
    from usv_formation.formation import load_formation

    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case1.yaml'))
    leader = formation.initial_state()[0]

    def drawn_goals(overrides):
        config = train.TrainConfig.from_yaml(None, ['num_envs=400'] + overrides)
        envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
        envs.reset()
        gap = envs.env.goal - leader[:2]
        distance = np.hypot(gap[:, 0], gap[:, 1])
        bearing = np.degrees(wrap_angle(np.arctan2(gap[:, 1], gap[:, 0]) - leader[3]))
        # The start is 250 m from the area's edges, so no band goal is clipped; a tenth of
        # the uniform goals fall in the band too.
        in_band = ((distance >= 180.0 - 1e-9) & (distance <= 240.0 + 1e-9)
                   & (np.abs(bearing) >= 60.0) & (np.abs(bearing) <= 120.0))
        return envs.env.goal, bearing, in_band

    goals, bearing, in_band = drawn_goals(['goal_band_fraction=0.25',
                                           'goal_band_distance_m=[180.0, 240.0]',
                                           'goal_band_bearing_deg=[60.0, 120.0]'])
    assert 0.25 < in_band.mean() < 0.45
    assert 0.3 < (bearing[in_band] > 0).mean() < 0.7
    assert ((goals >= 0.0) & (goals <= 500.0)).all()
    assert drawn_goals([])[2].mean() < 0.15


def test_team_weight_credits_a_follower_with_the_rewards_of_its_followers():
    from usv_formation.formation import load_formation

    config = train.TrainConfig.from_yaml(None, ['num_envs=2'])
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'training_deep.yaml'))
    envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
    ids = [formation.vessels[i].id for i in envs.followers]
    pairs = {(ids[i], ids[j]) for i, j in zip(*np.nonzero(envs.followed_by))}
    # usv1 and usv2 follow the leader, who learns from its own reward only.
    assert pairs == {('usv1', 'usv3'), ('usv2', 'usv4'), ('usv3', 'usv5'), ('usv4', 'usv6')}
    reward = np.array([[-1.0, -2.0, -3.0, -4.0, -5.0, -6.0]] * 2)
    np.testing.assert_allclose(envs.team_reward(reward, 0.5),
                               [[-2.5, -4.0, -5.5, -7.0, -5.0, -6.0]] * 2)


def test_n_step_returns_sum_the_rewards_of_an_episode_and_no_further():
    gamma = 0.5
    returns = train.NStepReturns(3, gamma)
    rewards = np.array([[1.0, 1.0], [2.0, 10.0], [4.0, 100.0], [8.0, 1000.0]])
    # Row 0's episode ends (reached) at sample 1; row 1's goes on.
    done = np.array([[False, False], [True, False], [False, False], [False, False]])
    out = []
    for t in range(4):
        obs = np.array([[10.0 * t], [10.0 * t + 1.0]])
        batch = returns.add(obs, obs + 0.5, rewards[t], obs + 10.0, done[t], done[t])
        out.append(None if batch is None else [column.tolist() for column in batch])
    assert out[0] is None
    # Ended: the one-sample transition of sample 1 and the two-sample one from sample 0.
    assert out[1] == [[[10.0], [0.0]], [[10.5], [0.5]], [2.0, 1.0 + gamma * 2.0],
                      [[20.0], [20.0]], [True, True], [gamma, gamma ** 2]]
    # Row 1: three rewards each from samples 0 and 1; row 0's new episode is still short.
    assert out[2] == [[[1.0]], [[1.5]], [1.0 + gamma * 10.0 + gamma ** 2 * 100.0], [[31.0]],
                      [False], [gamma ** 3]]
    assert out[3] == [[[11.0]], [[11.5]], [10.0 + gamma * 100.0 + gamma ** 2 * 1000.0],
                      [[41.0]], [False], [gamma ** 3]]


def test_angle_weight_scales_the_angle_term_of_the_follower_reward():
    from usv_formation.formation import load_formation

    for weight in (1.0, 3.0):
        config = train.TrainConfig.from_yaml(None, ['num_envs=4', f'angle_weight={weight}'])
        formation = load_formation(os.path.join(ROOT, config.formation))
        envs = train.TrainingFormation(config, formation, LIMITS, np.random.default_rng(5))
        envs.reset()
        hold = np.zeros((4, len(formation.vessels)))
        step = envs.step(hold, hold)
        assert (np.abs(step.angle_error) > 0.01).all()
        np.testing.assert_allclose(step.follower_reward,
                                   -np.abs(step.distance_error / envs.env.distance)
                                   - weight * np.abs(step.angle_error))


def test_hidden_matmul_auto_takes_bfloat16_only_where_the_cpu_multiplies_it(tmp_path):
    cpuinfo = tmp_path / 'cpuinfo'
    cpuinfo.write_text('processor\t: 0\nflags\t\t: fpu avx2 amx_bf16 amx_tile\n')
    assert train.cpu_flags(str(cpuinfo)) == {'fpu', 'avx2', 'amx_bf16', 'amx_tile'}
    assert train.cpu_flags(str(tmp_path / 'missing')) == set()
    assert train.resolve_hidden_matmul('auto', {'avx2', 'amx_bf16'}) == 'bfloat16'
    assert train.resolve_hidden_matmul('auto', {'avx512f', 'avx512_bf16'}) == 'bfloat16'
    assert train.resolve_hidden_matmul('auto', {'avx2', 'fma'}) == 'float32'
    assert train.resolve_hidden_matmul('bfloat16', set()) == 'bfloat16'
    with pytest.raises(ValueError, match="hidden_matmul must be 'auto'.*'fp16'"):
        train.resolve_hidden_matmul('fp16', set())


def test_smoke_train_exports_working_torchscript(tmp_path):
    out = tmp_path / 'models'
    paths = train.run([
        '--config', os.path.join(ROOT, 'params', 'training.yaml'),
        '--set', f'formation={os.path.join(ROOT, "params", "formations", "training.yaml")}',
        '--set', f'vessels={os.path.join(ROOT, "params", "vessels.yaml")}',
        '--set', 'num_envs=4', '--set', 'total_steps=300', '--set', 'learning_starts=64',
        '--set', 'batch_size=32', '--set', 'hidden=[32, 32]', '--set', 'log_every_s=1000',
        '--set', 'checkpoint_every=100', '--set', f'checkpoint_dir={tmp_path / "ck"}',
        '--set', 'run_name=smoke', '--set', f'export_dir={out}', '--set', 'threads=1',
        '--set', 'export_actor=online'])
    assert sorted(paths) == ['leader', 'left', 'right']
    assert (tmp_path / 'ck' / 'smoke' / 'latest.pt').is_file()
    with open(out / 'left.json', encoding='utf-8') as stream:
        meta = json.load(stream)
    layout = meta['observation_layout']['name']
    # The metadata says which precision the run took, not 'auto'.
    assert meta['training_config']['hidden_matmul'] == train.resolve_hidden_matmul(
        'auto', train.cpu_flags())
    actors = load_actors(str(out), layout, LIMITS)
    rng = np.random.default_rng(1)
    for role, actor in actors.items():
        obs = rng.normal(size=(16, actor.layout.size))
        action = actor(obs)
        assert action.shape == (16, 1 if role == 'leader' else 2)
        assert np.all(np.isfinite(action))
    # Resume continues from the checkpoint.
    checkpoint = tmp_path / 'ck' / 'smoke' / 'latest.pt'
    resumed = train.run(['--resume', str(checkpoint), '--set', f'export_dir={tmp_path / "again"}'])
    assert os.path.isfile(resumed['left'])
    # export_actor=target exports the soft-updated copy; only export options may change.
    train.run(['--export-only', str(checkpoint), '--set', 'export_actor=target',
               '--set', f'export_dir={tmp_path / "target"}'])
    networks = torch.load(checkpoint, weights_only=False)
    for directory, key in (('again', 'actor'), ('target', 'actor_target')):
        first = torch.jit.load(str(tmp_path / directory / 'left.pt')).state_dict()['net.0.weight']
        trained = networks[key]['net.0.weight'][train.LEFT, :first.shape[1]]
        assert torch.equal(first.t(), trained), key
    assert not torch.equal(networks['actor']['net.0.weight'],
                           networks['actor_target']['net.0.weight'])
    with open(tmp_path / 'target' / 'left.json', encoding='utf-8') as stream:
        assert json.load(stream)['training_config']['export_actor'] == 'target'
    with pytest.raises(ValueError, match=r'total_steps: a resumed or exported run keeps'):
        train.run(['--resume', str(checkpoint), '--set', 'total_steps=600'])
    with pytest.raises(ValueError, match=r"export_actor must be one of \['online', 'target'\]"):
        train.run(['--export-only', str(checkpoint), '--set', 'export_actor=best'])
    # A curriculum stage on another formation starts from the checkpoint's networks: with
    # no update before its end, it exports the very actors it was given.
    stage = [
        '--config', os.path.join(ROOT, 'params', 'training.yaml'),
        '--set', f'formation={os.path.join(ROOT, "params", "formations", "training_deep.yaml")}',
        '--set', f'vessels={os.path.join(ROOT, "params", "vessels.yaml")}',
        '--set', 'num_envs=2', '--set', 'total_steps=20', '--set', 'learning_starts=1000',
        '--set', 'hidden=[32, 32]', '--set', f'checkpoint_dir={tmp_path / "ck"}',
        '--set', 'run_name=stage2', '--set', f'export_dir={tmp_path / "stage2"}',
        '--set', 'threads=1', '--set', f'init_from={checkpoint}']
    train.run(stage)
    with open(tmp_path / 'stage2' / 'left.json', encoding='utf-8') as stream:
        lineage = json.load(stream)['initialised_from']
    assert (lineage['run_name'], lineage['step']) == ('smoke', 300)
    # The stage's own checkpoint carries the lineage: re-exporting it needs no source file.
    hidden_source = tmp_path / 'source-moved.pt'
    os.replace(checkpoint, hidden_source)
    train.run(['--export-only', str(tmp_path / 'ck' / 'stage2' / 'latest.pt'),
               '--set', f'export_dir={tmp_path / "stage2-again"}'])
    os.replace(hidden_source, checkpoint)
    with open(tmp_path / 'stage2-again' / 'left.json', encoding='utf-8') as stream:
        assert json.load(stream)['initialised_from'] == lineage
    source = torch.load(checkpoint, weights_only=False)['actor']
    staged = torch.load(tmp_path / 'ck' / 'stage2' / 'latest.pt', weights_only=False)['actor']
    for key, value in source.items():
        assert torch.equal(value, staged[key]), key
    # Learning with the leader frozen moves the followers' actors and not the leader's.
    train.run(stage + ['--set', 'learning_starts=32', '--set', 'batch_size=32',
                       '--set', 'run_name=frozen', '--set', 'frozen_roles=[leader]'])
    frozen = torch.load(tmp_path / 'ck' / 'frozen' / 'latest.pt', weights_only=False)['actor']
    for key, value in source.items():
        assert torch.equal(value[0], frozen[key][0]), key
    assert not all(torch.equal(value[1:], frozen[key][1:]) for key, value in source.items())
    # The smoothness term changes what the followers learn.
    train.run(stage + ['--set', 'learning_starts=32', '--set', 'batch_size=32',
                       '--set', 'run_name=smooth', '--set', 'frozen_roles=[leader]',
                       '--set', 'smoothness_weight=1.0'])
    smooth = torch.load(tmp_path / 'ck' / 'smooth' / 'latest.pt', weights_only=False)['actor']
    assert not all(torch.equal(frozen[key][1:], smooth[key][1:]) for key in source)
    # TD3's delayed policy update: with a delay longer than the run only the critics learn;
    # target policy smoothing changes what they learn.
    train.run(stage + ['--set', 'learning_starts=32', '--set', 'batch_size=32',
                       '--set', 'run_name=delayed', '--set', 'policy_delay=1000000'])
    delayed = torch.load(tmp_path / 'ck' / 'delayed' / 'latest.pt', weights_only=False)
    for key, value in source.items():
        assert torch.equal(value, delayed['actor'][key]), key
    plain_critic = networks['critic']
    assert not all(torch.equal(plain_critic[key], delayed['critic'][key])
                   for key in plain_critic)
    train.run(stage + ['--set', 'learning_starts=32', '--set', 'batch_size=32',
                       '--set', 'run_name=smoothed', '--set', 'policy_delay=1000000',
                       '--set', 'target_noise=0.2'])
    smoothed = torch.load(tmp_path / 'ck' / 'smoothed' / 'latest.pt', weights_only=False)
    assert not all(torch.equal(delayed['critic'][key], smoothed['critic'][key])
                   for key in plain_critic)
    # n-step returns: the memory holds gamma^m for transitions of m <= 3 rewards.
    train.run(stage + ['--set', 'run_name=nstep', '--set', 'n_step=3',
                       '--set', 'total_steps=300'])
    memory = torch.load(tmp_path / 'ck' / 'nstep' / 'latest.pt', weights_only=False)['buffer']
    stored = memory['discount'][:, :int(memory['size'].min())].unique()
    gamma = train.TrainConfig.from_yaml(os.path.join(ROOT, 'params', 'training.yaml')).gamma
    allowed = torch.tensor([gamma, gamma ** 2, gamma ** 3])
    assert torch.isclose(stored[:, None], allowed[None]).any(dim=1).all(), stored
    assert len(stored) == 3, 'episodes ended in the run, so shorter returns are stored too'
    for override, message in (
            ('team_weight=-1.0', r'team_weight must be >= 0, got -1.0'),
            ('policy_delay=0', r'policy_delay must be >= 1, got 0'),
            ('n_step=0', r'n_step must be >= 1, got 0'),
            ('target_noise=-0.1', r'target_noise must be >= 0 .* got -0.1 and 0.5'),
            ('angle_weight=0.0', r'angle_weight must be > 0, got 0.0'),
            ('smoothness_weight=-1.0', r'smoothness_weight must be >= 0, got -1.0'),
            ('frozen_roles=[boss]', r"frozen_roles: unknown role\(s\) \['boss'\]"),
            ('hidden=[16, 16]', r'init_from .*hidden = \[32, 32\].*\[16, 16\]')):
        with pytest.raises(ValueError, match=message):
            train.run(stage + ['--set', override])
    # A layout with an added input is refused, unless widened: then the networks start out
    # computing exactly what the source's did, whatever the new input reads.
    rate = stage + ['--set', 'follower_layout=relative_rate', '--set', 'run_name=widened']
    with pytest.raises(ValueError, match=r"follower_layout = 'relative'.*widen_inputs"):
        train.run(rate)
    train.run(rate + ['--set', 'widen_inputs=true'])
    widened = torch.load(tmp_path / 'ck' / 'widened' / 'latest.pt', weights_only=False)
    assert widened['lineage']['widened_inputs'] == ['followed_turn_rate_rad_s']
    obs = torch.randn(3, 5, 8)
    action = torch.rand(3, 5, 2) * 2 - 1
    for make, key, inputs in ((train.Actor, 'actor', (obs,)),
                              (train.Critic, 'critic', (obs, action))):
        args = (torch.ones(3, 1, 2),) if key == 'actor' else ()
        before, after = make(7, [32, 32], *args), make(8, [32, 32], *args)
        before.load_state_dict(networks[key])
        after.load_state_dict(widened[key])
        with torch.no_grad():
            torch.testing.assert_close(after(*inputs), before(obs[..., :7], *inputs[1:]),
                                       rtol=0, atol=0)


@pytest.mark.parametrize('leader_cap_deg', [0.0, 3.0])
def test_export_matches_the_trained_ensemble(tmp_path, leader_cap_deg):
    mask = torch.tensor([[[0.0, 1.0]], [[1.0, 1.0]], [[1.0, 1.0]]])
    actor = train.Actor(7, [16, 16], mask)
    scale = torch.full((3, 7), 2.0)
    scale[0, 1:] = 0.0
    from usv_formation import mdp
    layout = mdp.follower_layout('relative')
    config = train.TrainConfig(follower_layout='relative',
                               leader_turn_rate_cap_deg=leader_cap_deg)
    train.export_actors(actor, config, scale, (mdp.LEADER_LAYOUT, layout, layout), LIMITS,
                        str(tmp_path))
    actors = load_actors(str(tmp_path), 'relative', LIMITS)
    bound = math.radians(leader_cap_deg) if leader_cap_deg else LIMITS.leader_turn_rate_max
    assert actors['leader'].metadata['actions'][0]['max'] == pytest.approx(bound)
    obs = torch.randn(3, 10, 7)
    obs[0, :, 1:] = 0.0
    with torch.no_grad():
        bounds = train.action_scale(LIMITS, leader_cap_deg)
        expected = actor(obs * scale[:, None]) * bounds[:, None]
    np.testing.assert_allclose(actors['leader'](obs[0, :, :1].numpy())[:, 0],
                               expected[0, :, 1].numpy(), rtol=1e-5, atol=1e-7)
    for r, role in ((1, 'left'), (2, 'right')):
        np.testing.assert_allclose(actors[role](obs[r].numpy()), expected[r].numpy(),
                                   rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize('cap_deg', [-1.0, 4.5])
def test_leader_turn_rate_cap_outside_the_vessel_limit_is_refused(cap_deg):
    with pytest.raises(ValueError, match=r'leader_turn_rate_cap_deg must be in \[0, 4\]'):
        train.action_scale(LIMITS, cap_deg)


def test_turn_feedforward_is_the_same_in_training_and_in_the_export(tmp_path):
    from usv_formation import mdp
    layout = mdp.follower_layout('relative_rate')
    config = train.TrainConfig(follower_layout='relative_rate', turn_feedforward=True)
    index = train.turn_feedforward_index(config, layout)
    assert layout.fields[index] == 'followed_turn_rate_rad_s'
    with pytest.raises(ValueError, match=r"turn_feedforward needs .*'relative' has none"):
        train.turn_feedforward_index(config, mdp.follower_layout('relative'))
    assert train.turn_feedforward_index(train.TrainConfig(), layout) == -1
    mask = torch.tensor([[[0.0, 1.0]], [[1.0, 1.0]], [[1.0, 1.0]]])
    actor = train.Actor(8, [16, 16], mask)
    scale = torch.full((3, 8), 2.0)
    scale[0, 1:] = 0.0
    train.export_actors(actor, config, scale, (mdp.LEADER_LAYOUT, layout, layout), LIMITS,
                        str(tmp_path))
    actors = load_actors(str(tmp_path), 'relative_rate', LIMITS)
    assert actors['left'].metadata['turn_rate_feedforward'] == 'followed_turn_rate_rad_s'
    assert actors['leader'].metadata['turn_rate_feedforward'] is None
    # One formation of a leader and four left followers; the turn rates read in their
    # observations run past the bound, so the clipping is exercised too.
    obs = torch.randn(1, 4, 8)
    obs[..., index] = torch.linspace(-0.2, 0.2, 4)
    with torch.no_grad():
        normalised = actor(obs.expand(3, 4, 8) * scale[:, None])[train.LEFT][None]
    vessel_scale = train.action_scale(LIMITS)[[train.LEADER] + [train.LEFT] * 4].numpy()
    stepped = train.physical_action(
        np.concatenate([np.zeros((1, 1, 2)), normalised.numpy()], axis=1), vessel_scale,
        obs.numpy(), np.arange(1, 5), index, LIMITS.follower_turn_rate_max)[0, 1:]
    exported = actors['left'](obs[0].numpy())
    np.testing.assert_allclose(exported, stepped, rtol=1e-5, atol=1e-7)
    without = normalised[0].numpy() * vessel_scale[1:]
    assert not np.allclose(exported[:, 1], without[:, 1])
    assert np.all(np.abs(exported[:, 1]) <= LIMITS.follower_turn_rate_max * (1 + 1e-6))
    assert torch.jit.load(str(tmp_path / 'right.pt')).feedforward_index == index
    assert torch.jit.load(str(tmp_path / 'leader.pt')).feedforward_index == -1


def test_evaluator_json_schema(tmp_path):
    out = tmp_path / 'eval.json'
    code = evaluate.main([
        '--formation', os.path.join(ROOT, 'params', 'formations', 'case1.yaml'),
        '--goal', '450,450', '--controller', 'ddpg', '--models', os.path.join(ROOT, 'models'),
        '--vessels', os.path.join(ROOT, 'params', 'vessels.yaml'), '--steps', '30',
        '--json', str(out), '--plots', str(tmp_path / 'plots')])
    assert code == 0
    runs = json.loads(out.read_text())['runs']
    assert len(runs) == 1
    run = runs[0]
    assert set(run) == {'formation', 'goal', 'controller', 'reached', 'steps',
                        'leader_time_ratio', 'min_separation_m', 'followers'}
    assert run['formation'] == 'case1' and run['goal'] == [450.0, 450.0]
    assert run['controller'] == 'ddpg' and isinstance(run['reached'], bool)
    assert isinstance(run['steps'], int) and isinstance(run['min_separation_m'], float)
    assert set(run['followers']) == {'usv1', 'usv2'}
    for follower in run['followers'].values():
        assert set(follower) == {'mean_abs_distance_error_m', 'mean_abs_angle_error_deg',
                                 'settle_step'}
        assert follower['settle_step'] is None or isinstance(follower['settle_step'], int)
    assert len(list((tmp_path / 'plots').glob('*.png'))) == 2


def test_report_writes_the_three_figures_per_prefix(tmp_path):
    rng = np.random.default_rng(3)
    for run, followers in (('triangle', 2), ('deep', 6)):
        os.makedirs(tmp_path / run)
        episodes = rng.uniform(0.1, 5.0, size=(40, 3 + 3 * followers))
        np.save(tmp_path / run / 'episodes.npy', episodes)
    written = report.plot_runs([str(tmp_path / 'triangle')], str(tmp_path / 'out'), window=5)
    staged = report.plot_runs([str(tmp_path / 'deep')], str(tmp_path / 'out'), window=5,
                              prefix='stage2')
    names = sorted(os.path.basename(path) for path in written + staged)
    assert names == sorted(f'{prefix}_{kind}.png' for prefix in ('training', 'stage2')
                           for kind in ('steps', 'rewards', 'errors'))
    assert all(os.path.getsize(path) > 1000 for path in written + staged)


def test_train_command_reports_a_bad_option_in_one_line(tmp_path, capsys):
    code = train.main(['--config', os.path.join(ROOT, 'params', 'training.yaml'),
                       '--set', f'init_from={tmp_path / "missing.pt"}'])
    assert code == 2
    error = capsys.readouterr().err
    assert error.startswith('train: error: init_from ') and 'missing.pt' in error
    assert 'Traceback' not in error
