"""The behaviours of the paper's sequels: trajectories, platoon variance, escort, keep-in, flocking, the supervisor.

Every task's Jacobian is also checked against finite differences in test_jacobians.py (its
``example`` case); here each is held to closed forms and invariants of its own.
"""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from nsbcontrol import formations
from nsbcontrol.errors import MissionError
from nsbcontrol.mission import load_example, parse_mission
from nsbcontrol.mission.build import build_obstacles
from nsbcontrol.obstacles import ObstacleField
from nsbcontrol.run.summary import reached_at
from nsbcontrol.sim import simulate
from nsbcontrol.tasks import Cohesion, Escort, KeepIn, Migration, SpreadLimit, Variance
from nsbcontrol.trajectories import TrajectorySpec


def _mission(**changes):  # type: ignore[no-untyped-def]
    base = {
        "duration": 20.0, "seed": 3,
        "timing": {"physics_step": 0.05, "measurement_period": 0.05, "control_period": 0.05},
        "robots": {"model": "point", "count": 1, "initial": {"poses": [[0.0, 0.0]]}},
        "sensing": {"noise": {"kind": "none"}},
        "tasks": [{"barycenter": {"target": [1.0, 0.5], "gain": 0.8}}],
    }
    base.update(changes)
    return parse_mission(base)


# -- trajectories -------------------------------------------------------------------------------
TRAJECTORIES = [
    {"line": {"start": [0.2, -0.1], "velocity": [0.3, -0.2], "t0": 1.0}},
    {"circle": {"center": [1.0, 2.0], "radius": 0.7, "period": 9.0, "phase_deg": 30}},
    {"circle": {"center": [0.0, 0.0], "radius": 1.5, "period": 20.0, "clockwise": True, "t0": 2.0}},
    {"lemniscate": {"center": [-1.0, 0.5], "size": 0.8, "period": 12.0}},
    {"waypoints": [[0.0, 0.0, 0.0], [4.0, 1.0, 2.0], [9.0, -1.0, 2.0]]},
]


@pytest.mark.parametrize("spec", TRAJECTORIES, ids=lambda s: next(iter(s)))
def test_trajectory_rate_is_the_derivative_of_its_position(spec: dict) -> None:  # type: ignore[type-arg]
    r, rate = TrajectorySpec.model_validate(spec).reference()
    kinks = {1.0, 4.0, 9.0, 0.0}
    for t in np.linspace(0.3, 15.0, 37):
        if any(abs(t - k) < 1e-3 for k in kinks):
            continue
        h = 1e-6
        np.testing.assert_allclose(rate(t), (r(t + h) - r(t - h)) / (2 * h), atol=1e-6)


def test_trajectory_closed_forms() -> None:
    r, _ = TrajectorySpec.model_validate(TRAJECTORIES[1]).reference()
    for t in (0.0, 2.5, 9.0):
        assert np.hypot(*(r(t) - [1.0, 2.0])) == pytest.approx(0.7)
    np.testing.assert_allclose(r(0.0), [1 + 0.7 * np.cos(np.pi / 6), 2 + 0.7 * np.sin(np.pi / 6)])
    np.testing.assert_allclose(r(9.0), r(0.0), atol=1e-12)          # one lap per period
    cw, cw_rate = TrajectorySpec.model_validate(TRAJECTORIES[2]).reference()
    x, v = cw(2.0), cw_rate(2.0)
    assert x[0] * v[1] - x[1] * v[0] < 0                              # clockwise: angular momentum < 0
    g, _ = TrajectorySpec.model_validate(TRAJECTORIES[3]).reference()
    np.testing.assert_allclose(g(6.0), [-1.0, 0.5], atol=1e-12)       # a figure eight crosses its centre
    np.testing.assert_allclose(g(3.0), [-1.0 + 0.8, 0.5], atol=1e-12)  # at a quarter, its right tip


def test_barycenter_trajectory_tracked_without_lag() -> None:
    """With the exact rate as feed-forward the error decays as e^{−λt}; without it a circle at speed
    s would leave a lag of s/√(λ² + ω²) (here 0.063 m)."""
    circle = {"circle": {"center": [0.0, 0.0], "radius": 0.5, "period": 20.0}}
    m = _mission(duration=25.0, robots={"model": "point", "count": 1, "initial": {"poses": [[0.5, 0.0]]}},
                 tasks=[{"barycenter": {"trajectory": circle, "gain": 0.8}}],
                 timing={"physics_step": 0.01, "measurement_period": 0.01, "control_period": 0.01})
    res = simulate(m)
    r, _ = TrajectorySpec.model_validate(circle).reference()
    err = np.array([np.hypot(*(p[:2] - r(t))) for t, p in zip(res.log.t, res.log.pose[:, 0], strict=True)])
    assert err[res.log.t > 10].max() < 2e-3
    assert res.log.levels["barycenter"].values["target_x"][100] == pytest.approx(r(1.0)[0])


def test_spinning_formation_is_held_without_lag() -> None:
    """rotation_rate_deg: σ_f,d(t) = R(ωt) o with its rate as feed-forward; the closed form equals
    the generic dense eq. (5) at any t, and a run holds the spinning shape (no lag ω r/λ)."""
    from nsbcontrol.tasks import RigidFormation, Task

    rng = np.random.default_rng(3)
    task = RigidFormation(formations.polygon(4, radius=0.5), gain=0.7, rotation_rate=0.3)
    for _ in range(5):
        p, t = rng.uniform(-1, 1, (4, 2)), float(rng.uniform(0, 20))
        np.testing.assert_allclose(task.velocity(p, t), Task.velocity(task, p, t), atol=1e-12)
    m = _mission(duration=40.0, robots={"model": "point", "count": 4, "initial": {"poses": [[0, 0], [0.4, 0], [0.4, 0.4], [0, 0.4]]}},
                 tasks=[{"barycenter": {"target": [0.2, 0.2], "gain": 1.0}},
                        {"rigid_formation": {"shape": {"polygon": {"radius": 0.5}}, "gain": 0.7,
                                             "rotation_rate_deg": 20.0}}])
    res = simulate(m)
    t, p = res.log.t[-1], res.log.pose[-1, :, :2]
    a = np.deg2rad(20.0) * t
    expected = formations.polygon(4, radius=0.5) @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    # without the feed-forward the shape would trail by about ω r/λ = 0.25 m; with it, only the
    # sampling of a rotation by steps of constant velocity remains (radius grows (ωT)²/2 per step
    # against λT: a few mm)
    np.testing.assert_allclose(p - p.mean(axis=0), expected, atol=5e-3)


@pytest.mark.parametrize("spec", TRAJECTORIES, ids=lambda s: next(iter(s)))
def test_trajectory_heading_is_the_direction_of_its_rate(spec: dict) -> None:  # type: ignore[type-arg]
    """φ(t) is the direction of ṙ(t) wherever the reference moves, φ̇ the derivative of φ (finite
    differences of the unwrapped angle, away from the waypoints' corners); where the reference
    stands still it keeps the direction it last moved in (before any motion: the first)."""
    traj = TrajectorySpec.model_validate(spec)
    _, rate = traj.reference()
    heading = traj.heading()
    kinks = {0.0, 1.0, 4.0, 9.0}
    for t in np.linspace(0.3, 15.0, 41):
        phi, phi_dot = heading(t)
        v = rate(t)
        if np.hypot(*v) > 1e-9:
            assert np.cos(phi - np.arctan2(v[1], v[0])) == pytest.approx(1.0, abs=1e-12)
        if any(abs(t - k) < 1e-3 for k in kinks):
            continue
        h = 1e-6
        step = np.angle(np.exp(1j * (heading(t + h)[0] - heading(t - h)[0])))
        assert phi_dot == pytest.approx(step / (2 * h), abs=1e-6)
    if "waypoints" in spec:        # held after the last row: the last segment's direction
        assert heading(20.0)[0] == pytest.approx(np.pi)
    if "line" in spec:             # before t0 it stands still, heading where it will go
        assert heading(0.0)[0] == pytest.approx(np.arctan2(-0.2, 0.3))
    held = TrajectorySpec.model_validate({"waypoints": [[0, 1, 1], [5, 1, 1], [9, 1, 3], [12, 1, 3]]}).heading()
    assert [held(t)[0] for t in (2.0, 7.0, 10.0, 30.0)] == pytest.approx([np.pi / 2] * 4)


def test_formation_aligned_with_its_path_faces_where_it_goes() -> None:
    """align_with_path: σ_f,d(t) = R(φ(t)) o with φ the path's direction. The desired rate equals
    the finite difference of σ_f,d; in the shipped convoy the column, once formed, lies along the
    direction the target moves (computed here from finite differences of the lemniscate)."""
    from nsbcontrol.tasks import RigidFormation, Task

    m = load_example("convoy")
    path = m.tasks[1].spec.path()
    assert path is not None
    r, _ = path.reference()
    task = RigidFormation(formations.line(5, 0.2), gain=0.6, orientation=path.heading())
    rng = np.random.default_rng(4)
    for t in (12.0, 47.5, 90.0, 131.0):
        h = 1e-6
        fd = (task.desired(t + h).sigma_d - task.desired(t - h).sigma_d) / (2 * h)
        np.testing.assert_allclose(task.desired(t).sigma_d_dot, fd, atol=1e-6)
        p = rng.uniform(-1, 1, (5, 2))
        np.testing.assert_allclose(task.velocity(p, t), Task.velocity(task, p, t), atol=1e-12)
    res = simulate(m)
    formed = res.summary.phases[0].reached_at
    assert formed is not None
    worst = 0.0
    for j in np.flatnonzero(res.log.t > formed + 5.0):
        t = float(res.log.t[j])
        v = (r(t + 1e-4) - r(t - 1e-4)) / 2e-4
        a = np.arctan2(v[1], v[0])
        expected = formations.line(5, 0.2) @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        p = model_points(m, res.log.pose[j])
        worst = max(worst, float(np.abs(p - p.mean(axis=0) - expected).max()))
    assert worst < 0.03


def model_points(m, poses):  # type: ignore[no-untyped-def]
    return m.robots.build_model().control_points(poses)


# -- heading sector -----------------------------------------------------------------------------
def test_heading_row_is_the_unicycles_turn_rate() -> None:
    """For the point ℓ ahead of the axle, J_i u equals the ω the unicycle's point_ahead controller
    turns at for that u (its own closed form), and σ is the heading off the sector's centre."""
    from nsbcontrol.robots.unicycle import Unicycle
    from nsbcontrol.tasks import HeadingSector

    rng = np.random.default_rng(8)
    model = Unicycle(heading_controller="point_ahead", look_ahead=0.03)
    poses = np.c_[rng.uniform(-1, 1, (6, 2)), rng.uniform(-3, 3, 6)]
    task = HeadingSector(0.4, 0.6)
    task.observe_poses(poses)
    p = model.control_points(poses)
    u = rng.uniform(-0.1, 0.1, (6, 2))
    _, omega = model.body_velocity(poses, u)
    np.testing.assert_allclose(task.jacobian(p) @ u.reshape(-1), omega, atol=1e-12)
    np.testing.assert_allclose(task.sigma(p), np.angle(np.exp(1j * (poses[:, 2] - 0.4))), atol=1e-12)


def _turning_robot(sector: bool, anticipates: bool = True):  # type: ignore[no-untyped-def]
    from nsbcontrol.tasks import HeadingSector

    tasks = [{"barycenter": {"target": [-0.5, 0.8], "gain": 0.5}}]
    if sector:
        tasks.insert(0, {"heading_sector": {"half_width_deg": 35.0, "gain": 2.0}})
    m = _mission(duration=20.0, tasks=tasks,
                 timing={"physics_step": 0.005, "measurement_period": 0.05, "control_period": 0.2},
                 robots={"model": "khepera2", "count": 1, "overrides": {"heading_controller": "point_ahead"},
                         "initial": {"poses": [[0.0, 0.0, 0.0]]}})
    old = HeadingSector.anticipates
    HeadingSector.anticipates = anticipates
    try:
        return simulate(m).log.pose[:, 0]
    finally:
        HeadingSector.anticipates = old


def test_heading_sector_holds_a_turning_robot_without_overshoot() -> None:
    """A goal at 120° makes the robot turn at its top rate (π rad/s: 36° per 0.2 s period). Free, it
    turns past 90°. Held, a command turns it towards the side at most λ times its angle to the side
    as measured, and the measurement is up to a = 50 ms old, so it can pass the side by at most
    λ a × (the sector's width, 70°) = 7°; rows that only act at the side (no anticipation) let a
    whole period of turning through first. The goal lies outside the sector's double cone, so the
    held robot cannot reach it (docs/behaviours.md, Headings)."""
    assert np.rad2deg(_turning_robot(False)[:, 2]).max() > 90.0
    poses = _turning_robot(True)
    held = np.rad2deg(poses[:, 2])
    assert 34.0 < held.max() <= 35.0 + 2.0 * 0.05 * 70.0
    assert np.rad2deg(_turning_robot(True, anticipates=False)[:, 2]).max() > 35.0 + 15.0
    # at the side the point ahead can only move along the heading: the robot stops where the goal
    # is square to its heading, far from it (a goal outside the sector's double cone)
    x, y, th = poses[-1]
    h = np.array([np.cos(th), np.sin(th)])
    to_goal = np.array([-0.5, 0.8]) - (np.array([x, y]) + 0.02 * h)
    assert abs(to_goal @ h) / np.linalg.norm(to_goal) < 0.01
    assert np.linalg.norm(to_goal) > 0.5


def test_sweep_inverts_its_line_with_headings_in_the_sector() -> None:
    """The shipped sweep: free, the robots turn far off +x to cross each other; with the sector
    (and no barrier above it: the paper's law) they stay within 45° plus the bound of the test above
    (λ a × 90° with a = 60 ms), and the line still inverts. Under the safe law the barrier on top
    may turn a robot further while it keeps two apart; the paper's law has none, and robots may
    touch (docs/behaviours.md, Headings)."""
    base = load_example("sweep").model_dump(mode="json", exclude_none=True)
    runs = {}
    for label, keep in (("held", True), ("free", False)):
        d = {**base, "controller": {"law": "paper"},
             "tasks": [t for t in base["tasks"] if keep or "heading_sector" not in t]}
        m = parse_mission(d)
        runs[label] = (m, simulate(m))
    free = np.abs(np.rad2deg(runs["free"][1].log.pose[:, :, 2])).max()
    m, res = runs["held"]
    held = np.abs(np.rad2deg(res.log.pose[:, :, 2])).max()
    assert free > 70.0
    assert held <= 45.0 + 2.0 * 0.06 * 90.0
    assert all(ph.reached_at is not None for ph in res.summary.phases)


# -- variance -----------------------------------------------------------------------------------
def test_variance_of_a_line_is_the_discrete_uniform_closed_form() -> None:
    """n robots s apart on a line at angle α: V = s²(n² − 1)/12 along it, split by cos² and sin²."""
    n, s, a = 7, 0.3, 0.4
    p = formations.line(n, s, a) + [2.0, -1.0]
    V = s * s * (n * n - 1) / 12
    task = Variance([0, 0, 0])
    np.testing.assert_allclose(task.sigma(p), [V * np.cos(a) ** 2, V * np.sin(a) ** 2,
                                               V * np.cos(a) * np.sin(a)], atol=1e-12)


def test_variance_shapes_the_platoon_without_moving_its_barycenter() -> None:
    """J_v has zero mean per axis (the barycenter stays put), and v_i is linear in d_i = p_i − p̄,
    so the platoon only undergoes an affine map: the final deviations are the initial ones times
    one 2×2 matrix, and σ_v reaches its target."""
    rng = np.random.default_rng(5)
    p = rng.uniform(-0.5, 0.5, (9, 2))
    target = [0.04, 0.01, 0.005]
    task = Variance(target, gain=1.0)
    d0, mean0 = p - p.mean(axis=0), p.mean(axis=0)
    for _ in range(400):
        v = task.velocity(p).reshape(-1, 2)
        np.testing.assert_allclose(v.mean(axis=0), 0.0, atol=1e-12)
        p = p + 0.05 * v
    np.testing.assert_allclose(task.sigma(p), target, atol=1e-8)
    np.testing.assert_allclose(p.mean(axis=0), mean0, atol=1e-12)
    A, *_ = np.linalg.lstsq(d0, p - mean0, rcond=None)
    np.testing.assert_allclose(d0 @ A, p - mean0, atol=1e-10)


def test_spread_limit_acts_only_at_its_bound() -> None:
    p = formations.polygon(6, radius=0.5)                  # RMS radius 0.5
    spread = p.reshape(-1) * 0.4                           # a velocity that spreads the platoon
    inside = SpreadLimit(0.6, gain=2.0)
    np.testing.assert_allclose(inside.level(p, 0.0, spread).output, spread)
    at = SpreadLimit(0.5, gain=2.0)
    out = at.level(p, 0.0, spread).output
    J = at.jacobian(p)
    assert (J @ out)[0] == pytest.approx(0.0, abs=1e-12)     # spreading stopped at the bound
    shrink = -spread
    np.testing.assert_allclose(at.level(p, 0.0, shrink).output, shrink)   # shrinking is let through
    beyond = SpreadLimit(0.4, gain=2.0)
    assert (beyond.jacobian(p) @ beyond.level(p, 0.0, spread).output)[0] == pytest.approx(
        2.0 * (0.4 ** 2 - 0.5 ** 2))


# -- escort -------------------------------------------------------------------------------------
def test_escort_error_vanishes_on_the_regular_polygon_only() -> None:
    R = 0.35
    for n in (2, 3, 6):
        p = formations.polygon(n, radius=R, angle=0.3) + [1.0, -2.0]
        task = Escort(R)
        np.testing.assert_allclose(task.sigma_tilde(p[np.random.default_rng(n).permutation(n)]), 0.0, atol=1e-12)
        if n == 2:
            continue        # two robots 2R apart are always a regular 2-gon
        bunched = p.copy()
        bunched[0] = [1.0, -2.0] + R * np.array([np.cos(0.5), np.sin(0.5)])
        assert np.abs(task.sigma_tilde(bunched)).max() > 0.01
    np.testing.assert_allclose(Escort(R).sigma(formations.polygon(5, radius=R)).reshape(2, 5)[1].sum(),
                               2 * np.pi * R)        # the arcs add up to one circumference


def test_escort_never_moves_the_barycenter_and_converges() -> None:
    rng = np.random.default_rng(2)
    p = rng.uniform(-0.4, 0.4, (6, 2))
    task = Escort(0.5, gain=[1.0, 0.6])
    mean0 = p.mean(axis=0)
    for _ in range(600):
        v = task.velocity(p).reshape(-1, 2)
        np.testing.assert_allclose(v.mean(axis=0), 0.0, atol=1e-12)
        p = p + 0.05 * v
    np.testing.assert_allclose(p.mean(axis=0), mean0, atol=1e-12)
    np.testing.assert_allclose(task.sigma_tilde(p), 0.0, atol=1e-6)


def test_escort_mission_re_spreads_after_a_failure() -> None:
    """The shipped escort: the ring holds on the moving target, and after robot 3 fails the five
    left end 2π/5 apart on a 0.35 m circle about the target."""
    m = load_example("escort")
    res = simulate(m)
    assert res.summary.contacts.count == 0 and res.summary.converged
    survivors = [i for i in range(6) if i != 3]
    p = m.robots.build_model().control_points(res.log.pose[-1])[survivors]
    r, _ = TrajectorySpec.model_validate(m.model_dump()["tasks"][1]["barycenter"]["trajectory"]).reference()
    d = p - r(res.log.t[-1])
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 0.35, atol=0.02)
    phi = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    np.testing.assert_allclose(np.diff(np.r_[phi, phi[0] + 2 * np.pi]), 2 * np.pi / 5, atol=0.06)


# -- keep-in ------------------------------------------------------------------------------------
def test_keep_in_rows_are_signed_distances_to_the_edges() -> None:
    square = [[0, 0], [2, 0], [2, 1], [0, 1]]
    for poly in (square, square[::-1]):
        task = KeepIn(poly, margin=0.1)
        np.testing.assert_allclose(np.sort(task.sigma(np.array([[0.5, 0.25]]))), [0.25, 0.5, 0.75, 1.5])
    with pytest.raises(Exception, match="convex"):
        KeepIn([[0, 0], [2, 0], [1, 0.2], [2, 1], [0, 1]])


def test_keep_in_holds_robots_inside_while_the_goal_is_outside() -> None:
    hexagon = [[-1.0, -0.6], [1.0, -0.6], [1.4, 0.0], [1.0, 0.6], [-1.0, 0.6], [-1.4, 0.0]]
    m = _mission(duration=30.0, robots={"model": "point", "count": 3, "overrides": {"max_speed": 0.2},
                                        "initial": {"poses": [[0, 0], [0.3, 0], [0, 0.3]]}},
                 tasks=[{"keep_in": {"polygon": hexagon, "margin": 0.05, "gain": 2.0}},
                        {"barycenter": {"target": [3.0, 2.0], "gain": 1.0}},
                        {"rigid_formation": {"shape": {"line": {"spacing": 0.3}}}}])
    res = simulate(m)
    task = KeepIn(hexagon, margin=0.05)
    sig = np.array([task.sigma(p[:, :2]) for p in res.log.pose])
    # the task acts from the step at which a robot is at its bound: it overshoots by one period's
    # travel at most, top speed × T
    assert sig.min() >= 0.05 - 0.2 * 0.05 - 1e-9
    assert sig[-1].min() < 0.06          # pushed against the upper-right edges by the goal


# -- flocking -----------------------------------------------------------------------------------
def test_cohesion_uses_only_the_robots_a_robot_senses() -> None:
    rng = np.random.default_rng(8)
    p = rng.uniform(0, 1.5, (10, 2))
    task = Cohesion(sensing_radius=0.5, max_distance=0.05, gain=1.0, activation="distance")
    v = task.velocity(p).reshape(-1, 2)
    for i in range(10):
        others = np.delete(np.arange(10), i)
        far = others[np.hypot(*(p[others] - p[i]).T) > 0.5 + 0.05]
        q = p.copy()
        q[far] += rng.uniform(-0.02, 0.02, (len(far), 2))     # robots i does not sense, still out of range
        np.testing.assert_allclose(task.velocity(q).reshape(-1, 2)[i], v[i], atol=1e-12)
        nb = others[np.hypot(*(p[others] - p[i]).T) < 0.5]
        if len(nb):   # pulled straight towards its neighbours' centroid, λ(max_distance − ‖p_i − c_i‖)
            c = p[nb].mean(axis=0)
            dist = np.hypot(*(p[i] - c))
            if dist > 0.05:
                np.testing.assert_allclose(v[i], (0.05 - dist) * (p[i] - c) / dist, atol=1e-12)
        else:
            np.testing.assert_allclose(v[i], 0.0)


def test_migration_error_counts_only_beyond_the_arrival_radius() -> None:
    task = Migration([1.0, 0.0], arrival_radius=0.5, gain=2.0)
    p = np.array([[1.0, 0.3], [1.0, 1.5], [-1.0, 0.0]])
    np.testing.assert_allclose(task.robot_errors(task.sigma_tilde(p), (), 3), [0.0, 1.0, 1.5])
    np.testing.assert_allclose(task.velocity(p).reshape(-1, 2), 2.0 * ([1.0, 0.0] - p))


def test_flocking_mission_arrives_without_contact() -> None:
    res = simulate(load_example("flocking_50"))
    assert res.summary.contacts.count == 0 and res.summary.converged
    final = res.log.pose[-1, :, :2]
    assert np.hypot(*(final - [4.5, 0.0]).T).max() <= 1.6 + 0.02


# -- supervisor ---------------------------------------------------------------------------------
def test_supervised_plan_runs_in_file_order_and_reacts_to_a_failure() -> None:
    m = load_example("patrol")
    res = simulate(m)
    phases = res.summary.phases
    assert [ph.event for ph in phases] == [None, "barycenter", "failure+formation+barycenter",
                                           "barycenter", "barycenter"]
    assert res.summary.failed == [1]
    assert res.summary.contacts.count == 0 and res.summary.converged
    # each "reached" event fires when the phase's targets have held for 1 s (its hold) on the
    # measured poses, which the log's errors are computed on
    tol = m.metrics.tolerance
    goals = [lv for lv in res.log.levels.values() if not lv.set_based]
    ok = np.all([np.nan_to_num(lv.convergence_error(False), nan=0.0) < tol for lv in goals], axis=0)
    t = res.log.t
    for before, after in pairwise(phases):
        window = (t > before.start + 1e-9) & (t < after.start - 1e-9)
        since = reached_at(t[window], ok[window])
        assert since is not None
        assert after.start == pytest.approx(since + 1.0)      # every phase starts by a reached event
    hexagon = m.model_dump()["tasks"][1]["keep_in"]["polygon"]
    sig = np.array([KeepIn(hexagon).sigma(p[:, :2]) for p in res.log.pose])
    assert sig.min() > 0.06 - 0.02


def test_obstacle_within_fires_at_the_first_step_in_range() -> None:
    m = _mission(robots={"model": "point", "count": 1, "initial": {"poses": [[0.0, 0.0]]}},
                 obstacles=[{"circle": {"center": [1.5, 0.0], "radius": 0.2}}],
                 tasks=[{"barycenter": {"target": [3.0, 0.0], "gain": 0.5}}],
                 events=[{"when": {"obstacle_within": 0.6}, "barycenter": {"target": [0.0, 1.0]}}])
    res = simulate(m)
    field = ObstacleField(build_obstacles(m))
    dist = field.distances(res.log.measured[:, 0, :2])[:, 0]
    first = int(np.argmax(dist < 0.6))
    assert res.summary.phases[1].start == pytest.approx(res.log.t[first])
    assert dist[:first].min() >= 0.6


def test_change_event_sets_any_field_of_a_task() -> None:
    m = _mission(robots={"model": "point", "count": 4, "initial": {"poses": [[0, 0], [0.3, 0], [0, 0.3], [0.3, 0.3]]}},
                 tasks=[{"barycenter": {"target": [0.0, 0.0]}},
                        {"variance": {"variance": [0.02, 0.02], "gain": 1.0}}],
                 events=[{"at": 10.0, "change": {"task": "variance", "set": {"variance": [0.08, 0.01]}}}])
    res = simulate(m)
    j = int(np.searchsorted(res.log.t, 10.0))
    d = res.log.pose[j - 1, :, :2] - res.log.pose[j - 1, :, :2].mean(axis=0)
    np.testing.assert_allclose((d ** 2).mean(axis=0), [0.02, 0.02], atol=1e-4)
    d = res.log.pose[-1, :, :2] - res.log.pose[-1, :, :2].mean(axis=0)
    np.testing.assert_allclose((d ** 2).mean(axis=0), [0.08, 0.01], atol=1e-4)
    # wrong changes and conditions: tests/missions/bad/change_*.yaml, when_*.yaml


@pytest.mark.parametrize("name", ["platoon_variance", "escort", "patrol", "flocking_50", "convoy", "sweep"])
def test_new_shipped_missions_succeed_at_their_seed(name: str) -> None:
    m = load_example(name)
    res = simulate(m)
    ok, why = res.summary.judge(m)
    assert ok, why


def test_barycenter_accepts_one_target_kind_only() -> None:
    with pytest.raises(MissionError, match="exactly one of target, waypoints, trajectory"):
        _mission(tasks=[{"barycenter": {"target": [1, 0], "trajectory": TRAJECTORIES[0]}}])


def test_regions_of_the_keep_in_and_arena_tasks_are_drawn(tmp_path: Path) -> None:
    """The figures draw what the set-based region tasks keep the robots in (their outlines)."""
    from nsbcontrol.run.folder import RunData, write_run
    from nsbcontrol.tasks.set_based import ArenaSpec

    m = load_example("patrol").model_copy(update={"duration": 2.0, "events": []})
    run = RunData.load(write_run(simulate(m), tmp_path / "run"))
    np.testing.assert_allclose(run.regions[0], m.model_dump()["tasks"][1]["keep_in"]["polygon"])
    assert ArenaSpec(min=(0, 0), max=(2, 1)).outlines() == [[(0, 0), (2, 0), (2, 1), (0, 1)]]


def test_a_supervisor_switches_the_stack() -> None:
    """A priorities event may name a subset of the tasks: the stack switches. With the barycenter
    alone every robot gets the same velocity, so the shape at the switch is kept exactly while
    the platoon moves on, and the formation, off, is not logged."""
    m = _mission(duration=30.0, robots={"model": "point", "count": 3, "initial": {"poses": [[0, 0], [0.5, 0], [0, 0.5]]}},
                 tasks=[{"barycenter": {"target": [0.3, 0.3], "gain": 1.0}},
                        {"rigid_formation": {"shape": {"line": {"spacing": 0.3}}, "gain": 1.0}}],
                 events=[{"when": {"reached": True}, "priorities": ["barycenter"]},
                         {"when": {"after": 5.0}, "barycenter": {"target": [1.5, 1.0]}}])
    res = simulate(m)
    switch, move = res.summary.phases[1].start, res.summary.phases[2].start
    assert move == pytest.approx(switch + 5.0)
    t, pose = res.log.t, res.log.pose[:, :, :2]
    j = int(np.searchsorted(t, switch))
    shape = pose[j] - pose[j].mean(axis=0)
    for k in range(j, len(t)):
        np.testing.assert_allclose(pose[k] - pose[k].mean(axis=0), shape, atol=1e-12)
    np.testing.assert_allclose(pose[-1].mean(axis=0), [1.5, 1.0], atol=1e-3)
    formation = res.log.levels["rigid_formation"].error
    assert np.isfinite(formation[:j]).all() and np.isnan(formation[j:]).all()
