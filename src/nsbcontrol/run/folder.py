"""A run folder: written once by a run (mission.yaml, log.parquet, summary.json) and read back.

:func:`write_run` writes a simulated run; :class:`RunData` reads any run folder (simulated or
live) from its files alone, which is all that the figures, the report and the exports
(:func:`nsbcontrol.viz.render.render`) draw on. Nothing here draws or exports.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import NSBError
from ..files import write_atomic
from ..mission import Mission, dump_mission, load_mission
from ..mission.build import build_model, build_obstacles
from ..obstacles import Obstacle
from ..robots import RobotModel
from ..spec import TaskSpecBase
from .log import LevelLog, Log
from .summary import RunSummary

if TYPE_CHECKING:
    from ..sim.result import SimulationResult

FloatArray = NDArray[np.float64]


def default_run_dir(name: str, root: str | Path = "runs") -> Path:
    """``runs/<name>-<YYYYmmdd-HHMMSS>`` (a numeric suffix if it exists already; the name made
    safe for a file name and cut to 64 characters)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip(".")[:64] or "mission"
    base = Path(root) / f"{safe}-{datetime.now():%Y%m%d-%H%M%S}"
    out, k = base, 1
    while out.exists():
        out, k = base.with_name(f"{base.name}-{k}"), k + 1
    return out


def claim_run_dir(out: str | Path, replace: bool = False) -> Path:
    """Where a new run writes its folder ``out``: ``out`` itself when it does not exist or is an
    empty folder; with ``replace``, a new folder beside it that :func:`replace_run_dir` puts in
    its place once the run is written whole (so an old run is neither mixed with the new one nor
    lost to a run that fails); otherwise an :class:`NSBError` that names the folder and what it
    holds."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NSBError(f"--out {out}: a file is there, not a folder; choose another --out")
    held = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if not held:
        return out
    if not replace:
        shown = ", ".join(held[:4]) + (f" and {len(held) - 4} more" if len(held) > 4 else "")
        raise NSBError(f"--out {out}: the folder holds files already ({shown}); choose another --out, "
                       "or pass --replace to replace it whole")
    beside = out.with_name(f".{out.name}.new-{os.getpid()}")
    if beside.exists():
        shutil.rmtree(beside)
    return beside


def replace_run_dir(written: Path, out: str | Path) -> Path:
    """Put the finished run folder ``written`` (from :func:`claim_run_dir`) in place of ``out``:
    the old folder is renamed aside, the new one renamed in, then the old one removed."""
    out = Path(out)
    if written == out:
        return out
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    out.rename(old)
    written.rename(out)
    shutil.rmtree(old, ignore_errors=True)
    return out


def make_run_dir(out: str | Path) -> Path:
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NSBError(f"--out {out}: cannot create the run folder ({exc.strerror})") from None
    return out


def write_mission(mission: Mission, path: Path, header: str) -> None:
    """The resolved mission (every default filled in) with the package version, atomically."""
    from ..version import __version__

    write_atomic(path, dump_mission(mission.model_copy(update={"nsbcontrol": __version__}), header))


def write_run(result: SimulationResult, out: str | Path) -> Path:
    """Write ``mission.yaml``, ``log.parquet`` and ``summary.json`` into ``out`` (created)."""
    from ..version import __version__

    out = make_run_dir(out)
    write_mission(result.mission, out / "mission.yaml",
                  f"# Resolved mission written by nsbcontrol {__version__} (seed {result.mission.seed}).\n"
                  "# Every default is filled in: `nsb run` on this file repeats the run exactly.\n")
    result.log.save(out / "log.parquet")
    result.summary.save(out / "summary.json")
    return out


#: From this many robots on, what a person reads shows the team as a whole: figures draw it as
#: collections (one artist each, a bitmap inside an SVG) and time plots its spread instead of a
#: line per robot, and log.mcap draws it as one marker per step instead of a topic per robot —
#: 10 000 lines, labels or topics are more than a person can see (and took minutes and 84 MB of
#: SVG to draw).
LARGE_TEAM = 50


@dataclass
class RunData:
    """A run read back from its folder: the mission, the summary, the log, and what the figures
    need from them (arrays [step, robot, …], SI units)."""

    folder: Path
    mission: Mission
    summary: RunSummary
    log: Log
    model: RobotModel
    obstacles: list[Obstacle]

    @classmethod
    def from_result(cls, result: SimulationResult, folder: str | Path | None = None) -> RunData:
        """A run in memory (drawn without files; ``folder`` is where figures would be written), its
        mission as :func:`write_run` writes it (with the package version)."""
        from ..version import __version__

        m = result.mission.model_copy(update={"nsbcontrol": __version__})
        return cls(Path(folder) if folder is not None else Path("."), m, result.summary, result.log,
                   build_model(m.robots), build_obstacles(m))

    @classmethod
    def load(cls, folder: str | Path) -> RunData:
        folder = Path(folder)
        for name in ("mission.yaml", "log.parquet", "summary.json"):
            if not (folder / name).is_file():
                raise NSBError(f"{folder}: not a run folder (no {name})")
        mission = load_mission(folder / "mission.yaml")
        summary = RunSummary.load(folder / "summary.json")
        path = folder / "log.parquet"
        try:
            table = Log.read_table(path)
        except (OSError, ValueError):        # pyarrow's ArrowInvalid is a ValueError
            how = "empty" if path.stat().st_size == 0 else "cut short or overwritten"
            raise NSBError(f"{path}: damaged, not a Parquet log ({how}); run the mission again to "
                           "write it") from None
        log = Log.from_table(table, mission.robots.count, str(path))
        return cls(folder, mission, summary, log, build_model(mission.robots), build_obstacles(mission))

    def _level_of(self, offers: Callable[[Any], bool]) -> LevelLog | None:
        """The log of the first task whose spec ``offers`` a role (slots, the barycenter's target)."""
        name = next((t.name for t in self.mission.tasks if offers(t.spec)), None)
        return None if name is None else self.log.levels.get(name)

    # -- what the figures draw -------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.log.n

    @property
    def t(self) -> FloatArray:
        return self.log.t

    @property
    def pose(self) -> FloatArray:
        """True poses (J, n, 3), or the measured ones for a run without ground truth (live)."""
        return self.log.pose if self.log.truth else self.log.measured

    @property
    def measured(self) -> FloatArray:
        return self.log.measured

    @property
    def v(self) -> FloatArray:
        return self.log.v

    @property
    def omega(self) -> FloatArray:
        return self.log.omega

    @property
    def failed(self) -> NDArray[np.bool_]:
        return self.log.failed

    @property
    def formation_error(self) -> FloatArray:
        """‖σ̃_f,i‖ per robot (J, n) of the rigid formation (true poses where known); NaN without one."""
        lv = self._level_of(lambda spec: spec.formation() is not None)
        if lv is None:
            return np.full(self.log.v.shape, np.nan)
        return lv.true_robot_error if self.log.truth else lv.robot_error

    @property
    def barycenter_target(self) -> FloatArray:
        """σ_b,d (J, 2) of the barycenter task; NaN without one."""
        lv = self._level_of(lambda spec: spec.places_barycenter)
        if lv is None or "target_x" not in lv.values:
            return np.full((len(self.t), 2), np.nan)
        return np.stack([lv.values["target_x"], lv.values["target_y"]], axis=1)

    @property
    def safety_distance(self) -> float | None:
        clear = self.mission.clearance()
        return None if clear is None else float(clear.distance)

    @property
    def regions(self) -> list[FloatArray]:
        """Outlines (k, 2) of the regions the mission's tasks keep the robots in
        (:meth:`~nsbcontrol.spec.TaskSpecBase.outlines`: keep_in, arena), m."""
        return [np.asarray(o, dtype=np.float64) for t in self.mission.tasks
                if isinstance(t.spec, TaskSpecBase) for o in t.spec.outlines()]

    @property
    def event_times(self) -> list[float]:
        return [ph.start for ph in self.summary.phases[1:]]

    def avoiding(self, source: str) -> NDArray[np.bool_]:
        """(J, n): robot i had an active obstacle task on ``source`` ("obstacle" or "robot") at step j."""
        return self.log.active.any_of(source)

    def barycenter(self) -> FloatArray:
        """Actual barycenter (J, 2) of the working robots' controlled points."""
        pts = np.stack([self.model.control_points(p) for p in self.pose])
        w = (~self.failed).astype(float)
        return np.asarray((pts * w[..., None]).sum(axis=1) / np.maximum(w.sum(axis=1), 1)[:, None])
