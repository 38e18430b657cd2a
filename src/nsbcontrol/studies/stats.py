"""Statistics of a study: success rates with Wilson score intervals, and quantiles of its metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: z of a two-sided 95 % interval (the normal quantile 0.975).
Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (successes out of n): (low, high).

    ``(p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)``; (0, 1) for n = 0.
    """
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def percent(fraction: float) -> str:
    """``fraction`` as a percentage a person reads: one decimal, or as many more (up to three) as
    keep a value short of 0 or 100 % from reading as 0.0 or 100.0 (99.96 %, the lower end of
    10000/10000's interval)."""
    value = 100.0 * fraction
    for places in (1, 2, 3):
        text = f"{value:.{places}f}"
        if not (0.0 < value < 100.0) or float(text) not in (0.0, 100.0):
            return text
    return f"{value:.1f}"       # within rounding of 0 or 100 % (an interval's end at 1e-17)


def rate_text(successes: int, runs: int, interval: tuple[float, float]) -> str:
    """``p % (lo–hi %)``: a success rate and its 95 % interval (:func:`percent`)."""
    lo, hi = interval
    return f"{percent(successes / runs if runs else 0.0)} % ({percent(lo)}–{percent(hi)} %)"


#: The metrics summarised per variant by their median and 5th/95th percentiles.
MAIN_METRICS = ("phase0_reached_at", "phase1_reached_at", "phase0_settling_time", "phase1_settling_time",
                "min_robot_distance", "min_obstacle_clearance", "contact_depth", "intrusion_depth",
                "path_length", "control_effort", "saturated_v", "saturated_omega", "wall_time",
                "wall_per_step")


def describe(values: np.ndarray) -> dict[str, Any]:
    """Median and 5th/95th percentiles of the finite values, and how many there were."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "median": None, "p5": None, "p95": None}
    p5, med, p95 = np.percentile(v, [5, 50, 95])
    return {"n": int(v.size), "median": float(med), "p5": float(p5), "p95": float(p95)}
