"""USV kinematics, eq. (1) of the paper, and the action limits of Table II.

Eq. (1) updates speed and heading first and then advances the position with the *new* speed
and heading::

    v(t+1)   = v(t) + a(t) * T
    phi(t+1) = phi(t) + w(t) * T
    x(t+1)   = x(t) + v(t+1) * T * cos(phi(t+1))
    y(t+1)   = y(t) + v(t+1) * T * sin(phi(t+1))

Table II lists the follower "acceleration range [1, 9] m/s^2". Taken literally every step
would speed a follower up, so it is read as the follower *speed* range [1, 9] m/s, with a
symmetric acceleration bound of our choosing (``follower_accel_max``). Both are parameters
in ``params/vessels.yaml``.
"""

from dataclasses import dataclass, fields
import math

import numpy as np

from usv_formation.angles import wrap_angle

# Column order of a vessel state array: x (m), y (m), speed (m/s), heading (rad).
X, Y, SPEED, HEADING = 0, 1, 2, 3
STATE_SIZE = 4


class ActionError(ValueError):
    """An action that must not be integrated (non-finite)."""


@dataclass(frozen=True)
class VesselLimits:
    """Sample time, formation speed and action limits (Table II).

    Angular quantities are in rad/s here; the params file states them in deg/s.
    """

    sample_time: float = 1.0
    formation_speed: float = 5.0
    leader_turn_rate_max: float = math.radians(4.0)
    follower_turn_rate_max: float = math.radians(6.0)
    follower_accel_max: float = 1.0
    follower_speed_min: float = 1.0
    follower_speed_max: float = 9.0

    def __post_init__(self):
        for field in fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f'vessel limits: {field.name} must be a number, got {value!r}')
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'vessel limits: {field.name} must be finite and > 0, '
                                 f'got {value!r}')
        if self.follower_speed_min >= self.follower_speed_max:
            raise ValueError('vessel limits: follower_speed_min must be below follower_speed_max')
        if not self.follower_speed_min <= self.formation_speed <= self.follower_speed_max:
            raise ValueError('vessel limits: formation_speed must lie in the follower speed range')

    @classmethod
    def from_params(cls, params):
        """Build limits from the mapping of ``params/vessels.yaml`` (turn rates in deg/s)."""
        known = {
            'sample_time': 1.0, 'formation_speed': 1.0,
            'leader_turn_rate_max_deg': math.pi / 180.0,
            'follower_turn_rate_max_deg': math.pi / 180.0,
            'follower_accel_max': 1.0, 'follower_speed_min': 1.0, 'follower_speed_max': 1.0,
        }
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(f'vessel limits: unknown key(s) {unknown}; known: {sorted(known)}')
        values = {}
        for key, scale in known.items():
            if key not in params:
                continue
            value = params[key]
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f'vessel limits: {key} must be a number, got {value!r}')
            values[key.removesuffix('_deg')] = float(value) * scale
        return cls(**values)

    @classmethod
    def from_yaml(cls, path):
        """Load limits from a YAML file such as ``params/vessels.yaml``."""
        import yaml

        with open(path, encoding='utf-8') as stream:
            params = yaml.safe_load(stream) or {}
        if not isinstance(params, dict):
            raise ValueError(f'{path}: expected a mapping of vessel limits')
        try:
            return cls.from_params(params)
        except ValueError as error:
            raise ValueError(f'{path}: {error}') from None


@dataclass(frozen=True)
class ActionBounds:
    """Per-vessel action and speed bounds as arrays broadcastable against a state batch."""

    accel_max: np.ndarray
    turn_rate_max: np.ndarray
    speed_min: np.ndarray
    speed_max: np.ndarray


def action_bounds(is_leader, limits):
    """Return the bounds for vessels flagged ``is_leader`` (bool array) under ``limits``.

    The leader keeps its speed (acceleration bound 0) and turns within the leader limit;
    followers accelerate within +-follower_accel_max, keep their speed inside the follower
    speed range and turn within the follower limit.
    """
    is_leader = np.asarray(is_leader, dtype=bool)
    return ActionBounds(
        accel_max=np.where(is_leader, 0.0, limits.follower_accel_max),
        turn_rate_max=np.where(is_leader, limits.leader_turn_rate_max,
                               limits.follower_turn_rate_max),
        speed_min=np.where(is_leader, 0.0, limits.follower_speed_min),
        speed_max=np.where(is_leader, np.inf, limits.follower_speed_max),
    )


def turning_circle(x, y, heading, side, speed, turn_rate_max, sample_time=None):
    """Return ``(cx, cy, radius)`` of the circle a vessel turning at its limit runs along.

    ``side`` is +1 (left, counter-clockwise) or -1 (right); arrays broadcast. With
    ``sample_time`` ``None`` the continuous circle of radius ``v / w_max``. With ``T`` that of
    eq. (1)'s samples, which turn before they move: the positions lie on a circle of radius
    ``v T / (2 sin(w_max T / 2))`` through the start, tangent there to the heading already
    turned by half a step.
    """
    if sample_time is None:
        radius, lead = np.divide(speed, turn_rate_max), 0.0
    else:
        step_turn = np.multiply(turn_rate_max, sample_time)
        radius = np.multiply(speed, sample_time) / (2.0 * np.sin(step_turn / 2.0))
        lead = step_turn / 2.0
    start_heading = np.add(heading, np.multiply(side, lead))
    return (np.subtract(x, np.multiply(side, radius) * np.sin(start_heading)),
            np.add(y, np.multiply(side, radius) * np.cos(start_heading)), radius)


def step(state, accel, turn_rate, bounds, sample_time):
    """Advance vessel states by one sample with eq. (1).

    Args:
        state: array ``(..., 4)`` of ``[x, y, speed, heading]``.
        accel: acceleration (m/s^2), shape ``state.shape[:-1]``; clipped to the bounds.
        turn_rate: angular velocity (rad/s), same shape; clipped to the bounds.
        bounds: :class:`ActionBounds` broadcastable to ``state.shape[:-1]``.
        sample_time: T in seconds.

    Returns:
        The new state array; the input is not modified. Headings are wrapped to (-pi, pi].

    Raises:
        ActionError: if any action is NaN or infinite (nothing is integrated then).
    """
    accel = np.asarray(accel, dtype=float)
    turn_rate = np.asarray(turn_rate, dtype=float)
    if not (np.isfinite(accel).all() and np.isfinite(turn_rate).all()):
        raise ActionError('non-finite action (acceleration or turn rate is NaN or infinite)')
    accel = np.clip(accel, -bounds.accel_max, bounds.accel_max)
    turn_rate = np.clip(turn_rate, -bounds.turn_rate_max, bounds.turn_rate_max)
    speed = np.clip(state[..., SPEED] + accel * sample_time, bounds.speed_min, bounds.speed_max)
    heading = wrap_angle(state[..., HEADING] + turn_rate * sample_time)
    new_state = np.empty(np.broadcast_shapes(state.shape, speed.shape + (STATE_SIZE,)))
    new_state[..., X] = state[..., X] + speed * sample_time * np.cos(heading)
    new_state[..., Y] = state[..., Y] + speed * sample_time * np.sin(heading)
    new_state[..., SPEED] = speed
    new_state[..., HEADING] = heading
    return new_state
