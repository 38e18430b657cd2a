"""The safe law: the barrier against an independent QP, its invariant, and adversarial missions that try
to make bodies touch or trap a robot; the paper's law one switch away, unchanged."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.optimize import minimize

from nsbcontrol import compose, formations
from nsbcontrol.control.safe.barrier import BodyBarrier, active_set, meet_rows
from nsbcontrol.control.safe.check import noise_margin
from nsbcontrol.mission import load_example, parse_mission
from nsbcontrol.obstacles import Segment
from nsbcontrol.robots import khepera2
from nsbcontrol.sim import simulate
from nsbcontrol.tasks import Barycenter, RigidFormation


def _project(w: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    S = active_set(w, A, b)
    return meet_rows(A[S], b[S], w) if len(S) else w


def test_projection_equals_an_independent_qp() -> None:
    """min ‖u − w‖² s.t. aₖᵀu ≥ bₖ: the 2-D active set against SciPy's SLSQP."""
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(300):
        k = int(rng.integers(1, 5))
        ang = rng.uniform(0, 2 * np.pi, k)
        A = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        b = rng.uniform(-0.3, 0.05, k)
        w = rng.normal(0, 0.3, 2)
        u = _project(w, A, b)
        ref = minimize(lambda x, w=w: float((x - w) @ (x - w)), np.zeros(2), jac=lambda x, w=w: 2 * (x - w),
                       constraints=[{"type": "ineq", "fun": lambda x, j=j, A=A, b=b: A[j] @ x - b[j]}
                                    for j in range(k)],
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 200})
        if not ref.success or np.any(A @ ref.x < b - 1e-7):
            continue                  # infeasible sets are checked below
        np.testing.assert_allclose(u, ref.x, atol=1e-5)
        checked += 1
    assert checked > 200


def test_squeezed_constraints_violate_least() -> None:
    """Two opposite demands to move away that cannot both hold: the least-squares compromise."""
    A, b = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([0.1, 0.1])
    np.testing.assert_allclose(_project(np.array([0.0, 0.2]), A, b), [0.0, 0.2], atol=1e-12)


def _scene(rng: np.random.Generator, seg: Segment, r: float, m: float, size: float = 0.6) -> np.ndarray | None:
    n = int(rng.integers(2, 7))
    c = rng.uniform(0.6 - size, 0.6, (n, 2))
    d = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    if d.min() < 2 * r + m or (np.abs(c[:, 1] - 0.5) < r + m).any():
        return None                                       # start safe
    return c


def test_barrier_keeps_every_pair_within_its_allowance() -> None:
    """After the barrier level, each pair's closing speed along the line of centres is at most
    (σ − 2r − m)/T (each robot takes half), and each obstacle's at most (σ − r − m)/T."""
    rng = np.random.default_rng(3)
    model = khepera2()
    seg = Segment((0.0, 0.5), (0.6, 0.5))
    m, T = noise_margin("uniform", 0.005), 0.2
    r = model.body_radius
    barrier = BodyBarrier(r, m, T, (seg,), max_speed=0.2)
    checked = 0
    while checked < 100:
        c = _scene(rng, seg, r, m)
        if c is None:
            continue
        n = len(c)
        checked += 1
        out = barrier.level(c, 0.0, rng.normal(0, 0.2, 2 * n)).output.reshape(n, 2)
        d = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1))
        for i in range(n):
            for j in range(i + 1, n):
                rhat = (c[i] - c[j]) / d[i, j]
                closing = -(rhat @ out[i] - rhat @ out[j])
                assert closing <= (d[i, j] - 2 * r - m) / T + 1e-9
            od = seg.distance(c[i:i + 1])
            assert -(od.normal[0] @ out[i]) <= (od.distance[0] - r - m) / T + 1e-9


def test_the_command_check_predicts_the_wheels_lag() -> None:
    """A robot at 0.2 m/s heading for a wall 6 cm of clearance away: with a 0.3 s wheel lag, a zero
    command still coasts it about 0.2 · 0.3 (1 − e^(−T/0.3)) ≈ 3 cm in the period — into the
    margin — which the check sees only when it starts the wheels from what they run now."""
    from nsbcontrol.control.safe.check import SafetyLayer
    from nsbcontrol.robots import Command

    model = khepera2(wheel_lag=0.3)
    r = model.body_radius
    m = noise_margin("uniform", 0.005)
    wall = Segment((0.0 + r + m + 0.025, -1.0), (0.0 + r + m + 0.025, 1.0))     # 2.5 cm beyond the margin
    layer = SafetyLayer((wall,), model, 0.2, m, avoid_robots=False)
    poses = np.array([[0.0, 0.0, 0.0]])
    zero = Command(np.zeros((1, 2)), np.zeros(1), np.zeros(1), None, np.zeros(1, bool), np.zeros(1, bool))
    running = np.full((1, 2), 0.2)                                            # both wheels at 0.2 m/s
    assert not layer.unsafe(poses, zero)[0]                                   # an instant stop is safe
    assert layer.unsafe(poses, zero, running)[0]                              # the coasting wheels are not


def test_the_command_check_of_a_large_team_follows_only_robots_that_can_reach_an_obstacle() -> None:
    """From 64 robots on, only the robots whose predicted path can reach an obstacle are followed
    along it; the check judges (and slows) every robot as following all of them does."""
    from nsbcontrol.control.safe.check import SafetyLayer
    from nsbcontrol.obstacles import Circle

    rng = np.random.default_rng(12)
    model = khepera2()
    n = 150
    obstacles = (Segment((0.0, 1.0), (2.0, 1.0)), Circle((1.0, 0.4), 0.1))
    poses = np.c_[rng.uniform(0, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    cmd = model.command(poses, rng.uniform(-0.2, 0.2, (n, 2)))
    m = noise_margin("uniform", 0.005)
    for robots in (False, True):     # the obstacles alone, then with the robot pairs
        near = SafetyLayer(obstacles, model, 0.2, m, avoid_robots=robots)
        every = SafetyLayer(obstacles, model, 0.2, m, avoid_robots=robots, all_obstacle_samples_below=n + 1)
        assert n >= near.all_obstacle_samples_below
        bad = every.unsafe(poses, cmd)
        np.testing.assert_array_equal(near.unsafe(poses, cmd), bad)
        assert bad.sum() > 3        # some robots are about to touch, so the case means something
        np.testing.assert_array_equal(near.check(poses, cmd).actuators, every.check(poses, cmd).actuators)


def test_barrier_active_sets_skip_only_vehicles_that_need_none() -> None:
    """active_sets tests every vehicle's rows at once and solves only where some row may bind; the
    sets equal solving every vehicle with rows, including demands that put a row right at its
    bound (within active_set's tolerance)."""
    rng = np.random.default_rng(21)
    barrier = BodyBarrier(0.04, 0.01, 0.2, (Segment((0.0, 0.6), (1.0, 0.6)),), max_speed=0.3)
    p = rng.uniform(0, 0.6, (40, 2))
    w = rng.uniform(-0.3, 0.3, (40, 2))
    rows, sets = barrier.active_sets(p, w)
    k = int(np.flatnonzero(np.bincount(rows.vehicle, minlength=40))[0])
    lo = int(np.searchsorted(rows.vehicle, k))       # move vehicle k's first row onto its bound
    a, b = rows.a[lo], rows.b[lo]
    w[k] += (b - a @ w[k] - 5e-11) * a
    rows, sets = barrier.active_sets(p, w)
    starts = np.searchsorted(rows.vehicle, np.arange(41))
    solved = 0
    for i in range(40):
        if starts[i + 1] > starts[i]:
            expect = starts[i] + active_set(w[i], rows.a[starts[i]:starts[i + 1]], rows.b[starts[i]:starts[i + 1]])
            np.testing.assert_array_equal(sets[i], expect)
            solved += len(expect) > 0
        else:
            assert len(sets[i]) == 0
    assert solved > 2


@pytest.mark.parametrize("name", ["circle_100", "narrow_passage"])
def test_the_escape_looks_only_where_it_can_act(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The escape screens the obstacle task's candidates in one pass before its per-vehicle rules;
    a run equals one where every candidate goes through those rules (robots pressed together in
    circle_100, a trap in narrow_passage)."""
    from nsbcontrol.control.safe.escape import Escape

    m = load_example(name)
    if name == "circle_100":        # robot i on slot i: the ways cross and the robots press together
        m = m.with_changes({"tasks.2.rigid_formation.assign": "fixed"})
    screened = simulate(m)
    monkeypatch.setattr(Escape, "_worth_a_look", lambda self, w, vehicle, *rest: np.arange(len(vehicle)))
    np.testing.assert_array_equal(simulate(m).log.pose, screened.log.pose)


def test_barrier_level_is_eq6_with_its_active_set() -> None:
    """In a stack, the barrier's closed-form level (per-vehicle active sets) gives what the dense
    path's explicit SVD nesting of the same active sets as equality levels gives, and its report
    is consistent: output = own velocity + projection of the lower levels' (eq. 6)."""
    rng = np.random.default_rng(4)
    model = khepera2()
    seg = Segment((0.0, 0.5), (0.6, 0.5))
    m, T = noise_margin("uniform", 0.005), 0.2
    r = model.body_radius
    acted = 0
    for _ in range(200):
        c = _scene(rng, seg, r, m, size=0.3)
        if c is None:
            continue
        barrier = BodyBarrier(r, m, T, (seg,), max_speed=0.2)
        stack = [barrier, Barycenter(rng.uniform(0, 0.6, 2), gain=2.0),
                 RigidFormation(formations.line(len(c), 0.3, float(rng.uniform(0, 3))))]
        fast = compose(stack, c, path="fast")
        dense = compose(stack, c, path="dense")
        np.testing.assert_allclose(fast.velocity, dense.velocity, atol=1e-10)
        below = compose(stack[1:], c, path="fast").velocity.reshape(-1)
        lvl = barrier.level(c, 0.0, below)
        np.testing.assert_allclose(lvl.output, lvl.details.velocity + lvl.details.project(below), atol=1e-12)
        np.testing.assert_allclose(lvl.output, fast.velocity.reshape(-1), atol=1e-12)
        acted += int(not np.allclose(fast.velocity.reshape(-1), barrier.demand(c, below.reshape(-1))))
    assert acted > 10


def _mission(**over: Any) -> Any:
    base: dict[str, Any] = {
        "duration": 30.0, "seed": 1,
        "robots": {"model": "khepera2", "count": 2,
                   "overrides": {"heading_controller": "point_ahead", "look_ahead": 0.04},
                   "initial": {"poses": [[0.0, 0.0, 0.0], [0.30, 0.0, 180.0]]}},
        "tasks": [{"obstacle_avoidance": {"safety_distance": 0.16, "gain": 0.5}},
                  {"barycenter": {"target": [0.15, 0.0]}},
                  {"rigid_formation": {"shape": {"offsets": [[0.2, 0.0], [-0.2, 0.0]]}}}],
    }
    base.update(over)
    return parse_mission(base)


def _law(m: Any, law: str) -> Any:
    return m.model_copy(update={"controller": m.controller.model_copy(update={"law": law})})


BACK_TO_BACK = _mission(
    robots={"model": "khepera2", "count": 2, "overrides": {"heading_controller": "point_ahead", "look_ahead": 0.04},
            "initial": {"poses": [[0.0, 0.0, 180.0], [0.12, 0.0, 0.0]]}},
    tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.06, 0.0]}},
           {"rigid_formation": {"shape": {"offsets": [[0.25, 0.0], [-0.25, 0.0]]}}}])

ADVERSARIAL = {
    # two robots facing each other, their slots swapped: they must pass each other at full speed
    "head-on swap": _mission(),
    # back to back, slots swapped: the look-ahead points are 8 cm farther apart than the bodies
    "back-to-back swap": BACK_TO_BACK,
    # the middle robot squeezed between two robots driven at it and a segment just above it
    "squeezed against a segment": _mission(
        robots={"model": "khepera2", "count": 3, "initial": {"poses": [[-0.14, 0.0, 0.0], [0.0, 0.1, 90.0],
                                                                       [0.14, 0.0, 180.0]]}},
        obstacles=[{"segment": [[-0.5, 0.2], [0.5, 0.2]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.0, 0.15]}},
               {"rigid_formation": {"shape": {"offsets": [[0.01, 0.0], [0.0, 0.02], [-0.01, 0.0]]}}}]),
    # a corridor narrower than 2d, driven through
    "between two segments": _mission(
        duration=25.0,
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[-0.6, 0.0, 0.0]]}},
        obstacles=[{"segment": [[-0.3, 0.11], [0.3, 0.11]]}, {"segment": [[-0.3, -0.11], [0.3, -0.11]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.7, 0.0]}}]),
    # ten robots released in a tight cluster, asked for a line through it
    "tight cluster of ten": _mission(
        robots={"model": "khepera2", "count": 10,
                "initial": {"random": {"region": [[0.0, 0.0], [0.45, 0.35]], "min_spacing": 0.1}}},
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.2, 0.2]}},
               {"rigid_formation": {"shape": {"line": {"spacing": 0.2, "angle_deg": 90}}}}]),
    # the same pairs with noise at twice the paper's bound, and with a command latency
    "head-on, noise 1 cm": _mission(sensing={"noise": {"kind": "uniform", "position": 0.01}}),
    "back-to-back, 50 ms latency": BACK_TO_BACK.model_copy(update={
        "timing": BACK_TO_BACK.timing.model_copy(update={"command_latency": 0.05})}),
}


@pytest.mark.parametrize("name", list(ADVERSARIAL))
def test_adversarial_cases_end_without_contact(name: str) -> None:
    m = ADVERSARIAL[name]
    for seed in range(3):
        s = simulate(m.model_copy(update={"seed": seed})).summary
        assert s.contacts.count == 0, (name, seed, s.contacts)


def test_back_to_back_swap_touches_under_the_papers_law() -> None:
    """The back-to-back case makes the paper's law touch (its obstacle task keeps the look-ahead
    points apart, not the bodies): the cases do attack the invariant."""
    touched = [simulate(_law(BACK_TO_BACK, "paper").model_copy(update={"seed": s})).summary.contacts.count
               for s in range(3)]
    assert all(c > 0 for c in touched)


#: Seeds of the paper's mission that failed under its own law in a 1000-seed study: the deepest
#: contacts (62, 14, 536) and robots trapped in front of the segment (13, 22).
PAPER_FAILURES = {62: "contact", 14: "contact", 536: "contact", 13: "phase 0 not reached",
                  22: "phase 0 not reached"}


@pytest.mark.parametrize("seed", list(PAPER_FAILURES))
def test_paper_runs_that_failed_under_its_law_succeed(seed: int) -> None:
    m = load_example("paper").model_copy(update={"seed": seed})
    ok_paper, why = simulate(_law(m, "paper")).summary.judge(m)
    assert not ok_paper and PAPER_FAILURES[seed] in why
    s = simulate(m).summary
    assert s.judge(m) == (True, "") and s.contacts.count == 0


TRAPS = {
    "slot behind a flat segment": dict(
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[0.0, 0.0, 90.0]]}},
        obstacles=[{"segment": [[-0.3, 0.4], [0.3, 0.4]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.0, 0.8]}}]),
    "slot behind a wide wall, off centre": dict(
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[0.1, 0.0, 90.0]]}},
        obstacles=[{"polygon": [[-0.5, 0.4], [0.5, 0.4], [0.5, 0.45], [-0.5, 0.45]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.1, 0.9]}}]),
}


@pytest.mark.parametrize("name", list(TRAPS))
def test_traps_are_escaped_and_the_paper_law_stays_in_them(name: str) -> None:
    m = _mission(duration=60.0, **TRAPS[name])
    safe = simulate(m).summary
    paper = simulate(_law(m, "paper")).summary
    assert safe.phases[0].reached_at is not None and safe.contacts.count == 0
    assert paper.phases[0].reached_at is None and paper.final_errors["barycenter"] > 0.2


#: Concave obstacles: a cup around the robot's goal direction, the inner corner of an L approached
#: along its bisector, the inside of a ∧. The escape follows the boundary out (a corner escape
#: goes against the demand's sideways part) and is released only where the way is open.
CONCAVE = {
    "inside a cup": dict(
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[0.0, 0.0, 90.0]]}},
        obstacles=[{"polygon": [[-0.3, 0.1], [-0.3, 0.5], [0.3, 0.5], [0.3, 0.1], [0.25, 0.1], [0.25, 0.45],
                                [-0.25, 0.45], [-0.25, 0.1]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.0, 0.9]}}]),
    "inner corner of an L": dict(
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[0.0, 0.0, 45.0]]}},
        obstacles=[{"polyline": [[-0.2, 0.4], [0.4, 0.4], [0.4, -0.2]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.8, 0.8]}}]),
    "inside a wedge": dict(
        robots={"model": "khepera2", "count": 1, "initial": {"poses": [[0.0, 0.0, 90.0]]}},
        obstacles=[{"polyline": [[-0.35, 0.1], [0.0, 0.45], [0.35, 0.1]]}],
        tasks=[{"obstacle_avoidance": {}}, {"barycenter": {"target": [0.0, 0.9]}}]),
}


@pytest.mark.parametrize("name", list(CONCAVE))
def test_concave_obstacles_are_left_and_the_paper_law_fails_in_them(name: str) -> None:
    """The safe law reaches the goal behind a concave obstacle without contact from three starts;
    the paper's law either stays in it or pushes through it (a contact)."""
    for seed, (dx, dth) in enumerate([(0.0, 0.0), (0.06, -30.0), (-0.05, 40.0)]):
        spec = dict(CONCAVE[name])
        x, y, th = spec["robots"]["initial"]["poses"][0]  # type: ignore[index]
        spec["robots"] = {**spec["robots"], "initial": {"poses": [[x + dx, y, th + dth]]}}  # type: ignore[dict-item]
        m = _mission(duration=60.0, seed=seed, **spec)
        s = simulate(m).summary
        assert s.judge(m) == (True, ""), (name, seed, s.judge(m))
        assert s.final_errors["barycenter"] < 0.01
    paper = simulate(_law(_mission(duration=60.0, **CONCAVE[name]), "paper")).summary
    assert paper.contacts.count > 0 or paper.phases[0].reached_at is None


def test_the_papers_law_is_one_switch_away_and_unchanged() -> None:
    """controller.law = paper reproduces the paper mission's default run as recorded before the
    safe law existed: first formation at 12.2 s, the second settled 9.4 s after the inversion,
    closest robots 0.0905 m apart (3 and 4, t = 52.74 s), 19 intrusions, no contact."""
    s = simulate(_law(load_example("paper"), "paper")).summary
    assert s.phases[0].reached_at == pytest.approx(12.2) and s.phases[1].settling_time == pytest.approx(9.4)
    assert s.min_robot_distance is not None and s.min_robot_distance.robots == [3, 4]
    assert s.min_robot_distance.value == pytest.approx(0.0905145, abs=1e-6)
    assert s.min_robot_distance.t == pytest.approx(52.74)
    assert s.intrusions.count == 19 and s.contacts.count == 0


def test_the_escape_leaves_a_guided_robot_alone() -> None:
    """Two robots pushed head-on into a segment: the escape turns both along it; once robot 0 is
    exempt (guidance leads it), its demand is its own again and its latch is gone. An exempt
    robot still turns round another robot it is pushed into."""
    from nsbcontrol.control.safe.escape import Escape
    from nsbcontrol.tasks.obstacle_avoidance import ObstacleAvoidance

    wall = (Segment((-1.0, 0.5), (1.0, 0.5)),)
    escape = Escape()
    task = ObstacleAvoidance(wall, 0.16, 0.5, False, escape=escape, ids=np.arange(2))
    p = np.array([[-0.2, 0.37], [0.4, 0.37]])
    w = np.array([[0.0, 0.1], [0.0, 0.1]])                 # straight into the wall
    out = task.demand(p, w.reshape(-1)).reshape(-1, 2)
    assert set(escape.latched) == {0, 1} and np.all(np.abs(out[:, 0]) > 0.05)
    escape.exempt = frozenset({0})
    out = task.demand(p, w.reshape(-1)).reshape(-1, 2)
    assert set(escape.latched) == {1}
    np.testing.assert_array_equal(out[0], w[0])
    assert abs(out[1, 0]) > 0.05
    robots = Escape(exempt=frozenset({0}))
    pair = ObstacleAvoidance((), 0.16, 0.5, True, escape=robots, ids=np.arange(2))
    q = np.array([[0.0, 0.0], [0.0, 0.14]])
    out = pair.demand(q, np.array([[0.0, 0.1], [0.0, -0.1]]).reshape(-1)).reshape(-1, 2)
    assert robots.latched[0][0] == 1 and abs(out[0, 0]) > 0.05          # round robot 1
