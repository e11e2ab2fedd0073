"""The one percentile the benchmarks report, from ``statistics.quantiles``.

Every benchmark prints p50/p95/p99 of latencies and jitter; one definition keeps their numbers comparable.
Interpolation is ``inclusive`` (the samples are the whole population measured, as numpy's default), so a
percentile never lies outside the smallest and largest sample.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

RESOLUTION = 1000  # cut points per unit: percentiles to a tenth of a percent (p99.9)


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0 < q < 1, e.g. 0.99) of ``values``; NaN when there are none."""
    rank = round(q * RESOLUTION)
    if not 0 < rank < RESOLUTION or not math.isclose(rank, q * RESOLUTION, abs_tol=1e-6):
        raise ValueError(f"q must lie strictly between 0 and 1 in steps of {1 / RESOLUTION}, got {q}")
    if not values:
        return float("nan")
    if len(values) == 1:
        return float(values[0])
    return statistics.quantiles(values, n=RESOLUTION, method="inclusive")[rank - 1]
