"""The MuJoCo world against what its model says: wheel-speed responses, physical contacts, a run's seed."""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol.errors import NotBatchable
from nsbcontrol.mission import load_example
from nsbcontrol.mission.build import build_model
from nsbcontrol.obstacles import Segment
from nsbcontrol.run.metrics import SafetyMonitor
from nsbcontrol.sim import simulate

pytest.importorskip("mujoco")

from nsbcontrol.sim.physics import KHEPERA2, MujocoRobots

FAR = [[3.0 + 0.5 * i, 5.0, 0.0] for i in range(4)]     # the other robots, out of the way


def _world(first: list[list[float]], obstacles: list[Segment] | None = None) -> MujocoRobots:
    m = load_example("paper").with_changes({"world": "mujoco", "obstacles": [], "sensing.noise.kind": "none"})
    poses = np.array(first + FAR[:5 - len(first)], dtype=np.float64)
    return MujocoRobots(m, build_model(m.robots), poses, np.random.default_rng(0), list(obstacles or []))


def _drive(world: MujocoRobots, wheels: list[float], periods: int) -> np.ndarray:
    """Hold wheel speeds [left, right] (m/s) on robot 0 for ``periods`` control periods; the true
    poses at every physics step (S, n, 3)."""
    world.pending = np.zeros((world.n, 2))
    world.pending[0] = wheels
    return np.concatenate([world.advance() for _ in range(periods)])


def test_a_straight_line_reaches_the_commanded_speed_as_fast_as_the_motors_allow() -> None:
    w = _world([[0.0, 0.0, 0.0]])
    v = 0.12
    traj = _drive(w, [v, v], 5)
    dt = w.dt
    speed = np.hypot(*np.diff(traj[:, 0, :2], axis=0).T) / dt
    steady = speed[-40:].mean()
    assert steady == pytest.approx(v, rel=0.02)
    assert np.abs(traj[:, 0, 1]).max() < 1e-4 and np.abs(traj[:, 0, 2]).max() < 1e-3   # straight
    # no faster than two motors at their torque limit can push the robot's mass (no slip: their
    # force 2τ/r is below the wheels' friction μ·m·g), and there within the servo's settling
    b = KHEPERA2
    a_max = 2 * b.wheel_torque / (b.wheel_radius * b.mass)
    assert 2 * b.wheel_torque / b.wheel_radius < b.friction * b.mass * 9.81
    rise = (np.argmax(speed >= 0.9 * v) + 1) * dt
    assert 0.9 * v / a_max <= rise + dt
    assert rise <= 0.9 * v / a_max + 0.05


def test_a_spin_in_place_turns_at_the_wheels_rate_and_stays_put() -> None:
    w = _world([[0.5, 0.5, 0.3]])
    s = 0.05
    traj = _drive(w, [-s, s], 10)
    rate = np.diff(np.unwrap(traj[:, 0, 2])) / w.dt
    expected = 2 * s / 0.053                      # the kinematic model's ω of those wheel speeds
    assert rate[-100:].mean() == pytest.approx(expected, rel=0.1)
    assert np.hypot(*(traj[-1, 0, :2] - [0.5, 0.5])) < 2e-3


def test_driving_into_a_wall_is_a_physical_contact_and_the_wall_holds() -> None:
    wall_x = 0.15
    w = _world([[0.0, 0.0, 0.0]], [Segment((wall_x, -0.3), (wall_x, 0.3))])
    monitor = SafetyMonitor([Segment((wall_x, -0.3), (wall_x, 0.3))], 5, 0.04, None, 0.0, True)
    monitor.physical = True
    traj = _drive(w, [0.1, 0.1], 15)            # 3 s at 0.1 m/s: it gets there after about 1.1 s
    for t0, pairs, walls in w.contacts():
        monitor.observe_contacts(t0, w.dt, pairs, walls)
    report = monitor.report()["contacts"]
    assert report["robot_obstacle"]["count"] >= 1 and report["robot_robot"]["count"] == 0
    first = report["robot_obstacle"]["first"][0]
    assert first["robot_obstacle"] == [0, 0]
    assert first["t"] == pytest.approx((wall_x - KHEPERA2.wall_thickness - 0.04) / 0.1, abs=0.1)
    # the body stops at the wall: its rim within a millimetre of the wall's face, never through
    assert traj[:, 0, 0].max() < wall_x - KHEPERA2.wall_thickness - 0.04 + 1e-3


def test_two_robots_driven_together_touch_and_the_distance_test_is_not_what_counts() -> None:
    w = _world([[0.0, 0.0, 0.0], [0.2, 0.0, np.pi]])
    w.pending = np.zeros((5, 2))
    w.pending[:2] = 0.08
    traj = np.concatenate([w.advance() for _ in range(10)])
    blocks = w.contacts()
    touching = np.concatenate([pairs[:, 0, 1] for _, pairs, _ in blocks])
    assert np.isfinite(touching).any() and (touching[np.isfinite(touching)] >= 0.0).all()   # depths
    gap = np.hypot(*(traj[:, 0, :2] - traj[:, 1, :2]).T)
    assert gap.min() > 2 * 0.04 - 2e-3         # they push, they do not pass through each other


def test_a_mujoco_run_is_its_seed_and_the_batch_leaves_it_to_the_loop() -> None:
    m = load_example("paper").with_changes({"world": "mujoco", "duration": 6.0, "seed": 4, "events.0.at": 3.0})
    a, b = simulate(m), simulate(m)
    assert np.array_equal(a.log.pose, b.log.pose) and np.array_equal(a.log.measured, b.log.measured)
    kinematic = simulate(m.with_changes({"world": "kinematic"}))
    assert np.array_equal(a.log.pose[0], kinematic.log.pose[0])      # the same start, then its own physics
    assert not np.array_equal(a.log.pose[-1], kinematic.log.pose[-1])
    with pytest.raises(NotBatchable, match="kinematic world"):
        simulate(m, engine="batch")


def _point_world(poses: list[list[float]]) -> MujocoRobots:
    m = load_example("circle_100").with_changes({"world": "mujoco", "robots.count": len(poses),
                                                 "robots.initial": {"poses": poses},
                                                 "sensing.noise.kind": "none"})
    return MujocoRobots(m, build_model(m.robots), np.array(poses, dtype=np.float64),
                        np.random.default_rng(0), [])


def test_a_point_robot_is_a_holonomic_base_as_strong_as_the_two_motors() -> None:
    heading = 0.7
    w = _point_world([[0.0, 0.0, heading], [2.0, 2.0, 0.0]])
    v = np.array([0.09, -0.12])                       # any direction, whatever the heading
    w.pending = np.zeros((2, 2))
    w.pending[0] = v
    traj = np.concatenate([w.advance() for _ in range(5)])
    dt = w.dt
    vel = np.diff(traj[:, 0, :2], axis=0) / dt
    assert vel[-40:].mean(axis=0) == pytest.approx(v, rel=0.01)
    assert np.allclose(traj[:, 0, 2], heading, atol=1e-9)               # it never turns
    assert np.allclose(traj[:, 1], [2.0, 2.0, 0.0], atol=1e-9)          # nor moves unbidden
    # each axis's drive is the two motors' force at the floor, 2τ/r: the top acceleration of the
    # differential drive; its fastest axis reaches 90 % no sooner than that allows
    b = KHEPERA2
    a_max = 2 * b.wheel_torque / (b.wheel_radius * b.mass)
    axis = int(np.argmax(np.abs(v)))
    rise = (np.argmax(np.abs(vel[:, axis]) >= 0.9 * abs(v[axis])) + 1) * dt
    assert 0.9 * abs(v[axis]) / a_max <= rise + dt <= 0.9 * abs(v[axis]) / a_max + 0.05


def test_point_robots_pushed_together_touch_and_do_not_pass() -> None:
    w = _point_world([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])
    w.pending = np.array([[0.1, 0.0], [-0.1, 0.0]])
    traj = np.concatenate([w.advance() for _ in range(10)])
    touching = np.concatenate([pairs[:, 0, 1] for _, pairs, _ in w.contacts()])
    assert np.isfinite(touching).any()
    assert np.hypot(*(traj[:, 0, :2] - traj[:, 1, :2]).T).min() > 2 * 0.04 - 2e-3


def test_a_model_mujoco_cannot_build_is_refused_with_the_mission() -> None:
    from nsbcontrol.errors import MissionError
    from nsbcontrol.registry import ROBOTS
    from nsbcontrol.robots import PointRobot, RobotModel
    from nsbcontrol.robots.point import PointOverrides

    class Hovercraft(RobotModel):          # a plug-in's model: no wheels, not the point model
        kind, body_radius = "hovercraft_test", 0.04
        control_points = PointRobot.control_points
        command = PointRobot.command
        integrate = PointRobot.integrate

    ROBOTS.add("hovercraft_test", PointOverrides, lambda spec: Hovercraft(), Hovercraft)
    try:
        m = load_example("circle_100").with_changes({"robots.model": "hovercraft_test"})
        with pytest.raises(MissionError, match=r"world.*'hovercraft_test'.*pick world: kinematic"):
            m.with_changes({"world": "mujoco"})
    finally:
        ROBOTS.remove("hovercraft_test")


def test_a_contact_is_held_until_its_bodies_have_been_apart_for_apart_across_blocks() -> None:
    """The block-at-once bookkeeping against the rule stepped through one step at a time: a pair
    in contact reports its depth while it touches, 0 while it has been apart for at most APART,
    then nothing; a hold carries from one control period's block into the next."""
    from nsbcontrol.sim.physics import APART

    world = _world([[0.3, 0.3, 0.0], [0.6, 0.3, 0.0]], [Segment((0.0, 0.6), (1.0, 0.6))])
    apart = round(APART / world.dt)
    g_robot = [int(np.flatnonzero(world.geom_robot == i)[0]) for i in range(world.n)]
    g_wall = int(np.flatnonzero(world.geom_obstacle == 0)[0])
    rng = np.random.default_rng(4)
    S, blocks = 8, 12
    touches = rng.random((S * blocks, 2)) < 0.12          # robot pair, robot 1 and the wall
    held = [-1, -1]
    for b in range(blocks):
        seen = []
        for s in range(S):
            g1, g2, dist = [], [], []
            if touches[b * S + s, 0]:
                g1.append(g_robot[0]), g2.append(g_robot[1]), dist.append(-0.001 * (s + 1))
            if touches[b * S + s, 1]:
                g1.append(g_wall), g2.append(g_robot[1]), dist.append(-0.002)
            if g1:
                seen.append((s, np.array(g1), np.array(g2), np.array(dist)))
        pairs, walls = world._held(S, world.n, 1, seen)
        for s in range(S):
            for k, (got, depth) in enumerate(((pairs[s, 0, 1], 0.001 * (s + 1)), (walls[s, 1, 0], 0.002))):
                if touches[b * S + s, k]:
                    held[k] = 0
                elif held[k] >= 0:
                    held[k] = held[k] + 1 if held[k] < apart else -1
                want = np.nan if held[k] < 0 else (depth if held[k] == 0 else 0.0)
                np.testing.assert_equal(got, want, err_msg=f"block {b} step {s} pair {k}")
        assert np.isnan(pairs[:, 1, 0]).all() and np.isnan(walls[:, 0, 0]).all()     # nobody else
