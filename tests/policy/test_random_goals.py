"""The random-goal benchmark draws its goals by seed and reports the evaluator's runs."""

import json
import os

from _benchmarks import load_benchmark
from usv_formation import kinematics, mdp
from usv_formation.formation import load_formation
from usv_policy.evaluate import evaluate

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
random_goals = load_benchmark('random_goals')
LIMITS = kinematics.VesselLimits.from_yaml(os.path.join(ROOT, 'params', 'vessels.yaml'))
CASE1 = os.path.join(ROOT, 'params', 'formations', 'case1.yaml')
MODELS = os.path.join(ROOT, 'models')


def test_goals_are_drawn_by_seed_inside_the_area():
    goals = random_goals.draw_goals(50, 0)
    assert goals == random_goals.draw_goals(50, 0) != random_goals.draw_goals(50, 1)
    assert all(random_goals.AREA_LOW_M <= v <= random_goals.AREA_HIGH_M
               for goal in goals for v in goal)


def test_the_report_counts_the_evaluators_runs_and_every_leader_arrives(tmp_path):
    # Seed 0's first 13 goals hold three inside the leader's turning circle at case1's start.
    out = tmp_path / 'random.json'
    assert random_goals.main(['--formation', CASE1, '--count', '13', '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    goals = random_goals.draw_goals(13, 0)
    assert report['goals'] == [list(goal) for goal in goals]
    start = load_formation(CASE1).initial_state()[0]
    inside = [mdp.goal_inside_turning_circle(start, *goal, LIMITS.leader_turn_rate_max,
                                             LIMITS.sample_time) for goal in goals]
    assert sum(inside) == 3
    runs = evaluate([CASE1], goals, 'ddpg', MODELS, random_goals.STEP_LIMIT, LIMITS)[0]
    line, = report['formations']
    assert line == random_goals.summarize_formation(load_formation(CASE1), runs, LIMITS)
    assert (line['goals'], line['inside_turning_circle']) == (13, 3)
    assert line['reached'] == line['reached_inside_turning_circle'] + 10 == 13
    assert line['unreached_goals'] == []
    assert line['followers'] == 26


def test_a_bad_formation_file_is_an_error_that_names_it(tmp_path, capsys):
    missing = str(tmp_path / 'none.yaml')
    assert random_goals.main(['--formation', missing, '--json', str(tmp_path / 'x.json')]) == 2
    assert 'none.yaml' in capsys.readouterr().err
