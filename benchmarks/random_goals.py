"""Random goals: the evaluator on goals drawn uniformly over the area, not hand-picked ones.

The bar's goals (the corners and four others) all lie far from the start; goals drawn over
the whole area also fall inside the leader's turning circle at the start
(:func:`usv_formation.mdp.goal_inside_turning_circle`), which a leader that only turns
towards the goal never reaches (:func:`usv_formation.mdp.escape_turning_circle`). Per
formation it prints and writes the goals reached, how many lay inside a turning circle, the
largest leader time ratio over the others (inside one the shortest-time bound is only the
straight-line fallback, see :mod:`usv_formation.metrics`), the followers inside the bar's
1 m and 2 deg and the closest approach. Usage::

    python benchmarks/random_goals.py [--formation FILE ...] [--count 60] [--seed 0]
        [--controller ddpg|classical] [--models models] [--json output/random_goals.json]

(one command line; without ``--formation`` case1 to case4).
"""

import argparse
import json
import os
import sys

import numpy as np
from usv_formation import kinematics, mdp, metrics
from usv_formation.formation import load_formation
from usv_policy.evaluate import DEFAULT_FORMATIONS, evaluate

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEP_LIMIT = 300
# The training area of params/training.yaml, less a margin so that no goal is on its edge.
AREA_LOW_M, AREA_HIGH_M = 20.0, 480.0


def draw_goals(count, seed):
    """Return ``count`` goals ``(x, y)`` drawn uniformly over the area by ``seed``."""
    rng = np.random.default_rng(seed)
    return [tuple(goal) for goal in rng.uniform(AREA_LOW_M, AREA_HIGH_M, size=(count, 2))]


def summarize_formation(formation, runs, limits):
    """Return one formation's line of the report from its evaluator rows ``runs``."""
    leader_start = formation.initial_state()[0]
    # The vessel limit's circle, the one the time ratio's bound is drawn with.
    inside_circle = [bool(mdp.goal_inside_turning_circle(
        leader_start, *run['goal'], limits.leader_turn_rate_max, limits.sample_time))
        for run in runs]
    exact = [run['leader_time_ratio'] for run, inside in zip(runs, inside_circle)
             if run['reached'] and not inside]
    followers = [f for run in runs for f in run['followers'].values()]
    return {
        'formation': formation.name, 'goals': len(runs),
        'reached': sum(run['reached'] for run in runs),
        'inside_turning_circle': sum(inside_circle),
        'reached_inside_turning_circle': sum(run['reached'] for run, inside
                                             in zip(runs, inside_circle) if inside),
        'max_leader_time_ratio_outside': max(exact) if exact else None,
        'followers': len(followers),
        'followers_inside_bar': sum(metrics.inside_bar(f['mean_abs_distance_error_m'],
                                                       f['mean_abs_angle_error_deg'])
                                    for f in followers),
        'min_separation_m': min(run['min_separation_m'] for run in runs),
        'unreached_goals': [run['goal'] for run in runs if not run['reached']],
    }


def main(argv=None):
    """Evaluate every formation on the drawn goals, print one line each, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', action='append', help='formation YAML, repeatable')
    parser.add_argument('--count', type=int, default=60, help='goals drawn (default 60)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the goals (default 0)')
    parser.add_argument('--controller', choices=('ddpg', 'classical'), default='ddpg')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'random_goals.json'))
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f'--count must be at least 1, got {args.count}')
    goals = draw_goals(args.count, args.seed)
    paths = args.formation or [os.path.join(_ROOT, path) for path in DEFAULT_FORMATIONS]
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        formations = [load_formation(path) for path in paths]
        lines = [summarize_formation(formation, evaluate(
            [path], goals, args.controller, args.models, STEP_LIMIT, limits)[0], limits)
            for path, formation in zip(paths, formations)]
    except (OSError, ValueError) as error:
        print(f'random_goals: error: {error}', file=sys.stderr)
        return 2
    for line in lines:
        ratio = line['max_leader_time_ratio_outside']
        print(f'{line["formation"]}: {line["reached"]} of {line["goals"]} goals reached '
              f'({line["reached_inside_turning_circle"]} of the '
              f'{line["inside_turning_circle"]} inside a turning circle); time ratio at '
              f'most {"-" if ratio is None else f"{ratio:.3f}"} outside them; '
              f'{line["followers_inside_bar"]} of {line["followers"]} followers inside; '
              f'closest approach {line["min_separation_m"]:.1f} m')
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as out:
        json.dump({'controller': args.controller, 'models': args.models, 'seed': args.seed,
                   'goals': [list(goal) for goal in goals], 'formations': lines}, out,
                  indent=1)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
