"""Obstacles made of straight edges: the distance to the closest edge (segments, polylines, polygons)."""

from __future__ import annotations

import numpy as np

from .base import (
    CHAIN,
    POLYGON,
    FloatArray,
    IntArray,
    KernelShape,
    Obstacle,
    ObstacleDistance,
    _closest_on_segments,
    _left_normals,
    _unit_or,
)


class Chain(Obstacle):
    """Shared maths for obstacles made of straight edges."""

    def __init__(self, pts: FloatArray, closed: bool) -> None:
        self._pts = pts
        self._pts.setflags(write=False)
        self._a = pts
        self._b = np.roll(pts, -1, axis=0) if closed else pts[1:]
        if not closed:
            self._a = pts[:-1]
        self._edge_normals = _left_normals(self._a, self._b)

    @property
    def vertices(self) -> FloatArray:
        return self._pts

    def _boundary(self, p: FloatArray) -> tuple[FloatArray, FloatArray, IntArray]:
        """Closest boundary point (k, 2), its distance (k,) and the closest edge (k,)."""
        c, d, idx = _closest_on_segments(p, self._a, self._b)
        rows = np.arange(len(p))
        return c[rows, idx], d[rows, idx], idx

    def distance(self, p: FloatArray) -> ObstacleDistance:
        closest, dist, edge = self._boundary(p)
        normal = _unit_or(p - closest, dist, self._edge_normals[edge])
        return ObstacleDistance(dist, normal, closest)

    def kernel_shape(self) -> KernelShape:
        return KernelShape(POLYGON if self.solid else CHAIN,
                           (0.0, 0.0, 0.0, *self.vertices.min(axis=0), *self.vertices.max(axis=0)),
                           np.hstack([self._a, self._b, self._edge_normals]))
