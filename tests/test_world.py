"""The controller and the simulator for a loop of one's own: Controller.commands and World.step against simulate()."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsbcontrol import ArgumentError, Controller, World, load_mission, simulate
from nsbcontrol.mission import parse_mission
from nsbcontrol.robotio import Clock, PoseSample, RobotIO
from nsbcontrol.robots import Command

ROOT = Path(__file__).resolve().parents[1]


def _drive(world: World) -> Controller:
    controller = world.controller()
    while not world.done:
        world.step(controller.commands(world.poses()))
    return controller


@pytest.mark.parametrize(("name", "seed"), [("paper", 3), ("cup", 1), ("robot_failure", 0),
                                            ("decentralized_paper", 2), ("circle_100", 0)])
def test_a_world_stepped_by_its_controller_is_simulates_run_step_for_step(name: str, seed: int) -> None:
    """Guidance (cup), a failure event (robot_failure), message losses (decentralized), point
    robots (circle_100): the loop turned inside out logs what simulate's own loop logs, to the bit,
    and judges it the same."""
    mission = load_mission(name).model_copy(update={"seed": seed})
    if name == "circle_100":
        mission = mission.model_copy(update={"duration": 12.0})
    world = World(mission)
    controller = _drive(world)
    ref = simulate(mission, engine="loop")
    for column in ("pose", "measured", "u", "v", "omega", "wheels", "failed", "phase"):
        np.testing.assert_array_equal(getattr(controller.log, column), getattr(ref.log, column), err_msg=column)
    mine, theirs = dataclasses.asdict(world.summary(controller)), dataclasses.asdict(ref.summary)
    assert {k: v for k, v in mine.items() if k != "wall_time"} == {k: v for k, v in theirs.items() if k != "wall_time"}
    assert controller.step_index == controller.steps and world.t == pytest.approx(mission.duration)


def test_the_readmes_loop_runs_as_written_and_gives_nsb_runs_summary(tmp_path: Path) -> None:
    from .test_missions import nsb

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"### In a loop of your own\s+```python\n(.*?)```", text, flags=re.S)
    assert block is not None and len([ln for ln in block.group(1).splitlines() if ln.strip()]) <= 10
    out = io.StringIO()
    ns: dict[str, Any] = {}
    with contextlib.redirect_stdout(out):
        exec(block.group(1), ns)
    assert out.getvalue().strip() == ns["world"].summary(ns["controller"]).verdict()[1]
    cli = nsb("run", "paper", "--seed", "3", "--out", str(tmp_path / "r"), "--quiet", "--no-report", "--no-mcap")
    assert cli.returncode == 0, cli.stderr
    want = json.loads((tmp_path / "r" / "summary.json").read_text())
    got = ns["world"].summary(ns["controller"]).to_dict()
    # nsb run takes the batched engine: the same run, its sums to rounding
    _same(got, want, skip={"wall_time", "simulator", "engine"})


def _same(a: Any, b: Any, skip: set[str], path: str = "") -> None:
    if isinstance(a, dict):
        assert set(a) - skip == set(b) - skip, path
        for k in set(a) - skip:
            _same(a[k], b[k], skip, f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, skip, f"{path}[{k}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


class _ArcPlant(RobotIO, Clock):
    """Differential drives integrated here, in closed form, from the [v, ω] they were sent (no
    noise, no latency), recording the closest approach of two bodies and of a body and a segment."""

    def __init__(self, poses: np.ndarray, segment: np.ndarray) -> None:
        self.n, self.p, self.segment = len(poses), poses.copy(), segment
        self.v, self.w, self.now = np.zeros(self.n), np.zeros(self.n), 0.0
        self.closest, self.wall = np.inf, np.inf

    def poses(self) -> PoseSample:
        return PoseSample(self.p.copy(), np.full(self.n, self.now), np.zeros(self.n))

    def send(self, command: Command, robots: Any = None) -> None:
        self.v, self.w = command.v.copy(), command.omega.copy()

    def stop(self, robots: Any = None, suspect: frozenset[int] = frozenset()) -> list[Any]:
        self.v[:], self.w[:] = 0.0, 0.0
        return []

    def start(self) -> None:
        self.now = 0.0

    def wait_until(self, t: float) -> bool:
        dt = 0.005
        while self.now < t - 1e-9:
            v, w, th = self.v, self.w, self.p[:, 2]
            small = np.abs(w) < 1e-9
            ws = np.where(small, 1.0, w)
            self.p[:, 0] += np.where(small, v * dt * np.cos(th), v / ws * (np.sin(th + w * dt) - np.sin(th)))
            self.p[:, 1] += np.where(small, v * dt * np.sin(th), -v / ws * (np.cos(th + w * dt) - np.cos(th)))
            self.p[:, 2] = th + w * dt
            self.now += dt
            d = np.hypot(self.p[:, None, 0] - self.p[None, :, 0], self.p[:, None, 1] - self.p[None, :, 1])
            self.closest = min(self.closest, float(d[np.triu_indices(self.n, 1)].min()))
            self.wall = min(self.wall, float(_segment_distances(self.p[:, :2], self.segment).min()))
        return True


def test_a_world_of_robots_behind_the_robotio_boundary_is_driven_as_the_simulator_is() -> None:
    """Another plant (exact arcs, here) behind RobotIO and Clock, stepped as a World: the
    paper's team forms the line and inverts it, and no body ever touches another or the segment
    (the plant's own record), as the summary of the measured poses says too."""
    mission = load_mission("paper")
    rng = np.random.default_rng(4)
    while True:
        poses = np.column_stack([rng.uniform(0.2, 1.4, 5), rng.uniform(0.2, 0.7, 5), rng.uniform(-np.pi, np.pi, 5)])
        if min(np.hypot(*(a - b)) for i, a in enumerate(poses[:, :2]) for b in poses[i + 1:, :2]) >= 0.2:
            break
    plant = _ArcPlant(poses, np.asarray(mission.obstacles[0].spec, dtype=np.float64))
    world = World.of(mission, plant, plant)
    controller = _drive(world)
    radius = controller.model.body_radius
    assert plant.closest > 2 * radius and plant.wall > radius
    summary = world.summary(controller)
    assert summary.judge(mission)[0], summary.judge(mission)
    assert [p.reached_at is not None for p in summary.phases] == [True, True]
    assert summary.contacts.count == 0 and world.truth() is None
    # the controller alone, without the world: the same commands from the same poses
    alone = Controller(mission)
    log = controller.log
    for j in range(5):
        np.testing.assert_array_equal(np.column_stack([log.v[j], log.omega[j]]),
                                      alone.commands(log.measured[j], t=alone.t))


def _segment_distances(xy: np.ndarray, seg: np.ndarray) -> np.ndarray:
    a, b = seg
    t = np.clip(((xy - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    gap = xy - (a + t[..., None] * (b - a))
    return np.asarray(np.hypot(gap[..., 0], gap[..., 1])).ravel()


def test_a_loop_that_hands_over_wrong_things_is_told_what_was_expected() -> None:
    world = World("paper", seed=0)
    controller = world.controller()
    with pytest.raises(ArgumentError, match=r"poses.*\(5, 3\).*shape \(4, 3\)"):
        controller.commands(np.zeros((4, 3)))
    bad = world.poses()
    bad[2, 0] = np.nan
    with pytest.raises(ArgumentError, match=r"poses.*finite.*not finite"):
        controller.commands(bad)
    with pytest.raises(ArgumentError, match=r"\bt\b.*next control time, 0 s"):
        controller.commands(world.poses(), t=0.6)
    with pytest.raises(ArgumentError, match=r"commands.*\(5, 2\).*shape \(5, 3\)"):
        world.step(np.zeros((5, 3)))
    with pytest.raises(ArgumentError, match=r"commands.*finite"):
        world.step(np.full((5, 2), np.inf))
    with pytest.raises(ArgumentError, match="seed"):
        World("paper", seed=-1)
    short = World(load_mission("paper").model_copy(update={"duration": 0.4}))
    c = _drive(short)
    with pytest.raises(ArgumentError, match="before the mission's end"):
        c.commands(short.poses())
    with pytest.raises(ArgumentError, match="before the mission's end"):
        short.step(np.zeros((5, 2)))
    with pytest.raises(ArgumentError, match="commands\\(\\) first"):
        Controller(load_mission("paper")).summary()


def test_a_command_beyond_the_robots_limits_is_taken_as_the_robots_take_it() -> None:
    """A loop's own law asking too much: the Khepera II's wheels stop at its largest unit, a point
    robot at its top speed (the world does not integrate what no robot can do)."""
    world = World("paper", seed=0)
    model = world.model
    cmd = model.take(np.array([[5.0, 0.0]] * 5))
    assert np.all(np.abs(cmd.units) == model.max_units)
    point = parse_mission({"duration": 1.0, "robots": {"model": "point", "count": 2, "overrides": {"max_speed": 0.1},
                                                       "initial": {"poses": [[0, 0], [1, 0]]}},
                           "tasks": [{"barycenter": {"target": [0.5, 0.5]}}]})
    w = World(point)
    w.step(np.array([[3.0, 4.0], [0.0, 0.05]]))
    np.testing.assert_allclose(np.hypot(*(w.truth()[:, :2] - np.array([[0, 0], [1, 0]])).T),
                               [0.1 * w.period, 0.05 * w.period], rtol=1e-12)


def _irsim_example() -> str:
    text = (ROOT / "docs" / "howto" / "own-loop.md").read_text(encoding="utf-8")
    block = re.search(r"## In IR-SIM.*?```python\n(.*?)```", text, flags=re.S)
    assert block is not None
    return block.group(1)


def test_the_irsim_example_runs_as_written() -> None:
    pytest.importorskip("irsim")
    out = io.StringIO()
    ns: dict[str, Any] = {}
    with contextlib.redirect_stdout(out):
        exec(_irsim_example(), ns)
    assert "IR-SIM collision: False · no contact, every phase converged" in out.getvalue()


@pytest.mark.parametrize("seeds", [range(1, 26), range(26, 51), range(51, 76), range(76, 100)])
def test_the_controller_drives_irsims_robots_from_100_starts_without_a_collision(seeds: range) -> None:
    """IR-SIM integrates its own differential drives (Euler, once per control period) and checks
    its own collisions: from seeds 1-99 (and 0 above) none collides, and the team forms the line
    and its inversion within the mission's limits."""
    pytest.importorskip("irsim")
    ns: dict[str, Any] = {}
    with contextlib.redirect_stdout(io.StringIO()):
        exec(_irsim_example(), ns)
    for seed in seeds:
        collided, controller = ns["drive_irsim"](seed)
        summary = controller.summary()
        assert not collided, seed
        assert all(p.reached_at is not None for p in summary.phases), (seed, summary.judge(controller.mission))
        assert summary.judge(controller.mission)[0], (seed, summary.judge(controller.mission))
