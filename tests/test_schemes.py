"""The controller schemes NSB is compared with (weighted, competitive, CBF-QP, ORCA) on cases with known answers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsbcontrol import compose, nsb_velocity
from nsbcontrol.mission import parse_mission
from nsbcontrol.registry import SCHEMES
from nsbcontrol.schemes import SchemeContext, build_scheme
from nsbcontrol.sim import simulate
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation

from .test_missions import nsb

SCHEME_NAMES = ["nsb", "weighted", "competitive", "cbf_qp", "orca"]
D, LAMBDA_O, MAX_SPEED, T = 0.16, 0.5, 0.3, 0.1


def _mission(scheme: str, tasks: list[dict[str, Any]], poses: list[list[float]],
             obstacles: list[dict[str, Any]] | None = None, duration: float = 12.0) -> Any:
    return parse_mission({
        "duration": duration, "seed": 1,
        "timing": {"physics_step": 0.01, "measurement_period": T, "control_period": T},
        "robots": {"model": "point", "count": len(poses),
                   "overrides": {"body_radius": 0.04, "max_speed": MAX_SPEED},
                   "initial": {"poses": poses}},
        "sensing": {"noise": {"kind": "none"}},
        "obstacles": obstacles or [],
        "controller": {"scheme": scheme},
        "tasks": tasks,
    })


def _head_on(scheme: str, formation_gain: float) -> Any:
    """Two robots 1 m apart whose formation puts both at their barycenter (zero offsets)."""
    tasks = [{"obstacle_avoidance": {"safety_distance": D, "gain": LAMBDA_O, "avoid_robots": True}},
             {"barycenter": {"target": [0.0, 0.0], "gain": 1.0}},
             {"rigid_formation": {"shape": {"offsets": [[0.0, 0.0], [0.0, 0.0]]}, "gain": formation_gain}}]
    return simulate(_mission(scheme, tasks, [[-0.5, 0.0], [0.5, 0.0]]))


def _gap(res: Any) -> np.ndarray:
    xy = res.log.pose[:, :, :2]
    return np.asarray(np.hypot(*(xy[:, 0] - xy[:, 1]).T))


def test_weighted_is_driven_into_contact_where_its_closed_form_says() -> None:
    """Weighted sum on the axis: λ_f s/2 (formation, inwards) balances λ_o (d − s) (avoidance,
    outwards) at s* = λ_o d / (λ_o + λ_f/2): with λ_f = 5, 2.7 cm, deeper than the bodies' 8 cm."""
    lam_f = 5.0
    res = _head_on("weighted", lam_f)
    s_star = LAMBDA_O * D / (LAMBDA_O + lam_f / 2)
    assert _gap(res)[-1] == pytest.approx(s_star, abs=1e-6)
    assert s_star < 2 * 0.04 and res.summary.contacts.count >= 1


@pytest.mark.parametrize("scheme", ["cbf_qp", "orca", "nsb"])
def test_the_safe_schemes_keep_the_distance_head_on(scheme: str) -> None:
    """The barrier certificate keeps h = s² − d² ≥ 0 and ORCA keeps its agents (radius d/2) apart,
    so the pair never comes closer than d; NSB's safe law never lets the bodies touch."""
    res = _head_on(scheme, 5.0)
    gap = _gap(res)
    if scheme == "nsb":
        assert res.summary.contacts.count == 0 and gap.min() > 2 * 0.04
    else:
        assert gap.min() >= D - 2e-3, gap.min()
        # the formation still pulls them together: the gap closes towards d, ever more slowly
        # (the certificate's allowed closing γ h³ vanishes at h = 0)
        assert np.all(np.diff(gap) <= 1e-6) and gap[-1] < gap[0] - 0.5     # (ORCA: float32)


def test_competitive_overshoots_by_at_most_one_period() -> None:
    """Subsumption: inside d only the avoidance acts (pushing out), outside only the formation
    (pulling in at top speed): the pair dips below d by at most two robots' travel in one period."""
    gap = _gap(_head_on("competitive", 5.0))
    assert gap.min() >= D - 2 * MAX_SPEED * T - 1e-9
    assert gap[-40:].max() < D + 2 * MAX_SPEED * T + 1e-9    # it chatters about d, never settles away


@pytest.mark.parametrize("scheme", SCHEME_NAMES)
def test_one_robot_past_a_disc(scheme: str) -> None:
    """A robot crossing a disc on its way: CBF-QP and ORCA keep d from it, the competitive scheme
    enters by at most one period's travel, NSB touches nothing; every scheme stays finite."""
    tasks = [{"obstacle_avoidance": {"safety_distance": D, "gain": LAMBDA_O}},
             {"barycenter": {"target": [2.0, 0.0], "gain": 1.0}}]
    res = simulate(_mission(scheme, tasks, [[0.0, 0.0]], [{"circle": {"center": [1.0, 0.03], "radius": 0.2}}]))
    xy = res.log.pose[:, 0, :2]
    clearance = np.hypot(xy[:, 0] - 1.0, xy[:, 1] - 0.03) - 0.2
    assert np.all(np.isfinite(xy))
    if scheme in ("cbf_qp", "orca"):
        assert clearance.min() >= D - 2e-3, clearance.min()
    elif scheme == "competitive":
        assert clearance.min() >= D - MAX_SPEED * T - 1e-9
    elif scheme == "nsb":
        assert res.summary.contacts.count == 0


def _built(name: str) -> Any:
    return build_scheme(name, {}, SchemeContext(T, np.inf))


@pytest.mark.parametrize("scheme", ["weighted", "competitive", "cbf_qp", "orca"])
def test_without_anything_to_avoid_every_scheme_is_its_goal_behaviour(scheme: str) -> None:
    """Nothing within reach: CBF-QP and ORCA pass eq. (6) of the goal tasks through (ORCA in its
    single precision), the weighted scheme is the sum of the tasks' velocities and the competitive
    one the highest active goal task's; one robot alone gets the barycenter's velocity from all."""
    rng = np.random.default_rng(2)
    for n in (1, 3):
        p = rng.uniform(-0.2, 0.2, (n, 2)) + 10.0 * np.arange(n)[:, None]     # 10 m apart
        stack = [ObstacleAvoidance([], safety_distance=D, gain=LAMBDA_O, avoid_robots=True),
                 Barycenter((0.3, -0.2), gain=0.7),
                 RigidFormation(np.column_stack([np.arange(n) * 10.0 + 0.05, np.zeros(n)]), gain=0.4)]
        goal = stack[1:]
        u = np.asarray(_built(scheme).compose(stack, p, 0.0).velocity)
        v_b, v_f = (np.asarray(t.velocity(p, 0.0)).reshape(-1, 2) for t in goal)
        if scheme in ("cbf_qp", "orca"):
            np.testing.assert_allclose(u, nsb_velocity(goal, p), rtol=1e-6 if scheme == "orca" else 0,
                                       atol=1e-6 if scheme == "orca" else 1e-12)
        elif scheme == "weighted":
            np.testing.assert_allclose(u, v_b + v_f, atol=1e-12)
        else:
            np.testing.assert_allclose(u, v_b, atol=1e-12)
        if n == 1:
            np.testing.assert_allclose(u, v_b, atol=1e-6)


def test_reports_sum_to_the_velocity_and_follow_the_stack() -> None:
    """Each scheme reports every task of the stack; the contributions add up to its velocity."""
    rng = np.random.default_rng(5)
    p = rng.uniform(0, 0.4, (6, 2))
    stack = [ObstacleAvoidance([], safety_distance=D, gain=LAMBDA_O, avoid_robots=True),
             Barycenter((1.0, 1.0)), RigidFormation(np.column_stack([np.arange(6) * 0.3, np.zeros(6)]))]
    for name in ("weighted", "competitive", "cbf_qp", "orca"):
        r = _built(name).compose(stack, p, 0.0)
        assert [lv.name for lv in r.levels] == [t.name for t in stack]
        np.testing.assert_allclose(sum(lv.contribution for lv in r.levels), r.velocity, atol=1e-9)
    ref = compose(stack, p)
    assert [lv.name for lv in ref.levels] == [t.name for t in stack]


def test_every_scheme_is_registered_with_its_parameters() -> None:
    assert set(SCHEME_NAMES) <= set(SCHEMES.names())
    assert _built("cbf_qp").solver == "daqp"


@pytest.mark.parametrize(("controller", "expected"), [
    ({"scheme": "cbf_qp", "params": {"barrier_gain": -1}}, "controller.params.barrier_gain"),
    ({"scheme": "cbf"}, "did you mean 'cbf_qp'"),
    ({"scheme": "orca", "params": {"time_horizon": "soon"}}, "controller.params.time_horizon"),
    ({"scheme": "weighted", "params": {"weight": {}}}, "controller.params.weight"),
    ({"scheme": "cbf_qp", "params": {"solver": "gurobi"}}, "not installed"),
    ({"scheme": "weighted", "params": {"weights": {"formation": 2.0}}}, "not tasks of the stack"),
])
def test_bad_scheme_parameters_are_one_line_errors(tmp_path: Path, controller: dict[str, Any],
                                                   expected: str) -> None:
    import yaml

    from nsbcontrol.mission import example_text

    data = yaml.safe_load(example_text("paper"))
    data["controller"] = controller
    data["duration"] = 1.0
    data["events"] = []
    mission = tmp_path / "m.yaml"
    mission.write_text(yaml.safe_dump(data))
    out = nsb("run", str(mission), "--quiet", "--no-report", "--no-mcap", "--out", str(tmp_path / "run"))
    assert out.returncode == 2, out.stderr
    assert expected in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) <= 2
