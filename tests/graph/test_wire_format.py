"""The simulator's CDR bytes against rclpy's serialization (no ROS graph needed).

The simulator writes VesselState and SimStatus and reads VesselCommand as bytes
(usv_graph.conversions); every reader of the graph deserializes them with rclpy. The
padding bytes of ``serialize_message`` are whatever memory held, so the bytes are compared
through rclpy's deserialization and by length.
"""

import math
import random

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rclpy.serialization import serialize_message
from usv_formation_msgs.msg import SimStatus
from usv_formation_msgs.msg import VesselCommand
from usv_formation_msgs.msg import VesselCounters
from usv_formation_msgs.msg import VesselState
from usv_graph.conversions import read_command
from usv_graph.conversions import state_message
from usv_graph.conversions import StateEncoder
from usv_graph.conversions import status_bytes


def vessel_id(rng):
    return 'usv' + str(rng.randrange(10 ** rng.randrange(1, 7)))


def random_command(rng):
    msg = VesselCommand(
        id=rng.choice([vessel_id(rng), '', 'usv\u00e9x']), step=rng.randrange(2 ** 32),
        acceleration=rng.uniform(-5.0, 5.0), turn_rate=rng.choice([rng.uniform(-1, 1), math.inf]),
        safe_fallback=rng.random() < 0.5,
        leader_plan=[rng.random() for _ in range(rng.randrange(4))],
        leader_plan_step=rng.randrange(100),
        own_plan=[rng.random() for _ in range(rng.randrange(4))])
    msg.header.frame_id = rng.choice(['map', '', 'mapmap'])
    return msg


def test_state_bytes_are_the_serialized_state_message():
    rng = random.Random(1)
    for _ in range(300):
        vid = vessel_id(rng)
        state = np.array([rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4), rng.uniform(0, 9),
                          rng.uniform(-math.pi, math.pi)])
        step, sample_time = rng.randrange(2 ** 31), rng.choice([1.0, 0.1, 0.37])
        data = StateEncoder(vid).encode(step, state, sample_time)
        expected = state_message(vid, step, state, sample_time)
        assert deserialize_message(data, VesselState) == expected
        assert len(data) == len(serialize_message(expected))


def test_read_command_reads_what_rclpy_deserializes_and_refuses_what_it_refuses():
    rng = random.Random(2)
    for _ in range(150):
        msg = random_command(rng)
        data = serialize_message(msg)
        assert tuple(read_command(data)) == (msg.id, msg.step, msg.acceleration,
                                             msg.turn_rate, msg.safe_fallback)
        # Every cut of the bytes: refused (ValueError) exactly when rclpy refuses it.
        for cut in range(len(data)):
            try:
                deserialize_message(data[:cut], VesselCommand)
            except Exception:  # rclpy raises RuntimeError, or others for the shortest
                with pytest.raises(ValueError):
                    read_command(data[:cut])
            else:
                read_command(data[:cut])
    with pytest.raises(ValueError, match='encapsulation'):
        read_command(b'\x07\x07\x00\x00' + serialize_message(random_command(rng))[4:])
    for _ in range(2000):  # garbage raises nothing but ValueError
        try:
            read_command(b'\x00\x01\x00\x00' + rng.randbytes(rng.randrange(80)))
        except ValueError:
            pass


def test_status_bytes_are_the_serialized_status():
    rng = random.Random(3)
    for _ in range(200):
        msg = SimStatus(
            step=rng.randrange(2 ** 32), mode=rng.choice(['lockstep', 'realtime']),
            done=rng.random() < 0.5, reason=rng.choice(['', 'goal', 'no_vessels']),
            goal_distance=rng.choice([math.nan, rng.uniform(0.0, 1e4)]),
            vessels=[VesselCounters(id=vessel_id(rng), active=rng.random() < 0.5,
                                    commands=rng.randrange(2 ** 32), missing=rng.randrange(9),
                                    rejected_step=rng.randrange(9),
                                    rejected_nonfinite=rng.randrange(9),
                                    rejected_writer=rng.randrange(9),
                                    safe_fallback=rng.randrange(9))
                     for _ in range(rng.randrange(5))],
            latency_p50_ms=rng.uniform(0.0, 9.0), latency_p99_ms=math.nan,
            latency_max_ms=rng.uniform(0.0, 99.0))
        msg.header.frame_id = rng.choice(['map', '', 'mapmap'])
        msg.header.stamp.sec, msg.header.stamp.nanosec = rng.randrange(2 ** 31), 999_999_999
        data = status_bytes(msg)
        # str: the messages hold NaN, which compares unequal to itself.
        assert str(deserialize_message(data, SimStatus)) == str(msg)
        assert len(data) == len(serialize_message(msg))
