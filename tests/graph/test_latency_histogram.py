"""The simulator's latency histogram against exact percentiles (no ROS needed)."""

import math

import numpy as np
import pytest
from usv_sim.latency import LatencyHistogram


def test_percentiles_match_sorted_samples_within_the_bin_width():
    rng = np.random.default_rng(3)
    samples = rng.lognormal(mean=2.0, sigma=0.8, size=20000)
    histogram = LatencyHistogram()
    for value in samples:
        histogram.add(float(value))
    ordered = np.sort(samples)
    for q in (1.0, 50.0, 90.0, 99.0, 99.9):
        exact = ordered[math.ceil(q / 100.0 * len(samples)) - 1]
        assert histogram.percentile(q) == pytest.approx(exact, rel=0.005), q
    assert histogram.maximum == ordered[-1] and histogram.minimum == ordered[0]
    assert histogram.count == len(samples)


def test_extremes_and_the_empty_histogram():
    histogram = LatencyHistogram()
    assert math.isnan(histogram.percentile(50.0))
    histogram.add(0.0)
    histogram.add(5e7)
    assert histogram.percentile(0.0) == 0.0
    assert histogram.percentile(100.0) == 5e7
    histogram.add(7.0)
    assert histogram.percentile(50.0) == pytest.approx(7.0, rel=0.005)
    with pytest.raises(ValueError, match='finite'):
        histogram.add(math.nan)
