"""The preview follower of benchmarks/preview_horizon.py holds a slot it knows the way to."""

import json
import math
import os

from _benchmarks import load_benchmark
import pytest
from usv_formation import geometry, kinematics, metrics
from usv_formation.formation import load_formation
from usv_policy.evaluate import model_follower_layout
from usv_policy.rollout import DdpgController, run_formation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
preview_horizon = load_benchmark('preview_horizon')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
MODELS = os.path.join(ROOT, 'models')


def straight_pair(tmp_path, offset_m):
    """Write a leader heading north and a left follower ``offset_m`` behind its slot."""
    x, y = geometry.slot_position(250.0, 250.0, math.pi / 2.0, 1.0, 30.0, math.radians(150.0))
    path = tmp_path / 'pair.yaml'
    path.write_text(
        'name: pair\nvessels:\n'
        '  - {id: usv0, type: leader, position: [250.0, 250.0], heading_deg: 90.0, '
        'speed: 5.0}\n'
        f'  - {{id: usv1, type: left, follow: usv0, position: [{x:.3f}, {y - offset_m:.3f}], '
        'distance: 30.0, angle_deg: 150.0}\n')
    return str(path)


def test_the_preview_follower_closes_on_its_slot_and_stays_in_it(tmp_path):
    formation = load_formation(straight_pair(tmp_path, 8.0))
    controller = preview_horizon.actors_controller(formation, LIMITS, MODELS)
    result = preview_horizon.preview(formation, (250.0, 450.0), 'usv1', LIMITS, controller,
                                     [5], 30)
    distance_error, angle_error = result['preview']['5']['errors']
    # Started 8 m off, it is in its slot by the bar's half.
    assert distance_error < 0.05 and angle_error < 0.1


def test_vessels_that_are_not_at_the_back_of_a_chain_are_refused(tmp_path, capsys):
    case2 = os.path.join(ROOT, 'params', 'formations', 'case2.yaml')
    out = tmp_path / 'out.json'
    for follower, reason in (('usv1', 'usv3 follow usv1; pick a vessel at the back'),
                             ('usv0', 'usv0 is the leader'), ('usv9', "no vessel 'usv9'")):
        assert preview_horizon.main(['--formation', case2, '--goal', '480,300', '--follower',
                                     follower, '--json', str(out)]) == 2
        assert reason in capsys.readouterr().err
    assert preview_horizon.main(['--formation', case2, '--goal', '480,300', '--follower',
                                 'usv3', '--models', str(tmp_path), '--json', str(out)]) == 2
    assert str(tmp_path) in capsys.readouterr().err
    assert not out.exists()
    for refused in (['--horizon', '0'], ['--iterations', '0']):
        with pytest.raises(SystemExit):
            preview_horizon.main(['--formation', case2, '--goal', '1,2', '--follower', 'usv3',
                                  *refused])


def test_the_report_scores_the_actors_as_the_evaluator_does(tmp_path):
    path = straight_pair(tmp_path, 8.0)
    out = tmp_path / 'out.json'
    assert preview_horizon.main(['--formation', path, '--goal', '250,450', '--follower',
                                 'usv1', '--horizon', '3', '--iterations', '5',
                                 '--json', str(out)]) == 0
    run, = json.loads(out.read_text())['runs']
    assert set(run['preview']) == {'3'}
    formation = load_formation(path)
    controller = DdpgController(formation, LIMITS, MODELS, model_follower_layout(MODELS))
    states = run_formation(formation, (250.0, 450.0), controller, LIMITS, 300)
    expected = metrics.summarize_run(formation, states, (250.0, 450.0), LIMITS)
    assert run['steps'] == expected['steps']
    follower = expected['followers']['usv1']
    assert run['actors'] == [follower['mean_abs_distance_error_m'],
                             follower['mean_abs_angle_error_deg']]
