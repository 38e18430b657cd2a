"""Free space on a grid: each cell's clearance from the obstacles, and the widest way between points.

The clearance of a point is its distance to the nearest obstacle (negative inside a solid one),
and, inside an arena box, to the box's walls. A robot keeping a safety distance d can be where
the clearance is at least d. The widest way from a point to another is the path whose smallest
clearance is largest (the bottleneck, or maximin, path): it is the path between them in a maximum
spanning tree of the grid graph whose edges weigh the smaller clearance of their two cells, which
``scipy.sparse.csgraph`` builds in one call. How narrow the narrowest of several such ways is, and
where, labelling the cells above a few thresholds (``scipy.ndimage.label``) answers faster.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...obstacles import Obstacle, ObstacleField

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: At most this many cells: a larger area gets a coarser grid.
MAX_CELLS = 1_000_000


@dataclass(frozen=True)
class Way:
    """The widest way from a point to the grid's root: its narrowest clearance (m) and where."""

    clearance: float
    at: tuple[float, float]


@dataclass
class FreeSpace:
    """A grid of cells of side ``h`` (m) from ``origin`` over the box [lo, hi] and their clearance.

    ``clearance`` (ny, nx) is the clearance at each cell's centre, m."""

    lo: FloatArray
    h: float
    clearance: FloatArray
    _tree: tuple[IntArray, int] | None = field(default=None, repr=False)
    #: Per clearance d asked of :meth:`nearest_free`: each cell's nearest cell of that clearance.
    _nearest: dict[float, tuple[IntArray, IntArray]] = field(default_factory=dict, repr=False)
    _lo: tuple[float, float] = field(init=False, repr=False)
    #: The last column and row, for clipping: (2,).
    _top: FloatArray = field(init=False, repr=False)
    #: Per sample count of :meth:`line_clearance`: the samples' fractions of the way (k, 1).
    _fractions: dict[int, FloatArray] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._lo = (float(self.lo[0]), float(self.lo[1]))
        ny, nx = self.clearance.shape
        self._top = np.array([nx - 1.0, ny - 1.0])

    @classmethod
    def build(cls, obstacles: Sequence[Obstacle], lo: ArrayLike, hi: ArrayLike, h: float,
              box: tuple[tuple[float, float], tuple[float, float]] | None = None) -> FreeSpace:
        """The grid over [lo, hi] at resolution ``h`` (made coarser if it would exceed MAX_CELLS)."""
        lo_, hi_ = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        extent = np.maximum(hi_ - lo_, h)
        h = max(h, float(np.sqrt(extent[0] * extent[1] / MAX_CELLS)))
        nx, ny = (int(np.ceil(e / h)) + 1 for e in extent)
        xs, ys = lo_[0] + h * np.arange(nx), lo_[1] + h * np.arange(ny)
        gx, gy = np.meshgrid(xs, ys)
        clear = clearance(obstacles, np.column_stack([gx.ravel(), gy.ravel()]), box)
        # the grid's own edge is not a wall: beyond it the clearance is unknown, not zero
        return cls(lo_, h, clear.reshape(ny, nx))

    @classmethod
    def covering(cls, obstacles: Sequence[Obstacle], points: Sequence[ArrayLike], margin: float, h: float,
                 box: tuple[tuple[float, float], tuple[float, float]] | None = None) -> FreeSpace:
        """The grid holding ``points`` (arrays of (k, 2) points) and every obstacle's whole shape,
        ``margin`` (m) beyond them on each side."""
        allp = np.vstack([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in points]
                         + [ob.bounds() for ob in obstacles])
        return cls.build(obstacles, allp.min(axis=0) - margin, allp.max(axis=0) + margin, h, box)

    # -- cells and points -------------------------------------------------------------------------
    def cell(self, p: ArrayLike) -> tuple[int, int]:
        """The (row, column) of the cell holding point ``p`` (clipped to the grid)."""
        # Python floats: the same IEEE arithmetic and round-half-to-even as numpy's, at a tenth
        # of the cost on two numbers (the guide asks this several times a control step)
        if isinstance(p, tuple) and len(p) == 2:
            x, y = float(p[0]), float(p[1])
        else:
            x, y = (float(c) for c in np.asarray(p, dtype=np.float64).reshape(2))
        ny, nx = self.clearance.shape
        x0, y0 = self._lo
        return (_index((y - y0) / self.h, ny - 1), _index((x - x0) / self.h, nx - 1))

    def point(self, cell: tuple[int, int]) -> tuple[float, float]:
        return (float(self.lo[0] + self.h * cell[1]), float(self.lo[1] + self.h * cell[0]))

    def clearance_at(self, p: ArrayLike) -> float:
        return float(self.clearance[self.cell(p)])

    def line_clearance(self, p: ArrayLike, q: ArrayLike) -> float:
        """The smallest clearance of the cells along the straight way from ``p`` to ``q`` (sampled
        a cell apart, both ends included), m."""
        a, b = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
        span = b - a
        steps = max(2, int(np.ceil(np.hypot(span[0], span[1]) / self.h)) + 1)
        # the guide asks this of every guided robot each control period: the samples' fractions
        # made once per count, the cells' rows and columns clipped in one call
        lin = self._fractions.get(steps)
        if lin is None:
            lin = self._fractions[steps] = np.linspace(0.0, 1.0, steps)[:, None]
        return float(self.clearance[self._cells(a + lin * span)].min())

    def clearances_at(self, points: ArrayLike) -> FloatArray:
        """The clearance of the cells holding ``points`` (k, 2) (clipped to the grid), (k,)."""
        out: FloatArray = self.clearance[self._cells(np.asarray(points, dtype=np.float64).reshape(-1, 2))]
        return out

    def _cells(self, points: FloatArray) -> tuple[IntArray, IntArray]:
        """The rows and columns of the cells holding ``points`` (k, 2), clipped to the grid (as
        :meth:`cell`)."""
        rc = np.clip(np.rint((points - self.lo) / self.h), 0.0, self._top).astype(np.intp)
        return rc[:, 1], rc[:, 0]

    def nearest_free(self, p: ArrayLike, d: float) -> tuple[int, int] | None:
        """The cell nearest to ``p`` whose clearance is at least ``d`` (None if there is none)."""
        free = self.clearance >= d
        if not free.any():
            return None
        here = self.cell(p)
        if free[here]:
            return here
        idx = self._nearest.get(d)
        if idx is None:     # one transform for every point asked (each robot's start, say)
            from scipy import ndimage  # 0.3 s to import: only when a point lies outside free space

            _, both = ndimage.distance_transform_edt(~free, return_indices=True)
            idx = self._nearest[d] = (both[0], both[1])
        return (int(idx[0][here]), int(idx[1][here]))

    # -- the widest ways --------------------------------------------------------------------------
    def widest_ways(self, root: tuple[int, int], cells: Sequence[tuple[int, int]]) -> list[Way]:
        """For each cell, the widest way between it and ``root``: its narrowest clearance and where."""
        parent = self._parents(root)
        nx = self.clearance.shape[1]
        flat = self.clearance.ravel()
        out = []
        start = root[0] * nx + root[1]
        for c in cells:
            k = c[0] * nx + c[1]
            low, where = flat[k], k
            while k != start and k >= 0:
                k = int(parent[k])
                if k >= 0 and flat[k] < low:
                    low, where = flat[k], k
            if k < 0:            # not in the root's tree: no way at all (a wall of unknown cells)
                low, where = -np.inf, c[0] * nx + c[1]
            out.append(Way(float(low), self.point(divmod(where, nx))))
        return out

    def narrowest_way(self, root: tuple[int, int], cells: Sequence[tuple[int, int]], d: float) -> Way | None:
        """``min(widest_ways(root, cells))``, the narrowest of the widest ways between ``root``
        and each of ``cells`` (the first of them when several are as narrow), when each keeps at
        least ``d``; found by thresholds instead of the spanning tree. None when one of them keeps
        less than ``d`` or no finite clearance, or when the tree's choice among places of the same
        clearance cannot be told without it: then :meth:`widest_ways` answers.

        A widest way keeps at least t exactly when both ends lie in one 4-connected part of the
        cells of clearance ≥ t; the narrowest of them keeps the largest t that joins every cell to
        ``root``, a cell's own clearance, found by halving the candidates. The way that narrow is
        that of the first cell whose own clearance is t (the place is the cell itself) or that
        leaves the part of clearance > t; a place that is the only cell of clearance t lies on
        it. A few labellings of the grid cost a fifth of the tree."""
        from scipy import ndimage  # 0.3 s to import: only where feasibility is checked

        c = self.clearance
        rows = np.array([root[0], *(r for r, _ in cells)], dtype=np.intp)
        cols = np.array([root[1], *(k for _, k in cells)], dtype=np.intp)

        def labels(keep: NDArray[np.bool_]) -> NDArray[np.integer[Any]]:
            at: NDArray[np.integer[Any]] = ndimage.label(keep)[0][rows, cols]
            return at

        def joined(keep: NDArray[np.bool_]) -> bool:
            at = labels(keep)
            return bool(at[0] != 0 and (at == at[0]).all())

        part_of = ndimage.label(c >= d)[0]
        home = part_of[rows[0], cols[0]]
        part = part_of == home
        if home == 0 or not part[rows, cols].all():
            return None
        top = float(c[rows, cols].min())
        if not np.isfinite(top):
            return None
        # the largest candidate that still joins them (the smallest does: it keeps all of `part`)
        best, left = top, c[part & (c < top)]
        if not joined(part & (c >= top)):
            best = float(left.min())
            while left.size:
                m = float(np.partition(left, left.size // 2)[left.size // 2])
                if joined(part & (c >= m)):
                    best, left = m, left[left > m]
                else:
                    left = left[left < m]
        wider = labels(part & (c > best))
        first = next(k for k in range(1, len(rows)) if c[rows[k], cols[k]] == best
                     or wider[k] == 0 or wider[k] != wider[0])
        if c[rows[first], cols[first]] == best:
            return Way(best, self.point((int(rows[first]), int(cols[first]))))
        at = np.flatnonzero((c == best) & part)
        if at.size != 1:
            return None
        return Way(best, self.point(divmod(int(at[0]), c.shape[1])))

    def _parents(self, root: tuple[int, int]) -> IntArray:
        """Each cell's parent on its widest way to ``root`` (a maximum spanning tree, rooted)."""
        ny, nx = self.clearance.shape
        key = root[0] * nx + root[1]
        if self._tree is not None and self._tree[1] == key:
            return self._tree[0]
        c = self.clearance
        top = float(np.max(np.where(np.isfinite(c), c, -np.inf), initial=0.0))
        finite = np.where(np.isfinite(c), c, top + 1.0)      # no obstacle: wider than any other
        idx = np.arange(ny * nx).reshape(ny, nx)
        a = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
        b = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
        w = np.minimum(finite.ravel()[a], finite.ravel()[b])
        if not w.size:      # one cell (a clearance larger than the whole map): the root alone
            alone: IntArray = np.full(ny * nx, -1, dtype=np.intp)
            alone[key] = key
            self._tree = (alone, key)
            return alone
        # a maximum spanning tree as the minimum one of (top − w); weights must stay positive
        weight = (w.max() + 1.0) - w
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

        tree = minimum_spanning_tree(coo_matrix((weight, (a, b)), shape=(ny * nx, ny * nx)).tocsr())
        _, found = breadth_first_order(tree, key, directed=False, return_predecessors=True)
        parent: IntArray = np.asarray(found).astype(np.intp)
        parent[parent < 0] = -1
        parent[key] = key
        self._tree = (parent, key)
        return parent


def clearance(obstacles: Sequence[Obstacle], points: FloatArray,
              box: tuple[tuple[float, float], tuple[float, float]] | None = None,
              made: ObstacleField | None = None) -> FloatArray:
    """The clearance (k,) of ``points`` (k, 2), m: the distance to the nearest obstacle (negative
    inside one) and to the walls of ``box``, inf with neither (``made``: the obstacles' field,
    made already)."""
    if made is None and obstacles:
        made = ObstacleField(obstacles)
    clear = made.clearance(points) if made is not None else np.full(len(points), np.inf)
    if box is not None:
        (x0, y0), (x1, y1) = box
        x, y = points[:, 0], points[:, 1]
        walls = np.minimum.reduce([x - x0, x1 - x, y - y0, y1 - y])
        clear = np.minimum(clear, walls)
    out: FloatArray = clear
    return out


def _index(q: float, top: int) -> int:
    """``int(np.clip(np.rint(q), 0, top))`` (q finite or infinite; NaN raises ValueError, as there)."""
    if q <= 0.0:
        return 0
    if q >= top:
        return top
    return round(q)
