"""Formation shapes as (n, 2) offsets in the barycenter frame (m), and slot permutations between them."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _validate as v
from .errors import ArgumentError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


#: The largest team a formation is made for (the schema's and the batch's limits are lower).
MAX_ROBOTS = 10_000_000


def _count(n: int, name: str = "n", minimum: int = 1) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not minimum <= n <= MAX_ROBOTS:
        raise ArgumentError(name, f"an integer number of robots from {minimum} to {MAX_ROBOTS}", repr(n))
    return int(n)


def centered(offsets: FloatArray) -> FloatArray:
    """Offsets shifted to zero mean (sigma_f always has zero mean)."""
    return np.asarray(offsets - offsets.mean(axis=0))


def line(n: int, spacing: float, angle: float = 0.0) -> FloatArray:
    """A straight line: robot i (0-based) at ``(i − (n−1)/2)·spacing`` along ``(cos angle, sin angle)``.

    Args:
        n: number of robots.
        spacing: distance between neighbours, m (the paper: 0.30).
        angle: direction of the line from the x axis, rad, CCW (the paper: −25°).
    """
    n = _count(n)
    spacing = v.positive_scalar(spacing, "spacing")
    angle = float(angle)
    if not np.isfinite(angle):
        raise ArgumentError("angle", "a finite angle in rad", repr(angle))
    s = (np.arange(n) - (n - 1) / 2.0) * spacing
    return np.stack([s * np.cos(angle), s * np.sin(angle)], axis=1)


def polygon(n: int, radius: float | None = None, side: float | None = None,
            angle: float = 0.0) -> FloatArray:
    """A regular polygon (circle) of n vertices, robot i at angle ``angle + 2πi/n`` (CCW).

    Give exactly one of ``radius`` (circumradius, m) or ``side`` (neighbour distance, m).
    """
    n = _count(n)
    if (radius is None) == (side is None):
        raise ArgumentError("radius/side", "exactly one of radius or side",
                            f"radius={radius!r}, side={side!r}")
    if side is not None:
        side = v.positive_scalar(side, "side")
        radius = side / (2.0 * np.sin(np.pi / n)) if n > 1 else 0.0
    else:
        radius = v.positive_scalar(radius, "radius")
    phi = float(angle) + 2.0 * np.pi * np.arange(n) / n
    return np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1)


circle = polygon


def grid(n: int, columns: int, spacing: float, angle: float = 0.0) -> FloatArray:
    """Rows of ``columns`` robots ``spacing`` apart (row-major, robot 0 first), centred, rotated by
    ``angle`` (rad). The last row may be partial."""
    n = _count(n)
    columns = _count(columns, "columns")
    spacing = v.positive_scalar(spacing, "spacing")
    i = np.arange(n)
    pts = np.stack([(i % columns) * spacing, -(i // columns) * spacing], axis=1).astype(float)
    return rotate(centered(pts), angle)


def explicit(offsets: ArrayLike, n: int | None = None) -> FloatArray:
    """Offsets given point by point (k, 2), m, shifted to zero mean; ``n`` checks the count."""
    arr = v.as_float_array(offsets, "offsets")
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 1:
        raise ArgumentError("offsets", "an array of shape (n, 2)", v.describe(arr))
    v.finite(arr, "offsets")
    if n is not None and len(arr) != n:
        raise ArgumentError("offsets", f"{n} rows (one per robot)", f"{len(arr)} rows")
    return centered(arr)


def rotate(offsets: FloatArray, angle: float) -> FloatArray:
    """Offsets rotated CCW by ``angle`` (rad) about the barycenter."""
    c, s = np.cos(angle), np.sin(angle)
    return np.asarray(offsets @ np.array([[c, s], [-s, c]]))


def reverse(n: int) -> IntArray:
    """The paper's symmetric inversion: robot i takes robot n−1−i's slot."""
    return np.arange(_count(n))[::-1].copy()


def permute(offsets: FloatArray, permutation: ArrayLike) -> FloatArray:
    """New offsets where robot i takes the slot robot ``permutation[i]`` had.

    ``permute(line(5, 0.3), reverse(5))`` is the paper's second step (the line inverted).
    """
    perm = np.asarray(permutation)
    n = len(offsets)
    if perm.shape != (n,) or not np.issubdtype(perm.dtype, np.integer) or \
            sorted(perm.tolist()) != list(range(n)):
        raise ArgumentError("permutation", f"a permutation of 0..{n - 1}", v.describe(perm))
    return np.asarray(offsets[perm])
