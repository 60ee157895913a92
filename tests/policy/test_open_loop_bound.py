"""The open-loop bound scores the evaluator's run and only ever improves on it."""

import json
import os

from _benchmarks import load_benchmark
import pytest
import torch
from usv_formation import kinematics, metrics
from usv_formation.formation import load_formation
from usv_policy import chain_tuning
from usv_policy.evaluate import model_follower_layout
from usv_policy.rollout import DdpgController, run_formation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
open_loop_bound = load_benchmark('open_loop_bound')


def test_bound_starts_from_the_evaluators_run_and_lowers_the_bar_score(tmp_path):
    formation_path = os.path.join(ROOT, 'params', 'formations', 'case2.yaml')
    out = tmp_path / 'bound.json'
    assert open_loop_bound.main(['--formation', formation_path, '--goal', '480,300',
                                 '--iterations', '300', '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    run, = report['runs']
    limits = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
    formation = load_formation(formation_path)
    models = os.path.join(ROOT, 'models')
    controller = DdpgController(formation, limits, models, model_follower_layout(models))
    states = run_formation(formation, (480.0, 300.0), controller, limits, 300)
    expected = metrics.summarize_run(formation, states, (480.0, 300.0), limits)
    assert run['steps'] == expected['steps']
    for vid, follower in expected['followers'].items():
        assert abs(run['actors'][vid][0] - follower['mean_abs_distance_error_m']) < 1e-3
        assert abs(run['actors'][vid][1] - follower['mean_abs_angle_error_deg']) < 1e-3
    score = sum(d ** 2 + (a / 2.0) ** 2 for d, a in run['actors'].values()) / 4
    # 300 Adam steps from the actors' actions lower the bar score by a margin; the scores of
    # the optimised run are recomputed by the core's metrics.
    bound = sum(d ** 2 + (a / 2.0) ** 2 for d, a in run['open_loop'].values()) / 4
    assert bound < 0.7 * score
    assert run['open_loop_loss'] < run['actors_loss']
    assert report['inside']['open_loop'] >= report['inside']['actors']


def test_bad_files_and_options_are_refused_before_any_run(tmp_path, capsys):
    missing = str(tmp_path / 'no_such.yaml')
    assert open_loop_bound.main(['--formation', missing, '--goal', '1,2',
                                 '--json', str(tmp_path / 'out.json')]) == 2
    assert 'no_such.yaml' in capsys.readouterr().err
    assert open_loop_bound.main(['--formation', os.path.join(ROOT, 'params', 'formations',
                                                             'case1.yaml'),
                                 '--goal', '1,2', '--models', str(tmp_path),
                                 '--json', str(tmp_path / 'out.json')]) == 2
    assert str(tmp_path) in capsys.readouterr().err
    assert not (tmp_path / 'out.json').exists()
    with pytest.raises(SystemExit):
        open_loop_bound.main(['--formation', missing, '--goal', '1,2', '--iterations', '0'])


def test_rank_by_rank_moves_one_rank_and_leaves_the_ranks_ahead_as_they_are():
    limits = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
    formations = os.path.join(ROOT, 'params', 'formations')
    echelon = load_formation(os.path.join(formations, 'echelon4.yaml'))
    assert open_loop_bound.follower_ranks(echelon.topology()).tolist() == [1, 2, 3]
    formation = load_formation(os.path.join(formations, 'case2.yaml'))
    ranks = open_loop_bound.follower_ranks(formation.topology())
    assert ranks.tolist() == [1, 1, 2, 2]
    models = open_loop_bound.load_models(os.path.join(ROOT, 'models'), limits)
    rollout, run_args, _ = open_loop_bound.actors_run(formation, (480.0, 300.0), limits, models)
    config = chain_tuning.ChainTuningConfig(objective='bar')
    behind = ranks == 2
    accel, turn_rate = rollout.accel.detach().clone(), rollout.turn_rate.detach().clone()
    with torch.no_grad():
        before = open_loop_bound.group_loss(rollout, run_args, config, behind)
        ahead_before = open_loop_bound.group_loss(rollout, run_args, config, ~behind)
    # Adam's first steps at the benchmark's rate raise this loss; 30 of them found no lower
    # point from session 39's actors, 100 do.
    open_loop_bound.descend(rollout, run_args, config, behind, 100, 3e-3)
    # The second rank's score pulls on the first rank's actions too; they must not move.
    assert torch.equal(rollout.accel[:, ~behind], accel[:, ~behind])
    assert torch.equal(rollout.turn_rate[:, ~behind], turn_rate[:, ~behind])
    assert not torch.equal(rollout.turn_rate[:, behind], turn_rate[:, behind])
    with torch.no_grad():
        assert open_loop_bound.group_loss(rollout, run_args, config, behind) < before
        assert open_loop_bound.group_loss(rollout, run_args, config, ~behind) == ahead_before


def test_a_window_start_optimises_the_errors_from_that_sample_on():
    limits = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
    formation = load_formation(os.path.join(ROOT, 'params', 'formations', 'case2.yaml'))
    models = open_loop_bound.load_models(os.path.join(ROOT, 'models'), limits)
    rollout, run_args, _ = open_loop_bound.actors_run(formation, (480.0, 300.0), limits, models)
    config = chain_tuning.ChainTuningConfig(objective='bar')
    every = torch.ones(4, dtype=torch.bool)
    with torch.no_grad():
        before = open_loop_bound.group_loss(rollout, run_args, config, every, 10)
        half_before = open_loop_bound.group_loss(rollout, run_args, config, every)
    assert float(before) != pytest.approx(float(half_before), rel=1e-3)
    # From session 49's actors 100 of Adam's steps at the benchmark's rate (3e-3) find no lower
    # point than the start, which the descent keeps; at 1e-3 they do.
    open_loop_bound.descend(rollout, run_args, config, every, 100, 1e-3, 10)
    with torch.no_grad():
        assert open_loop_bound.group_loss(rollout, run_args, config, every, 10) < before
    with pytest.raises(SystemExit):
        open_loop_bound.main(['--formation', 'case1.yaml', '--goal', '1,2',
                              '--window-start', '-1'])


def test_only_ranks_optimises_those_ranks_behind_the_actors_as_they_drove(tmp_path, capsys):
    limits = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
    formation_path = os.path.join(ROOT, 'params', 'formations', 'case2.yaml')
    formation = load_formation(formation_path)
    models = open_loop_bound.load_models(os.path.join(ROOT, 'models'), limits)
    result = open_loop_bound.bound(formation, (480.0, 300.0), limits, models, 100, 3e-3,
                                   only_ranks=[2])
    ranks = open_loop_bound.follower_ranks(formation.topology()).tolist()
    ids = [vessel.id for vessel in formation.vessels[1:]]
    # The first rank replays the actors' commands, so its run is theirs.
    for vid in (vid for vid, rank in zip(ids, ranks) if rank == 1):
        assert result['open_loop'][vid] == pytest.approx(result['actors'][vid], abs=1e-9)

    def second_rank_score(run):
        return sum(d ** 2 + (a / 2.0) ** 2 for vid, (d, a) in run.items()
                   if ranks[ids.index(vid)] == 2)
    assert second_rank_score(result['open_loop']) < second_rank_score(result['actors'])
    out = str(tmp_path / 'out.json')
    assert open_loop_bound.main(['--formation', formation_path, '--goal', '1,2',
                                 '--only-ranks', '3', '--json', out]) == 2
    assert 'case2: no follower of rank 3; its deepest rank is 2' in capsys.readouterr().err
    assert not os.path.exists(out)
    for refused in (['--only-ranks', '0'], ['--only-ranks', 'two'],
                    ['--only-ranks', '2', '--rank-by-rank']):
        with pytest.raises(SystemExit):
            open_loop_bound.main(['--formation', formation_path, '--goal', '1,2', *refused])
