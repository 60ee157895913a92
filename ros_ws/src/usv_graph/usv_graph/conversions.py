"""Messages to and from the formation core's arrays, roles and sample times."""

import math

from builtin_interfaces.msg import Time
import numpy as np
from usv_formation.formation import LEADER
from usv_formation.formation import LEFT_ROLE
from usv_formation.formation import RIGHT_ROLE
from usv_formation_msgs.msg import FormationAssignment
from usv_formation_msgs.msg import VesselState
from usv_graph.topics import vessel_id_error

ROLE_CODES = {LEADER: FormationAssignment.ROLE_LEADER,
              LEFT_ROLE: FormationAssignment.ROLE_LEFT,
              RIGHT_ROLE: FormationAssignment.ROLE_RIGHT}
ROLE_NAMES = {code: name for name, code in ROLE_CODES.items()}


def sim_time(step, sample_time):
    """Return the builtin_interfaces/Time of sample ``step`` (step * sample_time)."""
    nanoseconds = int(round(step * sample_time * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def state_message(vessel_id, step, state, sample_time):
    """Return the VesselState of ``state`` (``[x, y, speed, heading]``) at a step."""
    msg = VesselState(id=vessel_id, step=int(step), x=float(state[0]), y=float(state[1]),
                      speed=float(state[2]), heading=float(state[3]))
    msg.header.stamp = sim_time(step, sample_time)
    msg.header.frame_id = 'map'
    return msg


def state_array(msg):
    """Return ``[x, y, speed, heading]`` of a VesselState."""
    return np.array([msg.x, msg.y, msg.speed, msg.heading], dtype=float)


def assignment_error(msg):
    """Why a FormationAssignment cannot be flown (role code, followed id, slot), or None.

    The manager sends valid ones; a node that takes one from the graph checks it all the same,
    since a bad role code or followed id would otherwise raise inside its callbacks.
    """
    role = ROLE_NAMES.get(msg.role)
    if role is None:
        return f'unknown role code {msg.role}'
    if role == LEADER:
        return None
    error = vessel_id_error(msg.follow)
    if error:
        return f'followed {error}'
    if not (math.isfinite(msg.distance) and msg.distance > 0.0):
        return f'distance must be a finite number > 0 m, got {msg.distance!r}'
    if not (math.isfinite(msg.angle) and 0.0 < msg.angle <= math.pi):
        return f'angle must be in (0, pi] rad, got {msg.angle!r}'
    return None
