"""Write a large tree formation whose every slot is feasible (params/formations/fleet100.yaml).

::

    source activate.sh
    python tools/fleet_formation.py                      # 100 vessels, the shipped file
    python tools/fleet_formation.py --count 48 --out /tmp/fleet48.yaml

The leader heads north at (250, 250). The followers take the points of a triangular grid
behind it (``--pitch`` m between neighbours, ``--half-width`` m either side of the centre
line), front rows first, the centre of a row first (:func:`build`). A point is taken by a
vessel already placed when its slot there (20-45 m, 135-180 deg: around the 30 m, 150-160
deg the actors were trained on) is free, keeps the rank (vessels between a follower and the
leader) at most ``--max-rank`` and can be held through a long turn at the leader's turn-rate
limit in both directions (``Formation.slots_beyond_limits`` with it added is empty).
Every follower starts in its slot, at the formation speed, heading as the leader does.
"""

import argparse
import math
from pathlib import Path
import sys

from usv_formation.formation import make_formation
from usv_formation.formation import VesselSpec
from usv_formation.kinematics import VesselLimits
import yaml

ROOT = Path(__file__).resolve().parent.parent
LEADER_XY = (250.0, 250.0)
HEADING = math.pi / 2
# Slot distances (m) and angles (deg) a follower may be given: around the 30 m, 150-160 deg
# the actors were trained on; longer links reach further back within the rank limit.
DISTANCE_RANGE = (20.0, 45.0)
ANGLE_RANGE = (135.0, 180.0)


def grid(pitch, rows, half_width):
    """Candidate slot points behind the leader, front rows first, centre first in a row.

    Rows ``pitch`` * sqrt(3) / 2 apart, points ``pitch`` apart, every other row shifted by
    half a pitch (a triangular grid: every point ``pitch`` from its neighbours).
    """
    points = []
    for row in range(1, rows + 1):
        y = LEADER_XY[1] - row * pitch * math.sqrt(3.0) / 2.0
        shift = 0.0 if row % 2 else pitch / 2.0
        count = int(half_width // pitch) + 1
        xs = [LEADER_XY[0] + shift + k * pitch for k in range(-count, count + 1)]
        points += sorted(((x, y) for x in xs if abs(x - LEADER_XY[0]) <= half_width),
                         key=lambda p: abs(p[0] - LEADER_XY[0]))
    return points


def slot_to(parent, point):
    """``(role, distance, angle rad)`` that puts ``point`` in a slot of ``parent``, or None."""
    dx, dy = point[0] - parent.x, point[1] - parent.y
    distance = math.hypot(dx, dy)
    offset = math.remainder(math.atan2(dy, dx) - HEADING, 2.0 * math.pi)
    role, angle = ('left', offset) if offset > 0.0 else ('right', -offset)
    if abs(angle) < 1e-9 or abs(abs(offset) - math.pi) < 1e-6:
        role, angle = 'left', math.pi
    if not (DISTANCE_RANGE[0] <= distance <= DISTANCE_RANGE[1]
            and math.radians(ANGLE_RANGE[0]) <= angle <= math.pi):
        return None
    return role, round(distance, 3), angle


def build(count, max_rank, pitch, half_width, limits):
    """Return the vessel specs of a ``count``-vessel formation (leader first) and its depth.

    Each grid point in turn (:func:`grid`) joins the formation as a follower of the placed
    vessel furthest ahead of it (the longest slot: fewest ranks for the depth) that has the
    point's side free, a rank below ``max_rank`` and whose slot there passes the
    steady-turn check; points that no vessel can take are skipped (the edges of the deeper
    rows: the width a turn allows narrows with depth).
    """
    vessels = [VesselSpec('usv0', 'leader', *LEADER_XY, heading=HEADING, speed=5.0)]
    rank = {'usv0': 0}
    taken = set()
    for point in grid(pitch, 10 * count, half_width):
        if len(vessels) == count:
            break
        options = []
        for parent in vessels:
            slot = slot_to(parent, point)
            if slot and rank[parent.id] < max_rank and (parent.id, slot[0]) not in taken:
                options.append(((rank[parent.id] - slot[1] / 30.0,), parent, slot))
        for _, parent, (role, distance, angle) in sorted(options, key=lambda o: o[0]):
            spec = VesselSpec(f'usv{len(vessels)}', role, round(point[0], 1),
                              round(point[1], 1), heading=HEADING, speed=5.0,
                              follow=parent.id, distance=distance, angle=angle)
            if not make_formation('trial', vessels + [spec]).slots_beyond_limits(limits):
                vessels.append(spec)
                rank[spec.id] = rank[parent.id] + 1
                taken.add((parent.id, role))
                break
    if len(vessels) < count:
        raise SystemExit(f'only {len(vessels)} vessels fit: raise --max-rank or --half-width')
    return vessels, max(rank.values())


def entry(spec, goal_ahead):
    """Return the formation-file mapping of one vessel, as soak24.yaml writes it."""
    if spec.follow is None:
        return {'id': spec.id, 'type': 'leader', 'position': [spec.x, spec.y],
                'heading_deg': 90.0, 'speed': 5.0,
                'goal': [spec.x, spec.y + goal_ahead]}
    return {'id': spec.id, 'type': spec.role, 'follow': spec.follow,
            'position': [spec.x, spec.y], 'distance': spec.distance,
            'angle_deg': round(math.degrees(spec.angle), 6)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--count', type=int, default=100)
    parser.add_argument('--max-rank', type=int, default=7)
    parser.add_argument('--pitch', type=float, default=12.0, help='metres between slots')
    parser.add_argument('--half-width', type=float, default=45.0,
                        help='metres of the grid either side of the centre line')
    parser.add_argument('--goal-ahead', type=float, default=3250.0,
                        help='metres from the leader to the goal, straight ahead (north)')
    parser.add_argument('--vessels', default=str(ROOT / 'params' / 'vessels.yaml'))
    parser.add_argument('--out', default=str(ROOT / 'params' / 'formations' / 'fleet100.yaml'))
    args = parser.parse_args()
    limits = VesselLimits.from_yaml(args.vessels)
    vessels, depth = build(args.count, args.max_rank, args.pitch, args.half_width, limits)
    name = Path(args.out).stem
    header = (f'# {name}: {args.count} vessels, {depth} ranks below the leader, written by '
              f'tools/fleet_formation.py\n# --count {args.count} --max-rank {args.max_rank} '
              f'--pitch {args.pitch:g} --half-width {args.half_width:g}. Every slot can be\n'
              "# held through a steady turn at the leader's turn-rate limit "
              '(Formation.slots_beyond_limits\n# is empty with params/vessels.yaml), no two '
              f'slots are closer than {args.pitch:g} m on a straight\n# course (rounded to '
              '0.1 m), and every follower starts in its slot. The goal lies straight ahead,\n'
              f'# {args.goal_ahead:g} m off: more than a 600 s run at the formation speed.\n')
    lines = [f'name: {name}', 'vessels:']
    for spec in vessels:
        lines.append('  - ' + yaml.safe_dump(entry(spec, args.goal_ahead), default_flow_style=True,
                                             sort_keys=False, width=200).strip())
    Path(args.out).write_text(header + '\n'.join(lines) + '\n')
    print(f'wrote {args.out}: {len(vessels)} vessels, {depth} ranks')
    return 0


if __name__ == '__main__':
    sys.exit(main())
