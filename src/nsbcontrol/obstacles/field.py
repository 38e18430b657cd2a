"""Obstacles queried together: packed into flat arrays for the compiled kernels, or on the numpy path."""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .. import _kernels
from .. import _validate as v
from ..errors import PerformanceWarning
from .base import FloatArray, KernelShape, Obstacle


class Packed(NamedTuple):
    """Obstacles packed into flat arrays for the compiled kernels (see ``_kernels.py``).

    ``shapes[k] = [code, first edge, end edge]`` (:attr:`~.base.KernelShape.code`); ``params[k]``
    and the ``edges`` rows are the shapes' :class:`~.base.KernelShape` params and edges.
    """

    shapes: NDArray[np.intp]
    params: FloatArray
    edges: FloatArray


def kernel_shape(ob: Obstacle) -> KernelShape | None:
    """``ob``'s compiled form, trusted only when the class that gives it also defines the
    :meth:`~.base.Obstacle.distance` it stands for (a subclass that changes it loses the form)."""
    for base in type(ob).__mro__:
        if "kernel_shape" in base.__dict__:
            return ob.kernel_shape() if type(ob).distance is base.__dict__.get("distance", None) else None
    return None


def pack(obstacles: tuple[Obstacle, ...]) -> Packed | None:
    """Pack the obstacles that give a :meth:`~.base.Obstacle.kernel_shape`; ``None`` if any does
    not (the numpy path then, with a :class:`~nsbcontrol.errors.PerformanceWarning` naming it).
    The same obstacles are packed once: a stack is rebuilt whenever its references change (a
    guided run: every step), with the same obstacles (the cache keeps them, so no other takes
    their identity)."""
    try:
        return _pack_once(obstacles)
    except TypeError:           # an obstacle that defines __eq__ and no __hash__
        return _pack(obstacles)


@functools.lru_cache(maxsize=64)
def _pack_once(obstacles: tuple[Obstacle, ...]) -> Packed | None:
    return _pack(obstacles)


def _pack(obstacles: tuple[Obstacle, ...]) -> Packed | None:
    shapes: list[tuple[int, int, int]] = []
    params: list[tuple[float, ...]] = []
    edges: list[FloatArray] = []
    count = 0
    for ob in obstacles:
        ks = kernel_shape(ob)
        if ks is None:
            warnings.warn(f"obstacle {ob!r} ({type(ob).__name__}) is not a shape the compiled kernels "
                          "know: every obstacle of this task runs on the numpy path (about 8x slower)",
                          PerformanceWarning, stacklevel=4)
            return None
        k = 0 if ks.edges is None else len(ks.edges)
        shapes.append((ks.code, count, count + k))
        params.append(tuple(float(x) for x in ks.params))
        if ks.edges is not None:
            edges.append(ks.edges)
        count += k
    return Packed(np.array(shapes, dtype=np.intp).reshape(-1, 3),
                  np.array(params, dtype=np.float64).reshape(-1, 7),
                  np.ascontiguousarray(np.concatenate(edges) if edges else np.zeros((1, 6))))


#: Until the distance kernel is loaded in this process, a query of at most this many
#: point–obstacle pairs runs on numpy: importing numba and loading the kernel take most of a
#: second, numpy a tenth of a microsecond to a microsecond a pair (``nsb validate`` asks for a
#: grid of the map). Both give the same bits (the tests hold them to it): the choice changes no
#: result.
COLD_MAX = 1_000_000


class ObstacleField:
    """A fixed set of obstacles queried together, on the compiled kernel when every one is a
    built-in shape (else on each obstacle's numpy :meth:`~Obstacle.distance`, with a
    :class:`~nsbcontrol.errors.PerformanceWarning` from :func:`pack`)."""

    def __init__(self, obstacles: Sequence[Obstacle] = ()) -> None:
        self.obstacles = tuple(obstacles)
        self.packed = pack(self.obstacles) if self.obstacles else None

    def __len__(self) -> int:
        return len(self.obstacles)

    def distances(self, points: FloatArray) -> FloatArray:
        """Signed distance (P, m) of every point (P, 2) to every obstacle, m."""
        q = v.kernel_array(points).reshape(-1, 2)
        if not self.obstacles:
            return np.zeros((len(q), 0))
        pk = self.packed
        if pk is not None and (len(q) * len(self.obstacles) > COLD_MAX or _kernels.distances_loaded()):
            out: FloatArray = _kernels.distances(q, pk.shapes, pk.params, pk.edges)
            return out
        return np.stack([ob.distance(q).distance for ob in self.obstacles], axis=1)

    def clearance(self, points: FloatArray) -> FloatArray:
        """Signed distance (P,) of every point (P, 2) to its nearest obstacle, m (inf without one):
        the row minima of :meth:`distances`."""
        dist = self.distances(points)
        if not dist.shape[1]:
            return np.full(len(dist), np.inf)
        out: FloatArray = dist[:, 0].copy()
        for k in range(1, dist.shape[1]):       # a column at a time: numpy reduces a short last
            np.minimum(out, dist[:, k], out=out)    # axis some fifteen times slower
        return out

    def distances_normals(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance (P, m) and outward unit normal (P, m, 2) of every point to every obstacle."""
        q = v.kernel_array(points).reshape(-1, 2)
        if not self.obstacles:
            return np.zeros((len(q), 0)), np.zeros((len(q), 0, 2))
        pk = self.packed
        if pk is not None:
            dist, nrm = _kernels.distances_normals(q, pk.shapes, pk.params, pk.edges)
            return dist, nrm
        found = [ob.distance(q) for ob in self.obstacles]
        return (np.stack([f.distance for f in found], axis=1),
                np.stack([f.normal for f in found], axis=1))
