"""Hypothesis strategies shared by the fuzz tests: formations, broken formations, wild values."""

import math

from hypothesis import strategies as st
from usv_formation.formation import MAX_COORDINATE
from usv_formation.formation import MAX_SLOT_DISTANCE

ROLES = ('leader', 'left', 'right')
# A leader goal no run reaches within the examples of a benchmark (5-9 m per step): the
# simulator's run must not end, or every later spawn and command would only be refused.
FAR_GOAL = [1e6, 1e6]
# Publisher GIDs as the simulator's command reader hands them over (rmw_gid_t data): the
# vessel's own node, and another writer the simulator must refuse once it has bound the first.
OWN_WRITER, FOREIGN_WRITER = bytes(range(16)), bytes(range(16, 32))
VESSEL_KEYS = ('id', 'type', 'position', 'heading_deg', 'speed', 'follow', 'distance',
               'angle_deg', 'goal')

valid_ids = st.from_regex(r'[A-Za-z][A-Za-z0-9_]{0,20}', fullmatch=True)
# Every shape of id a message or a file can carry: valid, empty, unicode, spaces, slashes,
# leading digits, very long, control characters.
any_ids = st.one_of(
    valid_ids, st.just(''), st.text(max_size=30),
    st.from_regex(r'[0-9_/ ~{}.-][A-Za-z0-9_/]{0,10}', fullmatch=True),
    st.text(alphabet='a', min_size=60, max_size=300),
    st.sampled_from(['usv0', 'usv1', 'usv2', 'usv 1', 'usv/1', 'üsv', '\x00', 'usv1\n']))
# Every float a float64 field can hold, the awkward ones weighted in.
wild_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-300, 1e308, -1e308,
                     math.pi, 180.0, 5e-324]))
# What YAML can make of a value: every scalar type and some nesting.
yaml_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=10 ** 300),
    wild_floats, st.text(max_size=20), st.sampled_from(['30', '.nan', 'leader', 'usv0']))
yaml_values = st.recursive(
    yaml_scalars,
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(st.text(max_size=8), children, max_size=4)),
    max_leaves=12)


def deep(depth, leaf=0.0):
    """Return ``leaf`` nested ``depth`` lists deep, built without recursion."""
    value = leaf
    for _ in range(depth):
        value = [value]
    return value


coordinates = st.floats(min_value=-MAX_COORDINATE, max_value=MAX_COORDINATE, allow_nan=False)
far_coordinates = st.floats(min_value=MAX_COORDINATE, exclude_min=True, allow_infinity=False)
points = st.lists(coordinates, min_size=2, max_size=2)


@st.composite
def formation_mappings(draw, max_vessels=8, ids=None):
    """Draw a valid formation mapping: a leader and followers in a tree, entries shuffled.

    ``ids``: the vessels' ids (in any order), else drawn.
    """
    if ids is None:
        count = draw(st.integers(min_value=1, max_value=max_vessels))
        ids = draw(st.lists(valid_ids, min_size=count, max_size=count, unique=True))
    else:
        ids = draw(st.permutations(list(ids)))
    entries = []
    free = []  # (followed id, side) slots still open
    for index, vid in enumerate(ids):
        entry = {'id': vid, 'position': draw(points)}
        if draw(st.booleans()):
            entry['heading_deg'] = draw(st.floats(-1e4, 1e4, allow_nan=False))
        if draw(st.booleans()):
            entry['speed'] = draw(st.floats(0.0, 100.0))
        if index == 0:
            entry['type'] = 'leader'
            if draw(st.booleans()):
                entry['goal'] = draw(points)
        else:
            followed, side = free.pop(draw(st.integers(0, len(free) - 1)))
            entry.update(type=side, follow=followed,
                         distance=draw(st.floats(1e-3, MAX_SLOT_DISTANCE)),
                         angle_deg=draw(st.floats(1e-3, 180.0)))
        free.extend([(vid, 'left'), (vid, 'right')])
        entries.append(entry)
    mapping = {'vessels': draw(st.permutations(entries))}
    if draw(st.booleans()):
        mapping['name'] = draw(st.text(max_size=20))
    return mapping


def _copy(mapping):
    return {key: ([dict(entry) for entry in value] if key == 'vessels' else value)
            for key, value in mapping.items()}


@st.composite
def broken_formations(draw):
    """Draw ``(mapping, words)``: a formation with one defect, refused naming a word."""
    mapping = _copy(draw(formation_mappings()))
    vessels = mapping['vessels']
    entry = draw(st.sampled_from(vessels))
    followers = [v for v in vessels if v['type'] != 'leader']
    kinds = ['bad value', 'missing', 'unknown key', 'bad id', 'two leaders', 'no leader',
             'top level']
    if followers:
        kinds += ['follow unknown', 'follow self', 'slot taken', 'cycle', 'duplicate id']
    kind = draw(st.sampled_from(kinds))
    if kind == 'bad value':
        key = draw(st.sampled_from(['position', 'heading_deg', 'speed', 'goal', 'distance',
                                    'angle_deg', 'follow', 'type']))
        if key in ('distance', 'angle_deg', 'follow') and entry['type'] == 'leader':
            return mapping_with(mapping, entry, key, 1.0), [key]  # not allowed for a leader
        if key == 'goal' and entry['type'] != 'leader':
            return mapping_with(mapping, entry, key, [0.0, 0.0]), [key]
        value = draw(bad_values(key))
        return mapping_with(mapping, entry, key, value), [key]
    if kind == 'missing':
        key = draw(st.sampled_from(['id', 'type', 'position'] + (
            ['follow', 'distance', 'angle_deg'] if entry['type'] != 'leader' else [])))
        del entry[key]
        return mapping, [key]
    if kind == 'unknown key':
        key = draw(st.text(min_size=1, max_size=12).filter(lambda k: k not in VESSEL_KEYS))
        entry[key] = draw(yaml_scalars)
        return mapping, ['unknown key']
    if kind == 'bad id':
        vid = draw(st.one_of(any_ids, yaml_scalars).filter(lambda v: not _valid_id(v)))
        entry['id'] = vid
        return mapping, ['id']
    if kind == 'two leaders':
        other = (draw(st.sampled_from(followers)) if followers
                 else dict(entry, id=draw(fresh_ids(vessels))))
        for key in ('follow', 'distance', 'angle_deg'):
            other.pop(key, None)
        other['type'] = 'leader'
        if not followers:
            vessels.append(other)
        return mapping, ['type']
    if kind == 'no leader':
        leader = next(v for v in vessels if v['type'] == 'leader')
        leader.pop('goal', None)
        leader.update(type='left', follow=leader['id'], distance=30.0, angle_deg=150.0)
        return mapping, ['type', 'follow']
    if kind == 'top level':
        choice = draw(st.sampled_from(['vessels empty', 'vessels not a list', 'name',
                                       'unknown']))
        if choice == 'vessels empty':
            mapping['vessels'] = []
        elif choice == 'vessels not a list':
            mapping['vessels'] = draw(yaml_scalars)
        elif choice == 'name':
            mapping['name'] = draw(yaml_values.filter(lambda v: not isinstance(v, str)))
            return mapping, ['name']
        else:
            mapping[draw(st.text(max_size=8).filter(lambda k: k not in ('name', 'vessels')))] = 1
            return mapping, ['unknown top-level']
        return mapping, ['vessels']
    follower = draw(st.sampled_from(followers))
    if kind == 'follow unknown':
        follower['follow'] = draw(fresh_ids(vessels))
    elif kind == 'follow self':
        follower['follow'] = follower['id']
    elif kind == 'slot taken':
        other = draw(st.sampled_from(vessels))
        if other is follower or (follower['follow'], follower['type']) == (
                other.get('follow'), other['type']):
            follower['follow'] = follower['id']  # no other slot to collide with: follow self
        else:
            twin = dict(follower, id=draw(fresh_ids(vessels)), follow=other['id'])
            taker = dict(twin, id=draw(fresh_ids(vessels + [twin])))
            vessels.extend([twin, taker])
        return mapping, ['follow', 'type']
    elif kind == 'cycle':
        # The followed vessel follows its follower back: both leave the leader's tree.
        followed = next(v for v in vessels if v['id'] == follower['follow'])
        if followed['type'] == 'leader':
            follower['follow'] = follower['id']
        else:
            followed['follow'] = follower['id']
    else:
        follower['id'] = draw(st.sampled_from([v['id'] for v in vessels if v is not follower]))
        return mapping, ['id', 'follow', 'type']
    return mapping, ['follow', 'type']


def fresh_ids(vessels):
    """Return a strategy of valid ids that no entry of ``vessels`` has."""
    taken = {entry.get('id') for entry in vessels}
    return valid_ids.filter(lambda vid: vid not in taken)


def mapping_with(mapping, entry, key, value):
    """Set ``entry[key] = value`` (entry belongs to mapping) and return mapping."""
    entry[key] = value
    return mapping


def _valid_id(vid):
    from usv_formation.formation import id_error

    return id_error(vid) is None


def bad_values(key):
    """Values that are wrong for ``key`` of a vessel entry."""
    not_numbers = st.one_of(st.none(), st.booleans(), st.text(max_size=10),
                            st.lists(yaml_scalars, max_size=3),
                            st.dictionaries(st.text(max_size=3), yaml_scalars, max_size=2),
                            st.integers(0, 3000).map(deep))
    non_finite = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]),
                           st.integers(min_value=10 ** 309, max_value=10 ** 4000))
    bad_numbers = st.one_of(not_numbers, non_finite)
    if key in ('position', 'goal'):
        wrong_points = [not_numbers,
                        st.lists(coordinates, max_size=5).filter(lambda v: len(v) != 2),
                        st.tuples(bad_numbers, coordinates).map(list)]
        if key == 'position':  # a goal may lie anywhere; a vessel starts near the origin
            wrong_points.append(st.tuples(coordinates, far_coordinates).map(list))
        return st.one_of(*wrong_points)
    if key == 'speed':
        return st.one_of(bad_numbers, st.floats(max_value=-1e-9, allow_infinity=False))
    if key == 'distance':
        return st.one_of(bad_numbers, st.floats(max_value=0.0, allow_infinity=False),
                         st.floats(min_value=MAX_SLOT_DISTANCE, exclude_min=True,
                                   allow_infinity=False))
    if key == 'angle_deg':
        return st.one_of(bad_numbers, st.floats(max_value=0.0, allow_infinity=False),
                         st.floats(min_value=180.0, exclude_min=True, allow_infinity=False))
    if key == 'follow':
        return st.one_of(st.none(), st.integers(), st.lists(valid_ids, max_size=2),
                         st.just(deep(500)))
    if key == 'type':
        return st.one_of(yaml_values.filter(lambda v: v not in ROLES), st.just('Leader'))
    return bad_numbers


def send_command(sim, vessel_id, msg, writer=OWN_WRITER):
    """Hand ``msg`` to the simulator's command handler as its reader does: serialized, GID."""
    from rclpy.serialization import serialize_message

    sim._on_command(sim.vessels[vessel_id], writer, serialize_message(msg))
