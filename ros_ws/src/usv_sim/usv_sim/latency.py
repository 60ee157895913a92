"""Latency percentiles in constant memory and time: the simulator's state -> command figure.

A run can last millions of samples; keeping every latency and sorting them for each status
message grows without bound (it cost a fifth of the simulator's time after a few thousand
steps). :class:`LatencyHistogram` counts samples in logarithmic bins instead, so a
percentile is exact to within the bin's relative width (0.5 %), and the minimum and maximum
are exact.
"""

import math

import numpy as np


class LatencyHistogram:
    """Counts of positive durations in log-spaced bins from ``low`` to ``high``.

    Args:
        low: the lower edge of the first bin; smaller values fall into it.
        high: the upper edge of the last bin; larger values fall into it.
        relative_width: ratio between consecutive edges, minus 1.
    """

    def __init__(self, low=1e-3, high=1e6, relative_width=0.005):
        if not 0.0 < low < high or relative_width <= 0.0:
            raise ValueError('need 0 < low < high and relative_width > 0')
        self._log_low = math.log(low)
        self._log_step = math.log1p(relative_width)
        bins = int(math.ceil((math.log(high) - self._log_low) / self._log_step))
        self._counts = np.zeros(bins, dtype=np.int64)
        self.count = 0
        self.minimum = math.inf
        self.maximum = -math.inf

    def add(self, value):
        """Count one duration (any unit, the same for every call)."""
        if not math.isfinite(value):
            raise ValueError(f'latency must be finite, got {value!r}')
        position = (math.log(value) - self._log_low) / self._log_step if value > 0 else 0.0
        self._counts[min(max(int(position), 0), len(self._counts) - 1)] += 1
        self.count += 1
        self.minimum = min(self.minimum, value)
        self.maximum = max(self.maximum, value)

    def percentile(self, q):
        """Return a percentile, ``q`` from 0 to 100, of the counted values; NaN when empty.

        The value is the geometric centre of the bin holding the ``ceil(q / 100 * count)``-th
        smallest value, clipped to the exact minimum and maximum; the smallest and the
        largest value are exact.
        """
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        if rank == 1:
            return self.minimum
        if rank >= self.count:
            return self.maximum
        index = int(np.searchsorted(np.cumsum(self._counts), rank))
        centre = math.exp(self._log_low + (index + 0.5) * self._log_step)
        return min(max(centre, self.minimum), self.maximum)
