"""Registries: plug-in tasks, obstacles and schemes used from mission files; unknown names listed;
the controller options of a mission reach the composer."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from nsbcontrol import compose
from nsbcontrol.errors import MissionError, PerformanceWarning
from nsbcontrol.mission import example_text, loads_mission
from nsbcontrol.obstacles import Circle, Obstacle, ObstacleDistance
from nsbcontrol.registry import OBSTACLES, TASKS, RegistryError, load_plugin, register_obstacle
from nsbcontrol.sim import simulate
from nsbcontrol.spec import XY, Strict
from nsbcontrol.tasks import ObstacleAvoidance

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _leader_mission(plugins: str) -> str:
    text = (EXAMPLES / "leader.yaml").read_text()
    return text.replace("plugins: [custom_task.py]", plugins)


def test_plugin_task_through_its_entry_point_is_used_by_nsb_run(tmp_path: Path) -> None:
    """The plug-in is found through the `nsbcontrol.tasks` entry-point group of an installed
    distribution (a dist-info on the path), as a pip-installed package would be, with no --plugin."""
    dist = tmp_path / "site" / "leader_plugin-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: leader-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[nsbcontrol.tasks]\nleader_x = custom_task:LeaderX\n")
    mission = tmp_path / "leader.yaml"
    mission.write_text(_leader_mission("plugins: []"))
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(EXAMPLES), str(tmp_path / "site")])}
    out = subprocess.run([sys.executable, "-m", "nsbcontrol", "run", str(mission), "--out",
                          str(tmp_path / "run"), "--quiet", "--no-mcap"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    log = __import__("pyarrow.parquet", fromlist=["x"]).read_table(tmp_path / "run" / "log.parquet")
    x0 = log.filter(log.column("robot").to_numpy() == 0).column("x").to_numpy()
    assert abs(x0[-1] - 1.2) < 0.02          # the strict scheme meets the plug-in's level
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["contacts"]["count"] == 0


def test_a_plug_in_installed_after_the_registries_loaded_is_found_when_its_name_is_asked(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The registries read the installed entry points once between them; a name none of them
    knows reads them again, so a distribution installed since (a notebook's ``pip install``) is
    found without a restart."""
    assert "obstacle_avoidance" in TASKS.names()          # loaded, the entry points read
    assert "late_barycenter" not in TASKS.names()
    (tmp_path / "late_plugin.py").write_text(
        "from nsbcontrol.tasks.barycenter import Barycenter\n\n\n"
        "class LateBarycenter(Barycenter):\n    kind = 'late_barycenter'\n")
    dist = tmp_path / "late_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: late-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[nsbcontrol.tasks]\nlate_barycenter = late_plugin:LateBarycenter\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "late_plugin", raising=False)
    try:
        entry = TASKS.get("late_barycenter")
        assert entry.target.__name__ == "LateBarycenter" and "late_barycenter" in TASKS.names()
    finally:
        if "late_barycenter" in TASKS.names():
            TASKS.remove("late_barycenter")


def test_plugin_listed_in_the_mission_file_is_imported_relative_to_it() -> None:
    m = loads_mission(_leader_mission(f"plugins: [{EXAMPLES / 'custom_task.py'}]"))
    assert [t.kind for t in m.tasks] == ["obstacle_avoidance", "barycenter", "leader_x", "rigid_formation"]
    result = simulate(m)
    x = result.log.pose[-1, :, 0]
    bary = result.log.pose[-1, :, :2].mean(axis=0)
    # independently of the controller: strict priority meets both upper levels exactly
    assert abs(x[0] - 1.2) < 0.02 and np.allclose(bary, (0.5, 0.5), atol=0.02)


def test_unknown_kinds_list_the_known_ones() -> None:
    paper = example_text("paper")
    cases = {
        "tasks[0].obstacle_avoidanse: unknown task 'obstacle_avoidanse'; did you mean 'obstacle_avoidance'?":
            paper.replace("- obstacle_avoidance:", "- obstacle_avoidanse:"),
        "obstacles[0].segmnt: unknown obstacle shape 'segmnt'; did you mean 'segment'?":
            paper.replace("- segment:", "- segmnt:"),
        "robots.model: unknown robot model 'khepera3'; did you mean 'khepera2'?":
            paper.replace("model: khepera2", "model: khepera3"),
        "controller.composition: unknown composition 'strikt'; did you mean 'strict'?":
            paper.replace("controller: {law: safe}", "controller: {law: safe, composition: strikt}"),
    }
    for expected, text in cases.items():
        with pytest.raises(MissionError) as err:
            loads_mission(text, "m.yaml")
        assert expected in str(err.value)
        assert "(known: " in str(err.value)
    with pytest.raises(MissionError, match=r"robots.overrides.wheel_base: unknown key 'wheel_base'.*"
                                           r"valid keys: body_radius, max_speed"):
        loads_mission(paper.replace("model: khepera2", "model: point")
                      .replace("heading_controller: point_ahead", "wheel_base: 0.05"), "m.yaml")


def test_a_name_cannot_be_registered_twice_by_another_class() -> None:
    class Other:
        kind = "barycenter"
        Spec = XY

        @classmethod
        def from_spec(cls, spec: object, ctx: object) -> None:
            return None

    with pytest.raises(RegistryError, match="registered already"):
        TASKS.register(Other)
    with pytest.raises(RegistryError, match="no such file"):
        load_plugin("no_such_plugin.py")


def _short_paper(extra: str = "", seed: int = 3) -> str:
    return (example_text("paper").replace("duration: 100.0", "duration: 8.0").replace("at: 50.0", "at: 4.0")
            .replace("seed: 7", f"seed: {seed}") + extra)


@pytest.mark.parametrize("option", ["{path: dense}", "{compiled: false}"])
def test_controller_options_give_the_same_run_by_an_independent_path(option: str) -> None:
    """The dense SVD path and the numpy obstacle path are independent implementations of eq. (6):
    chosen in the mission file, they reproduce the default run."""
    base = simulate(loads_mission(_short_paper()))
    other = simulate(loads_mission(_short_paper(f"controller: {option}\n").replace("controller: {law: safe}\n", "")))
    assert other.mission.controller != base.mission.controller
    np.testing.assert_allclose(other.log.u, base.log.u, atol=1e-9)
    np.testing.assert_allclose(other.log.pose, base.log.pose, atol=1e-9)


def test_controller_composition_and_damping_reach_the_composer() -> None:
    m = loads_mission(_short_paper("controller: {composition: strict, damping: {mu: 0.2, epsilon: 0.5}, "
                                   "law: paper}\n").replace("controller: {law: safe}\n", ""))
    result = simulate(m)
    from nsbcontrol.control.controller import MissionController

    ctrl = MissionController(m)
    p = ctrl.mission.robots.build_model().control_points(result.log.measured[0])
    direct = compose(ctrl.stack(), p, 0.0, "strict", ctrl.damping, "dense")
    np.testing.assert_allclose(result.log.u[0], direct.velocity, atol=1e-12)
    assert ctrl.damping is not None and ctrl.damping.mu == 0.2 and ctrl.damping.epsilon == 0.5


class DiscSpec(Strict):
    center: XY
    radius: float


class Disc(Obstacle):
    """A user-defined solid disc (the same maths as Circle, written again outside the package)."""

    kind = "disc"
    Spec = DiscSpec
    solid = True

    def __init__(self, center: XY, radius: float) -> None:
        self.c, self.r = np.asarray(center, float), float(radius)

    @classmethod
    def from_spec(cls, spec: DiscSpec) -> Disc:
        return cls(spec.center, spec.radius)

    @property
    def vertices(self) -> np.ndarray:
        return self.c[None, :]

    def distance(self, p: np.ndarray) -> ObstacleDistance:
        d = p - self.c
        r = np.hypot(d[:, 0], d[:, 1])
        normal = d / r[:, None]
        return ObstacleDistance(r - self.r, normal, self.c + self.r * normal)


@pytest.fixture
def disc() -> Iterator[None]:
    register_obstacle(Disc)
    yield
    OBSTACLES.remove("disc")


def test_user_obstacle_from_a_mission_file_warns_and_matches_the_builtin(disc: None) -> None:
    assert "disc" in OBSTACLES
    paper = _short_paper()
    segment = "- segment: [[0.45, 1.0], [0.75, 1.0]]"
    assert segment in paper

    def mission(kind: str) -> str:
        return paper.replace(segment, f"- {kind}: {{center: [0.6, 1.0], radius: 0.1}}")

    with pytest.warns(PerformanceWarning, match="Disc.*numpy path"):
        mine = simulate(loads_mission(mission("disc")))
    builtin = simulate(loads_mission(mission("circle")))
    np.testing.assert_allclose(mine.log.u, builtin.log.u, atol=1e-9)
    with pytest.warns(PerformanceWarning):
        ObstacleAvoidance([Disc((0, 0), 0.1), Circle((1, 1), 0.1)])
