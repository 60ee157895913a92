"""Messages to and from the formation core's arrays, roles and sample times.

The simulator's per-step traffic (a VesselState out and a VesselCommand in for every vessel)
is encoded and read here directly in CDR, the bytes rmw_fastrtps puts on the wire: building
and converting a Python message object costs several microseconds per field and message, the
bytes cost one ``struct`` call. :class:`StateEncoder` gives the same bytes as
``serialize_message`` of :func:`state_message`, and :func:`read_command` reads what
``deserialize_message`` reads (tests/graph/test_wire_format.py holds them to it).
"""

from collections import namedtuple
import math
import struct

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


# The CDR encapsulation headers (XCDR1, no options) and the struct byte order of each.
_CDR_LE = b'\x00\x01\x00\x00'
_BYTE_ORDERS = {b'\x00\x01': '<', b'\x00\x00': '>'}
_U32 = {order: struct.Struct(order + 'I') for order in '<>'}
_TWO_DOUBLES = {order: struct.Struct(order + '2d') for order in '<>'}
CommandFields = namedtuple('CommandFields',
                           ('id', 'step', 'acceleration', 'turn_rate', 'safe_fallback'))


def _stamp(step, sample_time):
    """Return ``(sec, nanosec)`` of sample ``step`` (step * sample_time)."""
    return divmod(int(round(step * sample_time * 1e9)), 1_000_000_000)


def sim_time(step, sample_time):
    """Return the builtin_interfaces/Time of sample ``step`` (step * sample_time)."""
    sec, nanosec = _stamp(step, sample_time)
    return Time(sec=sec, nanosec=nanosec)


def state_message(vessel_id, step, state, sample_time):
    """Return the VesselState of ``state`` (``[x, y, speed, heading]``) at a step."""
    msg = VesselState(id=vessel_id, step=int(step), x=float(state[0]), y=float(state[1]),
                      speed=float(state[2]), heading=float(state[3]))
    msg.header.stamp = sim_time(step, sample_time)
    msg.header.frame_id = 'map'
    return msg


class StateEncoder:
    """The serialized VesselState of one vessel (frame 'map'), as ``serialize_message``."""

    def __init__(self, vessel_id):
        encoded = vessel_id.encode()
        # After the stamp (8 bytes) and frame_id 'map' (4 + 4): id (4 + length + NUL),
        # padded to 4 for the step, then to 8 for the four float64.
        end = 16 + 4 + len(encoded) + 1
        id_padding = -end % 4
        step_padding = -(end + id_padding + 4) % 8
        self._layout = struct.Struct(f'<4siII4sI{len(encoded) + 1}s{id_padding}xI'
                                     f'{step_padding}x4d')
        self._id = encoded

    def encode(self, step, state, sample_time):
        """Return the CDR bytes of ``state`` (``[x, y, speed, heading]``) at ``step``."""
        sec, nanosec = _stamp(step, sample_time)
        x, y, speed, heading = state
        return self._layout.pack(_CDR_LE, sec, nanosec, 4, b'map', len(self._id) + 1,
                                 self._id, step, x, y, speed, heading)


def status_bytes(msg):
    """Return the CDR bytes of a SimStatus, as ``serialize_message`` (padding zeroed).

    The simulator publishes one per step with the counters of every vessel, which rclpy would
    convert field by field in C through Python attribute look-ups.
    """
    writer = _CdrWriter()
    writer.header(msg.header)
    writer.pack('I', 4, msg.step)
    writer.string(msg.mode)
    writer.pack('?', 1, msg.done)
    writer.string(msg.reason)
    writer.pack('d', 8, msg.goal_distance)
    writer.pack('I', 4, len(msg.vessels))
    for counters in msg.vessels:
        writer.string(counters.id)
        writer.pack('?', 1, counters.active)
        writer.pack('6I', 4, counters.commands, counters.missing, counters.rejected_step,
                    counters.rejected_nonfinite, counters.rejected_writer,
                    counters.safe_fallback)
    writer.pack('3d', 8, msg.latency_p50_ms, msg.latency_p99_ms, msg.latency_max_ms)
    return bytes(writer.data)


class _CdrWriter:
    """Little-endian XCDR1 in a bytearray: each value aligned to its size from the body."""

    def __init__(self):
        self.data = bytearray(_CDR_LE)

    def pack(self, layout, alignment, *values):
        self.data += bytes(-(len(self.data) - len(_CDR_LE)) % alignment)
        self.data += struct.pack('<' + layout, *values)

    def string(self, text):
        encoded = text.encode() + b'\x00'
        self.pack('I', 4, len(encoded))
        self.data += encoded

    def header(self, header):
        self.pack('iI', 4, header.stamp.sec, header.stamp.nanosec)
        self.string(header.frame_id)


def read_command(data):
    """Return the :data:`CommandFields` of a serialized VesselCommand (CDR bytes).

    Only the fields the simulator integrates are decoded; the header and the plans are
    checked to be complete, as ``deserialize_message`` does. Strings read as rclpy gives
    them: up to the first NUL, invalid UTF-8 replaced.

    Raises:
        ValueError: if the bytes are not a complete VesselCommand.
    """
    order = _BYTE_ORDERS.get(bytes(data[:2]))
    if order is None:
        raise ValueError(f'unknown CDR encapsulation {bytes(data[:4]).hex()}')
    body = memoryview(data)[4:]
    u32 = _U32[order]
    try:
        position = _string(body, 8, u32)[1]  # after the stamp: header.frame_id
        vessel_id, position = _string(body, position, u32)
        position += -position % 4
        step = u32.unpack_from(body, position)[0]
        position += 4 + -(position + 4) % 8
        acceleration, turn_rate = _TWO_DOUBLES[order].unpack_from(body, position)
        position += 16
        if position >= len(body):
            raise ValueError('safe_fallback missing')
        safe_fallback = bool(body[position])
        position = _skip_doubles(body, position + 1, u32)  # leader_plan
        position += -position % 4 + 4  # leader_plan_step
        _skip_doubles(body, position, u32)  # own_plan
    except struct.error as error:
        raise ValueError(f'VesselCommand cut short ({error})') from None
    return CommandFields(vessel_id, step, acceleration, turn_rate, safe_fallback)


def _string(body, position, u32):
    """Return the CDR string at ``position`` and the position after it."""
    position += -position % 4
    length = u32.unpack_from(body, position)[0]
    start = position + 4
    if start + length > len(body):
        raise ValueError('string cut short')
    raw = bytes(body[start:start + length]).partition(b'\x00')[0]
    return raw.decode('utf-8', 'replace'), start + length


def _skip_doubles(body, position, u32):
    """Return the position after the float64 sequence at ``position``; check it is there."""
    position += -position % 4
    count = u32.unpack_from(body, position)[0]
    position += 4
    if count:
        position += -position % 8 + 8 * count
        if position > len(body):
            raise ValueError('float64 sequence cut short')
    return position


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
