"""Compiled (numba) kernels for the obstacle-avoidance fast path: candidates and per-vehicle nesting.

These loops implement exactly what :mod:`nsbcontrol.obstacles` and
:meth:`nsbcontrol.tasks.ObstacleAvoidance.reference_candidates` compute with numpy; the numpy
versions are the reference the tests hold these to. Compiled because at the paper's five robots
numpy's per-call overhead, not the arithmetic, is the cost of a step (``bench/`` measures both).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _jit
from ._jit import njit, prange
from ._validate import POSITION_LIMIT, kernel_array

Array = NDArray[Any]

# In the fold's hottest loops an index computed from data (a sorted slot, a cell's first slot, a
# count) is cast to np.uintp: numba wraps a negative signed index as Python does, a compare, mask
# and add on every such access, and the casts leave them out. Those indices are never negative: cells
# carry a padding cell on every side, counts and slots start at 0.

# obstacle kinds in the packed representation
POINT, CIRCLE, CHAIN, POLYGON = 0, 1, 2, 3
_TINY = 1e-12


@njit(cache=True, nogil=True, inline="always")
def _obstacle_distance(px, py, kind, cx, cy, radius, start, stop, edges):
    """Signed distance and normal of one point to one packed obstacle (see obstacles.py).

    ``edges`` rows are ``[ax, ay, bx, by, nx, ny]``: an edge a→b and its fallback normal.
    """
    if kind in (POINT, CIRCLE):
        dx = px - cx
        dy = py - cy
        r = np.sqrt(dx * dx + dy * dy)
        if r > _TINY:
            nx, ny = dx / r, dy / r
        else:
            nx, ny = 1.0, 0.0
        return (r - radius if kind == CIRCLE else r), nx, ny
    best = np.inf
    bx = by = 0.0
    bedge = start
    for e in range(start, stop):
        ax, ay = edges[e, 0], edges[e, 1]
        abx, aby = edges[e, 2] - ax, edges[e, 3] - ay
        L2 = abx * abx + aby * aby
        t = 0.0
        if L2 > _TINY * _TINY:
            t = ((px - ax) * abx + (py - ay) * aby) / L2
            t = min(max(t, 0.0), 1.0)
        qx, qy = ax + t * abx, ay + t * aby
        dist = np.sqrt((px - qx) ** 2 + (py - qy) ** 2)
        if dist < best:
            best, bx, by, bedge = dist, qx, qy, e
    if best > _TINY:
        nx, ny = (px - bx) / best, (py - by) / best
    else:
        nx, ny = edges[bedge, 4], edges[bedge, 5]
    if kind == POLYGON:
        inside = False
        for e in range(start, stop):
            ay, by_ = edges[e, 1], edges[e, 3]
            if (ay > py) != (by_ > py):
                x_at = edges[e, 0] + (py - ay) * (edges[e, 2] - edges[e, 0]) / (by_ - ay)
                if px < x_at:
                    inside = not inside
        if best <= _TINY:
            return 0.0, edges[bedge, 4], edges[bedge, 5]
        if inside:
            return -best, -nx, -ny
    return best, nx, ny


#: From this many robots (or candidate rows) on, the kernels run on threads (numba ``prange``);
#: below, a thread pool's start-up costs more than it saves (measured in ``bench/``).
PARALLEL_MIN = 2048


@njit(nogil=True, inline="always")
def _grown(params, d):
    """Each obstacle's bounding box grown by ``d`` (m, 4: x_lo, y_lo, x_hi, y_hi) and their union:
    a point outside an obstacle's is farther than d from it. Once a call, not once a robot."""
    m = params.shape[0]
    grown = np.empty((m, 4))
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for k in range(m):
        grown[k, 0], grown[k, 1] = params[k, 3] - d, params[k, 4] - d
        grown[k, 2], grown[k, 3] = params[k, 5] + d, params[k, 6] + d
        x0, y0 = min(x0, grown[k, 0]), min(y0, grown[k, 1])
        x1, y1 = max(x1, grown[k, 2]), max(y1, grown[k, 3])
    return grown, (x0, y0, x1, y1)


@njit(nogil=True, inline="always")
def _outside(px, py, box):
    """Whether (``px``, ``py``) lies outside ``box`` (x_lo, y_lo, x_hi, y_hi)."""
    return px < box[0] or py < box[1] or px > box[2] or py > box[3]


@njit(nogil=True, inline="always")
def _vehicles(fill, p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs,
              vptr, ints, flts):
    """Every vehicle's candidates: counted into ``vptr[i + 1]``, or (``fill``) written from row
    ``vptr[i]`` on and sorted. The body is not a helper called per vehicle: numba would pay a
    reference-count round trip on every array argument at each call, several times the work."""
    n = p.shape[0]
    m = shapes.shape[0]
    d2 = d * d
    grown, union = _grown(params, d)
    for i in prange(n):
        first = vptr[i] if fill else 0
        c = first
        px, py = p[i, 0], p[i, 1]
        for k0 in range(0 if _outside(px, py, union) else m):
            k = np.uintp(k0)
            if _outside(px, py, (grown[k, 0], grown[k, 1], grown[k, 2], grown[k, 3])):
                continue    # outside the bounding box grown by d: farther than d
            s, nx, ny = _obstacle_distance(px, py, shapes[k, 0], params[k, 0], params[k, 1],
                                           params[k, 2], shapes[k, 1], shapes[k, 2], edges)
            if s < d:
                if fill:
                    ints[c, 0], ints[c, 1], ints[c, 2] = i, 0, k
                    flts[c, 0], flts[c, 1], flts[c, 2] = s, nx, ny
                c += 1
        if avoid_robots:
            lo = 0 if all_pairs else nbr_ptr[i]
            hi = n if all_pairs else nbr_ptr[i + 1]
            for q in range(lo, hi):
                j = q if all_pairs else nbr_idx[q]
                if j == i:
                    continue
                dx, dy = px - p[j, 0], py - p[j, 1]
                q2 = dx * dx + dy * dy
                if q2 > d2:         # no root for those beyond d (sqrt(q2) < d implies q2 <= d²)
                    continue
                s = np.sqrt(q2)
                if s < d:
                    if fill:
                        if s > 1e-12:
                            nx, ny = dx / s, dy / s
                        else:   # coincident robots: the lower index goes −x, the higher +x
                            nx, ny = (-1.0 if i < j else 1.0), 0.0
                        ints[c, 0], ints[c, 1], ints[c, 2] = i, 1, j
                        flts[c, 0], flts[c, 1], flts[c, 2] = s, nx, ny
                    c += 1
        if not fill:
            vptr[i + 1] = c
            continue
        # insertion sort of this vehicle's few candidates by (distance, tie key)
        for a in range(first + 1, c):
            b = a
            while b > first and _before(flts[b, 0], ints[b, 1] * m + ints[b, 2],
                                        flts[b - 1, 0], ints[b - 1, 1] * m + ints[b - 1, 2]):
                for col in range(3):
                    ints[b, col], ints[b - 1, col] = ints[b - 1, col], ints[b, col]
                    flts[b, col], flts[b - 1, col] = flts[b - 1, col], flts[b, col]
                b -= 1
        for a in range(first, c):
            ints[a, 3] = a - first
            ints[a, 4] = 1


@njit(inline="always")
def _candidates(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs):
    """Candidates (sigma_o < d) sorted by vehicle, then distance, then tie key.

    Obstacle k is ``shapes[k] = [kind, first edge, end edge]`` and ``params[k] = [cx, cy, radius,
    xmin, ymin, xmax, ymax]`` (see ``obstacles.Packed``). Robot neighbours come from the CSR lists
    ``nbr_ptr``/``nbr_idx`` (:func:`neighbours`), or from all pairs when ``all_pairs``. Returns
    ``ints`` (c, 5) = [vehicle, source, index, order, active=1], ``floats`` (c, 3) =
    [distance, r̂x, r̂y] and ``vptr`` (n + 1,), vehicle i's rows being ``vptr[i]:vptr[i + 1]``.

    Two passes over the vehicles (count, then fill at each vehicle's offset), each vehicle on
    its own, so that both passes run on threads.
    """
    n = p.shape[0]
    vptr = np.zeros(n + 1, np.intp)
    ints = np.empty((0, 5), np.intp)
    flts = np.empty((0, 3))
    _vehicles(False, p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs,
              vptr, ints, flts)
    for i in range(n):
        vptr[i + 1] += vptr[i]
    ints = np.empty((vptr[n], 5), np.intp)
    flts = np.empty((vptr[n], 3))
    _vehicles(True, p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs,
              vptr, ints, flts)
    return ints, flts, vptr


@njit(cache=True, nogil=True)
def _candidates_serial(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs):
    return _candidates(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs)


@njit(cache=True, nogil=True, parallel=True)
def _candidates_threads(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs):
    return _candidates(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs)


def candidates(p: Array, d: float, shapes: Array, params: Array, edges: Array, avoid_robots: bool,
               nbr_ptr: Array, nbr_idx: Array, all_pairs: bool) -> tuple[Array, Array, Array]:
    """:func:`_candidates`, on threads from :data:`PARALLEL_MIN` robots on."""
    kernel = _candidates_threads if p.shape[0] >= PARALLEL_MIN else _candidates_serial
    out: tuple[Array, Array, Array] = kernel(p, d, shapes, params, edges, avoid_robots, nbr_ptr,
                                             nbr_idx, all_pairs)
    return out


@njit(cache=True, nogil=True, inline="always")
def _before(d1, k1, d2, k2):
    return d1 < d2 or (d1 == d2 and k1 < k2)


def avoid(p: Array, w: Array, d: float, lam: float, speed: float, advancing: bool, shapes: Array,
          params: Array, edges: Array, avoid_robots: bool, nbr_ptr: Array, nbr_idx: Array,
          all_pairs: bool) -> tuple[Array, Array, Array]:
    """:func:`candidates` then :func:`nest` of ``w`` (n, 2) (the control loop's path).

    Returns (ints, floats, w_out); ``ints[:, 4]`` is the active flag.
    """
    ints, flts, _ = candidates(p, d, shapes, params, edges, avoid_robots, nbr_ptr, nbr_idx, all_pairs)
    out: Array = nest(w, ints, flts, d, lam, speed, advancing, False, True)
    return ints, flts, out


@njit(cache=True, nogil=True)
def nest(w, ints, flts, d, lam, speed, advancing, use_keep, with_task):
    """Apply each vehicle's candidates farthest first to a copy of ``w`` (n, 2): ``w ← v_o + N_o w``.

    ``ints``/``flts`` are :func:`candidates` rows. With ``use_keep`` the active set is
    ``ints[:, 4]``; otherwise every candidate, or (``advancing``) those with
    ``r̂·w < lam (d − sigma_o)``, and ``ints[:, 4]`` is updated. ``speed`` is the (damped) task
    gain; ``with_task=False`` applies the projectors only.
    """
    out = w.copy()
    n = w.shape[0]
    vptr = np.zeros(n + 1, np.intp)
    for k in range(ints.shape[0]):
        vptr[ints[k, 0] + 1] += 1
    for i in range(n):
        vptr[i + 1] += vptr[i]
    _nest_into(out, ints, flts, vptr, d, lam, speed, advancing, use_keep, with_task)
    return out


@njit(nogil=True, inline="always")
def _nest_into(out, ints, flts, vptr, d, lam, speed, advancing, use_keep, with_task):
    for i in prange(out.shape[0]):
        for k in range(vptr[i + 1] - 1, vptr[i] - 1, -1):     # farthest first
            if use_keep and ints[k, 4] == 0:
                continue
            nx, ny = flts[k, 1], flts[k, 2]
            radial = out[i, 0] * nx + out[i, 1] * ny
            err = d - flts[k, 0]
            if not use_keep:
                if advancing and radial >= lam * err:
                    ints[k, 4] = 0
                    continue
                ints[k, 4] = 1
            gap = (speed * err if with_task else 0.0) - radial
            out[i, 0] += gap * nx
            out[i, 1] += gap * ny


# -- neighbours on a cell grid -------------------------------------------------------------------
@njit(nogil=True, inline="always")
def _near(fill, sp, keys, head, dense, ncx, r2, order, ptr, idx):
    """The neighbours of every robot (visited in cell order): counted into ``ptr[i + 1]``, or
    (``fill``) written to ``idx`` from ``ptr[i]`` on. The robots of the three cells of a row next
    to a robot are one run of the sorted positions ``sp``, found in the dense grid's ``head``
    or by a search of the sorted cell ``keys``."""
    n = sp.shape[0]
    for s in prange(n):
        i = order[s]
        c = ptr[i] if fill else 0
        px, py = sp[s, 0], sp[s, 1]
        for row in range(-1, 2):
            k = keys[s] + row * ncx
            if dense:
                lo, hi = head[k - 1], head[k + 2]
            else:
                lo, hi = np.searchsorted(keys, k - 1), np.searchsorted(keys, k + 2)
            for q in range(lo, hi):
                dx, dy = px - sp[q, 0], py - sp[q, 1]
                if dx * dx + dy * dy <= r2 and q != s:
                    if fill:
                        idx[c] = order[q]
                    c += 1
        if not fill:
            ptr[i + 1] = c
            continue
        for a in range(ptr[i] + 1, c):      # each list ascending: the same whatever the grid
            b = a
            while b > ptr[i] and idx[b - 1] > idx[b]:
                idx[b - 1], idx[b] = idx[b], idx[b - 1]
                b -= 1


#: A counting sort over a dense grid of up to this many cells per robot (and DENSE_CELLS_MAX in
#: all) beats sorting the cell keys, whose sort grows as n log n while the counts grow with the
#: cells (``bench_nsb_velocity.py --neighbours`` measures both on the shipped layouts).
DENSE_CELLS, DENSE_CELLS_MAX = 32.0, float(2**23)


@njit(nogil=True, inline="always")
def _scan(p):
    """One pass over the rows of ``p`` (n, 2): whether every coordinate is finite and within
    POSITION_LIMIT, the mean row summed in order (as :func:`_mean`) and the bounding box
    (xmin, ymin, xmax, ymax; up to the first bad row when there is one). One loop, not three:
    the box's compares wait on nothing the sums do not already wait on. False (for the caller to
    check the positions) with no rows too: they have no mean."""
    n = p.shape[0]
    sx, sy = 0.0, 0.0
    xmin, ymin, xmax, ymax = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        x, y = p[i, 0], p[i, 1]
        if not (abs(x) <= POSITION_LIMIT and abs(y) <= POSITION_LIMIT):
            return False, 0.0, 0.0, (xmin, ymin, xmax, ymax)
        sx += x
        sy += y
        xmin, xmax = min(xmin, x), max(xmax, x)
        ymin, ymax = min(ymin, y), max(ymax, y)
    if n == 0:
        return False, 0.0, 0.0, (xmin, ymin, xmax, ymax)
    return True, sx / n, sy / n, (xmin, ymin, xmax, ymax)


@njit(inline="always")
def _sorted_cells(p, r, box):
    """The robots sorted by cell of a grid of side ``r`` (m), row by row: ``order`` (sorted slot ->
    robot), the sorted positions ``sp``, their cell ``keys``, the dense grid's ``head`` (cell ->
    first slot; one entry when not ``dense``), the grid's width ``ncx`` and the most robots in
    one cell. The three cells of a row next to a robot are then one run of slots.

    A counting sort over a dense grid; a sort of the cell keys when the robots are too spread
    out for one. Each cell's robots keep ascending index order (the sort is stable). ``box``: the
    robots' bounding box, as :func:`_scan` takes it.
    """
    n = p.shape[0]
    h = r if r > 0.0 else 1.0
    xmin, ymin, xmax, ymax = box
    # cells a hair (1 ppm) wider than r, at most 2^24 along a side: the keys take a product
    # (cheaper than a division) and, rounded either way (< 1e-8 of a cell), still put robots
    # within r in the same or next cells. Finite positions (POSITION_LIMIT) keep the spans finite.
    inv = (1.0 - 1e-6) / h
    wide = max(xmax - xmin, ymax - ymin)
    if wide * inv > 2.0**24:
        inv = 2.0**24 / wide
    # one empty cell of padding on every side: the cells next to any robot exist
    ncx = np.int64((xmax - xmin) * inv) + 3
    ncy = np.int64((ymax - ymin) * inv) + 3
    many = float(ncx) * float(ncy)
    dense = many <= DENSE_CELLS * n + 1024.0 and many <= DENSE_CELLS_MAX
    key = np.empty(n, np.int64)
    for i in prange(n):
        key[i] = (np.int64((p[i, 1] - ymin) * inv) + 1) * ncx + np.int64((p[i, 0] - xmin) * inv) + 1
    if dense and n >= BAND_MIN:
        order, sp, keys, head, most = _band_sort(p, key, ncx, ncy)
        return order, sp, keys, head, dense, ncx, most
    most = 0        # the most robots in one cell
    if dense:
        cells = ncx * ncy
        head = np.zeros(cells + 1, np.intp)
        for i in range(n):
            head[np.uintp(key[i] + 1)] += 1
        for c in range(cells):      # a pass of its own over the counts, which vectorizes
            most = max(most, head[c + 1])
        for c in range(cells):
            head[c + 1] += head[c]
        fill = head[:-1].copy()
        order = np.empty(n, np.intp)
        for i in range(n):      # stable: ascending index inside a cell
            k = np.uintp(key[i])
            order[np.uintp(fill[k])] = i
            fill[k] += 1
    else:
        head = np.zeros(1, np.intp)
        order = np.argsort(key, kind="mergesort")
    keys = np.empty(n, np.int64)
    sp = np.empty((n, 2))
    for s in prange(n):     # gathers in random order: the memory waits overlap on threads
        o = np.uintp(order[s])
        keys[s] = key[o]
        sp[s, 0], sp[s, 1] = p[o, 0], p[o, 1]
    if not dense:
        run = 0
        for s in range(n):
            run = run + 1 if s > 0 and keys[s] == keys[s - 1] else 1
            most = max(most, run)
    return order, sp, keys, head, dense, ncx, most


#: From this many robots on, the dense grid's counting sort goes by bands of rows
#: (:func:`_band_sort`); below, its cells fit in cache and one pass is faster.
BAND_MIN = 32768
#: From this many robots on, the obstacle level keeps its velocities in cell order as it nests
#: (:func:`_avoid_in_place`): below, they fit in cache and the copies cost more than they save.
CELL_ORDER_MIN = 32768
#: Cells in a band (whole rows), and the chunks of robots the first pass splits among threads.
BAND_CELLS, BAND_CHUNKS = 8192, 16


@njit(inline="always")
def _band_sort(p, key, ncx, ncy):
    """The dense grid's stable counting sort of the robots by cell ``key``, in two passes that
    keep to cache: by band of whole rows (a band's cells are one run of keys, so sorting by band,
    then by cell within each band, is the row-major sort), then within each band, bands on
    threads. Returns ``order``, the sorted positions ``sp`` and ``keys``, the grid's ``head``
    and the most robots in one cell, as :func:`_sorted_cells`' single pass does. That pass's
    scattered writes over every cell (2.4 million at 10⁶ robots) waited on memory for each robot.
    """
    n = key.shape[0]
    cells = ncx * ncy
    span = max(1, BAND_CELLS // ncx) * ncx
    nb = (cells + span - 1) // span
    T = BAND_CHUNKS
    at = np.zeros((T, nb), np.intp)        # each chunk's robots per band, then where they go
    for t in prange(T):
        for i in range(t * n // T, (t + 1) * n // T):
            at[t, key[i] // span] += 1
    start = np.empty(nb + 1, np.intp)
    c = 0
    for b in range(nb):     # band by band, chunk by chunk: ascending index within a band
        start[b] = c
        for t in range(T):
            k = at[t, b]
            at[t, b] = c
            c += k
    start[nb] = c
    # the robots band by band, with their key and position: the second pass reads them in order
    by_i = np.empty(n, np.intp)
    by_k = np.empty(n, np.int64)
    by_p = np.empty((n, 2))
    for t in prange(T):
        for i in range(t * n // T, (t + 1) * n // T):
            b = key[i] // span
            q = at[t, b]
            by_i[q], by_k[q], by_p[q, 0], by_p[q, 1] = i, key[i], p[i, 0], p[i, 1]
            at[t, b] = q + 1
    order = np.empty(n, np.intp)
    keys = np.empty(n, np.int64)
    sp = np.empty((n, 2))
    head = np.empty(cells + 1, np.intp)
    most = np.zeros(nb, np.intp)
    for b in prange(nb):
        k0, a = b * span, start[b]
        w = min(span, cells - k0)
        local = np.zeros(w + 1, np.intp)
        for q in range(a, start[b + 1]):
            local[by_k[q] - k0 + 1] += 1
        m = 0
        for c in range(w):
            m = max(m, local[c + 1])
            local[c + 1] += local[c]
            head[k0 + c] = a + local[c]
        for q in range(a, start[b + 1]):
            s = a + local[by_k[q] - k0]
            local[by_k[q] - k0] += 1
            order[s], keys[s], sp[s, 0], sp[s, 1] = by_i[q], by_k[q], by_p[q, 0], by_p[q, 1]
        most[b] = m
    head[cells] = n
    return order, sp, keys, head, most.max()


@njit(inline="always")
def _neighbours(p, r):
    """CSR lists (``ptr`` (n + 1,), ``idx``) of every robot's neighbours within ``r`` (m)
    (distance ≤ r, both directions of a pair, each list ascending), from a grid of cells of side r: a robot's
    neighbours lie in its own cell or the 8 around it. O(n + pairs).

    The robots are visited in cell order (:func:`_sorted_cells`): the memory a robot's search
    touches is mostly what its predecessor touched.
    """
    n = p.shape[0]
    ptr = np.zeros(n + 1, np.intp)
    if n == 0:
        return ptr, np.empty(0, np.intp)
    order, sp, keys, head, dense, ncx, _ = _sorted_cells(p, r, _scan(p)[3])
    r2 = r * r
    idx = np.empty(0, np.intp)
    _near(False, sp, keys, head, dense, ncx, r2, order, ptr, idx)
    for i in range(n):
        ptr[i + 1] += ptr[i]
    idx = np.empty(ptr[n], np.intp)
    _near(True, sp, keys, head, dense, ncx, r2, order, ptr, idx)
    return ptr, idx


@njit(cache=True, nogil=True)
def _neighbours_serial(p, r):
    return _neighbours(p, r)


@njit(cache=True, nogil=True, parallel=True)
def _neighbours_threads(p, r):
    return _neighbours(p, r)


def neighbours(p: Array, r: float) -> tuple[Array, Array]:
    """:func:`_neighbours` for positions ``p`` (n, 2), on threads from :data:`PARALLEL_MIN` robots on."""
    kernel = _neighbours_threads if p.shape[0] >= PARALLEL_MIN else _neighbours_serial
    out: tuple[Array, Array] = kernel(kernel_array(p), float(r))
    return out


#: Teams of at least this many robots take their close pairs (:func:`close_pairs`) from the cell
#: grid; smaller ones from every pair, which numpy checks faster than a grid is built.
GRID_MIN_PAIRS = 64


@functools.cache
def all_pairs(n: int) -> Array:
    """Every pair i < j of n robots (P, 2), ascending (read-only, made once per n)."""
    out: Array = np.stack(np.triu_indices(n, 1), axis=1).astype(np.intp)
    out.setflags(write=False)
    return out


def close_pairs(p: Array, r: float) -> Array:
    """The pairs i < j (P, 2) of positions ``p`` (n, 2) at most ``r`` (m) apart, ascending."""
    n = p.shape[0]
    if n < GRID_MIN_PAIRS:
        pairs = all_pairs(n)
        gap = p[pairs[:, 0]] - p[pairs[:, 1]]
        close: Array = pairs[np.hypot(gap[:, 0], gap[:, 1]) <= r]
        return close
    ptr, idx = neighbours(p, r)
    out: Array = pairs_from_lists(ptr, idx)
    return out


@njit(cache=True, nogil=True)
def pairs_from_lists(ptr, idx):
    """The unordered pairs i < j (P, 2) of CSR neighbour lists, ascending by i."""
    n = ptr.shape[0] - 1
    count = 0
    for i in range(n):
        for q in range(ptr[i], ptr[i + 1]):
            if idx[q] > i:
                count += 1
    out = np.empty((count, 2), np.intp)
    c = 0
    for i in range(n):
        for q in range(ptr[i], ptr[i + 1]):
            if idx[q] > i:
                out[c, 0], out[c, 1] = i, idx[q]
                c += 1
    return out


@njit(cache=True, nogil=True)
def block_travel(xy):
    """The farthest any position of a block ``xy`` (S, n, 2) gets from its first sample (m): numpy's
    ``sqrt(((xy - xy[:1]) ** 2).sum(axis=2).max())``, without its (S, n, 2) temporaries."""
    far = 0.0
    for s in range(1, xy.shape[0]):
        for i in range(xy.shape[1]):
            dx, dy = xy[s, i, 0] - xy[0, i, 0], xy[s, i, 1] - xy[0, i, 1]
            far = max(far, dx * dx + dy * dy)
    return np.sqrt(far)


@njit(cache=True, nogil=True)
def pair_block(xy, pairs, watch, stride):
    """A block ``xy`` (S, n, 2) for the pairs (P, 2): the closest sample (s, k) by squared
    distance (the first in (s, k) order, as numpy's argmin of the (S, P) distances), the pairs
    that may come closer than ``watch`` (W, 2, in the given order) and their distances
    sqrt(dx² + dy²) (S, W), +inf where they cannot.

    A pair's distance moves no more than both its robots do, so in a window of ``stride`` samples
    it stays above its value at the window's first sample minus the farthest each robot gets from
    there. Only the windows whose bound falls below ``watch``, or below the closest distance so
    far, are measured at every sample. One pass over the block, and no data-dependent branch per
    sample: a large team's close pairs hold or not at random, and mispredicted branches were most
    of the time of a pass that measured every pair at every sample."""
    S, P, n = xy.shape[0], pairs.shape[0], xy.shape[1]
    reach = np.empty(n)
    col = np.full(P, -1, np.intp)       # the pair's column in the order first watched
    stash = np.empty((S, P))            # the watched pairs' distances, by that column
    W = 0
    best, bs, bk = np.inf, -1, -1
    for a in range(0, S, stride):       # a window's samples stay in cache
        b = min(a + stride, S)
        reach[:] = 0.0
        for s in range(a + 1, b):
            for i in range(n):
                dx, dy = xy[s, i, 0] - xy[a, i, 0], xy[s, i, 1] - xy[a, i, 1]
                reach[i] = max(reach[i], dx * dx + dy * dy)
        for i in range(n):
            # margins of 1e-9 m keep the bound below the rounding of the distances it bounds
            reach[i] = np.sqrt(reach[i]) + 0.5e-9
        for k in range(P):
            i, j = pairs[k, 0], pairs[k, 1]
            dx, dy = xy[a, i, 0] - xy[a, j, 0], xy[a, i, 1] - xy[a, j, 1]
            low = np.sqrt(dx * dx + dy * dy) - reach[i] - reach[j]
            c = col[k]
            if not low >= watch:                        # NaN too: measured
                if c < 0:
                    c = col[k] = W
                    W += 1
                    for s in range(a):
                        stash[s, c] = np.inf
                q = np.inf
                for s in range(a, b):
                    dx, dy = xy[s, i, 0] - xy[s, j, 0], xy[s, i, 1] - xy[s, j, 1]
                    r2 = dx * dx + dy * dy
                    q = min(q, r2)
                    stash[s, c] = np.sqrt(r2)
            else:
                if c >= 0:
                    for s in range(a, b):
                        stash[s, c] = np.inf
                if low > 0.0 and low * low > best:    # cannot come as close as the closest so far
                    continue
                q = np.inf
                for s in range(a, b):
                    dx, dy = xy[s, i, 0] - xy[s, j, 0], xy[s, i, 1] - xy[s, j, 1]
                    q = min(q, dx * dx + dy * dy)
            if q <= best:           # seldom: find the first sample that has it
                for s in range(a, b):
                    dx, dy = xy[s, i, 0] - xy[s, j, 0], xy[s, i, 1] - xy[s, j, 1]
                    r2 = dx * dx + dy * dy
                    if r2 < best or (r2 == best and s < bs):    # k ascends within a sample
                        best, bs, bk = r2, s, k
    keys = np.empty((W, 2), np.intp)
    order = np.empty(W, np.intp)
    c = 0
    for k in range(P):
        if col[k] >= 0:
            keys[c, 0], keys[c, 1] = pairs[k, 0], pairs[k, 1]
            order[col[k]] = c
            c += 1
    out = np.empty((S, W))
    for s in range(S):
        for c in range(W):
            out[s, order[c]] = stash[s, c]
    return bs, bk, keys, out


@njit(cache=True, nogil=True)
def obstacle_block(xy, robots, shapes, params, edges, watch, stride):
    """A block ``xy`` (S, n, 2) against the packed obstacles for the ``robots``, keys (robot,
    obstacle) robot-major: the exact distances only where they can matter.

    A distance moves no more than its point (it is 1-Lipschitz), so in a window of ``stride``
    samples it stays above its value at the window's first sample minus the farthest the robot
    gets from there. Only the windows whose bound falls below ``watch`` are measured at every
    sample, and only the keys that have one are returned. Returns the closest sample (distance, s,
    key index; the first in (s, key) order on ties, as numpy's argmin of the (S, K) distances), the
    watched keys (W, 2) and their distances (S, W), +inf where the bound is ≥ ``watch``."""
    S, R, m = xy.shape[0], robots.shape[0], shapes.shape[0]
    nw = (S + stride - 1) // stride
    low = np.empty((R * m, nw))
    watched = np.zeros(R * m, np.bool_)
    best, bs, bk = np.inf, -1, -1
    for ri in range(R):
        i = robots[ri]
        for w in range(nw):
            a, b = w * stride, min(w * stride + stride, S)
            x0, y0 = xy[a, i, 0], xy[a, i, 1]
            far = 0.0
            for s in range(a + 1, b):
                dx, dy = xy[s, i, 0] - x0, xy[s, i, 1] - y0
                far = max(far, dx * dx + dy * dy)
            # a margin of 1e-9 m keeps the bound below the rounding of the distances it bounds
            reach = np.sqrt(far) + 1e-9
            for k in range(m):
                key = ri * m + k
                d = _obstacle_distance(x0, y0, shapes[k, 0], params[k, 0], params[k, 1], params[k, 2],
                                       shapes[k, 1], shapes[k, 2], edges)[0]
                if d < best or (d == best and (a < bs or (a == bs and key < bk))):
                    best, bs, bk = d, a, key
                low[key, w] = d - reach
                if not d - reach >= watch:       # NaN too: measured
                    watched[key] = True
    W = 0
    for key in range(R * m):
        W += watched[key]
    keys = np.empty((W, 2), np.intp)
    out = np.full((S, W), np.inf)
    c = 0
    for key in range(R * m):
        if not watched[key]:
            continue
        keys[c, 0], keys[c, 1] = robots[key // m], key % m
        c += 1
    # every sample of the watched windows and of those that may hold a closer one: the closest
    # only comes down, so a window passed over as too far stays too far
    c = -1
    for key in range(R * m):
        c += watched[key]
        i, k = robots[key // m], key % m
        for w in range(nw):
            fill = watched[key] and not low[key, w] >= watch
            if not fill and low[key, w] > best:
                continue
            for s in range(w * stride, min(w * stride + stride, S)):
                d = _obstacle_distance(xy[s, i, 0], xy[s, i, 1], shapes[k, 0], params[k, 0], params[k, 1],
                                       params[k, 2], shapes[k, 1], shapes[k, 2], edges)[0]
                if fill:
                    out[s, c] = d
                if d < best or (d == best and (s < bs or (s == bs and key < bk))):
                    best, bs, bk = d, s, key
    return best, bs, bk, keys, out


@njit(cache=True, nogil=True)
def episode_block(keys, span, prev, x, below, edge, room):
    """One block of a monitor's episodes: key k (of ``keys`` (K, 2), coded ``key0·span + key1``)
    holds at step s when ``x[s, k] < below`` (S, K); at the block's first step it continues an
    episode when its code is in ``prev`` (the codes that held at the step before). Returns the
    episodes started, the steps held, the deepest ``edge − x`` where held (−inf when none), the
    codes holding at the last step, and the first ``room`` starts as (step, key) rows in (step,
    key) order (numpy's argwhere order). One pass, no (S, K) temporaries."""
    S, K = x.shape
    codes = np.empty(K, np.int64)
    for k in range(K):
        codes[k] = keys[k, 0] * span + keys[k, 1]
    seen = np.sort(prev)
    started, held, deepest = 0, 0, -np.inf
    first = np.empty((max(room, 0), 2), np.intp)
    found = 0
    for s in range(S):
        for k in range(K):
            if not x[s, k] < below:
                continue
            held += 1
            deepest = max(deepest, edge - x[s, k])
            if s > 0:
                before = x[s - 1, k] < below
            else:
                at = np.searchsorted(seen, codes[k])
                before = at < seen.shape[0] and seen[at] == codes[k]
            if not before:
                started += 1
                if found < room:
                    first[found, 0], first[found, 1] = s, k
                    found += 1
    last = np.empty(K, np.int64)
    holding = 0
    for k in range(K if S > 0 else 0):
        if x[S - 1, k] < below:
            last[holding] = codes[k]
            holding += 1
    return started, held, deepest, last[:holding], first[:found]


@njit(inline="always")
def _distances(points, shapes, params, edges, normals):
    P, m = points.shape[0], shapes.shape[0]
    out = np.empty((P, m))
    nrm = np.empty((P if normals else 0, m, 2))
    for i in prange(P):
        for k in range(m):
            s, nx, ny = _obstacle_distance(points[i, 0], points[i, 1], shapes[k, 0], params[k, 0],
                                           params[k, 1], params[k, 2], shapes[k, 1], shapes[k, 2],
                                           edges)
            out[i, k] = s
            if normals:
                nrm[i, k, 0], nrm[i, k, 1] = nx, ny
    return out, nrm


@njit(cache=True, nogil=True)
def _distances_serial(points, shapes, params, edges, normals):
    return _distances(points, shapes, params, edges, normals)


@njit(cache=True, nogil=True, parallel=True)
def _distances_threads(points, shapes, params, edges, normals):
    return _distances(points, shapes, params, edges, normals)


def load_distances() -> None:
    """Load the distance kernels, serial and threaded (numba's thread pool with them), now: a live
    loop must not load one while the robots move."""
    p = np.zeros((PARALLEL_MIN, 2))
    shapes = np.array([[CIRCLE, 0, 0]], dtype=np.intp)
    params = np.array([[0.1, 0.0, 0.02, 0.08, -0.02, 0.12, 0.02]])
    distances(p[:1], shapes, params, np.zeros((1, 6)))
    distances(p, shapes, params, np.zeros((1, 6)))


def distances_loaded() -> bool:
    """Whether this process has the distance kernel loaded (compiled or read from the cache)."""
    return _jit.loaded() and bool(getattr(_distances_serial, "signatures", None)
                                  or getattr(_distances_threads, "signatures", None))


def distances(points: Array, shapes: Array, params: Array, edges: Array) -> Array:
    """Signed distance of every point (P, 2) to every packed obstacle: (P, m)."""
    kernel = _distances_threads if points.shape[0] >= PARALLEL_MIN else _distances_serial
    out: Array = kernel(points, shapes, params, edges, False)[0]
    return out


def distances_normals(points: Array, shapes: Array, params: Array, edges: Array) -> tuple[Array, Array]:
    """Signed distance (P, m) and outward normal (P, m, 2) of every point to every packed obstacle."""
    kernel = _distances_threads if points.shape[0] >= PARALLEL_MIN else _distances_serial
    out: tuple[Array, Array] = kernel(points, shapes, params, edges, True)
    return out


@njit(cache=True, nogil=True)
def vehicle_rank(vehicle, normal, tol):
    """Rank of rows ``r̂ᵀ`` (c, 2) on their vehicles' columns: per vehicle 1 if all its normals are
    parallel to its first, 2 if one is not (rows of different vehicles are independent)."""
    order = np.argsort(vehicle, kind="mergesort")
    c = vehicle.shape[0]
    rank = 0
    k = 0
    while k < c:
        first = order[k]
        rank += 1
        second = False
        k += 1
        while k < c and vehicle[order[k]] == vehicle[first]:
            q = order[k]
            if not second and abs(normal[first, 0] * normal[q, 1] - normal[first, 1] * normal[q, 0]) > tol:
                second = True
                rank += 1
            k += 1
    return rank


# -- the fused fold of eq. (6) ---------------------------------------------------------------------
#: Levels the fused fold knows (``Task.fold_op``): the paper's three tasks in closed form.
# -- the safe law's barrier: every vehicle's 2-D problem ---------------------------------------------
@njit(cache=True, nogil=True, inline="always")
def _meets(ux, uy, a, b, lo, hi, tol):
    """Whether u satisfies every row lo:hi, ``a_k · u ≥ b_k − tol``."""
    for k in range(lo, hi):  # noqa: SIM110 - numba compiles the loop, not a generator
        if a[k, 0] * ux + a[k, 1] * uy < b[k] - tol:
            return False
    return True


@njit(cache=True, nogil=True)
def barrier_sets(w, a, b, vptr, need, tol):
    """Each vehicle i with ``need[i]``: the active set of ``argmin ‖u − w_i‖ s.t. a_k · u ≥ b_k``
    over its unit rows ``vptr[i]:vptr[i + 1]`` (``tasks.body_barrier.active_set``), as flags (R,):
    none if w_i is feasible; else the cheapest feasible projection on one violated row; else the
    cheapest feasible corner of two rows with both multipliers ≥ −tol; else (squeezed) the
    violated rows. Vehicles are independent, each solved in closed form (2 × 2 by Cramer's rule)."""
    sel = np.zeros(a.shape[0], np.bool_)
    for i in range(w.shape[0]):
        if not need[i]:
            continue
        lo, hi = vptr[i], vptr[i + 1]
        wx, wy = w[i, 0], w[i, 1]
        if _meets(wx, wy, a, b, lo, hi, tol):
            continue
        first, second, best = -1, -1, np.inf
        for v in range(lo, hi):
            gap = b[v] - (a[v, 0] * wx + a[v, 1] * wy)
            if gap > 0.0:
                ux, uy = wx + gap * a[v, 0], wy + gap * a[v, 1]
                cost = (ux - wx) * (ux - wx) + (uy - wy) * (uy - wy)
                if cost < best and _meets(ux, uy, a, b, lo, hi, tol):
                    first, best = v, cost
        if first >= 0:
            sel[first] = True
            continue
        for k in range(lo, hi):
            for j in range(k + 1, hi):
                det = a[k, 0] * a[j, 1] - a[k, 1] * a[j, 0]
                if abs(det) < 1e-12:
                    continue
                ux = (b[k] * a[j, 1] - a[k, 1] * b[j]) / det
                uy = (a[k, 0] * b[j] - b[k] * a[j, 0]) / det
                ex, ey = ux - wx, uy - wy            # = λ_k a_k + λ_j a_j (KKT), λ ≥ 0
                lam_k = (ex * a[j, 1] - a[j, 0] * ey) / det
                lam_j = (a[k, 0] * ey - ex * a[k, 1]) / det
                if lam_k < -tol or lam_j < -tol or not _meets(ux, uy, a, b, lo, hi, tol):
                    continue
                cost = ex * ex + ey * ey
                if cost < best:
                    first, second, best = k, j, cost
        if first >= 0:
            sel[first] = True
            sel[second] = True
            continue
        for v in range(lo, hi):             # squeezed: violate the rows least
            if a[v, 0] * wx + a[v, 1] * wy < b[v]:
                sel[v] = True
    return sel


@njit(cache=True, nogil=True)
def barrier_meet(w, a, b, vptr, sel):
    """``w`` (n, 2) with each vehicle's selected rows met as equalities, ``A⁺ b + (I − A⁺A) w``:
    one row by its projection, two independent rows at their corner, more (or dependent) in
    least squares of minimum change."""
    out = w.copy()
    for i in range(w.shape[0]):
        lo, hi = vptr[i], vptr[i + 1]
        m = 0
        for k in range(lo, hi):
            if sel[k]:
                m += 1
        if m == 0:
            continue
        wx, wy = w[i, 0], w[i, 1]
        rows = np.empty(m, np.intp)
        c = 0
        for k in range(lo, hi):
            if sel[k]:
                rows[c] = k
                c += 1
        k = rows[0]
        if m == 1:
            gap = (b[k] - (a[k, 0] * wx + a[k, 1] * wy)) / (a[k, 0] * a[k, 0] + a[k, 1] * a[k, 1])
            out[i, 0], out[i, 1] = wx + gap * a[k, 0], wy + gap * a[k, 1]
            continue
        if m == 2:
            j = rows[1]
            det = a[k, 0] * a[j, 1] - a[k, 1] * a[j, 0]
            if abs(det) >= 1e-12:
                out[i, 0] = (b[k] * a[j, 1] - a[k, 1] * b[j]) / det
                out[i, 1] = (a[k, 0] * b[j] - b[k] * a[j, 0]) / det
                continue
        A = np.empty((m, 2))
        r = np.empty(m)
        for q in range(m):
            k = rows[q]
            A[q, 0], A[q, 1] = a[k, 0], a[k, 1]
            r[q] = b[k] - (a[k, 0] * wx + a[k, 1] * wy)
        x = np.linalg.lstsq(A, r)[0]
        out[i, 0], out[i, 1] = wx + x[0], wy + x[1]
    return out


# -- the point robot's physics ---------------------------------------------------------------------
@njit(cache=True, nogil=True)
def point_paths(poses, actuators, dt):
    """Positions after each of S steps of ``dt`` (s) at velocities ``actuators`` (S, n, 2) from
    ``poses`` (n, 3), the heading kept, and the speeds (S, n): numpy's ``poses + dt · cumsum``
    in one pass and the same order of operations (a running sum along the steps, from the first
    velocity itself), so the same numbers."""
    S, n = actuators.shape[0], actuators.shape[1]
    out = np.empty((S, n, 3))
    speed = np.empty((S, n))
    cx = np.empty(n)
    cy = np.empty(n)
    for s in range(S):
        for i in range(n):
            ax, ay = actuators[s, i, 0], actuators[s, i, 1]
            if s == 0:
                cx[i], cy[i] = ax, ay
            else:
                cx[i] += ax
                cy[i] += ay
            out[s, i, 0] = poses[i, 0] + dt * cx[i]
            out[s, i, 1] = poses[i, 1] + dt * cy[i]
            out[s, i, 2] = poses[i, 2]
            speed[s, i] = np.hypot(ax, ay)
    return out, speed


FOLD_BARYCENTER, FOLD_FORMATION, FOLD_AVOID = 0, 1, 2
#: The codes a task's fold op may carry; any other is refused before the kernel sees it.
FOLD_CODES = (FOLD_BARYCENTER, FOLD_FORMATION, FOLD_AVOID)
#: The fold's obstacle level without kept candidates works through the vehicles in chunks of at
#: least NEST_CHUNK_MIN vehicles, at most NEST_CHUNKS of them, each with its own small buffer
#: (threads take chunks; a small team is one chunk, one buffer).
NEST_CHUNKS, NEST_CHUNK_MIN = 64, 512


@njit(nogil=True, inline="always")
def _ring(keys, head, dense, ncx, first, stop):
    """The size of the ring of waiting halves for slots ``first:stop``: a power of two (a slot's
    place is a mask, not a division) of at least how many slots past its own a robot may find a
    neighbour forward (the end of the run of the row above)."""
    most = 1
    for s in range(first, stop):
        top = head[np.uintp(keys[s] + ncx + 2)] if dense else np.searchsorted(keys, keys[s] + ncx + 2)
        most = max(most, top - s)
    ring = 1
    while ring < most:
        ring *= 2
    return ring


@njit(nogil=True, inline="always")
def _measure(cand, cnt, pend, waiting, ring, sp, order, px, py, i, m, d, d2, lo, hi, forward, stop):
    """The robots of slots ``lo:hi`` within ``d`` of robot ``i`` at (``px``, ``py``) added to its
    candidates ``cand`` from row ``cnt`` on; returns the new count. ``forward``: the other robots'
    halves wait in the ``ring`` for their turn (those of the chunk, before ``stop``).

    One call a run (rather than a loop over the runs choosing each run's bounds), inlined, so
    that the robot's loop keeps its values in registers."""
    for q0 in range(lo, hi):
        q = np.uintp(q0)
        dx, dy = px - sp[q, 0], py - sp[q, 1]
        q2 = dx * dx + dy * dy
        if q2 > d2:
            continue
        sig = np.sqrt(q2)
        if sig < d:
            j = order[q]
            if sig > 1e-12:
                nx, ny = dx / sig, dy / sig
            else:
                nx, ny = (-1.0 if i < j else 1.0), 0.0
            c = np.uintp(cnt)
            cand[c, 0], cand[c, 1], cand[c, 2], cand[c, 3] = sig, m + j, nx, ny
            cnt += 1
            if forward and q0 < stop:
                rq = np.uintp(q0 & (ring - 1))
                e = waiting[rq]
                ue = np.uintp(e)
                pend[rq, ue, 0], pend[rq, ue, 1], pend[rq, ue, 2], pend[rq, ue, 3] = sig, m + i, -nx, -ny
                waiting[rq] = e + 1
    return cnt


@njit(nogil=True, inline="always")
def _avoid_in_place(w, p, d, lam, speed, advancing, shapes, params, edges, avoid_robots, box):
    """The obstacle level of eq. (6) on ``w`` (n, 2) in place, its candidates not kept: each
    vehicle's candidates found into its chunk's buffer (a pair of robots measured once, by the
    robot sorted first), sorted and nested at once. The same candidates, order and arithmetic as
    :func:`_candidates` then :func:`_nest_into`, so the same bits, without their (c, 5) and (c, 3)
    arrays or a counting pass (``nsb_velocity`` at 10⁵ robots allocated 8 MB a call for them).

    Robot neighbours come straight off the cell grid of :func:`_sorted_cells`, the vehicles
    visited in cell order, with no neighbour lists to build and read back. A vehicle's candidates
    are sorted by (distance, tie key), a total order, so where they were found does not change them.
    """
    n = p.shape[0]
    m = shapes.shape[0]
    if n == 0:
        return
    d2 = d * d
    if avoid_robots:
        order, sp, keys, head, dense, ncx, most = _sorted_cells(p, d, box)
    else:
        order, sp, keys, head, dense, ncx, most = _NO_SLOTS, p, _NO_KEYS, _NO_SLOTS, False, 0, 0
    cap = m + 9 * most          # a vehicle's candidates: the obstacles and its 9 cells' robots
    # a large team's velocities in the cell order its vehicles are visited in: in robot order
    # every vehicle's read and write of w would wait on memory
    cell = avoid_robots and n >= CELL_ORDER_MIN
    if cell:
        ws = np.empty((n, 2))
        for s in prange(n):
            ws[s, 0], ws[s, 1] = w[order[s], 0], w[order[s], 1]
    else:
        ws = w
    back = 5 * most             # the robots of a cell's left, own and lower 3 cells sorted before
    chunks = min(NEST_CHUNKS, max(1, n // NEST_CHUNK_MIN))
    grown, union = _grown(params, d)
    for c in prange(chunks):
        first, stop = c * n // chunks, (c + 1) * n // chunks
        cand = np.empty((cap, 4))       # distance, tie key (exact in a float), r̂x, r̂y
        # Each pair of robots is measured once, by the robot sorted first, which looks only
        # forward (the rest of its row's run, the run of the row above); the other robot's half,
        # negated (the same bits as measured from there), waits in a ring of slots for its turn.
        # A pair across the chunk's start is measured from this side: half the distances, and
        # chunks stay independent on threads.
        # from a helper: the same max loop written out in this prange body gave other results on
        # threads (and crashed): numba shared between chunks a variable of the body it could not
        # see written before it was read
        ring = _ring(keys, head, dense, ncx, first, stop) if avoid_robots else 1
        pend = np.empty((ring, back, 4))
        waiting = np.zeros(ring, np.intp)
        # robots whose lower row reaches back before the chunk: a first run of its slots
        behind = first > 0
        for s in range(first, stop):
            us = np.uintp(s)
            i = order[us] if avoid_robots else s
            cnt = 0
            px, py = sp[us, 0], sp[us, 1]
            for k0 in range(0 if _outside(px, py, union) else m):
                k = np.uintp(k0)
                if _outside(px, py, (grown[k, 0], grown[k, 1], grown[k, 2], grown[k, 3])):
                    continue
                sig, nx, ny = _obstacle_distance(px, py, shapes[k, 0], params[k, 0], params[k, 1],
                                                 params[k, 2], shapes[k, 1], shapes[k, 2], edges)
                if sig < d:
                    uc = np.uintp(cnt)
                    cand[uc, 0], cand[uc, 1], cand[uc, 2], cand[uc, 3] = sig, k, nx, ny
                    cnt += 1
            if avoid_robots:
                key = keys[us]
                r = np.uintp(s & (ring - 1))
                for e0 in range(waiting[r]):
                    e = np.uintp(e0)
                    uc = np.uintp(cnt)
                    cand[uc, 0], cand[uc, 1], cand[uc, 2], cand[uc, 3] = (
                        pend[r, e, 0], pend[r, e, 1], pend[r, e, 2], pend[r, e, 3])
                    cnt += 1
                waiting[r] = 0
                # the cells' first slots written out: a helper would pay numba's reference counts
                # of its array arguments on every call
                if dense:
                    rest, above, top = (head[np.uintp(key + 2)], head[np.uintp(key + ncx - 1)],
                                        head[np.uintp(key + ncx + 2)])
                else:
                    rest = np.searchsorted(keys, key + 2)
                    above, top = np.searchsorted(keys, key + ncx - 1), np.searchsorted(keys, key + ncx + 2)
                # the slots only grow: once a lower row starts in the chunk, all later ones do
                # (below is set on every path: numba shares between chunks a variable it might
                # read before this chunk wrote it)
                below = first
                if behind:
                    below = head[key - ncx - 1] if dense else np.searchsorted(keys, key - ncx - 1)
                    behind = below < first
                # the runs a robot looks along: forward, the rest of its row's run and the run
                # of the row above; back past the chunk's start, the row below and its own row
                cnt = _measure(cand, cnt, pend, waiting, ring, sp, order, px, py, i, m, d, d2, s + 1, rest,
                               True, stop)
                cnt = _measure(cand, cnt, pend, waiting, ring, sp, order, px, py, i, m, d, d2, above, top,
                               True, stop)
                if behind:
                    upto = head[key - ncx + 2] if dense else np.searchsorted(keys, key - ncx + 2)
                    cnt = _measure(cand, cnt, pend, waiting, ring, sp, order, px, py, i, m, d, d2, below,
                                   min(first, upto), False, stop)
                    lo = head[key - 1] if dense else np.searchsorted(keys, key - 1)
                    cnt = _measure(cand, cnt, pend, waiting, ring, sp, order, px, py, i, m, d, d2, lo, first,
                                   False, stop)
            for a in range(1, cnt):         # by (distance, tie key), as _vehicles sorts
                b = a
                while b > 0 and _before(cand[b, 0], cand[b, 1], cand[b - 1, 0], cand[b - 1, 1]):
                    for col in range(4):
                        cand[b, col], cand[b - 1, col] = cand[b - 1, col], cand[b, col]
                    b -= 1
            row = np.uintp(s if cell else i)
            for q0 in range(cnt - 1, -1, -1):    # farthest first, as _nest_into
                q = np.uintp(q0)
                nx, ny = cand[q, 2], cand[q, 3]
                radial = ws[row, 0] * nx + ws[row, 1] * ny
                err = d - cand[q, 0]
                if advancing and radial >= lam * err:
                    continue
                gap = speed * err - radial
                ws[row, 0] += gap * nx
                ws[row, 1] += gap * ny
    if cell:
        for s in prange(n):
            w[order[s], 0], w[order[s], 1] = ws[s, 0], ws[s, 1]


_NO_SLOTS = np.zeros(0, dtype=np.intp)
_NO_KEYS = np.zeros(0, dtype=np.int64)


@njit(nogil=True, inline="always")
def _mean(a):
    """The mean row (x, y) of ``a`` (n, 2), summed in order (one call per level, not per robot)."""
    sx, sy = 0.0, 0.0
    for i in range(a.shape[0]):
        sx += a[i, 0]
        sy += a[i, 1]
    return sx / a.shape[0], sy / a.shape[0]


@njit(inline="always")
def _fold_with(p, w, codes, scal, offsets, d, lam, speed, advancing, shapes, params, edges, avoid_robots,
               nbr_ptr, nbr_idx, all_pairs, threads, keep):
    """Eq. (6) over levels ``codes`` (highest first) into ``w`` (n, 2), lowest first from w = 0, in
    one pass each:

    * barycenter, ``scal[L] = [σd_x, σd_y, σ̇d_x, σ̇d_y, λ_x, λ_y, damping factor]``:
      ``w ← (w − mean w) + f (σ̇d + Λ (σd − mean p))``;
    * rigid formation, ``scal[L, 0]`` = λ × damping factor, ``offsets`` (n, 2) of zero mean:
      ``w_i ← g (offset_i − (p_i − mean p)) + mean w``;
    * obstacle avoidance (``d`` to ``avoid_robots``, as :func:`avoid`; the neighbour lists and
      ``all_pairs`` only with ``keep``: without, the level reads the robots off its own grid).

    Returns whether w holds the velocities and, with ``keep``, the obstacle level's candidates
    (ints, floats, their active flags set; empty without one or without ``keep``), which the
    batched simulator logs; without ``keep``, False when a coordinate of p is not finite or
    beyond POSITION_LIMIT, or p has no rows.
    """
    n = p.shape[0]
    ints = np.empty((0, 5), np.intp)
    flts = np.empty((0, 3))
    if keep:
        mx, my = _mean(p)
        box = (np.inf, np.inf, -np.inf, -np.inf)
    else:
        # unchecked positions (the hot path of nsb_velocity): none NaN, infinite or beyond
        # POSITION_LIMIT, or no rows, for the caller to check them (a grid of NaN has no cells)
        ok, mx, my, box = _scan(p)
        if not ok:
            return False, ints, flts
    for i in range(n):
        w[i, 0], w[i, 1] = 0.0, 0.0
    lowest = codes.shape[0] - 1
    for L in range(lowest, -1, -1):
        code = codes[L]
        if code == FOLD_AVOID and not keep:
            _avoid_in_place(w, p, d, lam, speed, advancing, shapes, params, edges, avoid_robots, box)
            continue
        if code == FOLD_AVOID:
            if threads:
                ints, flts, vptr = _candidates_threads(p, d, shapes, params, edges, avoid_robots,
                                                       nbr_ptr, nbr_idx, all_pairs)
            else:
                ints, flts, vptr = _candidates_serial(p, d, shapes, params, edges, avoid_robots,
                                                      nbr_ptr, nbr_idx, all_pairs)
            _nest_into(w, ints, flts, vptr, d, lam, speed, advancing, False, True)
            continue
        # the lowest level's w is 0, so its mean is too: no sum to take
        wx, wy = (0.0, 0.0) if lowest == L else _mean(w)
        if code == FOLD_BARYCENTER:
            f = scal[L, 6]
            ex = f * (scal[L, 2] + scal[L, 4] * (scal[L, 0] - mx)) - wx
            ey = f * (scal[L, 3] + scal[L, 5] * (scal[L, 1] - my)) - wy
            for i in prange(n):
                w[i, 0] += ex
                w[i, 1] += ey
        else:
            g = scal[L, 0]
            for i in prange(n):
                w[i, 0] = g * (offsets[i, 0] - (p[i, 0] - mx)) + wx
                w[i, 1] = g * (offsets[i, 1] - (p[i, 1] - my)) + wy
    return True, ints, flts


@njit(inline="always")
def _fold(p, w, scal, offsets, knobs, ints, threads):
    """:func:`_fold_with` into ``w`` (n, 2) from the arguments :func:`pack` packs, its robot
    neighbours from its own grid (no lists to pass); returns its flag (False: p not finite).

    Six arrays in, a flag out: a numba call's dispatch grows with its arguments, and boxing a
    returned array costs more than numpy's allocation of the one the caller passes."""
    L, m, e = ints[0], ints[1], ints[2]
    codes = ints[3:3 + L]
    shapes = ints[3 + L:3 + L + 3 * m].reshape((m, 3))
    params = knobs[5:5 + 7 * m].reshape((m, 7))
    edges = knobs[5 + 7 * m:5 + 7 * m + 6 * e].reshape((e, 6))
    return _fold_with(p, w, codes, scal, offsets, knobs[0], knobs[1], knobs[2], knobs[3] != 0.0, shapes,
                      params, edges, knobs[4] != 0.0, _NO_SLOTS, _NO_SLOTS, True, threads, False)[0]


@njit(cache=True, nogil=True)
def _fold_serial(p, w, scal, offsets, knobs, ints):
    return _fold(p, w, scal, offsets, knobs, ints, False)


@njit(cache=True, nogil=True, parallel=True)
def _fold_threads(p, w, scal, offsets, knobs, ints):
    return _fold(p, w, scal, offsets, knobs, ints, True)


def fold_kernel(n: int) -> Any:
    """The compiled :func:`_fold` for a team of ``n``: on threads from :data:`PARALLEL_MIN` on."""
    return _fold_threads if n >= PARALLEL_MIN else _fold_serial


def entry(kernel: Any, *args: Any) -> Any:
    """The compiled entry of ``kernel`` for the types of ``args`` (its dispatcher's own, which
    it has compiled or loaded for them), or ``kernel`` itself when numba has none to give.

    The entry skips the dispatcher's typing of every argument on every call, but checks
    nothing: call it only with arguments of exactly those types (dtype,
    dimensions, layout, flags), as :func:`~nsbcontrol._validate.kernel_array` makes them."""
    from numba import typeof

    try:
        return kernel.overloads[tuple(typeof(a) for a in args)].entry_point
    except (AttributeError, KeyError, TypeError, ValueError):  # NUMBA_DISABLE_JIT, another numba
        return kernel


def pack(codes: Array, d: float, lam: float, speed: float, advancing: bool, shapes: Array,
         params: Array, edges: Array, avoid_robots: bool) -> tuple[Array, Array]:
    """The fold's arguments that stay while its levels do, as :func:`_fold` takes them: the
    floats ``[d, λ, speed, advancing, avoid_robots, params…, edges…]`` and the integers
    ``[levels, obstacles, edges, codes…, shapes…]``."""
    knobs = np.concatenate(([d, lam, speed, float(advancing), float(avoid_robots)],
                            np.ravel(params), np.ravel(edges))).astype(np.float64)
    ints = np.concatenate(([len(codes), len(shapes), len(edges)], np.ravel(codes),
                           np.ravel(shapes))).astype(np.intp)
    return knobs, ints


def fold(p: Array, scal: Array, offsets: Array, knobs: Array, ints: Array) -> Array:
    """:func:`_fold` on the arguments :func:`pack` packs, on threads from :data:`PARALLEL_MIN`
    robots on; returns w (n, 2), with no rows when a coordinate of p is not finite or beyond
    POSITION_LIMIT."""
    w = np.empty((p.shape[0], 2))
    return w if fold_kernel(p.shape[0])(p, w, scal, offsets, knobs, ints) else w[:0]


def on_disk(*kernels: Any) -> bool:
    """Whether numba's cache holds each kernel compiled from its current source (a process that
    calls them then loads them, about a second on 2 cores, instead of compiling them for a minute).
    False when it cannot tell: it reads numba's cache index through its private attributes."""
    try:
        return all(bool(k._cache._cache_file._load_index()) for k in kernels)
    except Exception:       # another numba, no cache (NUMBA_DISABLE_JIT, a read-only install)
        return False


def warmed(threads: bool = False) -> tuple[Any, ...]:
    """The kernels :func:`warm_up` compiles or loads (``threads``: the threaded variants too)."""
    serial = (_candidates_serial, _neighbours_serial, _distances_serial, _fold_serial)
    both = serial + ((_candidates_threads, _neighbours_threads, _fold_threads) if threads else ())
    return both + (_distances_threads, nest, point_paths, barrier_sets, barrier_meet, pairs_from_lists,
                   block_travel, pair_block, obstacle_block, episode_block, vehicle_rank)


def warm_up(threads: bool = False) -> None:
    """Compile every kernel for the argument types the library passes (or load them from numba's
    cache, which ``cache=True`` keeps beside this file): the compiling happens here, once per
    install, not inside the first control step. ``threads`` also the threaded variants
    (:func:`warmed` lists them)."""
    for _ in warm_steps(threads):
        pass


def warm_steps(threads: bool = False) -> Iterator[str]:
    """:func:`warm_up` one kernel at a time: yields each kernel's name, then compiles or loads it
    (so that a caller can say which one takes the time)."""
    p = np.array([[0.0, 0.0], [0.05, 0.0]])
    w = np.zeros((2, 2))
    shapes = np.array([[CIRCLE, 0, 0]], dtype=np.intp)
    params = np.array([[0.1, 0.0, 0.02, 0.08, -0.02, 0.12, 0.02]])
    edges = np.zeros((1, 6))
    codes = np.array([FOLD_AVOID, FOLD_BARYCENTER, FOLD_FORMATION], dtype=np.intp)
    scal = np.zeros((3, 7))
    variants = [(_candidates_serial, _neighbours_serial, _distances_serial, _fold_serial)]
    if threads:
        variants.append((_candidates_threads, _neighbours_threads, _distances_threads, _fold_threads))
    for cand, near, dist, fld in variants:
        yield _name(near)
        ptr, idx = near(p, 0.1)
        yield _name(cand)
        ints, flts, _ = cand(p, 0.1, shapes, params, edges, True, ptr, idx, False)
        yield _name(dist)
        dist(p, shapes, params, edges, False)
        yield _name(fld)
        fld(p, np.empty((2, 2)), scal, w, *pack(codes, 0.1, 0.5, 0.5, True, shapes, params, edges, True))
    # a run's safety monitor measures a block of every physics step at once: thousands of points
    # however small the team, so the threaded distances always
    yield _name(_distances_threads)
    _distances_threads(p, shapes, params, edges, False)
    yield _name(nest)
    nest(w, ints, flts, 0.1, 0.5, 0.5, True, False, True)
    yield _name(point_paths)
    point_paths(np.zeros((2, 3)), np.zeros((1, 2, 2)), 0.1)
    rows_a, rows_b, vptr2 = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]), np.zeros(3), np.array([0, 3, 3])
    yield _name(barrier_sets)
    chosen = barrier_sets(w, rows_a, rows_b, vptr2, np.ones(2, dtype=np.bool_), 1e-10)
    yield _name(barrier_meet)
    barrier_meet(w, rows_a, rows_b, vptr2, chosen)
    yield _name(pairs_from_lists)
    pairs_from_lists(ptr, idx)
    block, pair = np.zeros((2, 2, 2)), np.zeros((1, 2), dtype=np.intp)     # a large team's monitor
    yield _name(block_travel)
    block_travel(block)
    yield _name(pair_block)
    pair_block(block, pair, 0.1, 8)
    yield _name(obstacle_block)
    obstacle_block(block, pair[:, 0].copy(), shapes, params, edges, 0.1, 32)     # and its obstacles
    yield _name(episode_block)
    episode_block(pair, 2, pair[:, 0].copy(), np.zeros((2, 1)), 0.1, 0.1, 20)
    yield _name(vehicle_rank)
    vehicle_rank(ints[:, 0].copy(), flts[:, 1:3].copy(), 1e-9)


def _name(kernel: Any) -> str:
    return str(getattr(kernel, "__name__", kernel))
