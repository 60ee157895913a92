"""Turn exits: where in its run each follower outside the bar loses its slot.

Runs the evaluator (the same controller, the same runs) and, for every follower outside the
bar's 1 m and 2 deg, relates its run to the leader's last turn: the sample where that turn
ends against the first sample the bar scores (the second half of the run), the follower's
heading off that of the vessel it follows at the turn's end, the peak of its angle error in
the scored half, and how many samples of that half it turns at its turn-rate limit. In a
steady turn the slots of vessels two or three ranks out head away from the vessel they
follow by tens of degrees; once that vessel straightens, the follower has to turn the
offset away at its limit while its slot runs straight on. Usage::

    python benchmarks/turn_exits.py --formation params/formations/vee6.yaml
        [--formation FILE ...] [--goal X,Y ...] [--models models]
        [--json output/turn_exits.json]

(one command line; without ``--goal`` the evaluator's four corner goals).
"""

import argparse
import json
import math
import os
import sys

import numpy as np
from usv_formation import kinematics, metrics
from usv_formation.angles import wrap_angle
from usv_formation.formation import CORNER_GOALS
from usv_policy.evaluate import evaluate, parse_goal

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEP_LIMIT = 300
# A leader heading change below this per sample (deg) is no turn: its law's commands once
# it heads for its goal are hundredths of a degree per second.
TURN_THRESHOLD_DEG = 0.5
# A follower turning within this much of its limit (deg/s) counts as at the limit.
LIMIT_MARGIN_DEG = 0.1


def leader_turn_end(leader_heading):
    """Return the first sample after the leader's last turn (0: it never turns).

    ``leader_heading`` ``(S + 1,)`` in rad, unwrapped or not.
    """
    change = np.degrees(np.abs(wrap_angle(np.diff(leader_heading))))
    turning = np.nonzero(change > TURN_THRESHOLD_DEG)[0]
    return int(turning[-1]) + 1 if len(turning) else 0


def exits(formation, states, followers, limits):
    """Return one row per follower outside the bar in the run ``states`` ``(S + 1, N, 4)``.

    ``followers`` is that run's ``'followers'`` of :func:`usv_formation.metrics.summarize_run`
    (the evaluator's JSON row).
    """
    _, angle_error = metrics.follower_errors(formation, states)
    topology = formation.topology()
    heading = np.unwrap(states[:, :, kinematics.HEADING], axis=0)
    samples = len(states) - 1
    half = samples // 2
    turn_end = leader_turn_end(heading[:, 0])
    at_limit = math.degrees(limits.follower_turn_rate_max) - LIMIT_MARGIN_DEG
    rows = []
    for column, n in enumerate(topology.follower_index):
        vid = formation.ids[n]
        score = followers[vid]
        if metrics.inside_bar(score['mean_abs_distance_error_m'],
                              score['mean_abs_angle_error_deg']):
            continue
        m = topology.followed[n]
        scored = np.degrees(np.abs(angle_error[half:, column]))
        turn_rate = np.degrees(np.abs(np.diff(heading[half:, n]))) / limits.sample_time
        rows.append({
            'follower': vid,
            'mean_abs_distance_error_m': score['mean_abs_distance_error_m'],
            'mean_abs_angle_error_deg': score['mean_abs_angle_error_deg'],
            'steps': samples, 'first_scored_sample': half, 'leader_turn_end': turn_end,
            'heading_off_followed_at_turn_end_deg': float(
                np.degrees(wrap_angle(heading[turn_end, n] - heading[turn_end, m]))),
            'peak_abs_angle_error_deg': float(scored.max()),
            'peak_sample': half + int(scored.argmax()),
            'scored_samples_at_turn_limit': int((turn_rate >= at_limit).sum())})
    return rows


def main(argv=None):
    """Evaluate every formation x goal, print one line per miss and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', action='append', required=True, help='formation YAML')
    parser.add_argument('--goal', action='append', type=parse_goal,
                        help='leader goal X,Y (m), repeatable; default the corner goals')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'turn_exits.json'))
    args = parser.parse_args(argv)
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        evaluated, trajectories = evaluate(args.formation, args.goal or list(CORNER_GOALS),
                                           'ddpg', args.models, STEP_LIMIT, limits)
    except (OSError, ValueError) as error:
        print(f'turn_exits: error: {error}', file=sys.stderr)
        return 2
    runs = []
    for run, (formation, goal, states) in zip(evaluated, trajectories):
        rows = exits(formation, states, run['followers'], limits)
        runs.append({'formation': formation.name, 'goal': [float(g) for g in goal],
                     'misses': rows})
        for row in rows:
            print(f'{formation.name} {goal[0]:g},{goal[1]:g} {row["follower"]}: '
                  f'{row["mean_abs_distance_error_m"]:.2f} m '
                  f'{row["mean_abs_angle_error_deg"]:.2f} deg; scored from sample '
                  f'{row["first_scored_sample"]} of {row["steps"]}, leader turn ends at '
                  f'{row["leader_turn_end"]}, heading '
                  f'{row["heading_off_followed_at_turn_end_deg"]:.1f} deg off the followed '
                  f'vessel\'s there; angle error peaks at {row["peak_abs_angle_error_deg"]:.1f} '
                  f'deg at sample {row["peak_sample"]}; '
                  f'{row["scored_samples_at_turn_limit"]} scored samples at the turn limit')
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as out:
        json.dump({'runs': runs, 'models': args.models}, out, indent=1)
    print(f'{sum(len(run["misses"]) for run in runs)} followers outside the bar in '
          f'{len(runs)} runs; wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
