"""First-rank offsets: deep same-side chains in their slots behind a first rank started off.

A start transient amplifies down a chain: each rank's swing moves the slot of the rank behind
it (models/TRAINING.md, session 45). This benchmark isolates that. For every slot given
(``--distance`` x ``--angle``) it builds a leader at (250, 250) heading 90 deg with a left and
a right chain of ``--depth`` followers, every follower on the side of the vessel it follows,
every one in its slot except the two first ranks, started ``--offset`` m off theirs in one of
``--directions`` directions, evenly spaced (one formation per direction). It runs each to the
eight goals of ``formation_sets.py`` and prints and writes, per slot, the followers whose slot
passes the steady-turn check, how many of them are inside the bar's 1 m and 2 deg, and every
one outside. Usage::

    python benchmarks/first_rank_offsets.py [--distance 26 --distance 30 ...]
        [--angle 155 --angle 160 ...] [--depth 4] [--offset 10] [--directions 8]
        [--controller ddpg|classical] [--models models] [--json output/first_rank_offsets.json]

(one command line; by default 26 and 30 m times 155 and 160 deg).
"""

import argparse
import math
import os
import sys

from formation_sets import ALL_GOALS, followers_beyond_limits, print_outside, STEP_LIMIT
from torch_report import write_report
from usv_formation import kinematics, metrics
from usv_formation.formation import (LEADER, LEFT_ROLE, make_formation, RIGHT_ROLE,
                                     SIDE_OF_ROLE, VesselSpec)
from usv_formation.geometry import slot_position
from usv_policy.evaluate import evaluate_formations

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LEADER_START = (250.0, 250.0, math.pi / 2.0, 5.0)  # x, y (m), heading (rad), speed (m/s)


def echelon_pair(depth, distance, angle, offset, direction):
    """Return the formation of a left and a right chain, first ranks ``offset`` m off.

    ``distance`` (m) and ``angle`` (rad) are every follower's slot; ``direction`` (rad,
    counter-clockwise from +x) is where the two first ranks are moved from theirs. Every
    other follower starts in the slot of the vessel it follows as that vessel starts, with
    the leader's heading and speed.
    """
    x0, y0, heading, speed = LEADER_START
    specs = [VesselSpec('usv0', LEADER, x0, y0, heading, speed)]
    for first, role in enumerate((LEFT_ROLE, RIGHT_ROLE), 1):
        ahead, (x, y) = 'usv0', (x0, y0)
        for rank in range(depth):
            vessel_id = f'usv{first + 2 * rank}'
            x, y = slot_position(x, y, heading, SIDE_OF_ROLE[role], distance, angle)
            if rank == 0:
                x, y = x + offset * math.cos(direction), y + offset * math.sin(direction)
            specs.append(VesselSpec(vessel_id, role, float(x), float(y), heading, speed,
                                    ahead, distance, angle))
            ahead = vessel_id
    name = (f'echelons{depth}_{distance:g}m_{math.degrees(angle):g}deg_'
            f'{offset:g}m_at_{math.degrees(direction):g}deg')
    return make_formation(name, specs)


def summarize_slot(formations, runs, limits):
    """Return one slot's line of the report from its formations and evaluator rows ``runs``.

    Followers whose slot fails the steady-turn check (no controller holds it through a long
    turn) are counted apart, not among the feasible ones.
    """
    beyond = followers_beyond_limits(formations, limits)
    feasible, outside = 0, []
    for run in runs:
        for vessel_id, errors in run['followers'].items():
            if vessel_id in beyond[run['formation']]:
                continue
            feasible += 1
            if not metrics.inside_bar(errors['mean_abs_distance_error_m'],
                                      errors['mean_abs_angle_error_deg']):
                outside.append({'formation': run['formation'], 'goal': run['goal'],
                                'follower': vessel_id, **errors, 'slot_within_limits': True})
    return {
        'runs': len(runs),
        'followers_beyond_limits': sum(len(run['followers']) for run in runs) - feasible,
        'feasible_followers': feasible,
        'feasible_inside_bar': feasible - len(outside),
        'every_goal_reached': all(run['reached'] for run in runs),
        'min_separation_m': min(run['min_separation_m'] for run in runs),
        'outside_bar': outside,
    }


def positive(text):
    """Argparse type: a float above 0."""
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'must be above 0, got {text}')
    return value


def main(argv=None):
    """Evaluate every slot's chains, print one line per slot and its misses, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--distance', action='append', type=positive,
                        help='slot distance (m), repeatable (default 26 and 30)')
    parser.add_argument('--angle', action='append', type=positive,
                        help='slot formation angle (deg, up to 180), repeatable '
                             '(default 155 and 160)')
    parser.add_argument('--depth', type=int, default=4, help='followers per chain (default 4)')
    parser.add_argument('--offset', type=float, default=10.0,
                        help="first ranks' start offset (m, default 10)")
    parser.add_argument('--directions', type=int, default=8,
                        help='directions of that offset, one formation each (default 8)')
    parser.add_argument('--controller', choices=('ddpg', 'classical'), default='ddpg')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'first_rank_offsets.json'))
    args = parser.parse_args(argv)
    distances = args.distance or [26.0, 30.0]
    angles = args.angle or [155.0, 160.0]
    if args.depth < 1:
        parser.error(f'--depth must be at least 1, got {args.depth}')
    if args.directions < 1:
        parser.error(f'--directions must be at least 1, got {args.directions}')
    if args.offset < 0.0:
        parser.error(f'--offset must be 0 or more, got {args.offset}')
    if any(angle > 180.0 for angle in angles):
        parser.error(f'--angle must be at most 180 deg, got {max(angles)}')
    lines = []
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        for distance in distances:
            for angle in angles:
                formations = [echelon_pair(args.depth, distance, math.radians(angle),
                                           args.offset, 2.0 * math.pi * k / args.directions)
                              for k in range(args.directions)]
                runs = evaluate_formations(formations, list(ALL_GOALS), args.controller,
                                           args.models, STEP_LIMIT, limits)[0]
                lines.append({'distance_m': distance, 'angle_deg': angle,
                              **summarize_slot(formations, runs, limits)})
    except (OSError, ValueError) as error:
        print(f'first_rank_offsets: error: {error}', file=sys.stderr)
        return 2
    for line in lines:
        print(f'{line["distance_m"]:g} m / {line["angle_deg"]:g} deg: '
              f'{line["feasible_inside_bar"]} of {line["feasible_followers"]} feasible followers '
              f'inside ({line["followers_beyond_limits"]} beyond the limits left out); '
              f'closest approach {line["min_separation_m"]:.1f} m; every goal reached: '
              f'{line["every_goal_reached"]}')
        print_outside(line['outside_bar'])
    write_report(args.json, {'controller': args.controller, 'models': args.models,
                             'depth': args.depth, 'offset_m': args.offset,
                             'directions': args.directions, 'slots': lines})
    return 0


if __name__ == '__main__':
    sys.exit(main())
