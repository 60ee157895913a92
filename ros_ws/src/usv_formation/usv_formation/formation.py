"""Formation description: one entry per vessel, the columns of Tables III to V.

A :class:`Formation` lists its vessels leader first and every follower after the vessel it
follows, so arrays built from it can be integrated and observed without a Python loop.

Formations are read from YAML files in ``params/formations/``::

    name: case1
    vessels:
      - {id: usv0, type: leader, position: [250, 250], goal: [450, 450]}
      - {id: usv1, type: left, follow: usv0, position: [220, 220], distance: 30,
         angle_deg: 150}

Per vessel: ``id`` (a letter, then letters, digits and underscores, at most 64 characters:
it names the vessel's topics ``/<id>/...``), ``type`` (``leader``/``left``/``right``),
``position`` ``[x, y]`` (m), optional ``heading_deg`` (default 90, counter-clockwise from
east) and ``speed`` (m/s, default 5); a follower has ``follow``, ``distance`` (m, > 0) and
``angle_deg`` (in (0, 180]); the leader may have a ``goal`` ``[x, y]`` (m). A key given
twice in one mapping is an error (YAML would keep the last one silently). An optional
top-level ``succession: [ids]`` names, in order, the followers that take over when the leader
is lost (see :meth:`Formation.successor`). Every error raises :class:`FormationError` naming
the file, the vessel and the field; the values it quotes are shortened, so that a message
stays one readable line whatever the file holds.

Bounds: a slot distance is in (0, :data:`MAX_SLOT_DISTANCE`] m and a position coordinate
within :data:`MAX_COORDINATE` m of the origin (see there why).

The roster edits a runtime formation manager needs (:meth:`Formation.with_vessel`,
:meth:`Formation.without_vessel`, :meth:`Formation.without_leader`,
:meth:`Formation.with_slot`) are pure functions that return a new formation validated by the
same checks as a file.
"""

import argparse
from dataclasses import dataclass, replace
import functools
import math
import re
import reprlib

import numpy as np

from usv_formation.geometry import LEFT, RIGHT, slot_position

LEADER, LEFT_ROLE, RIGHT_ROLE = 'leader', 'left', 'right'
ROLES = (LEADER, LEFT_ROLE, RIGHT_ROLE)
SIDE_OF_ROLE = {LEFT_ROLE: LEFT, RIGHT_ROLE: RIGHT}
OTHER_ROLE = {LEFT_ROLE: RIGHT_ROLE, RIGHT_ROLE: LEFT_ROLE}

# Goals near the four corners of the 500 m x 500 m area of Section 4, in the order of the
# paper's scenarios 1-4 as far as its figures show them; (50, 50) and (450, 50) lie behind
# the start (250, 250) heading north, so the formation must turn around.
CORNER_GOALS = ((450.0, 450.0), (50.0, 450.0), (50.0, 50.0), (450.0, 50.0))


def parse_goal(text):
    """``'X,Y'`` -> ``(x, y)`` in metres, for the command lines that take a leader goal.

    Raises argparse.ArgumentTypeError, which names the bad value, for anything else.
    """
    try:
        x, y = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'goal must be X,Y in metres, got {text!r}') from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f'goal must be finite, got {text!r}')
    return x, y


DEFAULT_HEADING_DEG = 90.0
DEFAULT_SPEED = 5.0
# A slot farther than 1 km is no formation: the slots of the paper and of the shipped files
# are 24-30 m, the operating area is 500 m across, and a follower that far off its leader
# observes nothing the actors were trained on. A 1e9 m slot is a typo or an attack, and the
# simulator would place the vessel there.
MAX_SLOT_DISTANCE = 1000.0
# Positions are in one local ENU plane: 100 km from its origin the plane already lies about
# 0.8 km above the earth's surface (d^2 / 2R), so a coordinate beyond that is not a place in
# this plane but an error.
MAX_COORDINATE = 100_000.0

_TOP_KEYS = ('name', 'vessels', 'succession')
_VESSEL_KEYS = ('id', 'type', 'position', 'heading_deg', 'speed', 'follow', 'distance',
                'angle_deg', 'goal')
_LEADER_ONLY = ('goal',)
_FOLLOWER_ONLY = ('follow', 'distance', 'angle_deg')


# A formation file is a few kB (about 120 bytes per vessel); the limit bounds what a service
# request can make a node read and parse (the YAML constructor takes about 1 s for 128 KiB).
MAX_TEXT_BYTES = 1 << 17
ID_MAX_LENGTH = 64
_ID = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


class FormationError(ValueError):
    """An invalid formation file or roster edit; the message names file, vessel and field."""


def natural_key(vessel_id):
    """Sort key of an id in natural order: ``usv2`` before ``usv10``."""
    return [(0, int(part), '') if part.isdigit() else (1, 0, part)
            for part in re.split(r'(\d+)', vessel_id)]


def _short_repr():
    # Bounded depth and length: a value nested a thousand deep (which repr() cannot print)
    # or a megabyte string is quoted in a few dozen characters.
    short = reprlib.Repr()
    short.maxlevel, short.maxstring, short.maxother = 3, 60, 60
    short.maxlist = short.maxtuple = short.maxdict = short.maxset = 4
    return short.repr


_shown = _short_repr()


def id_error(vessel_id):
    """Why ``vessel_id`` cannot be a vessel id (it names the topics ``/<id>/...``), or None."""
    if not isinstance(vessel_id, str) or not _ID.fullmatch(vessel_id):
        return (f'vessel id {_shown(vessel_id)} must start with a letter and contain only '
                'letters, digits and underscores (it becomes the topic namespace /<id>/)')
    if len(vessel_id) > ID_MAX_LENGTH:
        return (f'vessel id {_shown(vessel_id)} has {len(vessel_id)} characters, at most '
                f'{ID_MAX_LENGTH} are allowed (it becomes the topic namespace /<id>/)')
    return None


@dataclass(frozen=True)
class VesselSpec:
    """One vessel of a formation.

    Attributes:
        id: vessel id, e.g. ``'usv1'``.
        role: ``'leader'``, ``'left'`` or ``'right'``.
        x, y: initial position (m, local ENU plane).
        heading: initial heading (rad, counter-clockwise from +x).
        speed: initial speed (m/s).
        follow: id of the followed vessel (``None`` for the leader).
        distance: required formation distance (m; ``None`` for the leader).
        angle: required formation angle (rad, in (0, pi]; ``None`` for the leader).
    """

    id: str  # noqa: A003 (the paper's column name; a dataclass field)
    role: str
    x: float
    y: float
    heading: float = math.pi / 2.0
    speed: float = 5.0
    follow: str = None
    distance: float = None
    angle: float = None


@dataclass(frozen=True)
class Topology:
    """Index arrays of a formation, leader at index 0.

    ``followed[i]`` is the index of the vessel that vessel i follows (0 for the leader, whose
    entry is unused); ``side``, ``distance`` and ``angle`` hold each follower's slot
    (zeros for the leader); ``follower_index`` lists the indices 1..N-1.
    """

    followed: np.ndarray
    side: np.ndarray
    distance: np.ndarray
    angle: np.ndarray
    is_leader: np.ndarray

    @property
    def follower_index(self):
        """Indices of the followers."""
        return np.flatnonzero(~self.is_leader)

    def steady_turn_speeds(self, speed, turn_rate, distance=None, angle=None):
        """Speed (m/s) each vessel needs to hold its slot in a steady turn of the leader.

        The leader runs at ``speed`` m/s and ``turn_rate`` rad/s (> 0 turns left). With every
        follower in its slot the formation turns as a rigid body about one centre, each
        vessel heading along its own circle; each slot is set by the heading of the vessel
        it follows, which in a turn is not the leader's, so the offsets are chained vessel
        by vessel. ``distance`` and ``angle`` ``(..., N)``, if given, replace the slots
        (the leader's entries unused), one formation of this topology per leading index.
        Returns an array ``(..., N)``, leader first.
        """
        distance = self.distance if distance is None else np.asarray(distance, dtype=float)
        angle = self.angle if angle is None else np.asarray(angle, dtype=float)
        shape = np.broadcast_shapes(distance.shape, angle.shape)
        if turn_rate == 0.0:
            return np.full(shape, float(speed))
        radius = speed / turn_rate
        # Leader at the origin heading +x; the centre lies on its left (right) for a left
        # (right) turn, and every vessel's velocity is turn_rate x (position - centre).
        x, y, heading = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        for i in self.follower_index:
            m = self.followed[i]
            x[..., i], y[..., i] = slot_position(x[..., m], y[..., m], heading[..., m],
                                                 self.side[i], distance[..., i], angle[..., i])
            heading[..., i] = np.arctan2(turn_rate * x[..., i], -turn_rate * (y[..., i] - radius))
        return abs(turn_rate) * np.hypot(x, y - radius)

    def slots_within_limits(self, limits, distance=None, angle=None):
        """Whether each vessel's slot can be held through a long turn at the leader's limit.

        ``limits`` is a :class:`usv_formation.kinematics.VesselLimits`; ``distance`` and
        ``angle`` as in :meth:`steady_turn_speeds`. Returns booleans ``(..., N)``: True
        where the speed needed in a left and in a right turn at the formation speed and the
        leader's maximum turn rate is inside the followers' speed range (the leader: True).
        """
        within = True
        for sign in (1.0, -1.0):
            speeds = self.steady_turn_speeds(limits.formation_speed,
                                             sign * limits.leader_turn_rate_max, distance, angle)
            within = within & within_speed_range(speeds, limits)
        return within | self.is_leader


def within_speed_range(speed, limits):
    """Whether ``speed`` (m/s, or an array of them) is in the followers' range of ``limits``."""
    return (limits.follower_speed_min <= speed) & (speed <= limits.follower_speed_max)


@dataclass(frozen=True)
class Formation:
    """A leader with its optional goal ``(x, y)`` and followers in topological order.

    ``succession`` lists the followers, in order, that take over when the leader is lost.
    Build one with :func:`load_formation`, :func:`parse_formation` or
    :func:`make_formation`; the constructor itself does not validate.
    """

    name: str
    vessels: tuple
    goal: tuple = None
    succession: tuple = ()

    @property
    def ids(self):
        """Vessel ids in array order."""
        return [vessel.id for vessel in self.vessels]

    @property
    def leader(self):
        """The leader's spec."""
        return self.vessels[0]

    @property
    def followers(self):
        """Follower specs in array order."""
        return [vessel for vessel in self.vessels if vessel.role != LEADER]

    def index(self, vessel_id):
        """Array index of ``vessel_id``."""
        return self.ids.index(vessel_id)

    def vessel(self, vessel_id):
        """Return the spec of ``vessel_id``; :class:`FormationError` if there is none."""
        for vessel in self.vessels:
            if vessel.id == vessel_id:
                return vessel
        raise FormationError(f'formation {_shown(self.name)}: no vessel {_shown(vessel_id)}')

    def initial_state(self):
        """Array ``(N, 4)`` of the initial ``[x, y, speed, heading]``."""
        return np.array([[v.x, v.y, v.speed, v.heading] for v in self.vessels], dtype=float)

    @property
    def depth(self):
        """Follow links from the deepest follower up to the leader (0: the leader alone)."""
        return follow_depth({vessel.id: vessel.follow for vessel in self.vessels})

    def topology(self):
        """Return the :class:`Topology` of this formation."""
        index = {vessel.id: i for i, vessel in enumerate(self.vessels)}
        followers = [(i, v) for i, v in enumerate(self.vessels) if v.role != LEADER]
        followed = np.zeros(len(self.vessels), dtype=np.intp)
        side = np.zeros(len(self.vessels))
        distance = np.zeros(len(self.vessels))
        angle = np.zeros(len(self.vessels))
        for i, vessel in followers:
            followed[i] = index[vessel.follow]
            side[i] = SIDE_OF_ROLE[vessel.role]
            distance[i] = vessel.distance
            angle[i] = vessel.angle
        is_leader = np.array([v.role == LEADER for v in self.vessels])
        return Topology(followed, side, distance, angle, is_leader)

    def steady_turn_speeds(self, speed, turn_rate):
        """Speed (m/s) each vessel needs to hold its slot in a steady turn of the leader.

        The leader runs at ``speed`` m/s and ``turn_rate`` rad/s (> 0 turns left). A speed
        outside the followers' range means that no controller can hold the slot through a
        long turn at that rate. Returns an array ``(N,)``, leader first; see
        :meth:`Topology.steady_turn_speeds`.
        """
        return self.topology().steady_turn_speeds(speed, turn_rate)

    def slots_beyond_limits(self, limits):
        """Followers whose slot cannot be held through a long turn at the leader's limit.

        ``limits`` is a :class:`usv_formation.kinematics.VesselLimits`. Returns a list of
        ``(vessel id, 'left' or 'right', speed needed m/s)`` for every follower whose
        :meth:`steady_turn_speeds` at the formation speed and the leader's maximum turn rate
        falls outside the followers' speed range; empty without a leader turn limit.
        """
        beyond = []
        for direction, sign in (('left', 1.0), ('right', -1.0)):
            speeds = self.steady_turn_speeds(limits.formation_speed,
                                             sign * limits.leader_turn_rate_max)
            for vessel, speed in zip(self.vessels[1:], speeds[1:]):
                if not within_speed_range(speed, limits):
                    beyond.append((vessel.id, direction, float(speed)))
        return beyond

    def with_goal(self, goal):
        """Return a copy with the leader's goal ``(x, y)`` (or ``None``)."""
        return make_formation(self.name, self.vessels, goal, f'formation {_shown(self.name)}',
                              self.succession)

    def with_vessel(self, spec):
        """Return a copy with ``spec`` (a :class:`VesselSpec`) added, validated like a file."""
        return make_formation(self.name, self.vessels + (spec,), self.goal,
                              f'formation {_shown(self.name)} (adding {_shown(spec.id)})',
                              self.succession)

    def without_vessel(self, vessel_id):
        """Return a copy without follower ``vessel_id``; its followers move up a level.

        Each follower of the removed vessel is re-attached to the vessel it followed by the
        rule of :func:`reattached` (same side if free, else the other, else further down),
        keeping its distance and angle; its own followers stay on it.

        Raises:
            FormationError: for the leader or an unknown id.
        """
        source = f'formation {_shown(self.name)} (removing {_shown(vessel_id)})'
        removed = self.vessel(vessel_id)
        if removed.role == LEADER:
            raise FormationError(f"{source}: vessel {_shown(vessel_id)}: field 'type': "
                                 'the leader cannot be removed')
        vessels = [v for v in self.vessels if v.id != vessel_id]
        movers = [v.id for v in vessels if v.follow == vessel_id]
        return make_formation(self.name, reattached(vessels, movers, removed.follow, source),
                              self.goal, source,
                              tuple(v for v in self.succession if v != vessel_id))

    def successor(self):
        """Return the id of the follower that leads when the leader is lost (None: no one).

        The first id of ``succession``; without one, the first-rank follower (one that
        follows the leader) with the lowest id in natural order (``usv2`` before ``usv10``).
        A formation with followers always has a first-rank one.
        """
        if self.succession:
            return self.succession[0]
        first_rank = [v.id for v in self.vessels if v.follow == self.leader.id]
        return min(first_rank, key=natural_key) if first_rank else None

    def without_leader(self, successor=None):
        """Return the formation after the leader's loss, ``successor`` (or the rule's) leading.

        The successor becomes the leader where it is (its slot is dropped, its own followers
        stay on it); the old leader's other followers re-attach to it by the rule of
        :func:`reattached`. Validated like every edit.

        Raises:
            FormationError: when there is no follower to promote or ``successor`` is none.
        """
        leader = self.leader
        source = f'formation {_shown(self.name)} (losing the leader {leader.id!r})'
        successor = successor or self.successor()
        if successor is None:
            raise FormationError(f"{source}: vessel {leader.id!r}: field 'type': no follower "
                                 'to promote')
        spec = self.vessel(successor)
        if spec.role == LEADER:
            raise FormationError(f"{source}: vessel {successor!r}: field 'type': the "
                                 'successor must be a follower')
        promoted = replace(spec, role=LEADER, follow=None, distance=None, angle=None)
        vessels = [promoted if v.id == successor else v for v in self.vessels[1:]]
        movers = [v.id for v in vessels if v.follow == leader.id]
        return make_formation(self.name, reattached(vessels, movers, successor, source),
                              self.goal, source,
                              tuple(v for v in self.succession if v != successor))

    def with_slot(self, vessel_id, distance, angle, role=None, follow=None):
        """Return a copy where follower ``vessel_id`` has a new slot, validated like a file.

        Args:
            vessel_id: the follower to change.
            distance: required formation distance (m).
            angle: required formation angle (rad).
            role: new side ``'left'``/``'right'``; ``None`` keeps it.
            follow: new followed id; ``None`` keeps it.
        """
        source = f'formation {_shown(self.name)} (new slot of {_shown(vessel_id)})'
        spec = self.vessel(vessel_id)
        if spec.role == LEADER:
            raise FormationError(f"{source}: vessel {_shown(vessel_id)}: field 'type': "
                                 'the leader has no slot')
        spec = replace(spec, distance=distance, angle=angle, role=role or spec.role,
                       follow=follow or spec.follow)
        vessels = [spec if v.id == vessel_id else v for v in self.vessels]
        return make_formation(self.name, vessels, self.goal, source, self.succession)

    def to_mapping(self):
        """Return the plain-data (YAML) form; :func:`parse_formation` reads it back."""
        vessels = []
        for vessel in self.vessels:
            entry = {'id': vessel.id, 'type': vessel.role, 'position': [vessel.x, vessel.y],
                     'heading_deg': math.degrees(vessel.heading), 'speed': vessel.speed}
            if vessel.role == LEADER:
                if self.goal is not None:
                    entry['goal'] = list(self.goal)
            else:
                entry.update(follow=vessel.follow, distance=vessel.distance,
                             angle_deg=math.degrees(vessel.angle))
            vessels.append(entry)
        mapping = {'name': self.name, 'vessels': vessels}
        if self.succession:
            mapping['succession'] = list(self.succession)
        return mapping


def follow_depth(follows):
    """Return the most follow links from a vessel up to the leader.

    ``follows`` maps every vessel id to the id it follows (the leader: ``None`` or empty).
    A link to an id that is not in ``follows`` ends the count there, and a cycle counts each
    of its vessels once, so that a malformed roster still gives a finite depth.
    """
    depth = 0
    for vessel_id in follows:
        links, seen, ahead = 0, {vessel_id}, follows[vessel_id]
        while ahead and ahead not in seen:
            links += 1
            seen.add(ahead)
            ahead = follows.get(ahead)
        depth = max(depth, links)
    return depth


def chain_formation(name, depth, roles, distance, angle, start=(250.0, 250.0),
                    heading=math.pi / 2.0, speed=DEFAULT_SPEED):
    """Return a chain: a leader and ``depth`` followers, each following the one before.

    ``roles(rank) -> 'left' or 'right'`` gives the side of the follower at ``rank`` (1 the
    first); every follower is at ``distance`` (m) and ``angle`` (rad) and starts in its slot,
    every vessel at ``heading`` (rad) and ``speed`` (m/s), the leader at ``start``.
    """
    x, y = start
    vessels = [VesselSpec('usv0', LEADER, float(x), float(y), heading, speed)]
    for rank in range(1, depth + 1):
        role = roles(rank)
        x, y = slot_position(x, y, heading, SIDE_OF_ROLE[role], distance, angle)
        vessels.append(VesselSpec(f'usv{rank}', role, float(x), float(y), heading, speed,
                                  follow=f'usv{rank - 1}', distance=distance, angle=angle))
    return make_formation(name, vessels)


def reattached(vessels, movers, target, source):
    """Return ``vessels`` with each follower of ``movers`` (ids, in order) moved below target.

    A mover takes ``target``'s slot on its own side if free, else the other side; with both
    taken, the first vessel below ``target`` (breadth first, left before right) with a free
    slot, again its own side first. It keeps its distance, angle and its own followers.
    """
    by_id = {v.id: v for v in vessels}
    for mover_id in movers:
        mover = by_id[mover_id]
        # The mover's own link is left out, so the search never enters its own subtree.
        slots = {}
        for v in by_id.values():
            if v.role != LEADER and v.id != mover_id:
                slots.setdefault(v.follow, {})[v.role] = v.id
        queue = [target]
        for candidate in queue:
            taken = slots.get(candidate, {})
            free = [r for r in (mover.role, OTHER_ROLE[mover.role]) if r not in taken]
            if free:
                by_id[mover_id] = replace(mover, follow=candidate, role=free[0])
                break
            queue.extend(taken[r] for r in (LEFT_ROLE, RIGHT_ROLE))
        else:
            raise FormationError(f"{source}: vessel {mover_id!r}: field 'follow': no free "
                                 f'slot below {target!r}')
    return list(by_id.values())


def load_formation(path):
    """Read and validate the formation YAML file ``path``.

    Raises:
        FormationError: on any invalid content (see the module docstring), including a file
            that is not UTF-8 text, is larger than :data:`MAX_TEXT_BYTES` or whose name
            cannot name a file (a NUL character).
        OSError: if the file cannot be read (missing, a directory, no permission).
    """
    try:
        with open(path, 'rb') as stream:
            data = stream.read(MAX_TEXT_BYTES + 1)
    except ValueError as error:  # open() refuses a name with a NUL before any system call
        raise FormationError(f'{_shown(str(path))}: not a file name: {error}') from None
    if len(data) > MAX_TEXT_BYTES:
        raise FormationError(f'{path}: larger than {MAX_TEXT_BYTES} bytes; not a formation file')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as error:
        raise FormationError(f'{path}: not UTF-8 text: {error}') from None
    return parse_formation_text(text, str(path))


def parse_formation_text(text, source='<formation>'):
    """Validate the YAML text of a formation file and build it (see :func:`parse_formation`).

    Raises :class:`FormationError` naming ``source`` for text that is not YAML, YAML that is
    not a formation, a key given twice, text longer than :data:`MAX_TEXT_BYTES` or nesting
    deeper than the YAML reader can follow.
    """
    import yaml

    if len(text) > MAX_TEXT_BYTES:
        raise FormationError(f'{source}: larger than {MAX_TEXT_BYTES} characters; not a '
                             'formation')
    try:
        mapping = yaml.load(text, Loader=_unique_key_loader())
    except yaml.YAMLError as error:
        raise FormationError(f'{source}: not valid YAML: {error}') from None
    except RecursionError:
        # The constructor (and the pure-Python composer) recurse once per nesting level.
        raise FormationError(f'{source}: not a formation: YAML nested too deeply') from None
    return parse_formation(mapping, source)


@functools.lru_cache(maxsize=None)
def _unique_key_loader():
    """Return a yaml SafeLoader class that refuses a mapping with the same key twice.

    On libyaml's parser where PyYAML has it (its wheels do): the pure-Python scanner looks
    ahead through a whole flow collection once per nesting level, so 5000 nested brackets
    take it 7 s (quadratic in depth), while libyaml refuses nesting deeper than 1000 at once.
    """
    import yaml

    class UniqueKeyLoader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == (
                        'tag:yaml.org,2002:merge'):
                    continue
                key = self.construct_object(key_node)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        'while constructing a mapping', node.start_mark,
                        f'found the key {key!r} twice', key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep)

    return UniqueKeyLoader


def parse_formation(mapping, source='<formation>'):
    """Validate the plain-data form of a formation and build it, leader first.

    Args:
        mapping: the content of a formation file (see the module docstring).
        source: file name or other origin used in error messages.

    Returns:
        A :class:`Formation` with vessels in topological order.
    """
    if not isinstance(mapping, dict):
        raise FormationError(f'{source}: expected a mapping with keys {list(_TOP_KEYS)}')
    unknown = [key for key in mapping if key not in _TOP_KEYS]
    if unknown:
        raise FormationError(f'{source}: unknown top-level key(s) {_shown(unknown)}; '
                             f'known: {list(_TOP_KEYS)}')
    name = mapping.get('name', str(source))
    if not isinstance(name, str):
        raise FormationError(f"{source}: field 'name': expected a string, got {_shown(name)}")
    entries = mapping.get('vessels')
    if not isinstance(entries, list) or not entries:
        raise FormationError(f"{source}: field 'vessels': expected a non-empty list")
    specs, goals = [], []
    for position, entry in enumerate(entries):
        spec, goal = _parse_vessel(entry, position, source)
        specs.append(spec)
        if goal is not None:
            goals.append(goal)
    succession = mapping.get('succession', [])
    if not isinstance(succession, list) or not all(isinstance(v, str) for v in succession):
        raise FormationError(f"{source}: field 'succession': expected a list of vessel ids, "
                             f'got {succession!r}')
    return make_formation(name, specs, goals[0] if goals else None, source, succession)


def make_formation(name, vessels, goal=None, source='<formation>', succession=()):
    """Validate vessel specs as a whole and return the :class:`Formation`, leader first.

    This is the single check behind files and roster edits: roles, ids, slot values, the
    follow graph (one leader, known ids, no self-following, no cycle), unique slots, and a
    ``succession`` of distinct follower ids.
    """
    vessels = tuple(vessels)
    for spec in vessels:
        _check_spec(spec, source)
    if goal is not None:
        goal = tuple(_point(goal, source, vessels[0].id if vessels else '?', 'goal'))
    leaders = [v.id for v in vessels if v.role == LEADER]
    if not leaders:
        raise FormationError(f"{source}: no vessel has type 'leader' (field 'type')")
    if len(leaders) > 1:
        raise FormationError(f"{source}: vessel {_shown(leaders[1])}: field 'type': second "
                             f'leader (already {_shown(leaders[0])}); exactly one is allowed')
    ids = set()
    for spec in vessels:
        if spec.id in ids:
            raise FormationError(f"{source}: vessel {_shown(spec.id)}: field 'id': duplicate id")
        ids.add(spec.id)
    slots = {}
    for spec in vessels:
        if spec.role == LEADER:
            continue
        if spec.follow == spec.id:
            raise FormationError(f"{source}: vessel {_shown(spec.id)}: field 'follow': a vessel "
                                 'cannot follow itself')
        if spec.follow not in ids:
            raise FormationError(f"{source}: vessel {_shown(spec.id)}: field 'follow': unknown "
                                 f'vessel {_shown(spec.follow)}')
        slot = (spec.follow, spec.role)
        if slot in slots:
            raise FormationError(f"{source}: vessel {_shown(spec.id)}: field 'type': the "
                                 f'{spec.role} slot of {_shown(spec.follow)} is already taken by '
                                 f'{_shown(slots[slot])}')
        slots[slot] = spec.id
    succession = tuple(succession)
    followers = {v.id for v in vessels if v.role != LEADER}
    for position, vid in enumerate(succession):
        if vid not in followers:
            raise FormationError(f"{source}: field 'succession': {vid!r} is not a follower "
                                 f'of the formation (followers: {sorted(followers)})')
        if vid in succession[:position]:
            raise FormationError(f"{source}: field 'succession': {vid!r} is listed twice")
    return Formation(name, _topological(vessels, leaders[0], source), goal, succession)


def _topological(vessels, leader, source):
    """Order ``vessels`` leader first, each follower after its followed vessel."""
    children = {}
    for spec in vessels:
        if spec.role != LEADER:
            children.setdefault(spec.follow, []).append(spec)
    by_id = {spec.id: spec for spec in vessels}
    ordered = [by_id[leader]]
    for spec in ordered:
        ordered.extend(children.get(spec.id, ()))
    if len(ordered) < len(vessels):
        reached = {spec.id for spec in ordered}
        start = next(spec for spec in vessels if spec.id not in reached)
        chain = [start.id]
        # Walk the follow links; every unreached vessel ends in a cycle, so this terminates.
        while by_id[chain[-1]].follow not in chain:
            chain.append(by_id[chain[-1]].follow)
        cycle = chain[chain.index(by_id[chain[-1]].follow):] + [by_id[chain[-1]].follow]
        raise FormationError(f"{source}: vessel {_shown(start.id)}: field 'follow': follow "
                             f'cycle {" -> ".join(cycle)} never reaches the leader '
                             f'{_shown(leader)}')
    return tuple(ordered)


def _check_spec(spec, source):
    if not isinstance(spec, VesselSpec):
        raise FormationError(f'{source}: expected a VesselSpec, got {_shown(spec)}')
    vid = spec.id
    error = id_error(vid)
    if error:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'id': {error}")
    if spec.role not in ROLES:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'type': expected one of "
                             f'{list(ROLES)}, got {_shown(spec.role)}')
    for field in ('x', 'y', 'heading', 'speed'):
        _number(getattr(spec, field), source, vid, field)
    for field in ('x', 'y'):
        if abs(getattr(spec, field)) > MAX_COORDINATE:
            raise FormationError(f'{source}: vessel {_shown(vid)}: field {field!r}: must be '
                                 f'within {MAX_COORDINATE:g} m of the origin, got '
                                 f'{getattr(spec, field)!r}')
    if spec.speed < 0.0:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'speed': must be >= 0, "
                             f'got {_shown(spec.speed)}')
    if spec.role == LEADER:
        extra = [f for f in ('follow', 'distance', 'angle') if getattr(spec, f) is not None]
        if extra:
            raise FormationError(f'{source}: vessel {_shown(vid)}: field {extra[0]!r}: the leader '
                                 'has a goal, not a followed vessel or slot')
        return
    if spec.follow is None:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'follow': a {spec.role} "
                             'follower needs the id of the vessel it follows')
    if not isinstance(spec.follow, str):
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'follow': expected a "
                             f'string id, got {_shown(spec.follow)}')
    for field in ('distance', 'angle'):
        if getattr(spec, field) is None:
            raise FormationError(f'{source}: vessel {_shown(vid)}: field {field!r}: required '
                                 'for a follower')
    if not 0.0 < _number(spec.distance, source, vid, 'distance') <= MAX_SLOT_DISTANCE:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'distance': must be in "
                             f'(0, {MAX_SLOT_DISTANCE:g}] m, got {_shown(spec.distance)}')
    angle = _number(spec.angle, source, vid, 'angle')
    # A relative tolerance keeps 180 deg valid after the deg -> rad conversion.
    if not 0.0 < angle <= math.pi * (1.0 + 1e-12):
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'angle': must be in "
                             f'(0, 180] deg, got {_shown(math.degrees(angle))} deg')


def _parse_vessel(entry, position, source):
    label = f'#{position}'
    if isinstance(entry, dict) and isinstance(entry.get('id'), str):
        label = entry['id']
    if not isinstance(entry, dict):
        raise FormationError(f'{source}: vessel {label}: expected a mapping, got '
                             f'{_shown(entry)}')
    unknown = [key for key in entry if key not in _VESSEL_KEYS]
    if unknown:
        raise FormationError(f'{source}: vessel {_shown(label)}: unknown key(s) '
                             f'{_shown(unknown)}; known: {list(_VESSEL_KEYS)}')
    for key in ('id', 'type', 'position'):
        if key not in entry:
            raise FormationError(f'{source}: vessel {_shown(label)}: field {key!r}: missing')
    vid = entry['id']
    error = id_error(vid)
    if error:
        raise FormationError(f"{source}: vessel {_shown(label)}: field 'id': {error}")
    role = entry['type']
    if role not in ROLES:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'type': expected one of "
                             f'{list(ROLES)}, got {_shown(role)}')
    wrong = _FOLLOWER_ONLY if role == LEADER else _LEADER_ONLY
    extra = [key for key in wrong if key in entry]
    if extra:
        raise FormationError(f'{source}: vessel {_shown(vid)}: field {extra[0]!r}: not '
                             f'allowed for a {role}')
    x, y = _point(entry['position'], source, vid, 'position')
    if max(abs(x), abs(y)) > MAX_COORDINATE:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'position': must be "
                             f'within {MAX_COORDINATE:g} m of the origin, got {[x, y]!r}')
    heading = math.radians(_number(entry.get('heading_deg', DEFAULT_HEADING_DEG), source, vid,
                                   'heading_deg'))
    speed = _number(entry.get('speed', DEFAULT_SPEED), source, vid, 'speed')
    goal = _point(entry['goal'], source, vid, 'goal') if 'goal' in entry else None
    if role == LEADER:
        return VesselSpec(vid, role, x, y, heading, speed), goal
    if 'follow' not in entry:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'follow': a {role} "
                             'follower needs the id of the vessel it follows')
    for key in ('distance', 'angle_deg'):
        if key not in entry:
            raise FormationError(f'{source}: vessel {_shown(vid)}: field {key!r}: required for a '
                                 'follower')
    distance = _number(entry['distance'], source, vid, 'distance')
    angle_deg = _number(entry['angle_deg'], source, vid, 'angle_deg')
    if not 0.0 < angle_deg <= 180.0:
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'angle_deg': must be in "
                             f'(0, 180], got {_shown(angle_deg)}')
    follow = entry['follow']
    if not isinstance(follow, str):
        raise FormationError(f"{source}: vessel {_shown(vid)}: field 'follow': expected a "
                             f'string id, got {_shown(follow)}')
    return VesselSpec(vid, role, x, y, heading, speed, follow, distance,
                      math.radians(angle_deg)), None


def _number(value, source, vid, field):
    # bool is an int subclass; "true" as a distance is a typo, not 1 m.
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise FormationError(f'{source}: vessel {_shown(vid)}: field {field!r}: expected a '
                             f'number, got {_shown(value)}')
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range, e.g. 10**400
        number = math.inf
    if not math.isfinite(number):
        raise FormationError(f'{source}: vessel {_shown(vid)}: field {field!r}: must be '
                             f'finite, got {_shown(value)}')
    return number


def _point(value, source, vid, field):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise FormationError(f'{source}: vessel {_shown(vid)}: field {field!r}: expected [x, y], '
                             f'got {_shown(value)}')
    return (_number(value[0], source, vid, field), _number(value[1], source, vid, field))
