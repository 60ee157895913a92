"""Formation sets: the evaluator on the named sets of formations and goals the report scores.

``models/TRAINING.md`` counts the followers inside the bar's 1 m and 2 deg on these sets;
this script is how those counts are made. The sets, each a list of formations times a list
of goals:

- ``corner``: case1 to case4 x the four corner goals (the bar's 16 runs).
- ``other``: case1 to case4 x four other goals.
- ``untuned``: ``wedge5``, ``column4``, ``diamond8``, ``scattered`` x the other goals.
- ``held-out``: ``vee6``, ``echelon4`` (session 6) x all eight goals.
- ``fresh``: ``arrow7``, ``lopsided6``, ``echelon_left4`` (session 16) x all eight.
- ``unseen``: ``echelon6_tight``, ``zigzag5``, ``vee9`` (session 28; topologies in no
  training formation) x all eight.

Per set it prints and writes the followers inside the bar, the mean errors, the closest
approach, the largest leader time ratio, whether every leader arrived, and every follower
outside the bar, marked where its slot fails the core's steady-turn check (no controller holds
it through a long turn). Of the other, feasible, followers it also counts those inside but
past 0.9 of the bar and gives the largest error in units of the bar: which follower is just
outside changes from seed to seed, and that tail is steadier than the count. A last line sums
the sets past the corners. Usage::

    python benchmarks/formation_sets.py [--set NAME ...] [--controller ddpg|classical]
        [--models models] [--json output/formation_sets.json]

(one command line; without ``--set`` every set).
"""

import argparse
import json
import os
import sys

from usv_formation import kinematics, metrics
from usv_formation.formation import CORNER_GOALS, load_formation
from usv_policy.evaluate import evaluate_formations

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEP_LIMIT = 300
OTHER_GOALS = ((480.0, 300.0), (300.0, 20.0), (20.0, 200.0), (150.0, 480.0))
ALL_GOALS = CORNER_GOALS + OTHER_GOALS
CASES = ('case1', 'case2', 'case3', 'case4')
SETS = {
    'corner': (CASES, CORNER_GOALS),
    'other': (CASES, OTHER_GOALS),
    'untuned': (('wedge5', 'column4', 'diamond8', 'scattered'), OTHER_GOALS),
    'held-out': (('vee6', 'echelon4'), ALL_GOALS),
    'fresh': (('arrow7', 'lopsided6', 'echelon_left4'), ALL_GOALS),
    'unseen': (('echelon6_tight', 'zigzag5', 'vee9'), ALL_GOALS),
}
# A feasible follower inside the bar but past this share of it counts as near its edge.
NEAR_EDGE_SHARE = 0.9


def formation_paths(name):
    """Return the formation files of set ``name``."""
    return [os.path.join(_ROOT, 'params', 'formations', f'{formation}.yaml')
            for formation in SETS[name][0]]


def followers_beyond_limits(formations, limits):
    """Map each formation's name to its followers whose slot fails the steady-turn check."""
    return {formation.name: {vessel_id for vessel_id, _, _
                             in formation.slots_beyond_limits(limits)}
            for formation in formations}


def bar_share(errors):
    """Return a follower's larger mean error in units of the bar (above 1: outside)."""
    return max(errors['mean_abs_distance_error_m'] / metrics.BAR_DISTANCE_M,
               errors['mean_abs_angle_error_deg'] / metrics.BAR_ANGLE_DEG)


def summarize_set(runs, beyond):
    """Return one set's line of the report from its evaluator rows ``runs``.

    ``beyond`` is :func:`followers_beyond_limits` of the set's formations.
    """
    followers = [(run, vessel, errors) for run in runs
                 for vessel, errors in run['followers'].items()]
    feasible_shares = [bar_share(errors) for run, vessel, errors in followers
                       if vessel not in beyond[run['formation']]]
    outside = [{'formation': run['formation'], 'goal': run['goal'], 'follower': vessel,
                'mean_abs_distance_error_m': errors['mean_abs_distance_error_m'],
                'mean_abs_angle_error_deg': errors['mean_abs_angle_error_deg'],
                'slot_within_limits': vessel not in beyond[run['formation']]}
               for run, vessel, errors in followers
               if not metrics.inside_bar(errors['mean_abs_distance_error_m'],
                                         errors['mean_abs_angle_error_deg'])]
    feasible_outside = sum(miss['slot_within_limits'] for miss in outside)
    return {
        'runs': len(runs), 'followers': len(followers),
        'followers_inside_bar': len(followers) - len(outside),
        'feasible_followers': len(feasible_shares),
        'feasible_outside_bar': feasible_outside,
        'feasible_near_edge': sum(NEAR_EDGE_SHARE < share for share in feasible_shares)
        - feasible_outside,
        'largest_feasible_bar_share': max(feasible_shares, default=0.0),
        'mean_abs_distance_error_m': sum(e['mean_abs_distance_error_m']
                                         for _, _, e in followers) / len(followers),
        'mean_abs_angle_error_deg': sum(e['mean_abs_angle_error_deg']
                                        for _, _, e in followers) / len(followers),
        'min_separation_m': min(run['min_separation_m'] for run in runs),
        'max_leader_time_ratio': max(run['leader_time_ratio'] for run in runs),
        'every_goal_reached': all(run['reached'] for run in runs),
        'outside_bar': outside,
    }


def print_outside(misses):
    """Print one line per follower outside the bar, as :func:`summarize_set` lists them."""
    for miss in misses:
        print(f'  outside: {miss["formation"]} {miss["follower"]} -> '
              f'{miss["goal"][0]:g},{miss["goal"][1]:g}: '
              f'{miss["mean_abs_distance_error_m"]:.2f} m '
              f'{miss["mean_abs_angle_error_deg"]:.2f} deg'
              f'{"" if miss["slot_within_limits"] else " (slot beyond the limits)"}')


def print_past_corners(lines):
    """Print the sums over the sets past the corners, of the lines :func:`summarize_set` gave."""
    past = [line for name, line in lines.items() if name != 'corner']
    if not past:
        return
    total = {key: sum(line[key] for line in past)
             for key in ('followers', 'followers_inside_bar', 'feasible_followers',
                         'feasible_outside_bar', 'feasible_near_edge')}
    print(f'past the corners: {total["followers_inside_bar"]} of {total["followers"]} followers '
          f'inside; of {total["feasible_followers"]} in feasible slots '
          f'{total["feasible_outside_bar"]} outside and {total["feasible_near_edge"]} inside past '
          f'{NEAR_EDGE_SHARE:g} of the bar; largest error '
          f'{max(line["largest_feasible_bar_share"] for line in past):.3f} of the bar')


def main(argv=None):
    """Evaluate every chosen set, print one line per set and its misses, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--set', action='append', dest='sets', choices=tuple(SETS),
                        help='a set to score, repeatable (default: every set)')
    parser.add_argument('--controller', choices=('ddpg', 'classical'), default='ddpg')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'formation_sets.json'))
    args = parser.parse_args(argv)
    names = args.sets or list(SETS)
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        lines = {}
        for name in names:
            formations = [load_formation(path) for path in formation_paths(name)]
            runs = evaluate_formations(formations, list(SETS[name][1]), args.controller,
                                       args.models, STEP_LIMIT, limits)[0]
            lines[name] = summarize_set(runs, followers_beyond_limits(formations, limits))
    except (OSError, ValueError) as error:
        print(f'formation_sets: error: {error}', file=sys.stderr)
        return 2
    for name, line in lines.items():
        print(f'{name}: {line["followers_inside_bar"]} of {line["followers"]} followers '
              f'inside; mean {line["mean_abs_distance_error_m"]:.3f} m / '
              f'{line["mean_abs_angle_error_deg"]:.2f} deg; closest approach '
              f'{line["min_separation_m"]:.1f} m; time ratio at most '
              f'{line["max_leader_time_ratio"]:.3f}; every goal reached: '
              f'{line["every_goal_reached"]}')
        print_outside(line['outside_bar'])
    print_past_corners(lines)
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as out:
        json.dump({'controller': args.controller, 'models': args.models, 'sets': lines},
                  out, indent=1)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
