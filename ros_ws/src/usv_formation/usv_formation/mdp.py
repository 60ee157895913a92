"""The per-vessel MDP of Section 3.1: observations eqs. (16)-(17) and rewards eqs. (20)-(24).

Every function is vectorised: states are arrays ``(..., 4)`` of ``[x, y, speed, heading]``
(see :mod:`usv_formation.kinematics`) and all other arguments broadcast against
``state.shape[:-1]``. Angle differences are wrapped to (-pi, pi]; rewards use radians.

The follower observation of eq. (17) is the layout ``'paper'``. It feeds absolute
headings, which jump by 2 pi when a vessel heads west; the layout ``'relative'`` is a named,
better-conditioned alternative (the DDPG recipe's). ``'relative_plan_slot_followed_plan'``
(the shipped followers', widened from ``'relative'`` by chain tuning) adds three things a
memoryless follower cannot infer from one observation: the leader's next
:data:`PLAN_HORIZON` turn commands (:func:`leader_plan`; a follower two ranks down sees a
leader turn only once the vessel it follows has reacted to it, and the leader's law depends
on its own state and goal only, so its coming commands are known exactly), the follower's
own required distance and formation angle (one left and one right actor are copied onto
every slot of a formation, Section 4.4, and how far a slot moves when the vessel ahead turns
depends on that slot, ``d * w`` across the bearing), and the followed vessel's next turn
commands (the leader's plan behind the leader, else that follower's prediction of its own).
A model's metadata records the layout it was trained on and the policy refuses a model
whose layout does not match the observation it would be fed.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from usv_formation.angles import wrap_angle
from usv_formation.geometry import formation_angle, formation_distance, slot_position
from usv_formation.kinematics import (action_bounds, HEADING, SPEED, step,
                                      turning_circle, X, Y)

# Samples of the leader's (and the followed vessel's) coming turn commands observed.
PLAN_HORIZON = 10
# The plan travels down the ranks one step per rank: a follower takes the window of its step
# from the plan that came with the previous step's command of the vessel it follows
# (:func:`relay_plan`), so that no rank waits for the rank ahead to answer first. So rank r
# uses the leader's plan of r steps before, and a formation ``depth`` ranks deep needs
# :func:`plan_length` entries. The depth a leader plans for until it knows its formation's:
PLAN_RELAY = 10
# :func:`ease_out_of_turn` eases the leader's turns only farther from its goal than this
# many times the distance it covers in its ease-out time: eased everywhere at 24 s, a leader
# circled 13 of the random evaluation set's 60 goals on each of case1 to case4 for good;
# with 1, none.
EASE_OUT_DISTANCE_FACTOR = 1.0


@dataclass(frozen=True)
class ObservationLayout:
    """Names the entries of an observation vector, in order, with a version number."""

    name: str
    version: int
    fields: tuple

    @cached_property
    def size(self):
        """Number of entries."""
        return len(self.fields)

    @cached_property
    def plan_horizon(self):
        """How many of the leader's coming turn commands enter the observation (0: none)."""
        return sum(name.startswith('leader_plan_') for name in self.fields)

    @cached_property
    def followed_plan_horizon(self):
        """How many of the followed vessel's coming turn commands are observed (0: none)."""
        return sum(name.startswith('followed_plan_') for name in self.fields)

    @cached_property
    def observes_slot(self):
        """Whether the follower's required distance and formation angle are observed."""
        return 'required_distance_m' in self.fields

    def as_dict(self):
        """Plain-data form for model metadata."""
        return {'name': self.name, 'version': self.version, 'fields': list(self.fields),
                'size': self.size}


LEADER_LAYOUT = ObservationLayout('leader', 1, ('goal_bearing_error_rad',))

FOLLOWER_LAYOUTS = {
    'paper': ObservationLayout('paper', 1, (
        'distance_error_ratio',         # (d - d_req) / d_req
        'angle_error_rad',              # wrap(theta - theta_req)
        'speed_error_ratio',            # (v_n - v) / v, v = formation speed
        'heading_rad',                  # phi_n
        'followed_speed_error_ratio',   # (v_m - v) / v
        'followed_heading_rad',         # phi_m
    )),
    'relative': ObservationLayout('relative', 1, (
        'distance_error_ratio',         # (d - d_req) / d_req
        'angle_error_rad',              # wrap(theta - theta_req)
        'speed_error_ratio',            # (v_n - v) / v
        'relative_heading_rad',         # wrap(phi_n - phi_m)
        'followed_speed_error_ratio',   # (v_m - v) / v
        'slot_forward_ratio',           # slot offset ahead of vessel n, / d_req
        'slot_left_ratio',              # slot offset to the left of vessel n, / d_req
    )),
}
FOLLOWER_LAYOUTS['relative_plan_slot_followed_plan'] = ObservationLayout(
    'relative_plan_slot_followed_plan', 1, FOLLOWER_LAYOUTS['relative'].fields + tuple(
        # The leader's turn command of sample k + i (rad/s), i = 0 .. PLAN_HORIZON - 1.
        f'leader_plan_turn_rate_{i}_rad_s' for i in range(PLAN_HORIZON)) + (
        'required_distance_m',          # d_req
        'required_angle_rad',           # theta_req
    ) + tuple(
        # The followed vessel's turn command of sample k + i (rad/s), i = 0 .. PLAN_HORIZON - 1:
        # the leader's plan, or a follower's own prediction, made at sample k - 1.
        f'followed_plan_turn_rate_{i}_rad_s' for i in range(PLAN_HORIZON)))


def follower_layout(name):
    """Return the follower :class:`ObservationLayout` called ``name``."""
    try:
        return FOLLOWER_LAYOUTS[name]
    except KeyError:
        raise ValueError(f'unknown follower observation layout {name!r}; '
                         f'known: {sorted(FOLLOWER_LAYOUTS)}') from None


def goal_bearing_error(leader_state, goal_x, goal_y):
    """Angle (rad) from the leader's heading to the goal, theta_0 - phi_0 of eq. (16)."""
    bearing = np.arctan2(goal_y - leader_state[..., Y], goal_x - leader_state[..., X])
    return wrap_angle(bearing - leader_state[..., HEADING])


def goal_distance(leader_state, goal_x, goal_y):
    """Distance (m) from the leader to the goal."""
    return np.hypot(goal_x - leader_state[..., X], goal_y - leader_state[..., Y])


def goal_inside_turning_circle(leader_state, goal_x, goal_y, turn_rate_max, sample_time):
    """Whether the goal lies inside the leader's sampled turning circle on the goal's side.

    ``turn_rate_max`` (rad/s) is the leader's own bound (its actor's, the vessel limit).
    Eq. (16) gives the leader its bearing error alone, so a leader that turns towards such a
    goal at that bound runs around it for ever (:func:`escape_turning_circle`).
    """
    side = np.where(goal_bearing_error(leader_state, goal_x, goal_y) >= 0.0, 1.0, -1.0)
    cx, cy, radius = turning_circle(leader_state[..., X], leader_state[..., Y],
                                    leader_state[..., HEADING], side, leader_state[..., SPEED],
                                    turn_rate_max, sample_time)
    return np.hypot(goal_x - cx, goal_y - cy) < radius


def escape_turning_circle(turn_rate, leader_state, goal_x, goal_y, turn_rate_max,
                          sample_time):
    """Return the leader's ``turn_rate``, 0 (hold course) while the goal is inside its turn.

    Holding course moves the turning circle on until the goal lies on or outside it, where a
    turn at the limit and a straight leg reach the goal (the bound of
    :func:`usv_formation.metrics.shortest_time`). Not part of the paper's MDP: the trainer's
    leader learns from eqs. (16) to (21) as they are; every controller of the product, the
    evaluator and chain tuning command the leader through this.
    """
    inside = goal_inside_turning_circle(leader_state, goal_x, goal_y, turn_rate_max,
                                        sample_time)
    return np.where(inside, 0.0, turn_rate)


def ease_out_of_turn(turn_rate, leader_state, goal_x, goal_y, turn_rate_max, ease_out_s):
    """Return the leader's ``turn_rate``, ramped down to 0 over ``ease_out_s`` far out.

    A leader that turns at its limit until it heads at the goal stops turning within one
    sample; every vessel behind it then has to swing its heading by what its slot lagged in
    the turn (a slot 40 m behind a vessel turning at 4 deg/s jumps sideways at about 2.8
    m/s), which no follower's turn limit can follow at once. Bounded by
    ``sqrt(2 * a * |bearing error|)`` with ``a = turn_rate_max / ease_out_s``, the turn rate
    falls from the limit to 0 at the constant rate ``a`` (rad/s^2) over the turn's last
    ``ease_out_s`` seconds, which it reaches ``turn_rate_max * ease_out_s / 2`` rad before
    the goal's bearing, so that every slot's sideways speed changes at a constant rate too.
    Within ``EASE_OUT_DISTANCE_FACTOR * speed * ease_out_s`` of the goal, where the bearing
    moves too fast for so slow a law to close on it, the law is left as it is, so that the
    goal is still reached. ``ease_out_s`` 0 leaves it as it is everywhere (the paper's
    leader). Not part of the paper's MDP: chain tuning tunes the followers behind the leader
    law its models record (:class:`usv_policy.actor.Actor`'s ``ease_out_s``).
    """
    if ease_out_s <= 0.0:
        return turn_rate
    bearing_error = np.abs(goal_bearing_error(leader_state, goal_x, goal_y))
    eased = np.sign(turn_rate) * np.minimum(
        np.abs(turn_rate), np.sqrt(2.0 * turn_rate_max / ease_out_s * bearing_error))
    far = (goal_distance(leader_state, goal_x, goal_y)
           > EASE_OUT_DISTANCE_FACTOR * leader_state[..., SPEED] * ease_out_s)
    return np.where(far, eased, turn_rate)


def leader_observation(leader_state, goal_x, goal_y):
    """Eq. (16): ``[theta_0 - phi_0]``, shape ``(..., 1)``."""
    return np.asarray(goal_bearing_error(leader_state, goal_x, goal_y))[..., None]


def leader_reward(leader_state, goal_x, goal_y, goal_tolerance, weight=1.0):
    """Eqs. (20)-(21): ``-weight * |theta_0 - phi_0|``, and 0 once within the goal tolerance.

    Returns:
        ``(reward, reached)`` where ``reached`` flags the leader within ``goal_tolerance`` m.
    """
    reached = goal_distance(leader_state, goal_x, goal_y) <= goal_tolerance
    error = np.abs(goal_bearing_error(leader_state, goal_x, goal_y))
    return np.where(reached, 0.0, -weight * error), reached


def follower_errors(state_n, state_m, side, distance_req, angle_req):
    """Return the formation distance and angle of follower n about m, and their errors.

    Returns:
        ``(distance, angle, distance_error, angle_error)`` with the distance in metres,
        the angle in rad in (-pi, pi], ``distance_error = d - d_req`` and
        ``angle_error = wrap(theta - theta_req)``.
    """
    distance = formation_distance(state_n[..., X], state_n[..., Y],
                                  state_m[..., X], state_m[..., Y])
    angle = formation_angle(state_n[..., X], state_n[..., Y], state_m[..., X],
                            state_m[..., Y], state_m[..., HEADING], side)
    return distance, angle, distance - distance_req, wrap_angle(angle - angle_req)


def follower_observation(state_n, state_m, side, distance_req, angle_req, formation_speed,
                         layout='paper', leader_plan=None, followed_own_plan=None):
    """Eq. (17) (layout ``'paper'``) or a named variant, shape ``(..., layout size)``.

    ``leader_plan`` ``(..., PLAN_HORIZON)`` is the leader's turn commands from this sample
    on (:func:`leader_plan`), for the layouts that observe it, which refuse to go without.
    ``followed_own_plan`` ``(..., PLAN_HORIZON)`` is the followed vessel's turn commands
    from this sample on (the leader's plan, or a follower's prediction of its own, made at
    the sample before), for the layouts that observe it, which refuse to go without it and
    refuse one of another length.
    """
    layout = follower_layout(layout)
    if layout.plan_horizon:
        if leader_plan is None:
            raise ValueError(f'follower layout {layout.name!r} observes the leader plan, and '
                             'none was given')
        leader_plan = np.asarray(leader_plan, dtype=float)
        if leader_plan.shape[-1:] != (layout.plan_horizon,):
            raise ValueError(f'follower layout {layout.name!r} observes '
                             f'{layout.plan_horizon} leader plan entries, got an array of '
                             f'shape {leader_plan.shape}')
    _, _, distance_error, angle_error = follower_errors(
        state_n, state_m, side, distance_req, angle_req)
    columns = [
        distance_error / distance_req,
        angle_error,
        (state_n[..., SPEED] - formation_speed) / formation_speed,
    ]
    if layout.name == 'paper':
        columns += [
            state_n[..., HEADING],
            (state_m[..., SPEED] - formation_speed) / formation_speed,
            state_m[..., HEADING],
        ]
    else:
        slot_x, slot_y = slot_position(state_m[..., X], state_m[..., Y],
                                       state_m[..., HEADING], side, distance_req, angle_req)
        offset_x = slot_x - state_n[..., X]
        offset_y = slot_y - state_n[..., Y]
        cos_n = np.cos(state_n[..., HEADING])
        sin_n = np.sin(state_n[..., HEADING])
        columns += [
            wrap_angle(state_n[..., HEADING] - state_m[..., HEADING]),
            (state_m[..., SPEED] - formation_speed) / formation_speed,
            (cos_n * offset_x + sin_n * offset_y) / distance_req,
            (-sin_n * offset_x + cos_n * offset_y) / distance_req,
        ]
    # In the layout's order: lists of columns and (..., n) blocks of plan entries.
    pieces = [columns]
    if layout.plan_horizon:
        pieces.append(leader_plan)
    if layout.observes_slot:
        pieces.append([np.asarray(distance_req, dtype=float),
                       np.asarray(angle_req, dtype=float)])
    if layout.followed_plan_horizon:
        if followed_own_plan is None:
            raise ValueError(f'follower layout {layout.name!r} observes the plan of the '
                             'followed vessel, and none was given')
        followed_own_plan = np.asarray(followed_own_plan, dtype=float)
        if followed_own_plan.shape[-1:] != (layout.followed_plan_horizon,):
            raise ValueError(f'follower layout {layout.name!r} observes '
                             f'{layout.followed_plan_horizon} entries of the followed '
                             f"vessel's plan, got an array of shape {followed_own_plan.shape}")
        pieces.append(followed_own_plan)
    blocks = [piece for piece in pieces if not isinstance(piece, list)]
    shape = np.broadcast(state_n[..., X], state_m[..., X], side, distance_req, angle_req,
                         formation_speed, *(block[..., 0] for block in blocks)).shape
    if not shape:
        # One vessel (a policy node's case): np.stack of 29 columns would cost more than
        # the rest of its observation.
        return np.concatenate([np.array(piece) if isinstance(piece, list) else piece
                               for piece in pieces])
    # A batch: written piece by piece into one array, broadcast by the assignments.
    observation = np.empty(shape + (layout.size,))
    first = 0
    for piece in pieces:
        if isinstance(piece, list):
            for column in piece:
                observation[..., first] = column
                first += 1
        else:
            observation[..., first:first + piece.shape[-1]] = piece
            first += piece.shape[-1]
    return observation


def leader_plan(turn_rate_of, leader_state, limits, horizon=PLAN_HORIZON):
    """Return the leader's turn commands for this sample and the ``horizon - 1`` after it.

    ``turn_rate_of(state) -> rad/s`` is the leader's law (its actor or the classical one,
    with the goal bound in). The leader's command depends on its own state and goal only
    and eq. (1) is deterministic, so rolling the law forward gives exactly the commands it
    will send while its goal stays the same, whatever its followers do. The roll goes on
    past the goal, as the leader's law would.

    Returns:
        ``(horizon,)`` turn rates (rad/s), each within the leader's bound.
    """
    return roll_leader(turn_rate_of, leader_state, limits, horizon)[0]


def roll_leader(turn_rate_of, leader_state, limits, samples):
    """Roll the leader's law ``samples`` steps on from ``leader_state`` with eq. (1).

    Returns:
        ``(turns, states)``: ``(samples,)`` turn rates within the leader's bound and the
        ``(samples + 1, 4)`` states they lead through, ``leader_state`` first.
    """
    bounds = action_bounds([True], limits)
    states = np.empty((samples + 1, 4))
    states[0] = leader_state
    turns = np.empty(samples)
    for i in range(samples):
        turns[i] = np.clip(turn_rate_of(states[i]), -limits.leader_turn_rate_max,
                           limits.leader_turn_rate_max)
        states[i + 1] = step(states[i:i + 1], np.zeros(1), turns[i:i + 1], bounds,
                             limits.sample_time)[0]
    return turns, states


def plan_length(depth):
    """Leader plan entries that give every rank of a formation ``depth`` ranks deep a window."""
    return PLAN_HORIZON + max(int(depth), 1)


class LeaderPlanner:
    """:func:`leader_plan` sample after sample, rolling only the one new step where it can.

    While the leader is exactly where the previous plan put it one sample on (in simulation
    it always is: eq. (1) is deterministic) and its law is the same (``key``, e.g. the goal
    as a tuple), this sample's plan is the previous one shifted by one plus one step rolled
    at its end: bit for bit what a full roll gives, for one call of the law instead of
    ``horizon``. Otherwise (a real vessel off its predicted path, a new goal, another
    ``horizon``) it rolls the whole plan.
    """

    def __init__(self, limits, horizon=PLAN_HORIZON):
        self.limits = limits
        self.horizon = horizon
        self._key = self._turns = self._states = None

    def plan(self, turn_rate_of, leader_state, key, horizon=None):
        """Return :func:`leader_plan` ``(turn_rate_of, leader_state, limits, horizon)``.

        ``horizon`` ``None``: the planner's.
        """
        leader_state = np.asarray(leader_state, dtype=float)
        horizon = self.horizon if horizon is None else horizon
        if (self._states is not None and key == self._key and len(self._turns) == horizon
                and np.array_equal(self._states[1], leader_state)):
            turn, states = roll_leader(turn_rate_of, self._states[-1], self.limits, 1)
            self._turns = np.concatenate([self._turns[1:], turn])
            self._states = np.concatenate([self._states[1:], states[1:]])
        else:
            self._turns, self._states = roll_leader(turn_rate_of, leader_state, self.limits,
                                                    horizon)
        self._key = key
        return self._turns.copy()


def plan_window(plan, origin, step, horizon=PLAN_HORIZON):
    """Return ``(window, missing)``: the ``horizon`` entries of ``plan`` for step ``step``.

    ``plan`` holds the leader's commands from step ``origin`` on (:func:`leader_plan`); while
    the leader's goal stays the same they are exactly its commands, so the window of a later
    step is a slice. ``missing`` counts the entries the plan is too short for, filled with its
    last one (0: the window is exact).

    Raises:
        ValueError: ``plan`` has fewer than ``horizon`` entries or ``origin`` is after ``step``.
    """
    plan = np.asarray(plan, dtype=float)
    if plan.shape[-1] < horizon:
        raise ValueError(f'{plan.shape[-1]} entries, the model observes {horizon}')
    offset = step - origin
    if offset < 0:
        raise ValueError(f'made at step {origin}, after step {step}')
    window = plan[..., offset:offset + horizon]
    missing = horizon - window.shape[-1]
    if missing:
        window = np.concatenate([window, np.repeat(plan[..., -1:], missing, axis=-1)], -1)
    return window, missing


def relay_plan(plan, origin, step, horizon=PLAN_HORIZON):
    """Return ``(forward, window, missing)``: what a follower at ``step`` takes and sends on.

    ``plan`` holds the leader's commands from step ``origin`` on, as the followed vessel's
    command carried it; ``window`` and ``missing`` are :func:`plan_window`'s. ``forward`` is
    the ``(origin, entries)`` this follower's command of ``step`` carries for the ranks behind:
    the plan from ``step`` on (no rank behind uses an earlier entry), so that a plan shrinks
    by one entry per rank it travels; but never fewer than its last ``horizon`` entries, so
    that a rank behind a plan too short for it is told how many entries it lacks.
    """
    window, missing = plan_window(plan, origin, step, horizon)
    plan = np.asarray(plan, dtype=float)
    start = min(step - origin, plan.shape[-1] - horizon)
    return (origin + start, plan[..., start:]), window, missing


def follower_reward(distance_error, angle_error, distance_req, weight_distance=1.0,
                    weight_angle=1.0):
    """Eqs. (22)-(24): ``-l_d * |(d - d_req) / d_req| - l_theta * |theta - theta_req|``."""
    return (-weight_distance * np.abs(distance_error / distance_req)
            - weight_angle * np.abs(angle_error))
