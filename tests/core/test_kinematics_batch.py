"""Eq. (1) for a batch of vessels equals eq. (1) for each vessel alone, bit for bit.

The simulator integrates every active vessel in one :func:`kinematics.step` call; the
offline evaluator and a policy node's own prediction step vessels in other groupings. numpy
may take other code paths (SIMD) for arrays than for single values, so the equality of the
bits is checked, not closeness.
"""

from _paths import VESSELS
import numpy as np
import pytest
from usv_formation import kinematics

LIMITS = kinematics.VesselLimits.from_yaml(VESSELS)


@pytest.mark.parametrize('count', [1, 2, 7, 48, 100, 257])
def test_a_batch_step_equals_every_single_step_bit_for_bit(count):
    rng = np.random.default_rng(count)
    for _ in range(10):
        states = np.column_stack([
            rng.uniform(-1e4, 1e4, count), rng.uniform(-1e4, 1e4, count),
            rng.uniform(0.0, 10.0, count), rng.uniform(-np.pi, np.pi, count)])
        is_leader = rng.random(count) < 0.2
        # Beyond the limits too, so that the clipping is part of the comparison.
        accel = rng.uniform(-3.0, 3.0, count)
        turn_rate = rng.uniform(-0.3, 0.3, count)
        batch = kinematics.step(states, accel, turn_rate,
                                kinematics.action_bounds(is_leader, LIMITS),
                                LIMITS.sample_time)
        for i in range(count):
            bounds = kinematics.action_bounds(is_leader[i], LIMITS)
            single = kinematics.step(states[i], accel[i], turn_rate[i], bounds,
                                     LIMITS.sample_time)
            assert single.shape == (kinematics.STATE_SIZE,)
            assert single.tobytes() == batch[i].tobytes(), (i, single, batch[i])
