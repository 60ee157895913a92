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
    beyond = formation_sets.followers_beyond_limits(
        [load_formation(path) for path in formation_sets.formation_paths('corner')], LIMITS)
    assert line == formation_sets.summarize_set(runs, beyond)
    # case1 to case4 have 2, 3, 5 and 6 followers, four goals each.
    assert (line['runs'], line['followers']) == (16, 64)
    assert line['followers_inside_bar'] + len(line['outside_bar']) == 64


def two_follower_run(angle_errors_deg):
    return {'formation': 'f', 'goal': [1.0, 2.0], 'reached': True, 'leader_time_ratio': 1.01,
            'min_separation_m': 12.0, 'followers': {
                vessel: {'mean_abs_distance_error_m': 0.5, 'mean_abs_angle_error_deg': angle}
                for vessel, angle in zip(('usv1', 'usv2'), angle_errors_deg)}}


def test_a_missed_follower_is_listed_with_its_errors():
    line = formation_sets.summarize_set([two_follower_run((1.0, 2.5))], {'f': set()})
    assert line['followers_inside_bar'] == 1
    assert line['outside_bar'] == [{'formation': 'f', 'goal': [1.0, 2.0], 'follower': 'usv2',
                                    'mean_abs_distance_error_m': 0.5,
                                    'mean_abs_angle_error_deg': 2.5,
                                    'slot_within_limits': True}]
    assert line['mean_abs_angle_error_deg'] == pytest.approx(1.75)
    assert (line['feasible_followers'], line['feasible_outside_bar']) == (2, 1)
    assert line['largest_feasible_bar_share'] == pytest.approx(1.25)


def test_a_slot_beyond_the_limits_is_marked_and_left_out_of_the_feasible_figures():
    line = formation_sets.summarize_set([two_follower_run((1.9, 2.5))], {'f': {'usv2'}})
    assert [miss['slot_within_limits'] for miss in line['outside_bar']] == [False]
    assert (line['feasible_followers'], line['feasible_outside_bar']) == (1, 0)
    # usv1 is inside, at 0.95 of the bar on its angle: near the edge.
    assert line['feasible_near_edge'] == 1
    assert line['largest_feasible_bar_share'] == pytest.approx(0.95)


def test_the_sums_past_the_corners_leave_the_corner_set_out(capsys):
    far = formation_sets.summarize_set([two_follower_run((1.95, 2.5))], {'f': set()})
    near = formation_sets.summarize_set([two_follower_run((0.2, 0.4))], {'f': set()})
    formation_sets.print_past_corners({'corner': far, 'held-out': near, 'unseen': far})
    assert capsys.readouterr().out == (
        'past the corners: 3 of 4 followers inside; of 4 in feasible slots 1 outside and 1 inside '
        'past 0.9 of the bar; largest error 1.250 of the bar\n')


def test_a_missing_models_directory_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'no_models')
    assert formation_sets.main(['--set', 'corner', '--models', missing,
                                '--json', str(tmp_path / 'x.json')]) == 2
    assert 'no_models' in capsys.readouterr().err
