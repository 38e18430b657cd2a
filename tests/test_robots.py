"""Robot models against closed forms: straight runs, turns of known radius, quantization, saturation."""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol.robots import PointRobot, Unicycle, khepera2
from nsbcontrol.robots.khepera2 import SPEED_UNIT, WHEEL_BASE


def _constant(model, poses, wheels, steps, dt):  # type: ignore[no-untyped-def]
    block = np.broadcast_to(wheels, (steps,) + wheels.shape).copy()
    return model.integrate(poses, block, model.initial_state(len(poses)), dt)


def test_point_robot_is_explicit_euler() -> None:
    m = PointRobot()
    p0 = np.array([[0.1, 0.2, 0.3]])
    vel = np.array([[0.05, -0.02], [0.01, 0.04], [0.0, 0.1]])[:, None, :]   # 3 steps
    traj, *_ = m.integrate(p0, vel, m.initial_state(1), 0.2)
    expected = p0[0, :2] + 0.2 * np.cumsum(vel[:, 0], axis=0)
    np.testing.assert_allclose(traj[:, 0, :2], expected, atol=1e-15)
    np.testing.assert_allclose(traj[:, 0, 2], 0.3)


def test_point_robot_paths_of_a_large_team_are_numpys_to_the_bit() -> None:
    """The compiled pass gives exactly numpy's p + dt·cumsum(v) and |v| (the simulator's logs do
    not change with it), for many robots and steps, a −0 velocity included."""
    rng = np.random.default_rng(3)
    poses = rng.uniform(-5, 5, (3000, 3))
    vel = rng.uniform(-0.3, 0.3, (40, 3000, 2))
    vel[0, 0] = -0.0
    traj, speed, *_ = PointRobot().integrate(poses, vel, np.zeros((3000, 2)), 0.005)
    np.testing.assert_array_equal(traj[..., :2], poses[None, :, :2] + 0.005 * np.cumsum(vel, axis=0))
    np.testing.assert_array_equal(traj[..., 2], np.broadcast_to(poses[:, 2], (40, 3000)))
    np.testing.assert_array_equal(speed, np.hypot(vel[..., 0], vel[..., 1]))


def test_unicycle_straight_run() -> None:
    m = Unicycle()
    theta = 0.7
    traj, v, w, _ = _constant(m, np.array([[1.0, 2.0, theta]]), np.array([[0.1, 0.1]]), 400, 0.005)
    t = 2.0
    np.testing.assert_allclose(traj[-1, 0], [1 + 0.1 * t * np.cos(theta), 2 + 0.1 * t * np.sin(theta), theta],
                               atol=1e-12)
    np.testing.assert_allclose(v, 0.1)
    np.testing.assert_allclose(w, 0.0)


@pytest.mark.parametrize("dt", [0.005, 0.2, 1.0])
def test_unicycle_turn_of_known_radius_is_exact_for_any_step(dt: float) -> None:
    m = Unicycle(wheel_base=0.05)
    vl, vr = 0.05, 0.15
    v, w = (vl + vr) / 2, (vr - vl) / 0.05          # 0.1 m/s, 2 rad/s → radius 0.05 m
    R = v / w
    th0 = 0.3
    steps = round(3.0 / dt)
    traj, *_ = _constant(m, np.array([[0.0, 0.0, th0]]), np.array([[vl, vr]]), steps, dt)
    t = dt * np.arange(1, steps + 1)
    cx, cy = -R * np.sin(th0), R * np.cos(th0)      # centre of the circle, left of the robot
    np.testing.assert_allclose(traj[:, 0, 0], cx + R * np.sin(th0 + w * t), atol=1e-12)
    np.testing.assert_allclose(traj[:, 0, 1], cy - R * np.cos(th0 + w * t), atol=1e-12)
    np.testing.assert_allclose(np.hypot(traj[:, 0, 0] - cx, traj[:, 0, 1] - cy), R, atol=1e-12)


def test_khepera_quanta_are_the_papers() -> None:
    """One SerCom unit on both wheels is ≈0.8 cm/s; one unit between them is ≈9°/s (section IV)."""
    k = khepera2()
    v, w = k.body_from_wheels(np.array([[1, 1], [0, 1]]) * SPEED_UNIT)
    assert v[0] == pytest.approx(0.008)
    assert np.rad2deg(w[1]) == pytest.approx(9.0, abs=0.5)
    assert np.rad2deg(SPEED_UNIT / WHEEL_BASE) == pytest.approx(8.649, abs=1e-3)
    # commands are integers and the robot moves with the quantized speed
    cmd = k.command(np.array([[0, 0, 0.0]]), np.array([[0.0123, 0.0]]))
    assert cmd.units is not None and cmd.units.dtype.kind == "i"
    np.testing.assert_array_equal(cmd.units, [[2, 2]])              # 0.0123 / 0.008 = 1.54 → 2
    assert cmd.v[0] == pytest.approx(0.016)


@pytest.mark.parametrize("mode", ["scale", "clip"])
def test_saturation(mode: str) -> None:
    m = Unicycle(max_speed=0.2, max_turn_rate=np.pi, saturation=mode)  # type: ignore[arg-type]
    v, w, sv, sw = m.saturate(np.array([0.4, 0.1, 0.1]), np.array([np.pi, 4 * np.pi, 0.5]))
    if mode == "scale":
        np.testing.assert_allclose(v / w, [0.4 / np.pi, 0.1 / (4 * np.pi), 0.2])    # curvature kept
        np.testing.assert_allclose(v, [0.2, 0.025, 0.1])
    else:
        np.testing.assert_allclose(v, [0.2, 0.1, 0.1])
        np.testing.assert_allclose(w, [np.pi, np.pi, 0.5])
    np.testing.assert_array_equal(sv, [True, False, False])
    np.testing.assert_array_equal(sw, [False, True, False])


def test_heading_controller() -> None:
    m = Unicycle(heading_gain=2.0, max_speed=10, max_turn_rate=100)
    poses = np.array([[0, 0, 0.0], [0, 0, 0.0], [0, 0, np.pi / 2]])
    u = np.array([[0.1, 0.0], [-0.1, 0.0], [0.1, 0.1]])
    v, w = m.body_velocity(poses, u)
    np.testing.assert_allclose(v, [0.1, 0.0, np.hypot(0.1, 0.1) * np.cos(np.pi / 4)], atol=1e-15)
    np.testing.assert_allclose(w, [0.0, 2.0 * np.pi, -2.0 * np.pi / 4], atol=1e-12)


def test_point_ahead_moves_the_point_with_u() -> None:
    """The diffeomorphism inverts exactly: the point ℓ ahead moves with velocity u."""
    m = Unicycle(heading_controller="point_ahead", look_ahead=0.03, max_speed=10, max_turn_rate=100)
    poses = np.array([[0.2, -0.1, 1.1]])
    u = np.array([[0.07, -0.04]])
    cmd = m.command(poses, u)
    dt = 1e-6
    traj, *_ = _constant(m, poses, cmd.actuators, 1, dt)
    dp = (m.control_points(traj[0]) - m.control_points(poses)) / dt
    np.testing.assert_allclose(dp, u, atol=1e-6)


def test_robotarium_map_clips_omega() -> None:
    m = Unicycle(heading_controller="robotarium", max_turn_rate=np.pi)
    v, w = m.body_velocity(np.array([[0, 0, 0.0], [0, 0, 0.0]]), np.array([[0.1, 0.1], [-0.1, 0.01]]))
    np.testing.assert_allclose(v, [0.1, -0.1])
    np.testing.assert_allclose(w, [np.pi * (np.pi / 4) / (np.pi / 2), np.pi])     # 2nd: clipped


def test_wheel_lag_is_first_order() -> None:
    m = Unicycle(wheel_lag=0.05)
    steps, dt = 200, 0.001
    _, v, _, end = _constant(m, np.array([[0, 0, 0.0]]), np.array([[0.1, 0.1]]), steps, dt)
    t = dt * np.arange(steps)
    exact_mean = 0.1 * (1 - 0.05 / dt * (np.exp(-t / 0.05) - np.exp(-(t + dt) / 0.05)))
    np.testing.assert_allclose(v[:, 0], exact_mean, atol=1e-12)
    np.testing.assert_allclose(end, 0.1 * (1 - np.exp(-0.2 / 0.05)), atol=1e-12)
