"""Angle helpers."""

import numpy as np


def wrap_angle(angle):
    """Wrap an angle (rad, scalar or array) to the half-open interval (-pi, pi].

    ``-pi`` maps to ``+pi`` so that every direction has exactly one representation.
    """
    if isinstance(angle, float):  # np.float64 too: Python's % on floats is np.mod's, faster
        return np.pi - (np.pi - float(angle)) % (2.0 * np.pi)
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped
