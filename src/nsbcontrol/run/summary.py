"""A run's summary as typed records (summary.json, with a schema version): computed, saved, read, shown.

:func:`summarize` turns a run's log and safety monitor into a :class:`RunSummary`;
:meth:`RunSummary.save` / :meth:`RunSummary.load` write and read ``summary.json`` (validated by
pydantic from the dataclasses below, so a file that does not fit says where);
:func:`summary_sections` is the one formatter behind the console tables and the HTML report.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import TypeAdapter, ValidationError

from ..errors import NSBError
from ..files import json_safe, write_json
from ..numbering import numbers, robots

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from ..mission.schema import Mission
    from .log import Log

#: Version of the summary.json layout; :meth:`RunSummary.load` refuses other versions.
SUMMARY_SCHEMA_VERSION = 2


@dataclass(frozen=True)
class Phase:
    """A phase of the mission (every event starts one), when its targets were reached and held,
    and each equality task's convergence error on average over the phase (m): how well a
    formation held together on its way, besides where it ended."""

    start: float
    end: float
    event: str | None
    reached_at: float | None
    settling_time: float | None
    mean_errors: dict[str, float | None] = field(default_factory=dict)


@dataclass(frozen=True)
class RobotPairDistance:
    value: float
    robots: list[int]
    t: float


@dataclass(frozen=True)
class Clearance:
    value: float
    robot: int
    obstacle: int
    t: float


@dataclass(frozen=True)
class Episodes:
    """Intervals during which a condition held (contacts, intrusions): how many, for how long in
    all (s), the deepest (m), and the first ones (keys and start times)."""

    count: int
    total_time: float
    deepest: float
    first: list[dict[str, Any]]


@dataclass(frozen=True)
class Contacts:
    count: int
    robot_robot: Episodes
    robot_obstacle: Episodes


@dataclass(frozen=True)
class Intrusions:
    count: int
    total_time: float
    deepest: float
    robot_robot: Episodes
    robot_obstacle: Episodes


@dataclass(frozen=True)
class Stall:
    robot: int
    start: float
    duration: float


@dataclass(frozen=True)
class Stalls:
    count: int
    episodes: list[Stall]


@dataclass(frozen=True)
class Saturations:
    v: int
    omega: int
    samples: int


@dataclass(frozen=True)
class AvoidanceTime:
    """How long (s) robot ``robot`` had an active obstacle task on ``source`` ``index``."""

    robot: int
    source: str
    index: int
    time: float


@dataclass(frozen=True)
class LoopReport:
    """A live run's control loop: period, jitter, missed deadlines (s)."""

    target_period: float
    steps: int
    mean_period: float | None
    jitter: float | None
    max_period: float | None
    missed_deadlines: int
    max_compute: float | None


@dataclass(frozen=True)
class RunSummary:
    """The metrics of one run (simulated or live), as written to ``summary.json``.

    ``final_errors`` maps each equality task to its final convergence error (the largest robot
    error of a task that splits over robots, e.g. the formation; the norm otherwise), m;
    ``final_robot_errors`` gives the per-robot errors of the tasks that have them.
    """

    mission: str
    seed: int
    nsbcontrol: str
    duration: float
    robots: int
    model: str
    #: The poses the run started from (null for a robot never seen: a live run halted at the start).
    initial_poses: list[list[float | None]]
    phases: list[Phase]
    min_robot_distance: RobotPairDistance | None
    min_obstacle_clearance: Clearance | None
    contacts: Contacts
    intrusions: Intrusions
    stalls: Stalls
    saturations: Saturations
    avoidance: list[AvoidanceTime]
    failed: list[int]
    final_errors: dict[str, float | None]
    final_robot_errors: dict[str, list[float | None]]
    wall_time: float
    live: bool = False
    loop: LoopReport | None = None
    halted: str | None = None
    stop_failures: list[str] = field(default_factory=list)
    #: A live run's end: robots confirmed stopped, and robots whose stop was not confirmed.
    stopped: list[int] = field(default_factory=list)
    may_be_moving: list[int] = field(default_factory=list)
    #: A live run's links and pose source: firmware, exchanges, retries, late replies, datagrams.
    io: dict[str, Any] = field(default_factory=dict)
    #: A decentralized run's observer: ``final_error`` and ``mean_error`` (the largest robot's
    #: estimation error at the end and on average, m), ``converged_at`` (from when it stays below
    #: the tolerance, s) and the network's ``messages`` (sent, lost, delivered).
    observer: dict[str, Any] = field(default_factory=dict)
    #: Whether every slot can be reached with the clearance d (``metrics.check_feasibility``):
    #: ``feasible``, ``d``, the ``narrowest`` way's clearance and where, the slots that cannot be
    #: reached and why (``unreachable``: robot, phase, what, point, why), a ``message``.
    feasibility: dict[str, Any] = field(default_factory=dict)
    schema_version: int = SUMMARY_SCHEMA_VERSION

    # -- reading ---------------------------------------------------------------------------------
    @property
    def converged(self) -> bool:
        """Every phase reached its targets and held them to its end."""
        return all(ph.reached_at is not None for ph in self.phases)

    def __repr__(self) -> str:
        return f"RunSummary({self.mission!r}, seed {self.seed}: {self.verdict()[1]})"

    def verdict(self) -> tuple[bool, str]:
        """(safe and converged, a one-line verdict)."""
        c = self.contacts.count
        words = ["no contact" if not c else f"{c} contact(s)",
                 "every phase converged" if self.converged else "not every phase converged"]
        if self.stalls.count:
            words.append(f"{self.stalls.count} stall(s)")
        if self.halted:
            words.append(f"halted: {self.halted}")
        if self.may_be_moving:
            words.append(f"{robots(self.may_be_moving)} MAY STILL BE MOVING")
        return (not c and self.converged and not self.halted and not self.may_be_moving), ", ".join(words)

    def judge(self, mission: Mission) -> tuple[bool, str]:
        """(success, the reasons when not) by the mission's ``metrics.success``: every phase reached
        (within its time limit), contacts and stalls within their allowance, not halted."""
        rule = mission.metrics.success
        limits = rule.phase_time_limits or []
        reasons = []
        if self.contacts.count > rule.max_contacts:
            reasons.append("contact")
        for k, ph in enumerate(self.phases):
            limit = limits[k] if k < len(limits) else None
            if ph.reached_at is None:
                reasons.append(f"phase {k} not reached")
            elif limit is not None and ph.settling_time is not None and ph.settling_time > limit + 1e-9:
                reasons.append(f"phase {k} late")
        if rule.max_stalls is not None and self.stalls.count > rule.max_stalls:
            reasons.append("stall")
        if self.halted:
            reasons.append("halted")
        return not reasons, "; ".join(reasons)

    # -- files -----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain data (what summary.json holds; NaN and inf as None)."""
        # asdict copies record by record: a large team's 10⁵ avoidance times, flat, go directly
        out: dict[str, Any] = json_safe(asdict(replace(self, avoidance=[])))
        out["avoidance"] = [{**vars(a), "time": a.time if math.isfinite(a.time) else None}
                            for a in self.avoidance]
        return out

    @classmethod
    def from_dict(cls, data: Any, source: str = "summary") -> RunSummary:
        """Validate plain data as a summary; a wrong version or field raises NSBError naming it."""
        version = data.get("schema_version", SUMMARY_SCHEMA_VERSION) if isinstance(data, dict) else None
        if version is not None and version != SUMMARY_SCHEMA_VERSION:
            raise NSBError(f"{source}: summary schema_version {data.get('schema_version')!r}; this "
                           f"nsbcontrol reads version {SUMMARY_SCHEMA_VERSION} (re-run the mission)")
        try:
            summary: RunSummary = _ADAPTER.validate_python(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"])
            raise NSBError(f"{source}: {where}: {err['msg']}") from None
        return summary

    def save(self, path: str | Path) -> None:
        """Write ``summary.json`` atomically."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> RunSummary:
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise NSBError(f"{p}: cannot read the summary ({exc})") from None
        return cls.from_dict(data, str(p))


_ADAPTER: TypeAdapter[RunSummary] = TypeAdapter(RunSummary)


# -- computing ------------------------------------------------------------------------------------
def reached_at(times: NDArray[np.float64], ok: NDArray[np.bool_]) -> float | None:
    """First time from which ``ok`` holds until the end of the series (None if it never settles)."""
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(times[0] if len(bad) == 0 else times[bad[-1] + 1])


def stall_episodes(times: NDArray[np.float64], slow: NDArray[np.bool_], min_time: float) -> list[Stall]:
    """Episodes (robot, start, duration) where ``slow`` (J, n) holds for longer than ``min_time``."""
    J, n = slow.shape
    dt = float(times[1] - times[0]) if J > 1 else 0.0
    # every robot's runs of slow steps at once: its rising and falling edges, robot by robot
    padded = np.zeros((n, J + 2), dtype=np.int8)
    padded[:, 1:-1] = slow.T
    edges = np.diff(padded, axis=1)
    (robot, a), (_, b) = np.nonzero(edges == 1), np.nonzero(edges == -1)
    duration = (b - a) * dt
    return [Stall(int(r), float(times[k]), float(d)) for r, k, d in zip(robot, a, duration, strict=True)
            if d > min_time]


def summarize(mission: Mission, log: Log, safety: dict[str, Any],
              phase_starts: list[tuple[float, str | None]], failed: list[int], model: str,
              start: NDArray[np.float64], wall: float, messages: dict[str, int] | None = None,
              **live: Any) -> RunSummary:
    """The run's metrics from its log and safety monitor report (``SafetyMonitor.report()``).

    A phase's targets are reached when every equality task's convergence error is below the
    mission's tolerance (on the true poses where the world knows them, else on the measured
    ones), and held from then to the end of the phase. A stall is a robot slower than
    ``stall_speed`` whose largest robot error exceeds ``stall_error`` for longer than ``stall_time``.
    """
    m = mission.metrics
    times = log.t
    goals = {name: lv for name, lv in log.levels.items() if not lv.set_based}
    conv = {name: lv.convergence_error(log.truth) for name, lv in goals.items()}
    ok = np.ones(len(times), dtype=bool)
    for err in conv.values():
        if np.isfinite(err).any():
            ok &= np.nan_to_num(err, nan=0.0) < m.tolerance
    phases = []
    bounds = [s for s, _ in phase_starts] + [mission.duration]
    for k, (t0, why) in enumerate(phase_starts):
        sel = (times >= t0 - 1e-9) & (times < bounds[k + 1] - 1e-9)
        r = reached_at(times[sel], ok[sel])
        means = {name: float(np.nanmean(err[sel])) if np.isfinite(err[sel]).any() else None
                 for name, err in conv.items()}
        phases.append(Phase(t0, bounds[k + 1], why, r, None if r is None else r - t0, means))
    robot_err = np.zeros(log.v.shape)
    for lv in goals.values():
        if lv.per_robot:
            per = lv.true_robot_error if log.truth else lv.robot_error
            robot_err = np.fmax(robot_err, np.nan_to_num(per, nan=0.0))
    slow = (np.abs(log.v) < m.stall_speed) & (robot_err > m.stall_error) & ~log.failed
    stalls = stall_episodes(times, slow, m.stall_time)
    robot, source, index, spent = log.active.task_times(mission.timing.control_period)
    # the times are a few multiples of the period: Python's round once for each, and columns made
    # lists at once (a large team's summary holds 10⁵ of these records)
    values, which = np.unique(spent, return_inverse=True)
    spent = np.array([round(v, 6) for v in values.tolist()])[which]
    poses = start.round(6)
    initial = poses.tolist() if np.isfinite(poses).all() else \
        [[v if np.isfinite(v) else None for v in row] for row in poses.tolist()]

    def last(x: NDArray[np.float64]) -> float | None:
        return float(x[-1]) if len(x) and np.isfinite(x[-1]) else None

    return RunSummary.from_dict({
        "mission": mission.name, "seed": mission.seed, "nsbcontrol": _version(),
        "duration": mission.duration, "robots": mission.robots.count, "model": model,
        "initial_poses": initial,
        "phases": [asdict(p) for p in phases],
        **safety,
        "stalls": {"count": len(stalls), "episodes": [asdict(s) for s in stalls]},
        "saturations": {"v": int(log.saturated_v.sum()), "omega": int(log.saturated_omega.sum()),
                        "samples": int(log.saturated_v.size)},
        "avoidance": [{"robot": r, "source": s, "index": i, "time": v} for r, s, i, v in
                      zip(robot.tolist(), source.tolist(), index.tolist(), spent.tolist(), strict=True)],
        "failed": sorted(failed),
        "final_errors": {name: last(err) for name, err in conv.items()},
        "final_robot_errors": {name: _final_robot_errors(lv, log.truth) for name, lv in goals.items()
                               if lv.per_robot},
        "wall_time": time.perf_counter() - wall,
        "observer": observer_summary(log, m.tolerance, messages),
        **live,
    })


def observer_summary(log: Log, tolerance: float, messages: dict[str, int] | None) -> dict[str, Any]:
    """The observer part of a decentralized run's summary (empty for a centralized one)."""
    if log.estimate_error is None:
        return {}
    with np.errstate(all="ignore"):
        worst = np.nanmax(log.estimate_error, axis=1) if log.estimate_error.size else np.zeros(0)
    seen = np.isfinite(worst)
    if not seen.any():
        return {"messages": dict(messages or {})}
    return {"final_error": float(worst[seen][-1]), "mean_error": float(worst[seen].mean()),
            "converged_at": reached_at(log.t[seen], worst[seen] < tolerance),
            "messages": dict(messages or {})}


def _final_robot_errors(lv: Any, truth: bool) -> list[float | None]:
    per = lv.true_robot_error if truth else lv.robot_error
    return [None if not np.isfinite(x) else float(x) for x in (per[-1] if len(per) else [])]


def _version() -> str:
    from ..version import __version__

    return __version__


# -- reading it to a person -----------------------------------------------------------------------
def _fmt(x: float | None, unit: str = "", digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}{unit}"


def summary_sections(s: RunSummary, mission: Mission) -> dict[str, list[list[str]]]:
    """The summary as tables of text (the console and report.html both show these):
    ``phases`` (a header row, then one row per phase) and ``safety`` (label, value rows)."""
    tasks = list(dict.fromkeys(name for ph in s.phases for name in ph.mean_errors))
    phases = [["phase", "starts (s)", "event", "reached and held at (s)", "settling (s)",
               *(f"mean error: {name} (m)" for name in tasks)]]
    for k, ph in enumerate(s.phases):
        phases.append([str(k), f"{ph.start:g}", ph.event or "start", _fmt(ph.reached_at, digits=1),
                       _fmt(ph.settling_time, digits=1), *(_fmt(ph.mean_errors.get(name)) for name in tasks)])
    mr, mc, it, sat = s.min_robot_distance, s.min_obstacle_clearance, s.intrusions, s.saturations
    m = mission.metrics
    safety = [
        ["min robot–robot centre distance",
         "—" if mr is None else f"{mr.value:.3f} m (robots {numbers(mr.robots)}, t = {mr.t:.2f} s)"],
        ["min robot–obstacle clearance (rim)",
         "—" if mc is None else
         f"{mc.value:.3f} m (robot {mc.robot + 1}, obstacle {mc.obstacle}, t = {mc.t:.2f} s)"],
        ["contacts", str(s.contacts.count)],
        ["safety-area intrusions",
         f"{it.count} ({it.total_time:.1f} s in all, deepest {it.deepest * 100:.1f} cm)"],
        [f"stalls (slow with a large error > {m.stall_time:g} s)", str(s.stalls.count)],
        ["saturated commands (v / ω)", f"{sat.v} / {sat.omega} of {sat.samples}"],
    ]
    safety += [[f"final error: {name}", _fmt(err, " m")] for name, err in s.final_errors.items()]
    if s.feasibility:
        safety.append(["feasibility", str(s.feasibility.get("message", ""))])
    if s.observer:
        o = s.observer
        safety.append(["observer error (largest robot)", f"final {_fmt(o.get('final_error'), ' m')}, mean "
                       f"{_fmt(o.get('mean_error'), ' m')}, below {m.tolerance:g} m from "
                       f"{_fmt(o.get('converged_at'), ' s', 1)}"])
    if s.loop is not None:
        lp = s.loop
        safety.append(["control loop", f"mean period {_fmt(lp.mean_period, ' s', 4)}, jitter "
                                       f"{_fmt(lp.jitter, ' s', 4)}, {lp.missed_deadlines} missed "
                                       "deadlines"])
    if s.live:
        late = s.io.get("late_replies")
        if late is not None:
            safety.append(["late replies (per robot)", str(late)])
        poses = s.io.get("poses")
        if poses:
            safety.append(["pose datagrams", ", ".join(f"{k} {v}" for k, v in poses.items())])
        safety.append(["robots confirmed stopped", numbers(s.stopped) or "none"])
        if s.may_be_moving:
            safety.append(["MAY STILL BE MOVING",
                           f"{robots(s.may_be_moving)}: " + "; ".join(s.stop_failures)])
    return {"phases": phases, "safety": safety}
