"""Formation geometry of Section 3.1 and Fig. 3.

Vessel n follows vessel m. Its formation distance is the Euclidean distance between them;
its formation angle is the bearing of n seen from m, measured from m's heading,
counter-clockwise for a left follower and clockwise for a right one. With the paper's
Table II start (leader at (250, 250) heading 90 deg, followers at (220, 220) and
(280, 220)) both followers are at 42.43 m and 135 deg.
"""

import numpy as np

from usv_formation.angles import wrap_angle

# Sign of the side: the formation angle is side * (bearing - heading of the followed vessel).
LEFT = 1.0
RIGHT = -1.0


def formation_distance(xn, yn, xm, ym):
    """Distance (m) between follower n at (xn, yn) and followed vessel m at (xm, ym)."""
    return np.hypot(xn - xm, yn - ym)


def formation_angle(xn, yn, xm, ym, heading_m, side):
    """Return the formation angle (rad, in (-pi, pi]) of follower n around vessel m.

    ``side`` is :data:`LEFT` (+1, counter-clockwise) or :data:`RIGHT` (-1, clockwise).
    """
    bearing = np.arctan2(yn - ym, xn - xm)
    return wrap_angle(side * (bearing - heading_m))


def slot_position(xm, ym, heading_m, side, distance, angle):
    """Position (x, y) in metres where a follower at ``distance`` and ``angle`` belongs."""
    bearing = heading_m + np.multiply(side, angle)
    return xm + distance * np.cos(bearing), ym + distance * np.sin(bearing)
