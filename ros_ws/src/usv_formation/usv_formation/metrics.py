"""Run metrics shared by the evaluator, the bag analyzer and the trainer's logs.

A run is an array ``states`` of shape ``(S + 1, N, 4)``: the start and the ``S`` samples after
it, vessels in the order of :attr:`usv_formation.formation.Formation.ids`, columns
``[x, y, speed, heading]``.

Shortest-time bound. :func:`shortest_time` is the minimum time a vehicle with constant speed
``v`` and turn rate at most ``w_max`` needs to come within ``tolerance`` of the goal from a
start pose: turn at the limit towards the goal, then go straight (Dubins' CS path to a point
with free arrival heading), or stop on the arc if the arc enters the tolerance disc first.
It is evaluated in closed form for both turn directions and the smaller is taken.

Continuous or sampled: with ``sample_time`` ``None`` the bound is in continuous time (circle
radius ``v / w_max``). With ``sample_time`` ``T`` (what :func:`summarize_run` uses) it is the
bound for the samples of eq. (1): eq. (1) turns before it moves, so a leader turning at the
limit runs along a polygon of chords ``v T`` whose vertices lie on a circle of radius
``v T / (2 sin(w_max T / 2))`` through the start, tangent there to the heading *already
turned by half a step*, and a straight leg continues its last chord. The sampled bound is
that equivalent continuous path, still in closed form, in (fractional) samples; a goal
within one step's turn of the start heading is reached straight. A sampled leader that
turns at the limit and then goes straight therefore scores a ratio in about [1, 1 + 1 / steps]
(whole samples round up); the continuous bound would be beaten by up to one sample on
U-turns. If the goal lies inside a turning circle (within ``2 R`` beside the start; never for
the corner goals) a turn-turn path can be shorter; the bound then falls back to the looser
straight-line lower bound ``(distance - tolerance) / v`` and its ``exact`` flag is False.
"""

import math

import numpy as np

from usv_formation import mdp
from usv_formation.angles import wrap_angle
from usv_formation.formation import LEADER
from usv_formation.kinematics import HEADING, SPEED, turning_circle, X, Y

SETTLE_DISTANCE_FRACTION = 0.10
SETTLE_ANGLE = math.radians(5.0)
# The bar on each follower's second-half mean errors (summarize_run's 'followers').
BAR_DISTANCE_M = 1.0
BAR_ANGLE_DEG = 2.0


def follower_errors(formation, states):
    """Distance (m) and angle (rad) errors of every follower at every sample.

    Args:
        formation: the :class:`usv_formation.formation.Formation` of the run.
        states: ``(..., N, 4)``.

    Returns:
        ``(distance_error, angle_error)``, each ``(..., F)``, followers in array order.
    """
    states = np.asarray(states, dtype=float)
    topology = formation.topology()
    followers = topology.follower_index
    _, _, distance_error, angle_error = mdp.follower_errors(
        states[..., followers, :], states[..., topology.followed[followers], :],
        topology.side[followers], topology.distance[followers], topology.angle[followers])
    return distance_error, angle_error


def settle_step(distance_error, angle_error, distance_req,
                distance_fraction=SETTLE_DISTANCE_FRACTION, angle_tolerance=SETTLE_ANGLE):
    """First sample index after which both errors stay inside their bands, or ``None``.

    Args:
        distance_error: ``(S + 1,)`` in m.
        angle_error: ``(S + 1,)`` in rad.
        distance_req: required distance (m); the band is ``distance_fraction`` of it.
        distance_fraction: 0.10.
        angle_tolerance: 5 deg in rad.

    Returns:
        The smallest ``k`` with ``|distance_error[j]| < band`` and ``|angle_error[j]| <
        angle_tolerance`` for all ``j >= k``; ``None`` if the last sample is outside.
    """
    inside = ((np.abs(distance_error) < distance_fraction * distance_req)
              & (np.abs(angle_error) < angle_tolerance))
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return int(outside[-1] + 1) if outside.size else 0


def min_separation(states):
    """Smallest distance (m) between any two vessels at any sample (inf for one vessel)."""
    states = np.asarray(states, dtype=float)
    if states.shape[-2] < 2:
        return math.inf
    delta = states[..., :, None, :2] - states[..., None, :, :2]
    distance = np.hypot(delta[..., 0], delta[..., 1])
    upper = np.triu_indices(states.shape[-2], k=1)
    return float(distance[..., upper[0], upper[1]].min())


def goal_reached_step(leader_states, goal, goal_tolerance=5.0):
    """First sample index at which the leader is within ``goal_tolerance``, or ``None``."""
    leader_states = np.asarray(leader_states, dtype=float)
    within = mdp.goal_distance(leader_states, goal[0], goal[1]) <= goal_tolerance
    hits = np.flatnonzero(within)
    return int(hits[0]) if hits.size else None


def shortest_time(x, y, heading, goal, speed, turn_rate_max, tolerance=5.0,
                  sample_time=None):
    """Minimum time (s) to come within ``tolerance`` of ``goal``; see the module docstring.

    Args:
        x, y, heading: start pose (m, m, rad).
        goal: ``(x, y)`` in m.
        speed: constant speed (m/s), > 0.
        turn_rate_max: turn-rate limit (rad/s), > 0.
        tolerance: radius (m) of the goal disc.
        sample_time: ``None`` for continuous time, else T of eq. (1) for the sampled bound.

    Returns:
        ``(time, exact)``: ``exact`` is False when the straight-line fallback was used.
    """
    gx, gy = float(goal[0]), float(goal[1])
    distance = math.hypot(gx - x, gy - y)
    if distance <= tolerance:
        return 0.0, True
    if sample_time is not None and (abs(wrap_angle(math.atan2(gy - y, gx - x) - heading))
                                    <= turn_rate_max * sample_time):
        return (distance - tolerance) / speed, True
    best = math.inf
    for side in (1.0, -1.0):
        cx, cy, radius = (float(value) for value in turning_circle(
            x, y, heading, side, speed, turn_rate_max, sample_time))
        centre_distance = math.hypot(gx - cx, gy - cy)
        if centre_distance < radius:
            # Inside a turning circle a turn-turn path can beat every turn-straight path.
            return (distance - tolerance) / speed, False
        start = math.atan2(y - cy, x - cx)
        to_goal = math.atan2(gy - cy, gx - cx)
        tangent = math.sqrt(centre_distance ** 2 - radius ** 2)
        if tangent >= tolerance:
            leave = to_goal - side * math.acos(radius / centre_distance)
            sweep = (side * (leave - start)) % (2.0 * math.pi)
            best = min(best, sweep / turn_rate_max + (tangent - tolerance) / speed)
        # The arc itself may enter the tolerance disc first: circle points within tolerance
        # of the goal lie within +-half_width of the goal's angle around the centre.
        cos_half = ((radius ** 2 + centre_distance ** 2 - tolerance ** 2)
                    / (2.0 * radius * centre_distance))
        if cos_half <= 1.0:
            half_width = math.acos(max(cos_half, -1.0))
            sweep = (side * (to_goal - side * half_width - start)) % (2.0 * math.pi)
            best = min(best, sweep / turn_rate_max)
    return best, True


def leader_time_ratio(steps, leader_start, goal, speed, turn_rate_max, sample_time=1.0,
                      goal_tolerance=5.0):
    """Return ``steps * sample_time`` over the sampled :func:`shortest_time` bound."""
    bound, _ = shortest_time(leader_start[X], leader_start[Y], leader_start[HEADING], goal,
                             speed, turn_rate_max, goal_tolerance, sample_time)
    if bound <= 0.0:
        return 1.0
    return steps * sample_time / bound


def inside_bar(distance_error_m, angle_error_deg):
    """Whether a follower's mean errors (m, deg) are within the bar's 1 m and 2 deg."""
    return distance_error_m <= BAR_DISTANCE_M and angle_error_deg <= BAR_ANGLE_DEG


def summarize_run(formation, states, goal, limits, goal_tolerance=5.0):
    """Per-run metrics of one formation run.

    Args:
        formation: :class:`usv_formation.formation.Formation`.
        states: ``(S + 1, N, 4)``, the start first.
        goal: the leader's goal ``(x, y)`` (m).
        limits: :class:`usv_formation.kinematics.VesselLimits` (leader turn-rate limit and
            sample time).
        goal_tolerance: arrival radius (m).

    Returns:
        ``{'reached', 'steps', 'leader_time_ratio', 'min_separation_m', 'followers'}``:
        ``steps`` is the sample at which the leader first arrived, or ``S`` if it never did;
        ``leader_time_ratio`` is ``steps`` over the shortest-time bound (NaN if not reached);
        ``followers`` maps each follower id to ``mean_abs_distance_error_m`` and
        ``mean_abs_angle_error_deg`` over the second half of the run (samples ``S // 2`` to
        ``S``) and ``settle_step`` (int or None).
    """
    states = np.asarray(states, dtype=float)
    if states.ndim != 3 or states.shape[1] != len(formation.vessels) or states.shape[2] != 4:
        raise ValueError(f'states must be (S + 1, {len(formation.vessels)}, 4), got '
                         f'{states.shape}')
    total = states.shape[0] - 1
    leader = states[:, 0]
    reached_at = goal_reached_step(leader, goal, goal_tolerance)
    reached = reached_at is not None
    steps = reached_at if reached else total
    ratio = math.nan
    if reached:
        ratio = leader_time_ratio(steps, leader[0], goal, leader[0, SPEED],
                                  limits.leader_turn_rate_max, limits.sample_time,
                                  goal_tolerance)
    distance_error, angle_error = follower_errors(formation, states)
    half = total // 2
    followers = {}
    for column, spec in enumerate(v for v in formation.vessels if v.role != LEADER):
        settle = settle_step(distance_error[:, column], angle_error[:, column], spec.distance)
        followers[spec.id] = {
            'mean_abs_distance_error_m': float(np.abs(distance_error[half:, column]).mean()),
            'mean_abs_angle_error_deg': float(np.degrees(
                np.abs(wrap_angle(angle_error[half:, column]))).mean()),
            'settle_step': settle,
        }
    return {
        'reached': bool(reached),
        'steps': int(steps),
        'leader_time_ratio': float(ratio),
        'min_separation_m': min_separation(states),
        'followers': followers,
    }
