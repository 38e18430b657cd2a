"""Decentralized NSB: the distributed observer against its closed form, the network's delay and loss,
and the decentralized law equal to the centralized one when every robot senses everyone."""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol.errors import MissionError
from nsbcontrol.mission import load_example, parse_mission
from nsbcontrol.sim import simulate


def _static_pair(delay: float, loss: float = 0.0, gain: float = 0.8, duration: float = 4.0):  # type: ignore[no-untyped-def]
    """Two point robots 1 m apart that do not move (an inactive arena is the whole stack), each
    sensing only itself and linked to the other."""
    return parse_mission({
        "duration": duration, "seed": 1,
        "timing": {"physics_step": 0.1, "measurement_period": 0.1, "control_period": 0.1},
        "robots": {"model": "point", "count": 2, "initial": {"poses": [[0.0, 0.0], [1.0, 0.0]]}},
        "sensing": {"noise": {"kind": "none"}},
        "tasks": [{"arena": {"min": [-5, -5], "max": [5, 5]}}],
        "controller": {"decentralized": {"communication": {"edges": [[0, 1]], "delay": delay, "loss": loss},
                                         "sensing_radius": 0.1, "observer_gain": gain}},
    })


@pytest.mark.parametrize("delay, first", [(0.0, 1), (0.1, 1), (0.3, 3)])
def test_observer_error_decays_geometrically_once_messages_arrive(delay: float, first: int) -> None:
    """Robot 0 starts believing robot 1 is where it is itself (error 1 m). Robot 1 knows itself
    exactly and sends that; from the step its first message arrives (at least one period later),
    each step closes a fraction T k_o of the gap: e_k = (1 − T k_o)^(k − first + 1)."""
    m = _static_pair(delay)
    log = simulate(m).log
    assert log.estimate_error is not None
    Tk = 0.1 * 0.8
    k = np.arange(len(log.t))
    expected = np.where(k < first, 1.0, (1 - Tk) ** np.maximum(k - first + 1, 0))
    np.testing.assert_allclose(log.estimate_error[:, 0], expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(log.estimate_error[:, 1], expected, rtol=1e-12, atol=1e-15)   # symmetric
    assert np.all(log.pose[:, :, :2] == log.pose[0, :, :2])           # nobody moved


def test_lost_messages_are_drawn_at_their_rate_and_reproducible() -> None:
    """Each message is lost with probability p: over N messages the count is binomial (checked
    within 4 standard deviations). A robot keeps the newest message it has, so with a neighbour
    that does not change, a loss only delays the first arrival: from then on the error follows the
    lossless closed form."""
    p = 0.9
    res = simulate(_static_pair(0.1, p, duration=30.0))
    msgs = res.summary.observer["messages"]
    N = msgs["sent"]
    assert N == 2 * 300
    assert abs(msgs["lost"] - p * N) < 4 * np.sqrt(N * p * (1 - p))
    err = res.log.estimate_error[:, 0]
    first = int(np.argmax(err < 1.0))
    assert first >= 1
    k = np.arange(first, len(err))
    np.testing.assert_allclose(err[first:], (1 - 0.08) ** (k - first + 1), rtol=1e-9, atol=1e-15)
    again = simulate(_static_pair(0.1, p, duration=30.0))
    np.testing.assert_array_equal(again.log.estimate_error, res.log.estimate_error)
    other = simulate(_static_pair(0.1, p, duration=30.0).model_copy(update={"seed": 2}))
    assert other.summary.observer["messages"]["lost"] != msgs["lost"] or \
        not np.array_equal(other.log.estimate_error, res.log.estimate_error)


def test_decentralized_equals_centralized_when_every_robot_senses_everyone() -> None:
    """With a sensing radius that covers the team, every robot's view is the measured team, so each
    robot's own row of its composition is the centralized velocity: the runs are identical."""
    doc = load_example("paper").model_dump(mode="json", exclude_none=True)
    doc.update(duration=20.0, events=[])
    central = parse_mission(doc)
    doc["controller"]["decentralized"] = {"communication": {"radius": 10.0, "delay": 0.2, "loss": 0.5},
                                          "sensing_radius": 50.0}
    # both on the Python loop (a decentralized mission always is): bit for bit
    a, b = simulate(central, engine="loop"), simulate(parse_mission(doc))
    np.testing.assert_array_equal(a.log.pose, b.log.pose)
    np.testing.assert_array_equal(a.log.u, b.log.u)
    # every view is the measured team: the observer's error is the measurement error itself
    model = central.robots.build_model()
    noise = np.array([np.hypot(*(model.control_points(meas) - model.control_points(true)).T).max()
                      for meas, true in zip(b.log.measured, b.log.pose, strict=True)])
    assert b.log.estimate_error is not None
    np.testing.assert_allclose(b.log.estimate_error, np.repeat(noise[:, None], 5, axis=1), atol=1e-12)


def test_decentralized_paper_mission_reaches_both_formations_and_its_observer_converges() -> None:
    """The shipped mission (0.2 s delay, 10 % loss): no contact, both formations in the paper's time,
    and every robot's estimate of the team ends within the tolerance (the sensing noise is 5 mm)."""
    m = load_example("decentralized_paper")
    res = simulate(m)
    ok, why = res.summary.judge(m)
    assert ok, why
    obs = res.summary.observer
    assert obs["final_error"] < m.metrics.tolerance
    assert obs["converged_at"] is not None and obs["converged_at"] < m.duration - 10
    assert 0.07 < obs["messages"]["lost"] / obs["messages"]["sent"] < 0.13
    assert "estimate_error" in res.log.table().column_names


@pytest.mark.parametrize("change, message", [
    ({"observer_gain": 5.0}, "makes the consensus unstable"),
    ({"sensing_radius": 0.1}, "must sense farther than the safety distance"),
    ({"communication": {"edges": [[0, 7]]}}, "is not a link between two of robots"),
    ({"communication": {"radius": 1.0, "loss": 1.0}}, "less than 1"),
])
def test_bad_decentralized_settings_are_named(change: dict, message: str) -> None:  # type: ignore[type-arg]
    doc = load_example("decentralized_paper").model_dump(mode="json", exclude_none=True)
    doc["controller"]["decentralized"].update(change)
    with pytest.raises(MissionError, match=message):
        parse_mission(doc)


def test_with_the_papers_equal_gains_each_robot_needs_only_itself() -> None:
    """With Λ_b = Λ_f = λ I (the paper's gains), eq. (6) of the barycenter over the formation gives
    u_i = λ (σ_b,d + o_i − p_i): the barycenter drops out, so with nothing to avoid a robot's
    velocity needs no estimate of the others. With Λ_b ≠ Λ_f it does: there the observer matters."""
    from nsbcontrol import compose, formations
    from nsbcontrol.tasks import Barycenter, RigidFormation

    rng = np.random.default_rng(4)
    p = rng.uniform(0, 1, (5, 2))
    o = formations.line(5, 0.3, -0.4)
    target = np.array([0.8, 1.5])
    u = compose([Barycenter(target, 1.0), RigidFormation(o, 1.0)], p).velocity
    np.testing.assert_allclose(u, target + (o - o.mean(axis=0)) - p, atol=1e-12)
    q = p.copy()
    q[1:] += rng.uniform(-0.3, 0.3, (4, 2))                      # others wrongly estimated
    np.testing.assert_allclose(compose([Barycenter(target, 1.0), RigidFormation(o, 1.0)], q).velocity[0], u[0],
                               atol=1e-12)
    unequal = compose([Barycenter(target, 0.5), RigidFormation(o, 1.0)], q).velocity[0]
    assert np.hypot(*(unequal - compose([Barycenter(target, 0.5), RigidFormation(o, 1.0)], p).velocity[0])) > 1e-3


def test_a_failed_robot_leaves_the_network_and_the_rest_re_spread() -> None:
    """robot_failure run decentralized with Λ_b = 0.5 (so the estimates matter): the failed robot
    stops sending and leaves every estimate's error, the four left re-spread the line about the
    new target with no contact, and their observer ends within the tolerance."""
    doc = load_example("robot_failure").model_dump(mode="json", exclude_none=True)
    doc["tasks"][1]["barycenter"]["gain"] = 0.5
    doc["controller"]["decentralized"] = {"communication": {"radius": 1.0, "delay": 0.2, "loss": 0.1},
                                          "sensing_radius": 0.4}
    m = parse_mission(doc)
    res = simulate(m)
    ok, why = res.summary.judge(m)
    assert ok, why
    assert res.summary.failed == [2]
    after = res.log.t >= 30.0 + m.timing.control_period
    assert np.isnan(res.log.estimate_error[after, 2]).all()           # it no longer estimates
    assert np.isfinite(res.log.estimate_error[after][:, [0, 1, 3, 4]]).all()
    assert res.summary.observer["final_error"] < m.metrics.tolerance
