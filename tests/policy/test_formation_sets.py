"""The formation-set benchmark scores the evaluator's runs of each named set."""

import json
import os

from _benchmarks import load_benchmark
import pytest
from usv_formation import kinematics
from usv_formation.formation import load_formation
from usv_policy.evaluate import evaluate

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
formation_sets = load_benchmark('formation_sets')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
MODELS = os.path.join(ROOT, 'models')


@pytest.mark.parametrize('name', ['untuned', 'unseen'])
def test_the_sets_called_feasible_pass_the_steady_turn_check(name):
    for path in formation_sets.formation_paths(name):
        assert load_formation(path).slots_beyond_limits(LIMITS) == [], path


def test_the_report_counts_the_evaluators_runs(tmp_path):
    out = tmp_path / 'sets.json'
    assert formation_sets.main(['--set', 'corner', '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    assert list(report['sets']) == ['corner']
    runs = evaluate(formation_sets.formation_paths('corner'),
                    list(formation_sets.CORNER_GOALS), 'ddpg', MODELS,
                    formation_sets.STEP_LIMIT, LIMITS)[0]
    line = report['sets']['corner']
    assert line == formation_sets.summarize_set(runs)
    # case1 to case4 have 2, 3, 5 and 6 followers, four goals each.
    assert (line['runs'], line['followers']) == (16, 64)
    assert line['followers_inside_bar'] + len(line['outside_bar']) == 64


def test_a_missed_follower_is_listed_with_its_errors():
    run = {'formation': 'f', 'goal': [1.0, 2.0], 'reached': True, 'leader_time_ratio': 1.01,
           'min_separation_m': 12.0, 'followers': {
               'usv1': {'mean_abs_distance_error_m': 0.5, 'mean_abs_angle_error_deg': 1.0},
               'usv2': {'mean_abs_distance_error_m': 0.5, 'mean_abs_angle_error_deg': 2.5}}}
    line = formation_sets.summarize_set([run])
    assert line['followers_inside_bar'] == 1
    assert line['outside_bar'] == [{'formation': 'f', 'goal': [1.0, 2.0], 'follower': 'usv2',
                                    'mean_abs_distance_error_m': 0.5,
                                    'mean_abs_angle_error_deg': 2.5}]
    assert line['mean_abs_angle_error_deg'] == pytest.approx(1.75)


def test_a_missing_models_directory_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'no_models')
    assert formation_sets.main(['--set', 'corner', '--models', missing,
                                '--json', str(tmp_path / 'x.json')]) == 2
    assert 'no_models' in capsys.readouterr().err
