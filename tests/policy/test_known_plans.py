"""The known-plans benchmark feeds each follower the commands the vessel ahead then sends."""

import json
import os

from _benchmarks import load_benchmark
import numpy as np
import pytest
from usv_formation import kinematics, metrics
from usv_formation.formation import load_formation
from usv_policy.evaluate import evaluate, model_follower_layout

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
known_plans = load_benchmark('known_plans')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
MODELS = os.path.join(ROOT, 'models')
CASE2 = os.path.join(ROOT, 'params', 'formations', 'case2.yaml')
GOAL = (50.0, 450.0)


def test_the_window_is_the_vessels_commands_from_the_step_its_last_held():
    commands = np.arange(12.0).reshape(6, 2)
    assert known_plans.known_window(commands, 2, 1, 3).tolist() == [5.0, 7.0, 9.0]
    assert known_plans.known_window(commands, 4, 0, 4).tolist() == [8.0, 10.0, 10.0, 10.0]


def test_without_commands_the_controller_runs_as_the_evaluator():
    formation = load_formation(CASE2)
    controller = known_plans.KnownPlanController(formation, LIMITS, MODELS,
                                                 model_follower_layout(MODELS))
    states = known_plans.run_formation(formation, GOAL, controller, LIMITS,
                                       known_plans.STEP_LIMIT)
    expected = evaluate([CASE2], [GOAL], 'ddpg', MODELS, known_plans.STEP_LIMIT, LIMITS)[1]
    np.testing.assert_array_equal(states, expected[0][2])
    assert len(controller.sent) == len(states) - 1


def test_the_passes_end_where_each_follower_is_fed_what_the_vessel_ahead_sends():
    formation = load_formation(CASE2)
    controller = known_plans.known_plan_controller(formation, LIMITS, MODELS)
    predicted, known, change = known_plans.run_with_known_plans(controller, GOAL, passes=8)
    assert change == 0.0
    assert set(known) == set(predicted) == {v.id for v in formation.vessels[1:]}
    # The fed plans differ from the predictions, so the runs do.
    assert known != predicted


def test_the_report_counts_both_runs_and_lists_the_followers_that_cross(tmp_path):
    out = tmp_path / 'known.json'
    assert known_plans.main(['--set', 'corner', '--passes', '1', '--json', str(out)]) == 0
    line = json.loads(out.read_text())['sets']['corner']
    assert line['followers'] == 64
    gained = sum(metrics.inside_bar(*row['known']) for row in line['changed'])
    lost = sum(metrics.inside_bar(*row['predicted']) for row in line['changed'])
    assert gained + lost == len(line['changed'])
    assert line['inside_with_known_plans'] - line['inside_with_predictions'] == gained - lost


def test_models_that_observe_no_followed_plan_are_refused_by_layout(monkeypatch):
    monkeypatch.setattr(known_plans, 'model_follower_layout', lambda models_dir: 'relative')
    with pytest.raises(ValueError, match="observe no followed vessel plan .layout 'relative'"):
        known_plans.known_plan_controller(load_formation(CASE2), LIMITS, MODELS)


def test_a_missing_models_directory_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'no_models')
    assert known_plans.main(['--set', 'corner', '--models', missing,
                             '--json', str(tmp_path / 'x.json')]) == 2
    assert 'no_models' in capsys.readouterr().err
