"""The simulator: closed-form runs, multi-rate timing, events, reproducibility and the paper's mission."""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol.mission import example_names, load_example, parse_mission
from nsbcontrol.sim import simulate


def _mission(**changes):  # type: ignore[no-untyped-def]
    base = {
        "duration": 4.0, "seed": 3,
        "timing": {"physics_step": 0.2, "measurement_period": 0.2, "control_period": 0.2},
        "robots": {"model": "point", "count": 1, "initial": {"poses": [[0.1, -0.3]]}},
        "sensing": {"noise": {"kind": "none"}},
        "tasks": [{"barycenter": {"target": [1.0, 0.5], "gain": 0.8}}],
    }
    for k, v in changes.items():
        base[k] = v
    return parse_mission(base)


def test_one_robot_barycenter_is_the_discretised_exponential() -> None:
    """p_k = p_d + (p_0 − p_d)(1 − λT)^k: explicit Euler of ṗ = λ(p_d − p)."""
    res = simulate(_mission())
    k = np.arange(len(res.log.t))
    p0, pd = np.array([0.1, -0.3]), np.array([1.0, 0.5])
    expected = pd + (p0 - pd) * (1 - 0.8 * 0.2) ** k[:, None]
    np.testing.assert_allclose(res.log.pose[:, 0, :2], expected, atol=1e-12)
    np.testing.assert_allclose(res.log.t, 0.2 * k)
    # with a fine physics step the run approaches the continuous solution e^{−λt}
    fine = simulate(_mission(timing={"physics_step": 0.001, "measurement_period": 0.001,
                                     "control_period": 0.001}, duration=2.0))
    t = fine.log.t
    np.testing.assert_allclose(fine.log.pose[:, 0, :2], pd + (p0 - pd) * np.exp(-0.8 * t)[:, None], atol=1e-3)


def test_controller_uses_the_latest_measurement() -> None:
    """Measurements every 60 ms, control every 200 ms: the step at 0.2 s sees the pose of 0.18 s."""
    m = _mission(timing={"physics_step": 0.005, "measurement_period": 0.06, "control_period": 0.2})
    res = simulate(m)
    v0 = 0.8 * (np.array([1.0, 0.5]) - np.array([0.1, -0.3]))     # first command, from the exact pose
    np.testing.assert_allclose(res.log.measured[1, 0, :2], [0.1, -0.3] + 0.18 * v0, atol=1e-12)
    np.testing.assert_allclose(res.log.pose[1, 0, :2], [0.1, -0.3] + 0.2 * v0, atol=1e-12)
    np.testing.assert_allclose(res.log.u[1, 0], 0.8 * (np.array([1.0, 0.5]) - res.log.measured[1, 0, :2]))


def test_command_latency_delays_the_new_command() -> None:
    m = _mission(timing={"physics_step": 0.01, "measurement_period": 0.2, "control_period": 0.2,
                         "command_latency": 0.05})
    res = simulate(m)
    v0 = res.log.u[0, 0]
    # first period: 5 steps of the initial zero command, then 15 of v0
    np.testing.assert_allclose(res.log.pose[1, 0, :2], [0.1, -0.3] + 0.15 * v0, atol=1e-12)


def test_noise_is_bounded_and_seeded() -> None:
    m = _mission(sensing={"noise": {"kind": "uniform", "position": 0.005, "heading_deg": 1.0}})
    a, b = simulate(m), simulate(m)
    err = a.log.measured - a.log.pose
    assert np.abs(err[1:, :, :2]).max() <= 0.005 + 1e-12
    assert np.abs(err[1:, :, :2]).max() > 0.003
    assert a.log.table().equals(b.log.table())
    c = simulate(m.model_copy(update={"seed": 4}))
    assert not np.array_equal(a.log.measured, c.log.measured)
    rng_run = simulate(m, rng=np.random.default_rng(3))     # same seed passed as a Generator
    assert rng_run.log.table().equals(a.log.table())


def test_paper_mission_is_reproducible_bit_for_bit() -> None:
    m = load_example("paper").model_copy(update={"duration": 8.0})
    a, b = simulate(m), simulate(m)
    assert a.log.table().equals(b.log.table())
    assert a.summary.initial_poses == b.summary.initial_poses


def test_paper_mission_default_seed() -> None:
    """The issue's criteria: both formations reached in time, no contact, a robot avoids the segment."""
    res = simulate(load_example("paper"))
    s = res.summary
    first, second = s.phases
    assert first.reached_at is not None and first.reached_at <= 25.0
    assert second.start == 50.0 and second.settling_time is not None and second.settling_time <= 30.0
    assert s.contacts.count == 0
    segment = [a for a in s.avoidance if a.source == "obstacle" and a.index == 0]
    assert segment and max(a.time for a in segment) >= 1.0
    assert s.final_errors["rigid_formation"] < 0.02 and s.final_errors["barycenter"] < 0.02
    # the initial configuration is random but collision-free, in the region
    p = np.array(s.initial_poses)
    assert np.all((p[:, 0] >= 0.2) & (p[:, 0] <= 1.4) & (p[:, 1] >= 0.2) & (p[:, 1] <= 0.7))
    d = np.hypot(*(p[:, None, :2] - p[None, :, :2]).transpose(2, 0, 1))
    assert d[np.triu_indices(5, 1)].min() >= 0.2


def test_random_starts_keep_clear_of_the_obstacles() -> None:
    """Random initial positions are drawn where no robot starts on an obstacle: every centre at
    least half the spacing from each one, as from its neighbours' midpoint (a region that covers a
    disc and crosses a segment), with the spacing between robots kept."""
    from nsbcontrol.mission.build import initial_poses

    m = parse_mission({
        "duration": 5.0, "seed": 4,
        "robots": {"model": "point", "count": 40,
                   "initial": {"random": {"region": [[0.0, 0.0], [2.0, 2.0]], "min_spacing": 0.2}}},
        "obstacles": [{"circle": {"center": [1.0, 1.0], "radius": 0.5}}, {"segment": [[0.0, 0.3], [2.0, 0.3]]}],
        "tasks": [{"barycenter": {"target": [1.0, 1.0]}}]})
    for seed in range(5):
        p = initial_poses(m, np.random.default_rng(seed))[:, :2]
        assert np.hypot(*(p - [1.0, 1.0]).T).min() >= 0.5 + 0.1
        assert np.abs(p[:, 1] - 0.3).min() >= 0.1
        d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
        assert d[np.triu_indices(40, 1)].min() >= 0.2


def test_random_starts_are_the_one_candidate_at_a_time_rejection_sampling() -> None:
    """The start drawn in batches is, bit for bit, uniform rejection sampling drawing one
    candidate at a time (here written out), and leaves the generator where that leaves it: the
    headings drawn next, and whatever the caller draws after, are the same."""
    from nsbcontrol.mission.build import initial_poses

    m = parse_mission({
        "duration": 5.0, "seed": 4,
        "robots": {"model": "point", "count": 60,
                   "initial": {"random": {"region": [[0.0, 0.0], [2.0, 2.0]], "min_spacing": 0.18}}},
        "obstacles": [{"circle": {"center": [1.0, 1.0], "radius": 0.5}}],
        "tasks": [{"barycenter": {"target": [1.0, 1.0]}}]})
    for seed in range(3):
        rng = np.random.default_rng(seed)
        pts: list[np.ndarray] = []
        rejected = 0
        while len(pts) < 60:
            q = rng.uniform((0.0, 0.0), (2.0, 2.0))
            on_disc = np.hypot(*(q - 1.0)) - 0.5 < 0.09
            if on_disc or (pts and np.hypot(*(np.array(pts) - q).T).min() < 0.18):
                rejected += 1
                continue
            pts.append(q)
        expected = np.column_stack([pts, rng.uniform(-np.pi, np.pi, 60)])
        got_rng = np.random.default_rng(seed)
        np.testing.assert_array_equal(initial_poses(m, got_rng), expected)
        assert got_rng.random() == rng.random()
        assert rejected > 60                         # the batches hold many rejected candidates


def test_failure_event() -> None:
    """A failed robot stops where it is, the shape is re-spread over the rest, the rest avoid it."""
    m = parse_mission({
        "duration": 30.0, "seed": 1,
        "robots": {"model": "point", "count": 4, "initial": {"poses": [[0, 0], [0.4, 0], [0.8, 0], [1.2, 0]]}},
        "sensing": {"noise": {"kind": "none"}},
        "tasks": [{"obstacle_avoidance": {"safety_distance": 0.16, "avoid_robots": True}},
                  {"barycenter": {"target": [0.6, 0.3]}},
                  {"rigid_formation": {"shape": {"line": {"spacing": 0.3}}}}],
        "events": [{"at": 5.0, "failure": {"robot": 1}}],
    })
    res = simulate(m)
    log = res.log
    after = log.t >= 5.0
    stopped = log.pose[after, 1, :2]
    np.testing.assert_allclose(stopped - stopped[0], 0.0, atol=1e-12)
    assert log.failed[after, 1].all() and not log.failed[~after].any()
    assert len(res.summary.phases) == 2 and res.summary.phases[1].event == "failure"
    # three robots left on a re-spread line (0.3 m apart) around the target
    final = log.pose[-1, [0, 2, 3], :2]
    np.testing.assert_allclose(final.mean(axis=0), [0.6, 0.3], atol=0.02)
    gaps = np.sort(np.linalg.norm(final[:, None] - final[None], axis=2)[np.triu_indices(3, 1)])
    np.testing.assert_allclose(gaps, [0.3, 0.3, 0.6], atol=0.03)
    assert res.summary.failed == [1]


def test_waypoints_feed_forward_tracks_a_moving_target() -> None:
    """A ramp target with its slope as feed-forward is tracked with zero lag once converged."""
    m = _mission(duration=10.0, events=[{"at": 0.0, "barycenter": {"waypoints": [[0, 1.0, 0.5], [10, 2.0, 0.5]]}}],
                 timing={"physics_step": 0.01, "measurement_period": 0.01, "control_period": 0.01})
    res = simulate(m)
    t = res.log.t
    target_x = 1.0 + 0.1 * t
    # without feed-forward a ramp leaves a steady lag of rate/λ = 0.125 m; with it, the lag decays
    assert abs(res.log.pose[-1, 0, 0] - target_x[-1]) < 1e-3


def test_gain_and_priority_events() -> None:
    m = _mission(duration=2.0, events=[{"at": 1.0, "gain": {"task": "barycenter", "gain": 2.0}}])
    res = simulate(m)
    j = int(np.searchsorted(res.log.t, 1.0))
    np.testing.assert_allclose(res.log.u[j, 0], 2.0 * (np.array([1.0, 0.5]) - res.log.measured[j, 0, :2]))
    pm = load_example("paper").model_copy(update={"duration": 2.0})
    d = pm.model_dump()
    d["events"] = [{"at": 1.0, "priorities": ["barycenter", "obstacle_avoidance", "rigid_formation"]}]
    assert len(simulate(parse_mission(d)).summary.phases) == 2


def test_reference_feedback_mode_runs() -> None:
    m = _mission(sensing={"noise": {"kind": "none"}, "feedback": "reference"}, duration=10.0)
    res = simulate(m)
    np.testing.assert_allclose(res.log.pose[-1, 0, :2], [1.0, 0.5], atol=0.02)


@pytest.mark.parametrize("name", example_names())
def test_every_shipped_mission_runs_a_few_steps(name: str) -> None:
    m = load_example(name)
    short = min(m.duration, 2.0)
    res = simulate(m.model_copy(update={"duration": short,
                                        "events": [e for e in m.events if e.at is None or e.at <= short]}))
    assert np.all(np.isfinite(res.log.pose))
    assert res.log.table().num_rows == len(res.log.t) * m.robots.count


def test_obstacle_task_error_is_logged() -> None:
    """σ̃_o = d − σ_o of the active obstacle task, per robot; NaN while none is active."""
    m = _mission(robots={"model": "point", "count": 1, "initial": {"poses": [[0.1, 0.0]]}},
                 obstacles=[{"point": [0.0, 0.0]}],
                 tasks=[{"obstacle_avoidance": {"safety_distance": 0.16, "activation": "distance"}},
                        {"barycenter": {"target": [-1.0, 0.0]}}])
    log = simulate(m).log
    obstacle_error = log.levels["obstacle_avoidance"].robot_error
    assert obstacle_error[0, 0] == pytest.approx(0.16 - 0.1)
    dist = np.hypot(log.measured[:, 0, 0], log.measured[:, 0, 1])
    active = dist < 0.16
    np.testing.assert_allclose(obstacle_error[active, 0], 0.16 - dist[active], atol=1e-12)
    far = simulate(_mission(obstacles=[{"point": [5.0, 5.0]}],
                            tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [1.0, 0.5]}}])).log
    assert np.isnan(far.levels["obstacle_avoidance"].robot_error).all()
    assert (far.levels["obstacle_avoidance"].error == 0).all()      # a set-based task that never acted


def test_a_phase_s_mean_errors_average_its_worst_robot_error_and_the_barycenter_s_over_its_steps() -> None:
    from nsbcontrol.studies.runner import metrics_row

    r = simulate(load_example("paper").model_copy(update={"duration": 60.0}))    # the inversion at 50 s
    assert len(r.summary.phases) == 2
    form, bary = r.log.levels["rigid_formation"], r.log.levels["barycenter"]
    for k, ph in enumerate(r.summary.phases):
        steps = (r.log.t >= ph.start - 1e-9) & (r.log.t < ph.end - 1e-9)
        # the formation's: its farthest robot from its slot, on the true poses, step by step
        worst = np.max(form.true_robot_error[steps], axis=1)
        assert ph.mean_errors["rigid_formation"] == pytest.approx(worst.sum() / steps.sum(), rel=1e-12)
        assert ph.mean_errors["barycenter"] == pytest.approx(bary.true_error[steps].mean(), rel=1e-12)
        assert metrics_row(r)[f"phase{k}_mean_error.rigid_formation"] == ph.mean_errors["rigid_formation"]
    # the inversion's 10 s are mostly spent re-forming; phase 0 holds its formation for half its 50 s
    assert r.summary.phases[1].mean_errors["rigid_formation"] > r.summary.phases[0].mean_errors["rigid_formation"] > 0
