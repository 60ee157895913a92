"""The turn-exit report finds the leader's last turn and relates each miss to it."""

import json
import math
import os

from _benchmarks import load_benchmark
import numpy as np
import pytest
from usv_formation import kinematics, metrics
from usv_formation.formation import load_formation
from usv_policy.evaluate import evaluate

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
turn_exits = load_benchmark('turn_exits')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
CASE1 = os.path.join(ROOT, 'params', 'formations', 'case1.yaml')


def test_the_turn_end_is_the_sample_after_the_last_heading_change():
    # A turn across +-pi from sample 2 to 5, then a change too small to be a turn.
    heading = np.array([0.0, 0.0, 3.0, -3.1, -3.0, -2.9, -2.9, -2.9 + math.radians(0.2)])
    assert turn_exits.leader_turn_end(heading) == 5
    assert turn_exits.leader_turn_end(np.zeros(9)) == 0


def test_a_follower_left_behind_by_a_turn_is_reported_against_it():
    # The leader turns left by 2 deg per sample for 10 samples, then runs straight; the
    # followers stay where they start, heading north, without turning.
    formation = load_formation(CASE1)
    states = np.repeat(formation.initial_state()[None], 41, axis=0)
    leader = states[:, 0]
    for k in range(40):
        turn = math.radians(2.0) if k < 10 else 0.0
        leader[k + 1, 3] = leader[k, 3] + turn
        leader[k + 1, :2] = leader[k, :2] + 5.0 * np.array([math.cos(leader[k + 1, 3]),
                                                            math.sin(leader[k + 1, 3])])
    summary = metrics.summarize_run(formation, states, (250.0, 400.0), LIMITS)
    rows = turn_exits.exits(formation, states, summary['followers'], LIMITS)
    assert [row['follower'] for row in rows] == ['usv1', 'usv2']
    _, angle_error = metrics.follower_errors(formation, states)
    for column, row in enumerate(rows):
        assert row['mean_abs_distance_error_m'] == (
            summary['followers'][row['follower']]['mean_abs_distance_error_m'])
        assert (row['steps'], row['first_scored_sample'], row['leader_turn_end']) == (40, 20, 10)
        assert row['heading_off_followed_at_turn_end_deg'] == pytest.approx(-20.0)
        assert row['scored_samples_at_turn_limit'] == 0
        peak = np.degrees(np.abs(angle_error[20:, column]))
        assert row['peak_abs_angle_error_deg'] == pytest.approx(peak.max())
        assert row['peak_sample'] == 20 + int(peak.argmax())


def test_the_command_line_reports_exactly_the_evaluators_misses(tmp_path):
    out = tmp_path / 'exits.json'
    assert turn_exits.main(['--formation', CASE1, '--goal', '480,300', '--goal', '50,50',
                            '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    runs, _ = evaluate([CASE1], [(480.0, 300.0), (50.0, 50.0)], 'ddpg',
                       os.path.join(ROOT, 'models'), turn_exits.STEP_LIMIT, LIMITS)
    assert [run['goal'] for run in report['runs']] == [run['goal'] for run in runs]
    for got, run in zip(report['runs'], runs):
        outside = [vid for vid, f in run['followers'].items()
                   if f['mean_abs_distance_error_m'] > 1.0 or f['mean_abs_angle_error_deg'] > 2.0]
        assert [row['follower'] for row in got['misses']] == outside


def test_a_missing_formation_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'nowhere.yaml')
    assert turn_exits.main(['--formation', missing, '--json', str(tmp_path / 'x.json')]) == 2
    assert 'nowhere.yaml' in capsys.readouterr().err
    assert not (tmp_path / 'x.json').exists()
