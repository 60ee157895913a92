"""The first-rank-offset benchmark starts deep chains in their slots behind moved first ranks."""

import json
import math
import os

from _benchmarks import load_benchmark
import numpy as np
import pytest
from usv_formation import geometry, kinematics, metrics
from usv_policy.evaluate import evaluate_formations

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
first_rank_offsets = load_benchmark('first_rank_offsets')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))


def start_errors(formation):
    """Return each follower's start distance (m) and angle (rad) errors, by id."""
    distance_error, angle_error = metrics.follower_errors(formation, formation.initial_state())
    return {vessel.id: (d, a) for vessel, d, a
            in zip(formation.followers, distance_error, angle_error)}


def test_only_the_first_ranks_start_off_their_slots():
    angle = math.radians(155.0)
    formation = first_rank_offsets.echelon_pair(4, 26.0, angle, 10.0, 0.7)
    assert formation.ids == [f'usv{i}' for i in range(9)]
    follows = {v.id: (v.role, v.follow) for v in formation.followers}
    assert follows['usv7'] == ('left', 'usv5') and follows['usv8'] == ('right', 'usv6')
    assert follows['usv1'] == ('left', 'usv0') and follows['usv2'] == ('right', 'usv0')
    assert all((v.distance, v.angle) == (26.0, angle) for v in formation.followers)
    errors = start_errors(formation)
    for vessel_id in ('usv3', 'usv4', 'usv5', 'usv6', 'usv7', 'usv8'):
        np.testing.assert_allclose(errors[vessel_id], (0.0, 0.0), atol=1e-9)
    leader = formation.leader
    for vessel_id, side in (('usv1', geometry.LEFT), ('usv2', geometry.RIGHT)):
        vessel = formation.vessel(vessel_id)
        slot = geometry.slot_position(leader.x, leader.y, leader.heading, side, 26.0, angle)
        offset = np.subtract((vessel.x, vessel.y), slot)
        np.testing.assert_allclose(offset, 10.0 * np.array([math.cos(0.7), math.sin(0.7)]))


def test_followers_beyond_the_limits_are_left_out_and_misses_listed():
    # At 30 m / 150 deg the fourth ranks fail the steady-turn check (10.0 m/s in a turn).
    formation = first_rank_offsets.echelon_pair(4, 30.0, math.radians(150.0), 10.0, 0.0)
    inside = {'mean_abs_distance_error_m': 0.2, 'mean_abs_angle_error_deg': 1.0,
              'settle_step': 12}
    outside = {'mean_abs_distance_error_m': 0.2, 'mean_abs_angle_error_deg': 2.5,
               'settle_step': None}
    followers = {v.id: inside for v in formation.followers}
    runs = [{'formation': formation.name, 'goal': [50.0, 450.0], 'reached': True,
             'min_separation_m': 20.0,
             'followers': {**followers, 'usv5': outside, 'usv7': outside}}]
    line = first_rank_offsets.summarize_slot([formation], runs, LIMITS)
    assert (line['followers_beyond_limits'], line['feasible_followers']) == (2, 6)
    assert line['feasible_inside_bar'] == 5
    assert [miss['follower'] for miss in line['outside_bar']] == ['usv5']


def test_the_report_is_the_evaluators_runs_per_slot(tmp_path):
    out = tmp_path / 'offsets.json'
    assert first_rank_offsets.main(['--distance', '30', '--angle', '160', '--depth', '2',
                                    '--directions', '2', '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    line, = report['slots']
    formations = [first_rank_offsets.echelon_pair(2, 30.0, math.radians(160.0), 10.0, k * math.pi)
                  for k in range(2)]
    runs = evaluate_formations(formations, list(first_rank_offsets.ALL_GOALS), 'ddpg',
                               os.path.join(ROOT, 'models'), first_rank_offsets.STEP_LIMIT,
                               LIMITS)[0]
    assert line == {'distance_m': 30.0, 'angle_deg': 160.0,
                    **first_rank_offsets.summarize_slot(formations, runs, LIMITS)}
    assert line['runs'] == 16 and line['feasible_followers'] == 64
    assert line['every_goal_reached']


@pytest.mark.parametrize('argv, message', [
    (['--depth', '0'], '--depth must be at least 1'),
    (['--directions', '0'], '--directions must be at least 1'),
    (['--offset', '-1'], '--offset must be 0 or more'),
    (['--angle', '190'], '--angle must be at most 180'),
    (['--distance', '0'], 'must be above 0'),
])
def test_bad_arguments_are_refused_by_name(argv, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        first_rank_offsets.main(argv)
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err


def test_a_missing_models_directory_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'no-models')
    assert first_rank_offsets.main(['--depth', '1', '--directions', '1', '--distance', '30',
                                    '--angle', '160', '--models', missing,
                                    '--json', str(tmp_path / 'x.json')]) == 2
    assert 'no-models' in capsys.readouterr().err
