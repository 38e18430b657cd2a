"""Each compiled function of the batched engine against the numpy form it stands for, one at a time.

The end-to-end comparisons (a batched run against its single run) live in ``test_batch.py``;
these pin a disagreement to one function: the physics, the arcs, the measurement, the model's
command, the trap escape, the barrier on the bodies and the goal errors (the command check's
test is in ``test_batch.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol.control.safe.barrier import BodyBarrier
from nsbcontrol.control.safe.escape import Escape
from nsbcontrol.obstacles import Circle, ObstacleField, Point, Polygon, Segment
from nsbcontrol.robots import PointRobot, Unicycle, kernel_model, khepera2
from nsbcontrol.sim.batched import kernels as K
from nsbcontrol.sim.batched.records import packed
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation

#: The compiled sums and trigonometry may differ from numpy's vectorised ones in the last bits.
ATOL = 1e-12

MODELS = {
    "khepera2": khepera2(),
    "point_ahead": Unicycle(heading_controller="point_ahead", saturation="clip"),
    "robotarium": Unicycle(heading_controller="robotarium"),
    "point": PointRobot(max_speed=0.2),
}


def _poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


@pytest.mark.parametrize("name", MODELS)
def test_integrate_equals_the_models_integration(name: str) -> None:
    model = MODELS[name]
    rng = np.random.default_rng(1)
    n, S, switch, dt = 6, 9, 3, 0.005
    start = _poses(rng, n)
    first, rest = rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(-0.2, 0.2, (n, 2))
    actuators = np.stack([first] * switch + [rest] * (S - switch))
    want = model.integrate(start, actuators, model.initial_state(n), dt)[0]
    out = np.empty((S, n, 3))
    K._integrate(packed(kernel_model(model))[0], start, first, rest, switch, S, dt, out)
    np.testing.assert_allclose(out[:, :, :2], want[:, :, :2], rtol=0, atol=ATOL)
    # headings compared on the circle
    np.testing.assert_allclose(np.angle(np.exp(1j * (out[:, :, 2] - want[:, :, 2]))), 0.0, atol=ATOL)


def test_advance_keeps_the_trajectory_and_ends_on_the_last_pose() -> None:
    model = khepera2()
    rng = np.random.default_rng(2)
    n, S = 4, 40
    true = _poses(rng, n)
    running, pending = rng.uniform(-0.1, 0.1, (n, 2)), rng.uniform(-0.1, 0.1, (n, 2))
    want = model.integrate(true, np.stack([running] * 5 + [pending] * (S - 5)), model.initial_state(n), 0.005)[0]
    traj, block = np.zeros((S + 3, n, 2)), np.empty((S, n, 3))
    start = true.copy()
    K._advance(start, running, pending, 3, S, 5, 0.005, packed(kernel_model(model))[0], traj, block)
    np.testing.assert_allclose(traj[3:], want[:, :, :2], rtol=0, atol=ATOL)
    np.testing.assert_array_equal(start, block[-1])


@pytest.mark.parametrize("noisy", [True, False])
def test_measure_adds_the_scaled_draw_and_wraps_the_heading(noisy: bool) -> None:
    rng = np.random.default_rng(3)
    pose = _poses(rng, 7)
    pose[0, 2] = np.pi - 1e-3                      # the noise carries it over ±π
    draw = rng.uniform(-1, 1, (7, 3))
    draw[0, 2] = 1.0
    scale = np.array([0.005, 0.005, np.deg2rad(1.0)])
    out = np.empty((7, 3))
    K._measure(pose, draw, scale, noisy, out)
    want = pose + draw * scale if noisy else pose.copy()
    want[:, 2] = (want[:, 2] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(out, want, rtol=0, atol=ATOL)
    assert -np.pi <= out[0, 2] < np.pi


@pytest.mark.parametrize("name", MODELS)
def test_command_equals_the_models_command(name: str) -> None:
    model = MODELS[name]
    rng = np.random.default_rng(4)
    n = 40
    poses = _poses(rng, n)
    u = rng.normal(0.0, 0.3, (n, 2))                 # many beyond the limits
    u[0] = 0.0
    want = model.command(poses, u)
    wheels, units = np.empty((n, 2)), np.zeros((n, 2), dtype=np.int64)
    v, om = np.empty(n), np.empty(n)
    sat_v, sat_w = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    K._command(poses, u, packed(kernel_model(model))[0], model.has_units, wheels, units, v, om, sat_v, sat_w)
    np.testing.assert_allclose(wheels, want.actuators, rtol=0, atol=ATOL)
    np.testing.assert_allclose(v, want.v, rtol=0, atol=ATOL)
    np.testing.assert_allclose(om, want.omega, rtol=0, atol=ATOL)
    np.testing.assert_array_equal(sat_v, want.saturated_v)
    np.testing.assert_array_equal(sat_w, want.saturated_omega)
    if want.units is not None:
        np.testing.assert_array_equal(units, want.units)
    assert want.saturated_v.any()                   # the limits were exercised


def _packed(obstacles: tuple) -> tuple:
    pk = ObstacleField(obstacles).packed
    assert pk is not None
    verts = [np.asarray(ob.vertices, dtype=np.float64).reshape(-1, 2) for ob in obstacles]
    vptr = np.cumsum([0] + [len(x) for x in verts]).astype(np.intp)
    return pk.shapes, pk.params, pk.edges, np.concatenate(verts), vptr


@pytest.mark.parametrize("exempt_from", [None, 6])
def test_escape_follows_the_numpy_escape_step_after_step(exempt_from: int | None) -> None:
    """Robots driven head-on at a segment, a disc and each other: the kernel's demands and
    latches equal ``Escape.apply``'s through the obstacle task, over a run of steps; from step
    ``exempt_from`` on, robots 0 and 3 are guided (exempt from the environment's escapes, a latched
    one dropped, not from each other's)."""
    obstacles = (Segment((0.0, 0.5), (0.6, 0.5)), Circle((1.2, 0.4), 0.1), Polygon([(-0.8, 0.3), (-0.5, 0.3),
                                                                                   (-0.65, 0.6)]))
    d, dt = 0.16, 0.2
    p = np.array([[0.3, 0.37], [1.2, 0.18], [-0.65, 0.15], [0.9, 0.9], [0.95, 0.9]])
    goal = np.array([[0.3, 1.0], [1.2, 0.8], [-0.65, 0.9], [1.2, 0.9], [0.6, 0.9]])
    escape = Escape()
    task = ObstacleAvoidance(obstacles, d, 0.5, True, escape=escape, ids=np.arange(len(p)))
    shapes, params, edges, verts, vptr = _packed(obstacles)
    latch = np.full((len(p), 4), -1, dtype=np.intp)
    latched_steps = 0
    exempt = np.zeros(len(p), dtype=bool)
    dropped = False
    for step in range(25):
        if step == exempt_from:
            escape.exempt = frozenset({0, 3})
            exempt[[0, 3]] = True
            dropped = escape.latched.get(0, (-1,))[0] == 0
        w = 0.1 * (goal - p) / np.linalg.norm(goal - p, axis=1)[:, None]
        want = task.demand(p, w.reshape(-1)).reshape(-1, 2)
        ints, flts, _ = K._candidates_serial(p, d, shapes, params, edges, True, K._NONE, K._NONE, True)
        got = w.copy()
        K._escape(got, ints, flts, p, d, latch, exempt, shapes, params, edges, verts, vptr)
        np.testing.assert_allclose(got, want, rtol=0, atol=ATOL)
        assert {i: tuple(int(x) for x in latch[i]) for i in range(len(p)) if latch[i, 0] >= 0} == escape.latched
        latched_steps += bool(escape.latched)
        p = p + dt * want
    assert latched_steps >= 5                         # the escapes were exercised, not only idle
    assert dropped or exempt_from is None             # a latched escape from the segment was dropped


@pytest.mark.parametrize(("n", "robots"), [(6, True), (6, False), (90, True)])
def test_barrier_equals_the_body_barriers_level(n: int, robots: bool) -> None:
    """A crowd around obstacles, some demands over the top speed: the compiled barrier's velocity
    equals :meth:`BodyBarrier.level`'s output (all pairs for a small team, the cell grid from
    ``GRID_MIN_PAIRS`` robots on), and its error is the norm of the applied rows' σ̃."""
    from nsbcontrol._kernels import GRID_MIN_PAIRS

    rng = np.random.default_rng(5)
    side = 0.25 * np.sqrt(n)
    p = rng.uniform(0.0, side, (n, 2))
    obstacles = (Segment((0.1, 0.3), (0.5, 0.3)), Circle((side / 2, side / 2), 0.08), Point((0.6, 0.1)))
    offsets = rng.uniform(-0.01, 0.01, (n, 2))
    w = rng.normal(0.0, 0.15, (n, 2))
    radius, margin, period, top = 0.04, 0.015, 0.2, 0.2
    barrier = BodyBarrier(radius, margin, period, obstacles, robots, top)
    barrier.observe(offsets, np.ones(n, dtype=bool))
    want = barrier.level(p, 0.0, w.reshape(-1)).output.reshape(-1, 2)
    pk = ObstacleField(obstacles).packed
    got, error = K._barrier(w.copy(), p, offsets, radius, margin, period, top, robots, pk.shapes, pk.params,
                            pk.edges, GRID_MIN_PAIRS)
    np.testing.assert_allclose(got, want, rtol=0, atol=ATOL)
    assert not np.allclose(got, w)                     # the barrier acted
    assert error >= 0.0 and np.isfinite(error)


def test_errors_equal_the_tasks_own_errors() -> None:
    rng = np.random.default_rng(6)
    n = 5
    q = rng.uniform(0, 1, (n, 2))
    target = np.array([0.8, 1.5])
    offsets = rng.uniform(-0.3, 0.3, (n, 2))
    offsets -= offsets.mean(axis=0)
    bary, form = Barycenter(target), RigidFormation(offsets)
    codes = np.array([K.FOLD_BARYCENTER, K.FOLD_FORMATION], dtype=np.intp)
    scal = np.zeros((1, 2, 7))
    scal[0, 0, :2] = target
    err, rerr = np.full(2, np.nan), np.full((2, n), np.nan)
    K._errors(q, 0, codes, scal, offsets, 2, err, rerr, True)
    assert err[0] == pytest.approx(np.linalg.norm(bary.sigma_tilde(q, 0.0)), abs=ATOL)
    e_f = form.sigma_tilde(q, 0.0).reshape(n, 2)
    assert err[1] == pytest.approx(np.linalg.norm(e_f), abs=ATOL)
    np.testing.assert_allclose(rerr[1], np.linalg.norm(e_f, axis=1), rtol=0, atol=ATOL)
    assert np.isnan(rerr[0]).all()                    # the barycenter has no per-robot error
