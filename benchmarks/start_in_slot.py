"""Start in slot: which followers' start offsets leave a follower of a formation outside the bar.

A formation file starts its followers off their slots. This benchmark reruns a formation with
some of them moved into theirs and reports one follower's errors (``--follower``) and how
many followers are outside the bar's 1 m and 2 deg, per goal, for these starts:

- ``file``: the file's own.
- ``only <id>``: that follower alone moved into the slot of the vessel it follows as that
  vessel starts in the file; every other follower where the file has it.
- ``all but <id>``: every other follower moved into its slot, rank by rank from the leader
  (the slot of the vessel ahead as that one now starts), and that one kept at its file
  offset from its slot, so that it alone starts off.

Headings and speeds stay the file's. Usage::

    python benchmarks/start_in_slot.py --formation params/formations/vee9.yaml
        --follower usv7 [--goal 50,450 ...] [--models models]
        [--json output/start_in_slot.json]

(one command line; without ``--goal`` the four corner goals).
"""

import argparse
import dataclasses
import os
import sys

from formation_sets import STEP_LIMIT
from torch_report import write_report
from usv_formation import kinematics, metrics
from usv_formation.formation import (CORNER_GOALS, load_formation, make_formation,
                                     SIDE_OF_ROLE)
from usv_formation.geometry import slot_position
from usv_policy.evaluate import evaluate_formations, parse_goal

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def slot_of(vessel, ahead):
    """Return the position ``(x, y)`` of ``vessel``'s slot around ``ahead`` as it starts."""
    x, y = slot_position(ahead.x, ahead.y, ahead.heading, SIDE_OF_ROLE[vessel.role],
                         vessel.distance, vessel.angle)
    return float(x), float(y)


def moved_into_slots(formation, moved, cascade):
    """Return ``formation`` with the followers of ``moved`` (ids) started in their slots.

    ``cascade``: each slot is that of the vessel ahead as it starts in the returned
    formation, and every follower not moved keeps its offset from its slot; else the slot of
    the vessel ahead as it starts in ``formation``, and the others stay where they are.
    """
    original = {vessel.id: vessel for vessel in formation.vessels}
    placed = {}
    for vessel in formation.vessels:
        if vessel.follow is None:
            placed[vessel.id] = vessel
            continue
        ahead = placed[vessel.follow] if cascade else original[vessel.follow]
        if vessel.id in moved:
            x, y = slot_of(vessel, ahead)
        elif cascade:
            file_x, file_y = slot_of(vessel, original[vessel.follow])
            slot_x, slot_y = slot_of(vessel, ahead)
            x, y = vessel.x - file_x + slot_x, vessel.y - file_y + slot_y
        else:
            x, y = vessel.x, vessel.y
        placed[vessel.id] = dataclasses.replace(vessel, x=x, y=y)
    return make_formation(formation.name, placed.values(), formation.goal)


def starts(formation):
    """Return ``[(label, formation)]``: the file's start and every one-follower change."""
    followers = [vessel.id for vessel in formation.followers]
    return ([('file', formation)]
            + [(f'only {vessel_id}', moved_into_slots(formation, {vessel_id}, False))
               for vessel_id in followers]
            + [(f'all but {vessel_id}',
                moved_into_slots(formation, set(followers) - {vessel_id}, True))
               for vessel_id in followers])


def summarize_start(label, runs, follower):
    """Return one start's line: ``follower``'s errors and the followers outside, per goal."""
    return {'start': label, 'goals': [{
        'goal': run['goal'], 'reached': run['reached'],
        'follower': run['followers'][follower],
        'followers_outside_bar': sum(not metrics.inside_bar(e['mean_abs_distance_error_m'],
                                                            e['mean_abs_angle_error_deg'])
                                     for e in run['followers'].values())} for run in runs]}


def main(argv=None):
    """Run every start to every goal, print one line per start, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--formation', required=True, help='formation YAML')
    parser.add_argument('--follower', required=True, help='id of the follower reported')
    parser.add_argument('--goal', action='append', type=parse_goal,
                        help='leader goal X,Y, repeatable (default the four corner goals)')
    parser.add_argument('--models', default=os.path.join(_ROOT, 'models'))
    parser.add_argument('--vessels', default=os.path.join(_ROOT, 'params', 'vessels.yaml'))
    parser.add_argument('--json', default=os.path.join('output', 'start_in_slot.json'))
    args = parser.parse_args(argv)
    goals = args.goal or list(CORNER_GOALS)
    try:
        limits = kinematics.VesselLimits.from_yaml(args.vessels)
        formation = load_formation(args.formation)
        if args.follower not in {vessel.id for vessel in formation.followers}:
            raise ValueError(f'{args.formation}: no follower {args.follower!r}')
        lines = [summarize_start(label, evaluate_formations(
            [variant], goals, 'ddpg', args.models, STEP_LIMIT, limits)[0], args.follower)
            for label, variant in starts(formation)]
    except (OSError, ValueError) as error:
        print(f'start_in_slot: error: {error}', file=sys.stderr)
        return 2
    for line in lines:
        print(f'{line["start"]:>14}: ' + '; '.join(
            f'{goal["goal"][0]:g},{goal["goal"][1]:g} '
            f'{goal["follower"]["mean_abs_distance_error_m"]:.2f} m '
            f'{goal["follower"]["mean_abs_angle_error_deg"]:.2f} deg '
            f'({goal["followers_outside_bar"]} outside)' for goal in line['goals']))
    write_report(args.json, {'formation': args.formation, 'follower': args.follower,
                             'models': args.models, 'starts': lines})
    return 0


if __name__ == '__main__':
    sys.exit(main())
