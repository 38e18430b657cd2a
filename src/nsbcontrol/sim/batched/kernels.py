"""The batched simulator's compiled loop: many runs of one mission advanced together, no Python per step.

One run here is what :func:`nsbcontrol.sim.simulate`'s Python loop does for a mission of point
robots or differential drives whose stack folds (:func:`nsbcontrol.compose.fold_args`) under the
safe law's layers, step for step in the same order of operations: the multi-rate world of
:class:`~nsbcontrol.sim.kinematic.SimulatedRobots` (commands held after the latency, exact arcs at the
physics step, the newest measurement of a period with its pre-drawn noise), the controller step of
:class:`~nsbcontrol.control.loop.ControlLoop` (the bodies predicted for when the command acts, the
steered points, the fold of :mod:`nsbcontrol._kernels`, the obstacle task's trap escape and
nesting, the barrier on the bodies, the model's command, saturation and wheel units, the command
check) and what its log records. The parts of the plan that do not depend on the run (the stack
at every step after its timed events, packed by :mod:`nsbcontrol.sim.batched.planner`) come in as arrays;
runs go on threads with ``run_threads``.
"""

from __future__ import annotations

import numpy as np

from ..._jit import njit, prange
from ..._kernels import (
    FOLD_AVOID,
    FOLD_BARYCENTER,
    FOLD_FORMATION,
    _candidates_serial,
    _fold_with,
    _neighbours_serial,
    _nest_into,
    _obstacle_distance,
    barrier_meet,
    barrier_sets,
)
from ...control.safe.barrier import FEASIBLE_TOL, SURELY_FEASIBLE
from ...control.safe.check import RETREAT, SLOWDOWN
from ...control.safe.escape import BLOCKED_AT, CLOSING, CLOSING_AT, HOLD, KEEP, LEAVE, RELEASE, TRIGGER
from ...robots.base import HEADING, POINT, POINT_AHEAD

#: Levels above the fold, by code (beside ``_kernels.FOLD_*``): the obstacle task with its trap
#: escape, and the safe law's barrier.
AVOID_ESCAPE, BARRIER = 3, 4
_SLOWDOWN = np.array(SLOWDOWN)
_NONE = np.zeros(1, np.intp)


@njit(nogil=True, inline="always")
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(nogil=True, inline="always")
def _sinc(x):
    """numpy's sinc: sin(πx)/(πx), its own guard at 0."""
    y = np.pi * (1.0e-20 if x == 0.0 else x)
    return np.sin(y) / y


@njit(nogil=True)
def _arcs(start, first, rest, switch, S, dt, wheel_base, out):
    """``Unicycle.integrate`` without a lag: the poses after each of S steps of ``dt`` from
    ``start`` (n, 3), wheel speeds ``first`` for the first ``switch`` steps, ``rest`` after, into
    ``out[:S]`` (a running sum from the block's start, as numpy's cumsum)."""
    n = start.shape[0]
    for i in range(n):
        x0, y0, th0 = start[i, 0], start[i, 1], start[i, 2]
        cx, cy, ct = 0.0, 0.0, 0.0
        for s in range(S):
            src = first if s < switch else rest
            left, right = src[i, 0], src[i, 1]
            v = 0.5 * (left + right)
            om = (right - left) / wheel_base
            dth = om * dt
            ct = dth if s == 0 else ct + dth
            th_end = th0 + ct
            mid = th_end - 0.5 * dth
            step = v * dt * _sinc(dth / (2.0 * np.pi))
            sx, sy = step * np.cos(mid), step * np.sin(mid)
            cx = sx if s == 0 else cx + sx
            cy = sy if s == 0 else cy + sy
            out[s, i, 0] = x0 + cx
            out[s, i, 1] = y0 + cy
            out[s, i, 2] = _wrap(th_end)


@njit(nogil=True)
def _steps(start, first, rest, switch, S, dt, out, traj, k0, keep):
    """``point_paths`` without its speeds or temporaries: the poses after each of S steps into
    ``out[:S]`` (and, with ``keep``, the positions into ``traj[k0 + s]``), the same sums."""
    n = start.shape[0]
    cx, cy = np.empty(n), np.empty(n)
    for s in range(S):
        src = first if s < switch else rest
        for i in range(n):
            if s == 0:
                cx[i], cy[i] = src[i, 0], src[i, 1]
            else:
                cx[i] += src[i, 0]
                cy[i] += src[i, 1]
            x, y = start[i, 0] + dt * cx[i], start[i, 1] + dt * cy[i]
            out[s, i, 0], out[s, i, 1], out[s, i, 2] = x, y, start[i, 2]
            if keep:
                traj[k0 + s, i, 0], traj[k0 + s, i, 1] = x, y


@njit(nogil=True)
def _integrate(model, start, first, rest, switch, S, dt, out):
    """The model's ``integrate`` (no lag): poses after each of S steps into ``out[:S]``."""
    if model.kind == POINT:
        _steps(start, first, rest, switch, S, dt, out, out, 0, False)
    else:
        _arcs(start, first, rest, switch, S, dt, model.wheel_base, out)


@njit(nogil=True)
def _advance(true, running, pending, k0, S, latency, dt, model, traj, block):
    """Integrate S physics steps from tick ``k0``: ``running`` for the latency, then ``pending``;
    the positions go to ``traj[k0 + s]``, the poses to ``block[s]``; ``true`` becomes the last."""
    if model.kind == POINT:       # most of a large team's step: one pass, no copy
        _steps(true, running, pending, latency, S, dt, block, traj, k0, True)
        true[:, :] = block[S - 1]
        return
    _integrate(model, true, running, pending, latency, S, dt, block)
    for s in range(S):
        for i in range(true.shape[0]):
            traj[k0 + s, i, 0], traj[k0 + s, i, 1] = block[s, i, 0], block[s, i, 1]
    true[:, :] = block[S - 1]


@njit(nogil=True)
def _measure(pose, draw, scale, noisy, out):
    for i in range(pose.shape[0]):
        if noisy:
            out[i, 0] = pose[i, 0] + draw[i, 0] * scale[0]
            out[i, 1] = pose[i, 1] + draw[i, 1] * scale[1]
            out[i, 2] = _wrap(pose[i, 2] + draw[i, 2] * scale[2])
        else:
            out[i, 0], out[i, 1], out[i, 2] = pose[i, 0], pose[i, 1], pose[i, 2]


@njit(nogil=True)
def _points(poses, controller, look_ahead, out):
    for i in range(poses.shape[0]):
        if controller == POINT_AHEAD:
            th = poses[i, 2]
            out[i, 0] = poses[i, 0] + look_ahead * np.cos(th)
            out[i, 1] = poses[i, 1] + look_ahead * np.sin(th)
        else:
            out[i, 0], out[i, 1] = poses[i, 0], poses[i, 1]


@njit(nogil=True)
def _command(poses, u, model, units_on, out_wheels, out_units, out_v, out_om, sat_v, sat_w):
    """The model's command: a point's velocity limited to its top speed (direction kept); a
    unicycle's heading controller, saturation and wheels (quantized to units)."""
    controller, gain, look_ahead = int(model.controller), model.gain, model.look_ahead
    max_speed, max_turn, clip = model.max_speed, model.max_turn, model.clips != 0.0
    if model.kind == POINT:
        for i in range(poses.shape[0]):
            ux, uy = u[i, 0], u[i, 1]
            speed = np.hypot(ux, uy)
            sat = speed > max_speed
            scale = max_speed / speed if sat else 1.0
            out_wheels[i, 0], out_wheels[i, 1] = ux * scale, uy * scale
            out_v[i], out_om[i] = np.hypot(out_wheels[i, 0], out_wheels[i, 1]), 0.0
            sat_v[i], sat_w[i] = sat, False
        return
    for i in range(poses.shape[0]):
        th = poses[i, 2]
        c, s = np.cos(th), np.sin(th)
        ux, uy = u[i, 0], u[i, 1]
        along = c * ux + s * uy
        across = -s * ux + c * uy
        if controller == HEADING:
            speed = np.hypot(ux, uy)
            e = np.arctan2(across, along) if speed > 1e-12 else 0.0
            v, om = speed * max(np.cos(e), 0.0), gain * e
        elif controller == POINT_AHEAD:
            v, om = along, across / look_ahead
        else:
            om = max_turn * np.arctan2(across, along) / (np.pi / 2)
            v, om = along, min(max(om, -max_turn), max_turn)
        rv, rw = abs(v) / max_speed, abs(om) / max_turn
        sat_v[i], sat_w[i] = rv > 1.0, rw > 1.0
        if clip:
            v, om = min(max(v, -max_speed), max_speed), min(max(om, -max_turn), max_turn)
        else:
            k = max(1.0, max(rv, rw))
            v, om = v / k, om / k
        _wheel(i, v, om, model, units_on, out_wheels, out_units, out_v, out_om)


@njit(nogil=True, inline="always")
def _wheel(i, v, om, model, units_on, out_wheels, out_units, out_v, out_om):
    """Robot i's (v, ω) as wheel speeds, quantized to the robot's units where it takes them."""
    wheel_base, unit, max_units = model.wheel_base, model.unit, model.max_units
    half = 0.5 * wheel_base * om
    left, right = v - half, v + half
    if units_on:
        ul = min(max(np.rint(left / unit), -max_units), max_units)
        ur = min(max(np.rint(right / unit), -max_units), max_units)
        out_units[i, 0], out_units[i, 1] = int(ul), int(ur)
        left, right = ul * unit, ur * unit
        v, om = 0.5 * (left + right), (right - left) / wheel_base
    out_wheels[i, 0], out_wheels[i, 1] = left, right
    out_v[i], out_om[i] = v, om


# -- the trap escape (control/safe/escape.py, one vehicle at a time, latches in arrays) -------------------
@njit(nogil=True, inline="always")
def _dist(px, py, k, shapes, params, edges):
    return _obstacle_distance(px, py, shapes[k, 0], params[k, 0], params[k, 1], params[k, 2],
                              shapes[k, 1], shapes[k, 2], edges)


@njit(nogil=True)
def _closing(px, py, dx, dy, d, reach, shapes, params, edges):
    """Whether sliding from p along the unit (dx, dy) for ``reach`` closes on an obstacle."""
    for k in range(shapes.shape[0]):
        now = min(_dist(px, py, k, shapes, params, edges)[0], d)
        for a in CLOSING_AT:
            step = a * reach
            if _dist(px + step * dx, py + step * dy, k, shapes, params, edges)[0] < now - CLOSING:
                return True
    return False


@njit(nogil=True)
def _blocked(k, px, py, wx, wy, reach, shapes, params, edges):
    """Whether moving from p along w meets obstacle k within ``reach``."""
    speed = np.hypot(wx, wy)
    if speed <= 1e-12:
        return False
    ux, uy = wx / speed, wy / speed
    for a in BLOCKED_AT:
        step = a * reach
        if _dist(px + step * ux, py + step * uy, k, shapes, params, edges)[0] < reach / 3.0:
            return True
    return False


@njit(nogil=True)
def _shorter_side(k, px, py, tx, ty, side, verts, vptr):
    plus, low = -np.inf, np.inf
    for q in range(vptr[k], vptr[k + 1]):
        proj = (verts[q, 0] - px) * tx + (verts[q, 1] - py) * ty
        plus, low = max(plus, proj), min(low, proj)
    minus = -low
    if abs(plus - minus) > 1e-9:
        return 1 if plus < minus else -1
    return 1 if side >= 0.0 else -1


@njit(nogil=True)
def _escape_vehicle(out, i, src, idx, sigma, rx, ry, p, d, latch, shapes, params, edges, verts, vptr):
    """``Escape._vehicle``: trigger, follow or release vehicle i's escape from (src, idx)."""
    tx, ty = -ry, rx
    wx, wy = out[i, 0], out[i, 1]
    inward = -(rx * wx + ry * wy)
    side = tx * wx + ty * wy
    speed = np.hypot(wx, wy)
    if latch[i, 0] >= 0:
        s, corner = latch[i, 2], latch[i, 3]
        away = -inward > LEAVE * speed and (src == 1 or not _blocked(idx, p[i, 0], p[i, 1], wx, wy, 3.0 * d,
                                                                     shapes, params, edges))
        back = (corner == 0 and inward > 0.0 and s * side < -RELEASE * inward
                and (src == 1 or not _closing(p[i, 0], p[i, 1], np.sign(side) * tx, np.sign(side) * ty, d,
                                              3.0 * d, shapes, params, edges)))
        if away or back:
            latch[i, 0] = -1
            return
    elif inward <= 0.0 or sigma >= d:
        return
    elif abs(side) < TRIGGER * inward:
        s = 1 if src == 1 else _shorter_side(idx, p[i, 0], p[i, 1], tx, ty, side, verts, vptr)
        latch[i, 0], latch[i, 1], latch[i, 2], latch[i, 3] = src, idx, s, 0
    elif src == 0 and _closing(p[i, 0], p[i, 1], np.sign(side) * tx, np.sign(side) * ty, d, d,
                               shapes, params, edges):
        s = -1 if side > 0.0 else 1
        latch[i, 0], latch[i, 1], latch[i, 2], latch[i, 3] = src, idx, s, 1
    else:
        return
    hold = HOLD * (d - sigma) / d
    dx, dy = s * tx + hold * rx, s * ty + hold * ry
    norm = np.hypot(dx, dy)
    out[i, 0], out[i, 1] = speed * dx / norm, speed * dy / norm


@njit(nogil=True)
def _escape(w, ints, flts, p, d, latch, exempt, shapes, params, edges, verts, vptr):
    """``Escape.apply`` on the candidates (rows of ``_candidates``) of a team without failures:
    ``latch[i] = [source, index, s, corner]``, source −1 for none; ``exempt[i]``: guidance leads
    vehicle i round the environment's obstacles, which it then does not escape."""
    n = p.shape[0]
    seen = np.zeros(n, np.bool_)
    for i in range(n):
        if exempt[i] and latch[i, 0] == 0:
            latch[i, 0] = -1
    for k in range(ints.shape[0]):
        i, src, idx = ints[k, 0], ints[k, 1], ints[k, 2]
        if src == 0 and exempt[i]:
            continue
        if latch[i, 0] >= 0 and (latch[i, 0] != src or latch[i, 1] != idx):
            continue
        if latch[i, 0] < 0 and ints[k, 3] != 0:
            continue
        seen[i] = True
        _escape_vehicle(w, i, src, idx, flts[k, 0], flts[k, 1], flts[k, 2], p, d, latch, shapes, params,
                        edges, verts, vptr)
    for i in range(n):
        if latch[i, 0] < 0 or seen[i]:
            continue
        src, idx = latch[i, 0], latch[i, 1]
        if src == 0:
            sigma, rx, ry = _dist(p[i, 0], p[i, 1], idx, shapes, params, edges)
        else:
            dx, dy = p[i, 0] - p[idx, 0], p[i, 1] - p[idx, 1]
            sigma = np.hypot(dx, dy)
            if sigma <= 1e-12:
                latch[i, 0] = -1
                continue
            rx, ry = dx / sigma, dy / sigma
        if sigma > KEEP * d:
            latch[i, 0] = -1
            continue
        _escape_vehicle(w, i, src, idx, sigma, rx, ry, p, d, latch, shapes, params, edges, verts, vptr)


# -- the barrier on the bodies (control/safe/barrier.py) ---------------------------------------------
@njit(nogil=True)
def _barrier(w, p, offsets, radius, margin, period, max_speed, avoid_robots, shapes, params, edges, grid_min):
    """``BodyBarrier.level`` for a team without failures: w (n, 2) limited to the top speed, then
    each vehicle's rows met at once; returns the new w and ‖σ̃‖ of the rows applied."""
    n = p.shape[0]
    m = shapes.shape[0]
    fastest = 0.0
    for i in range(n):
        speed = np.hypot(w[i, 0], w[i, 1])
        if speed > max_speed:
            w[i, 0] *= max_speed / speed
            w[i, 1] *= max_speed / speed
        fastest = max(fastest, np.hypot(w[i, 0], w[i, 1]))
    reach = 2.0 * fastest * period + margin
    c = p - offsets
    robot_reach = 2 * radius + margin + reach
    pairs = avoid_robots and n > 1
    # the other bodies within reach, as BodyBarrier._robot_pairs finds them: all pairs of a small
    # team, a cell grid's lists (ascending) from GRID_MIN_PAIRS robots on
    grid = pairs and n >= grid_min
    nbr_ptr, nbr_idx = _neighbours_serial(c, robot_reach) if grid else (_NONE, _NONE)
    cap = n * m + (len(nbr_idx) if grid else (n * (n - 1) if pairs else 0))
    a = np.empty((cap, 2))
    b = np.empty(cap)
    sig = np.empty(cap)
    low = np.empty(cap)
    vptr = np.zeros(n + 1, np.intp)
    rows = 0
    for i in range(n):
        if pairs:
            lower = 2 * radius + margin
            lo, hi = (nbr_ptr[i], nbr_ptr[i + 1]) if grid else (0, n)
            for q in range(lo, hi):
                j = nbr_idx[q] if grid else q
                if j == i:
                    continue
                dx, dy = c[i, 0] - c[j, 0], c[i, 1] - c[j, 1]
                s = np.hypot(dx, dy)
                if not s < robot_reach:
                    continue
                if s <= 1e-12:
                    a[rows, 0], a[rows, 1] = (-1.0 if i < j else 1.0), 0.0
                else:
                    a[rows, 0], a[rows, 1] = dx / s, dy / s
                sig[rows], low[rows] = s, lower
                b[rows] = (lower - s) / (2.0 * period)
                rows += 1
        for k in range(m):
            s, nx, ny = _dist(c[i, 0], c[i, 1], k, shapes, params, edges)
            if not s - radius - margin < reach:
                continue
            a[rows, 0], a[rows, 1] = nx, ny
            sig[rows], low[rows] = s, radius + margin
            b[rows] = (radius + margin - s) / (1.0 * period)
            rows += 1
        vptr[i + 1] = rows
    a, b, sig, low = a[:rows], b[:rows], sig[:rows], low[:rows]
    unsure = np.zeros(n, np.bool_)
    for i in range(n):
        for k in range(vptr[i], vptr[i + 1]):
            if a[k, 0] * w[i, 0] + a[k, 1] * w[i, 1] - b[k] < SURELY_FEASIBLE:
                unsure[i] = True
    sel = barrier_sets(w, a, b, vptr, unsure, FEASIBLE_TOL)
    out = barrier_meet(w, a, b, vptr, sel)
    total = 0.0
    for k in range(rows):
        if sel[k]:
            e = max(0.0, low[k] - sig[k])
            total += e * e
    return out, np.sqrt(total)


# -- the command check (control/safe/check.py) --------------------------------------------------------
@njit(nogil=True)
def _unsafe(present, wheels, model, check, shapes, params, edges, path, rp, travel, bad, grid_min, focus,
            everyone, nbr_ptr, nbr_idx):
    """``SafetyLayer.unsafe``: the robots whose predicted body comes too close. A robot whose path
    cannot bring it within reach of an obstacle is judged by its present distance, as the large
    team's check does (exactly: it cannot be unsafe); robot pairs come from a cell grid from
    ``grid_min`` robots on, as ``close_pairs`` gives them.

    A verdict depends on the paths it is about alone, so after a slow-down only the robots in
    ``focus`` (the slowed ones, the rest keep their paths and were not unsafe) and their pairs
    are judged again, and only their samples ``rp`` (n, K + 1, 2) and ``travel`` (n,) are made anew;
    ``everyone`` judges everybody and makes the neighbour lists, which are returned for the
    re-checks (their radius bounds the faster paths they were made for)."""
    n = present.shape[0]
    radius, margin, period = check.radius, check.margin, check.period
    avoid_robots, K = check.robots != 0.0, int(check.samples)
    path[0] = present
    _integrate(model, present, wheels, wheels, K, K, period / K, path[1:])
    m = shapes.shape[0]
    retreat = max(RETREAT, margin)
    # each robot's samples side by side: the pair loop below reads two robots' whole paths, which
    # in the (K + 1, n) layout are K + 1 cache misses each
    for s in range(K + 1):
        for i in range(n):
            if everyone or focus[i]:
                rp[i, s, 0], rp[i, s, 1] = path[s, i, 0], path[s, i, 1]
    # the farthest sample from the first (hypot only on the farthest, by squared distance: it
    # bounds a search and need not be exact on the others)
    for i in range(n):
        bad[i] = False
        if not (everyone or focus[i]):
            continue
        far, fx, fy = 0.0, 0.0, 0.0
        for s in range(1, K + 1):
            dx, dy = rp[i, s, 0] - rp[i, 0, 0], rp[i, s, 1] - rp[i, 0, 1]
            if dx * dx + dy * dy > far:
                far, fx, fy = dx * dx + dy * dy, dx, dy
        travel[i] = np.hypot(fx, fy)
    if m:
        for i in range(n):
            if not everyone and not focus[i]:
                continue
            now = np.inf
            for k in range(m):
                now = min(now, _dist(rp[i, 0, 0], rp[i, 0, 1], k, shapes, params, edges)[0])
            if not now < radius + margin + travel[i] + 1e-9:
                continue
            lowest, end = now, now
            for s in range(1, K + 1):
                best = np.inf
                for k in range(m):
                    best = min(best, _dist(rp[i, s, 0], rp[i, s, 1], k, shapes, params, edges)[0])
                lowest = min(lowest, best)
                end = best
            bad[i] = _bad(now, lowest, end, radius, margin, retreat)
    if avoid_robots and n > 1:
        R = 2 * radius + margin + 2 * travel.max() + RETREAT
        grid = n >= grid_min
        if grid and everyone:
            nbr_ptr, nbr_idx = _neighbours_serial(path[0, :, :2].copy(), R)
        for i in range(n):
            lo, hi = (nbr_ptr[i], nbr_ptr[i + 1]) if grid else (i + 1, n)
            for q in range(lo, hi):
                j = nbr_idx[q] if grid else q
                if j <= i or not (everyone or focus[i] or focus[j]):
                    continue
                now = np.hypot(rp[i, 0, 0] - rp[j, 0, 0], rp[i, 0, 1] - rp[j, 0, 1])
                if not grid and not now <= R:
                    continue
                # beyond the margin with room for both paths: the pair cannot come within it
                # (its lowest distance is at least now − both travels), so it is not unsafe
                if not now < 2 * radius + margin + travel[i] + travel[j] + 1e-9:
                    continue
                lowest, end = now, now
                for s in range(1, K + 1):
                    dd = np.hypot(rp[i, s, 0] - rp[j, s, 0], rp[i, s, 1] - rp[j, s, 1])
                    lowest = min(lowest, dd)
                    end = dd
                if _bad(now, lowest, end, 2 * radius, margin, retreat):
                    bad[i] = True
                    bad[j] = True
    return nbr_ptr, nbr_idx


@njit(nogil=True, inline="always")
def _bad(now, low, end, contact, margin, retreat):
    if now < contact + 0.5 * margin:
        return low < now - 1e-12 or end < now + retreat
    if now < contact + margin:
        return low < now - 1e-12
    return low < contact + margin


@njit(nogil=True)
def _check(present, model, units_on, check, shapes, params, edges, wheels, units, v, om, grid_min):
    """``SafetyLayer.check``: the command (wheels, units, v, ω, changed in place) with the linear
    speed of robots about to touch scaled down, ω kept, down to turning in place."""
    n = present.shape[0]
    K = int(check.samples)
    path = np.empty((K + 1, n, 3))
    rp = np.empty((n, K + 1, 2))
    travel = np.zeros(n)
    bad = np.zeros(n, np.bool_)
    now_bad = np.zeros(n, np.bool_)
    nbr_ptr, nbr_idx = _unsafe(present, wheels, model, check, shapes, params, edges, path, rp, travel, bad,
                               grid_min, bad, True, _NONE, _NONE)
    if not bad.any():
        return
    v0, om0, act0 = v.copy(), om.copy(), wheels.copy()
    factor = np.ones(n)
    for f in _SLOWDOWN:
        for i in range(n):
            if bad[i]:
                factor[i] = f
        for i in range(n):
            _slowed(i, factor[i], model, units_on, v0, om0, act0, wheels, units, v, om)
        _unsafe(present, wheels, model, check, shapes, params, edges, path, rp, travel, now_bad, grid_min,
                bad, False, nbr_ptr, nbr_idx)
        if not (now_bad & bad).any():
            return
        bad |= now_bad
    for i in range(n):
        _slowed(i, 0.0 if bad[i] else factor[i], model, units_on, v0, om0, act0, wheels, units, v, om)


@njit(nogil=True, inline="always")
def _slowed(i, f, model, units_on, v0, om0, act0, wheels, units, v, om):
    """``RobotModel.slowed`` for robot i: a point's velocity scaled by ``f``; a unicycle's linear
    speed scaled, ω kept, re-quantized."""
    if model.kind == POINT:
        wheels[i, 0], wheels[i, 1] = act0[i, 0] * f, act0[i, 1] * f
        v[i], om[i] = v0[i] * f, om0[i]
    else:
        _wheel(i, v0[i] * f, om0[i], model, units_on, wheels, units, v, om)


@njit(nogil=True)
def _errors(q, t_index, codes, scal, offsets, L_count, err, rerr, with_robots):
    """The goal levels' errors at points ``q`` (n, 2): ‖σ̃‖ into ``err[L]``, the formation's per
    robot ‖σ̃_i‖ into ``rerr[L]`` (``with_robots``)."""
    n = q.shape[0]
    mx, my = 0.0, 0.0
    for i in range(n):
        mx += q[i, 0]
        my += q[i, 1]
    mx, my = mx / n, my / n
    for L in range(L_count):
        code = codes[L]
        if code != FOLD_BARYCENTER and code != FOLD_FORMATION:
            continue
        if code == FOLD_BARYCENTER:
            ex, ey = scal[t_index, L, 0] - mx, scal[t_index, L, 1] - my
            err[L] = np.sqrt(ex * ex + ey * ey)
            continue
        total = 0.0
        for i in range(n):
            ex = offsets[i, 0] - (q[i, 0] - mx)
            ey = offsets[i, 1] - (q[i, 1] - my)
            total += ex * ex + ey * ey
            if with_robots:
                rerr[L, i] = np.hypot(ex, ey)
        err[L] = np.sqrt(total)


@njit(nogil=True)
def _run(r, inputs, outputs, state, j0, j1):
    """Control steps ``j0:j1`` of run ``r`` (then, when ``j1`` is the last, the rest of the
    physics): ``inputs``, ``outputs`` and ``state`` as :func:`run_serial` takes them."""
    start, draws, scale, noisy = inputs.start, inputs.draws, inputs.scale, inputs.noisy
    model, units_on, timing = inputs.model[0], inputs.units_on, inputs.timing[0]
    seg, tops, codes = inputs.seg, inputs.tops, inputs.codes
    scal, offsets, off_rows, avoid = inputs.scal, inputs.offsets, inputs.off_rows, inputs.avoid
    shapes, params, edges, verts, vptr = inputs.shapes, inputs.params, inputs.edges, inputs.verts, inputs.vptr
    safe, check = inputs.safe[0], inputs.check[0]
    traj, pose, measured, u, v, omega = (outputs.traj, outputs.pose, outputs.measured, outputs.u, outputs.v,
                                         outputs.omega)
    wheels, units, age = outputs.wheels, outputs.units, outputs.age
    sat_v, sat_w = outputs.sat_v, outputs.sat_w
    err, rerr, terr, trerr = outputs.err, outputs.rerr, outputs.terr, outputs.trerr
    act, act_dist, act_count = outputs.act, outputs.act_dist, outputs.act_count
    true, meas, running, pending = state.true[r], state.measured[r], state.running[r], state.pending[r]
    latch, exempt, counters = state.latch[r], state.exempt[r], state.counters[r]
    dt = timing.physics_step
    per_control, per_measure = int(timing.per_control), int(timing.per_measure)
    latency, total = int(timing.latency), int(timing.total)
    latency_s = timing.latency_s
    grid_min, pair_grid = int(timing.grid_min), int(timing.pair_grid)
    escape_on, check_on = safe.escape != 0.0, check.on != 0.0
    n = start.shape[1]
    L_count = codes.shape[1]
    if j0 == 0 and counters[2] == 0:    # time zero: the first measurement, nothing running, no latch
        true[:, :] = start[r]
        _measure(true, draws[r, 0], scale, noisy, meas)
        running[:, :] = 0.0
        pending[:, :] = 0.0
        latch[:, :] = -1
        counters[0], counters[1], counters[2] = 0, 0, 1
    tick, measured_tick, drawn = counters[0], counters[1], counters[2]
    block = np.empty((max(per_control, 4), n, 3))
    p = np.empty((n, 2))
    q = np.empty((n, 2))
    ahead_poses = np.empty((4, n, 3))
    units_now = np.zeros((n, 2), np.int64)
    none = np.zeros(1, np.intp)
    rows = act_count[r]     # the records since the caller last read them
    for j in range(j0, j1 + 1):
        target = min(j * per_control, total)
        while tick < target:
            S = min(per_control, total - tick)
            _advance(true, running, pending, tick - counters[3], S, min(latency, S), dt, model, traj[r],
                     block)
            running[:, :] = pending
            last = (tick + S) // per_measure * per_measure    # the newest measurement of the period
            if last > tick:
                _measure(block[last - tick - 1], draws[r, drawn], scale, noisy, meas)
                drawn += 1
                measured_tick = last
            tick += S
        if j == j1:
            break               # integrated up to step j1: its measurement is in
        s = seg[j]
        top = tops[s]
        age_now = (tick - measured_tick) * dt
        _points(meas, int(model.controller), model.look_ahead, p)
        # where the bodies are when this command takes effect: the measurement moved on by the
        # command they still run, for its age and the latency (ControlLoop.step)
        present = meas
        ahead = age_now + latency_s
        if j > 0 and ahead > 0.0:
            _integrate(model, meas, pending, pending, 4, 4, ahead / 4, ahead_poses)
            present = ahead_poses[3]
        here = avoid[s]
        d, lam, speed, advancing = here.d, here.gain, here.speed, here.advancing != 0.0
        avoid_robots = here.robots != 0
        # robot neighbours as the obstacle task finds them: all pairs, or a cell grid from GRID_MIN_ROBOTS on
        nbr_ptr, nbr_idx, all_pairs = none, none, True
        if avoid_robots and n >= grid_min:
            nbr_ptr, nbr_idx = _neighbours_serial(p, d)
            all_pairs = False
        w = np.empty((n, 2))
        _, ints, flts = _fold_with(p, w, codes[s, top:], scal[j, top:], offsets[off_rows[j, 0]], d, lam,
                                   speed, advancing, shapes, params, edges, avoid_robots, nbr_ptr,
                                   nbr_idx, all_pairs, False, True)
        oa_level = -1
        for L in range(top, L_count):
            if codes[s, L] == FOLD_AVOID:
                oa_level = L
        for L in range(top - 1, -1, -1):
            if codes[s, L] == AVOID_ESCAPE:
                ints, flts, cptr = _candidates_serial(p, d, shapes, params, edges, avoid_robots, nbr_ptr,
                                                      nbr_idx, all_pairs)
                if escape_on:
                    _escape(w, ints, flts, p, d, latch, exempt, shapes, params, edges, verts, vptr)
                _nest_into(w, ints, flts, cptr, d, lam, speed, advancing, False, True)
                oa_level = L
            else:
                w, level_error = _barrier(w, p, p - present[:, :2], safe.radius, safe.margin, safe.period,
                                          safe.max_speed, safe.robots != 0.0, shapes, params, edges,
                                          pair_grid)
                err[r, j, L] = level_error
        _command(meas, w, model, units_on, pending, units_now, v[r, j], omega[r, j], sat_v[r, j],
                 sat_w[r, j])
        if check_on:
            _check(present, model, units_on, check, shapes, params, edges, pending, units_now, v[r, j],
                   omega[r, j], pair_grid)
        pose[r, j] = true
        measured[r, j] = meas
        u[r, j] = w
        wheels[r, j] = pending
        units[r, j] = units_now
        age[r, j, :] = age_now
        _errors(p, j, codes[s], scal, offsets[off_rows[j, 1]], L_count, err[r, j], rerr[r, j], True)
        _points(true, int(model.controller), model.look_ahead, q)
        _errors(q, j, codes[s], scal, offsets[off_rows[j, 1]], L_count, terr[r, j], trerr[r, j], True)
        if oa_level >= 0:
            total_sq = 0.0
            for k in range(ints.shape[0]):
                if ints[k, 4] == 0:
                    continue
                e = d - flts[k, 0]
                total_sq += e * e
                i = ints[k, 0]
                if not rerr[r, j, oa_level, i] >= e:       # NaN (none yet) or smaller
                    rerr[r, j, oa_level, i] = e
                if rows < act.shape[1]:
                    act[r, rows, 0], act[r, rows, 1], act[r, rows, 2] = j, i, ints[k, 1]
                    act[r, rows, 3], act[r, rows, 4] = ints[k, 2], ints[k, 3]
                    act_dist[r, rows] = flts[k, 0]
                rows += 1
            err[r, j, oa_level] = np.sqrt(total_sq)
    act_count[r] = rows
    counters[0], counters[1], counters[2] = tick, measured_tick, drawn


@njit(cache=True, nogil=True)
def run_serial(inputs, outputs, state, j0, j1):
    """Control steps ``j0:j1`` of every run ``r`` of the batch, one after the other, filling
    ``outputs`` and carrying ``state`` in place (call it with consecutive ranges from 0; the last
    range also integrates the physics to the end). A call ends having integrated up to step j1,
    so that its measurement is in ``state.measured`` before the step itself runs (a guided run's
    references are made from it, between the calls); ``j0 == j1`` only integrates. The
    trajectory goes to ``outputs.traj`` from tick ``state.counters[r, 3]`` and the active records
    to ``outputs.act`` from row ``outputs.act_count[r]``: the caller resets both when it has read
    them.

    ``inputs``, ``outputs`` and ``state`` are the records of :mod:`.records`
    (:class:`~.records.Inputs`, :class:`~.records.Outputs`, :class:`~.records.State`), as
    :func:`nsbcontrol.sim.batched.planner.simulate_batch` makes them.
    """
    for r in range(inputs.start.shape[0]):
        _run(r, inputs, outputs, state, j0, j1)


@njit(cache=True, nogil=True, parallel=True)
def run_threads(inputs, outputs, state, j0, j1):
    """:func:`run_serial` with the runs on threads."""
    for r in prange(inputs.start.shape[0]):
        _run(r, inputs, outputs, state, j0, j1)
