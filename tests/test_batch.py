"""The batched simulator: every batched run equals its single run (log, safety monitor, summary) to
rounding, under the safe law and the paper's, on shipped missions and on variants that exercise the
other models, noises, latencies and events; studies use it and fall back to single runs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsbcontrol.mission import Mission, example_text, load_example, loads_mission
from nsbcontrol.sim import simulate
from nsbcontrol.sim.batched import planner as batch
from nsbcontrol.sim.batched.planner import NotBatchable, batch_reason, simulate_batch
from nsbcontrol.sim.result import SimulationResult
from nsbcontrol.studies.runner import metrics_row, run_chunk

#: Rounding: the compiled trigonometry and sums may differ from numpy's in the last bits.
TOL = 1e-9


def _with(mission: Mission, **controller: Any) -> Mission:
    return mission.model_copy(update={"controller": mission.controller.model_copy(update=controller)})


def _differences(a: Any, b: Any, path: str = "", tol: float = TOL) -> list[str]:
    """Where two plain-data trees differ beyond ``tol`` (wall times aside)."""
    if isinstance(b, dict) and isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [x for k in b if k != "wall_time" for x in _differences(a[k], b[k], f"{path}.{k}", tol)]
    if isinstance(b, list) and isinstance(a, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} items"]
        return [x for k, (u, v) in enumerate(zip(a, b, strict=True))
                for x in _differences(u, v, f"{path}[{k}]", tol)]
    if isinstance(a, float) and isinstance(b, float):
        same = (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol * max(1.0, abs(b))
        return [] if same else [f"{path}: {a!r} vs {b!r}"]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def _assert_same_run(batched: SimulationResult, single: SimulationResult, tol: float = TOL,
                     top_speed: float | None = None) -> None:
    """``top_speed`` (point robots): the barrier limits a demand to exactly the top speed, where
    the saturation flag ‖u‖ > top speed is decided by the last bit; there alone flags may differ."""
    a, b = batched.log, single.log
    for name in ("t", "pose", "measured", "u", "v", "omega", "wheels", "age"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and np.allclose(x, y, rtol=0.0, atol=tol, equal_nan=True), name
    for name in ("units", "saturated_v", "saturated_omega", "failed", "phase"):
        x, y = getattr(a, name), getattr(b, name)
        if name == "saturated_v" and top_speed is not None:
            at_limit = np.abs(np.hypot(b.u[..., 0], b.u[..., 1]) - top_speed) < TOL
            assert np.array_equal(x[~at_limit], y[~at_limit]), name
            continue
        assert (x is None and y is None) or np.array_equal(x, y), name
    assert list(a.levels) == list(b.levels)
    for name, lv in b.levels.items():
        mine = a.levels[name]
        assert (mine.kind, mine.set_based, mine.per_robot) == (lv.kind, lv.set_based, lv.per_robot)
        for col in ("error", "robot_error", "true_error", "true_robot_error"):
            assert np.allclose(getattr(mine, col), getattr(lv, col), rtol=0.0, atol=tol, equal_nan=True), \
                (name, col)
        for key, values in lv.values.items():
            assert np.allclose(mine.values[key], values, rtol=0.0, atol=tol, equal_nan=True), (name, key)
    assert [[[(x.source, x.index, x.order) for x in cell] for cell in row] for row in a.active] == \
        [[[(x.source, x.index, x.order) for x in cell] for cell in row] for row in b.active]
    assert np.allclose([x.distance for row in a.active for cell in row for x in cell],
                       [x.distance for row in b.active for cell in row for x in cell], rtol=0.0, atol=tol)
    mine, theirs = batched.summary.to_dict(), single.summary.to_dict()
    if top_speed is not None:
        assert mine.pop("saturations")["samples"] == theirs.pop("saturations")["samples"]
    assert _differences(mine, theirs, tol=tol) == []


def _compare(mission: Mission, seeds: list[int], tol: float = TOL,
             top_speed: float | None = None) -> list[SimulationResult]:
    assert batch_reason(mission) is None
    batched = simulate_batch(mission, seeds)
    assert [r.mission.seed for r in batched] == seeds
    for res, seed in zip(batched, seeds, strict=True):
        _assert_same_run(res, simulate(mission.model_copy(update={"seed": seed}), engine="loop"), tol, top_speed)
    return batched


@pytest.mark.parametrize(("name", "law"), [("paper", "safe"), ("paper", "paper"), ("narrow_passage", "safe"),
                                           ("square_to_line", "safe"), ("convoy", "safe")])
def test_batched_runs_equal_their_single_runs(name: str, law: str) -> None:
    results = _compare(_with(load_example(name), law=law), [0, 3])
    if name == "paper":     # the paper's law touches in some runs, the safe one never: both are compared
        assert all(r.summary.contacts.count == 0 for r in results) == (law == "safe")


def test_batched_escape_follows_the_single_run_around_a_trap() -> None:
    """A robot pushed into the middle of a wall: the escape latches, slides round its end and
    releases, in the batch as in the single run (its active records and path the same)."""
    text = """
name: trap
duration: 12.0
robots: {model: khepera2, count: 1, overrides: {heading_controller: point_ahead, look_ahead: 0.04},
         initial: {poses: [[0.5, 0.2, 90.0]]}}
sensing: {noise: {kind: none}}
obstacles: [{segment: [[0.2, 0.5], [0.9, 0.5]]}]
tasks:
  - obstacle_avoidance: {safety_distance: 0.16, gain: 0.5}
  - barycenter: {target: [0.52, 1.0]}
"""
    mission = loads_mission(text)
    res = _compare(mission, [0])[0]
    x = res.log.pose[:, 0, 0]
    assert res.summary.phases[0].reached_at is not None     # it got round the wall,
    assert (x < 0.2).any() or (x > 0.9).any()                 # past one of its ends
    stuck = _compare(_with(mission, law="paper"), [0])[0]     # without the escape it stays trapped
    assert stuck.summary.phases[0].reached_at is None
    assert np.all((stuck.log.pose[:, 0, 0] > 0.2) & (stuck.log.pose[:, 0, 0] < 0.9))


def _fixed_circle() -> Mission:
    """circle_100 with robot i on slot i (the batch runs fixed slots; the shipped one assigns them)."""
    return load_example("circle_100").with_changes({"tasks.2.rigid_formation.assign": "fixed"})


def test_a_large_team_of_point_robots_equals_its_single_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """circle_100: point robots, robot neighbours from the cell grid (100 ≥ 32), the barrier's and
    the command check's pairs from it too (100 ≥ 64) and the monitor's large-team path, under the
    safe law; the kernel stopped every 7 periods for the monitor, as a 10 000-robot team is."""
    mission = _fixed_circle().model_copy(update={"duration": 12.0})
    monkeypatch.setattr(batch, "TRAJECTORY_BYTES", 16 * 100 * 40 * 7)
    assert batch._segment(batch._plan(mission)) == 7
    results = _compare(mission, [0, 1], top_speed=0.15)
    assert sum(len(cell) for r in results for row in r.log.active for cell in row) > 1000


def test_a_run_with_more_active_records_than_room_is_run_on_the_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    mission = _fixed_circle().model_copy(update={"duration": 6.0})
    batched = simulate_batch(mission, [2])[0]
    monkeypatch.setattr(batch, "ACTIVE_ROOM", 0)
    monkeypatch.setattr(batch, "ACTIVE_SLACK", 0)       # no room at all: the run goes on the loop
    res = simulate_batch(mission, [2])[0]
    loop = simulate(mission.model_copy(update={"seed": 2}), engine="loop")
    assert np.array_equal(res.log.u, loop.log.u) and res.log.active == loop.log.active
    assert (res.engine, batched.engine) == ("loop", "batch")
    row = run_chunk(mission.model_dump(mode="json", exclude_none=True), 0, [2])[0]
    assert row["simulator"] == "single"                  # and a study's row says so
    assert not np.array_equal(batched.log.u, loop.log.u)    # (the batch differs in the last bits)


def _variant(**edits: str) -> Mission:
    text = example_text("paper").replace("duration: 100.0", "duration: 30.0").replace("at: 50.0", "at: 12.0")
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new)
    return loads_mission(text)


@pytest.mark.parametrize("edits", [
    # gaussian noise, a command latency, measurements every 50 ms (dividing the period)
    {"noise: {kind: uniform, position: 0.005, heading_deg: 1.0}":
     "noise: {kind: gaussian, position: 0.002, heading_deg: 0.5}",
     "timing: {physics_step: 0.005, measurement_period: 0.060, control_period: 0.200}":
     "timing: {physics_step: 0.005, measurement_period: 0.050, control_period: 0.200, command_latency: 0.03}"},
    # a plain unicycle with the heading controller and clipped saturation, no noise: no wheel units
    # round the commands, so the last bits of the trigonometry grow (to ~1e-7 m in 30 s, measured);
    # under the paper's law, since the barrier limits demands to exactly the top speed, where the
    # saturation flag |v|/v_max > 1 is decided by the last bit
    {"tol": "1e-6", "controller: {law: safe}": "controller: {law: paper}", "model: khepera2": "model: unicycle",
     "overrides: {heading_controller: point_ahead, look_ahead: 0.04}":
     "overrides: {heading_controller: heading, saturation: clip, body_radius: 0.04}",
     "noise: {kind: uniform, position: 0.005, heading_deg: 1.0}": "noise: {kind: none}"},
    # the Robotarium's map, the paper's law with its literal activation, a gain event beside the inversion
    {"overrides: {heading_controller: point_ahead, look_ahead: 0.04}": "overrides: {heading_controller: robotarium}",
     "controller: {law: safe}": "controller: {law: paper}",
     "gain: 0.5, avoid_robots: true": "gain: 0.5, avoid_robots: true, activation: distance",
     "  - {at: 12.0, formation: {permute: reverse}}":
     "  - {at: 12.0, formation: {permute: reverse}}\n  - {at: 20.0, gain: {task: barycenter, gain: 2.0}}"},
], ids=["gaussian-latency", "unicycle-heading-clip", "robotarium-paper-law-events"])
def test_batched_variants_equal_their_single_runs(edits: dict[str, str]) -> None:
    tol = float(edits.pop("tol", TOL))
    _compare(_variant(**edits), [1, 2], tol)


def test_noise_drawn_at_once_is_the_noise_drawn_one_measurement_at_a_time() -> None:
    """The batch draws a run's measurement noise in one call; numpy's generators fill arrays in
    order, so it is the sequence the single run draws (n, 3) at a time."""
    for draw in (lambda g, shape: g.uniform(-1.0, 1.0, shape), lambda g, shape: g.standard_normal(shape)):
        at_once = draw(np.random.default_rng(11), (40, 5, 3))
        one_by_one = np.stack([draw(g, (5, 3)) for g in [np.random.default_rng(11)] for _ in range(40)])
        assert np.array_equal(at_once, one_by_one)


@pytest.mark.parametrize(("name", "why"), [
    ("robot_failure", "no failure"), ("decentralized_paper", "centralized"),
    ("sweep", "'heading_sector' has no compiled form"), ("flocking_50", "'migration' has no compiled form"),
    ("patrol", "no supervisor"),
])
def test_batch_reason_names_what_it_does_not_run(name: str, why: str) -> None:
    reason = batch_reason(load_example(name))
    assert reason is not None and why in reason
    with pytest.raises(NotBatchable, match=why):
        simulate_batch(load_example(name), [0])


def test_a_team_beyond_the_largest_is_not_batched() -> None:
    grid = load_example("grid_10000")
    huge = grid.model_copy(update={"robots": grid.robots.model_copy(update={"count": batch.MAX_ROBOTS + 1})})
    assert f"up to {batch.MAX_ROBOTS} robots" in (batch_reason(huge) or "")


def test_threads_give_the_serial_batch() -> None:
    mission = _variant()
    serial = simulate_batch(mission, [0, 1, 2])
    threads = simulate_batch(mission, [0, 1, 2], threads=True)
    for a, b in zip(serial, threads, strict=True):
        assert np.array_equal(a.log.pose, b.log.pose)
        assert _differences(a.summary.to_dict(), b.summary.to_dict()) == []


def test_runs_split_into_groups_are_the_same_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    mission = _variant()
    whole = simulate_batch(mission, [0, 1, 2])
    monkeypatch.setattr(batch, "MEMORY", 1)         # one run per group
    for a, b in zip(whole, simulate_batch(mission, [0, 1, 2]), strict=True):
        assert np.array_equal(a.log.pose, b.log.pose) and a.log.active == b.log.active


def test_a_study_chunk_runs_batched_and_falls_back_run_by_run() -> None:
    mission = _variant()
    rows = run_chunk(mission.model_dump(mode="json", exclude_none=True), 0, [4, 5])
    assert [r["simulator"] for r in rows] == ["batch", "batch"]
    for row in rows:
        single = metrics_row(simulate(mission.model_copy(update={"seed": row["seed"]}), engine="loop"))
        mine = {k: row[k] for k in single}
        assert _differences(mine, single) == []
    failing = load_example("robot_failure")
    short = failing.model_copy(update={"duration": 31.0})
    rows = run_chunk(short.model_dump(mode="json", exclude_none=True), 0, [0])
    assert rows[0]["simulator"] == "single" and rows[0]["error"] is None


def test_nsb_run_takes_the_engine(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from .test_missions import nsb_here

    text = example_text("paper").replace("duration: 100.0", "duration: 6.0").replace("at: 50.0", "at: 3.0")
    path = tmp_path / "short.yaml"
    path.write_text(text)
    quiet = ("--quiet", "--no-report", "--no-mcap")
    for engine in ("loop", "auto"):
        code, _, err = nsb_here(capsys, "run", str(path), "--engine", engine, "--out", str(tmp_path / engine), *quiet)
        assert code == 0, err
        again = simulate(loads_mission(text), engine="loop" if engine == "loop" else "batch")
        assert pq.read_table(tmp_path / engine / "log.parquet").equals(again.log.table())
    code, _, err = nsb_here(capsys, "run", str(path), "--engine", "fast", *quiet)
    assert code == 2 and "--engine: expected one of auto, loop, batch" in err and "Traceback" not in err
    code, _, err = nsb_here(capsys, "run", "robot_failure", "--engine", "batch", *quiet)
    assert code == 2 and "no failure" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("n", "point"), [(12, True), (12, False), (90, True), (90, False)])
def test_the_compiled_command_check_equals_the_safety_layer_when_it_slows_robots_down(n: int, point: bool) -> None:
    """A crowd packed around obstacles, every robot driven at its top speed towards the middle: the
    check slows many robots down over several rounds (a re-check looks again only at the slowed
    robots and their pairs). Its commands equal ``SafetyLayer.check``'s, all pairs (12 robots) and
    from the cell grid (90)."""
    from nsbcontrol.control.safe.check import SafetyLayer
    from nsbcontrol.obstacles import Circle, ObstacleField, Segment
    from nsbcontrol.robots import PointRobot, kernel_model, khepera2
    from nsbcontrol.sim.batched import kernels as _batch
    from nsbcontrol.sim.batched.records import CheckRecord
    from nsbcontrol.sim.batched.records import packed as pack_record

    rng = np.random.default_rng(n)
    model = PointRobot(body_radius=0.04, max_speed=0.3) if point else khepera2()
    obstacles = (Circle((0.0, 0.0), 0.1), Segment((-0.6, 0.5), (0.6, 0.5)))
    layer = SafetyLayer(obstacles, model, period=0.2, margin=0.016, samples=8)
    side = 0.15 * np.sqrt(n)
    xy = rng.uniform(-side, side, (n, 2))
    xy = xy[np.hypot(xy[:, 0], xy[:, 1]) > 0.2]
    heading = np.arctan2(-xy[:, 1], -xy[:, 0]) + rng.uniform(-0.3, 0.3, len(xy))     # facing the middle
    poses = np.column_stack([xy, heading])
    u = -poses[:, :2] / np.hypot(poses[:, 0], poses[:, 1])[:, None] * 0.5
    cmd = model.command(poses, u)
    first = layer.unsafe(poses, cmd)
    assert first.sum() >= 3                        # something to slow down
    want = layer.check(poses, cmd)
    packed = ObstacleField(obstacles).packed
    assert packed is not None
    wheels, v, om = cmd.actuators.copy(), cmd.v.copy(), cmd.omega.copy()
    units = np.zeros((len(poses), 2), dtype=np.int64) if cmd.units is None else cmd.units.copy()
    check = pack_record(CheckRecord(layer.radius, layer.margin, layer.period, 1.0, 8.0, 1.0))[0]
    _batch._check(poses, pack_record(kernel_model(model))[0], model.has_units, check, packed.shapes, packed.params,
                  packed.edges, wheels, units, v, om, 64)
    assert np.array_equal(wheels, want.actuators) and np.array_equal(v, want.v)
    assert not np.array_equal(want.actuators, cmd.actuators)     # it did slow robots down
    if want.units is not None:
        assert np.array_equal(units, want.units)
