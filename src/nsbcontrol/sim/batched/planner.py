"""Batched simulation: the seeds of a mission run together in one compiled loop, each equal to its single run.

:func:`simulate_batch` gives the :class:`~nsbcontrol.sim.result.SimulationResult` of
:func:`~nsbcontrol.sim.engine.simulate` for every seed, with the same initial poses, noise, physics,
controller, log, safety monitor and summary, to rounding (the compiled trigonometry may differ
from numpy's vectorized one in the last bit). What does not depend on the seed is planned once in
Python, through the mission's own :class:`~nsbcontrol.control.controller.MissionController`: the stack
at every step after its timed events, packed as the compiled fold's arguments
(:func:`~nsbcontrol.compose.fold_args`). :func:`batch_reason` says why a mission cannot be batched
(then simulate it run by run): today the batch covers point robots and differential drives (no
wheel lag) in teams of up to :data:`MAX_ROBOTS`, whose stack folds (barycenter, rigid formation,
turning or not, obstacle avoidance: the paper's law) under the safe law's barrier, escape and
command check, measured feedback and timed events that need no positions.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ... import _kernels
from ..._kernels import FOLD_AVOID, GRID_MIN_PAIRS
from ...compose import fold_args, trusts_op
from ...control.controller import MissionController
from ...control.guidance.feasibility import feasibility_record
from ...control.guidance.geodesic import Guide, first_guided
from ...control.loop import monitor_args
from ...errors import ArgumentError, MissionError, NotBatchable
from ...mission.build import build_model, initial_poses, resolve_layout, run_streams
from ...mission.schema import Mission
from ...obstacles import Obstacle, ObstacleField
from ...robots import RobotModel, kernel_model
from ...run.log import ActiveRecords, LevelLog, Log
from ...run.metrics import DENSE_PAIRS_MAX, SafetyMonitor
from ...run.summary import summarize
from ...tasks import FoldOp, Task
from ...tasks.obstacle_avoidance import GRID_MIN_ROBOTS
from ..result import SimulationResult
from ..stepped import simulate_streams
from . import kernels as _batch
from .records import AVOIDANCE, BarrierRecord, CheckRecord, Inputs, Outputs, State, Timing
from .records import packed as pack_record

FloatArray = NDArray[np.float64]

#: Room for active obstacle records per robot and step, on average over a run, and beyond.
ACTIVE_ROOM, ACTIVE_SLACK = 4, 1024
#: A group of runs holds at most this many bytes of arrays (a study's chunk may be split).
MEMORY = 256 * 2**20
#: A large team's trajectory buffer: the kernel stops this often for the monitor to read it.
TRAJECTORY_BYTES = 64 * 2**20
#: A guided run that nobody is guided in runs ahead this many control steps at a time.
AHEAD = 25
#: The largest team the batch runs (its pairs come from cell grids; the log of a larger one would
#: hold gigabytes).
MAX_ROBOTS = 20_000


@dataclass
class _Plan:
    """What every seed of a mission shares: the timing, the model and the stack at each step."""

    mission: Mission
    model: RobotModel
    kernel_model: NDArray[np.void]          # (1,) the packed KernelModel
    steps: int
    seg: NDArray[np.intp]                   # (J,) the stack of each step
    tops: NDArray[np.intp]                  # (G,) per stack, how many levels are above the fold
    codes: NDArray[np.intp]                 # (G, L) per stack, the level codes (highest first)
    scal: FloatArray                        # (J, L, 7) per step
    offsets: FloatArray                     # (G + 2 turning steps, n, 2): the formation's offsets
    off_rows: NDArray[np.intp]              # (J, 2) the rows of offsets the fold and the errors read
    avoid: NDArray[np.void]                 # (G,) AVOIDANCE: per stack, the obstacle task's arguments
    obstacles: tuple[NDArray[np.intp], FloatArray, FloatArray]
    verts: FloatArray                       # the obstacles' vertices, obstacle k's from vptr[k]
    vptr: NDArray[np.intp]
    safe: NDArray[np.void]                  # (1,) packed BarrierRecord
    check: NDArray[np.void]                 # (1,) packed CheckRecord
    names: list[list[str]]                  # (G, L) the tasks' names
    levels: dict[str, LevelLog]             # empty records, as the single run makes them
    values: dict[str, dict[str, FloatArray]]    # the tasks' logged values per step
    phase: NDArray[np.int64]
    monitor: tuple[Any, ...]                # the SafetyMonitor's arguments
    guided: str | None                      # the formation task whose stalls the guide watches
    guide: Guide | None                     # the mission's guide, and each step's slots (J, n, 2)
    slots: FloatArray
    phase_starts: list[tuple[float, str | None]] = field(default_factory=list)


def batch_reason(mission: Mission) -> str | None:
    """Why ``mission`` cannot be simulated in a batch, or None when it can."""
    try:
        _plan(mission)
    except NotBatchable as why:
        return str(why)
    return None


def _plan(mission: Mission) -> _Plan:
    model = build_model(mission.robots)
    n = mission.robots.count
    c = mission.controller
    compiled = kernel_model(model)
    if compiled is None:
        raise NotBatchable(f"the {model.kind!r} robot model has no compiled form (the batch runs point "
                           "robots and differential drives without a wheel lag)")
    if n > MAX_ROBOTS:
        raise NotBatchable(f"the batch runs teams of up to {MAX_ROBOTS} robots")
    if mission.world != "kinematic":
        raise NotBatchable(f"the batch runs the kinematic world (world: {mission.world} steps on the loop)")
    if mission.sensing.feedback != "measured":
        raise NotBatchable("the batch runs measured feedback only")
    if c.decentralized is not None:
        raise NotBatchable("the batch runs centralized missions only")
    if c.composition != "nsb" or c.path != "fast":
        raise NotBatchable("the batch runs the fast NSB composition only")
    if any(e.when is not None or e.failure is not None for e in mission.events):
        raise NotBatchable("the batch runs timed events that need no positions (no supervisor, no failure)")
    ctrl = MissionController(mission, model)
    if ctrl.scheme is not None:
        raise NotBatchable(f"the batch runs the NSB law, not the {c.scheme!r} scheme")
    if ctrl.assign != "fixed":
        raise NotBatchable("the batch runs fixed slots (slots assigned by distance need positions)")
    dt, per_control, _, _, total = _timing(mission)
    steps = -(-total // per_control)
    p0 = np.zeros((n, 2))       # a team of the size: the fold ops read no positions
    seg = np.zeros(steps, dtype=np.intp)
    scal_rows: list[FloatArray] = []
    stacks: list[list[Task]] = []
    packed: list[tuple[int, list[int], tuple[Any, ...]]] = []
    phase = np.zeros(steps, dtype=np.int64)
    slots = np.full((steps if ctrl.guide is not None else 0, n, 2), np.nan)
    fixed = False       # whether the slots stay put while the stack does
    phase_starts: list[tuple[float, str | None]] = [(0.0, None)]
    first = ctrl.stack()
    monitor = monitor_args(ctrl, model)
    levels = Log.levels_for(first, steps, n)
    values = {name: {k: np.full(steps, np.nan) for k in lv.values} for name, lv in levels.items()}
    avoidance: list[tuple[Any, ...] | None] = []
    # a turning formation (align_with_path, a spin) has offsets of its own at every step: the
    # fold's (σ_f,d + σ̇_f,d / λ, its op's) and the errors' (σ_f,d)
    turning: list[tuple[int, FloatArray, FloatArray]] = []
    for j in range(steps):
        t = j * per_control * dt
        due = ctrl.due_events(t)
        for ev in due:
            ctrl.apply(ev)
        if due:
            phase_starts.append((t, "+".join(ev.kind for ev in due)))
        phase[j] = len(phase_starts) - 1
        stack = ctrl.stack()
        if ctrl.guide is not None:
            if not stacks or stack is not stacks[-1]:
                fixed = ctrl.slots_fixed()
            slots[j] = slots[j - 1] if fixed and stacks and stack is stacks[-1] else ctrl.slot_points(t)
        top, args = fold_args(stack, p0, t, ctrl.damping)
        if not stacks or stack is not stacks[-1]:
            over = _above_the_fold(stack[:top], ctrl)
            packed.append((top, [code for code, _ in over], args or ()))
            stacks.append(stack)
            ops = [op for _, op in over if op is not None] + [
                op for task in stack[top:] if (op := task.fold_op(p0, t, ctrl.damping)) is not None]
            avoidance.append(next((op.avoid for op in ops if op.avoid is not None), None))
        seg[j] = len(stacks) - 1
        # a turning formation measures its error against σ_f,d, not against the offsets it folds
        sigma_d = next((op.sigma_d for task in stack[top:]
                        if (op := task.fold_op(p0, t, ctrl.damping)) is not None and op.sigma_d is not None),
                       None)
        if sigma_d is not None and args is not None:
            turning.append((j, args[2], sigma_d))
        scal_rows.append(np.zeros((len(stack), 7)) if args is None else
                         np.vstack([np.zeros((top, 7)), args[1]]))
        for task in stack:
            for k, value in task.log_values(t).items():
                if task.name in values and k in values[task.name]:
                    values[task.name][k][j] = value
    L = len(first)
    if any(len(st) != L for st in stacks):
        raise NotBatchable("the batch runs stacks of one size")
    obstacles, verts, vptr = _obstacle_arrays(ctrl.obstacles)
    codes = np.zeros((len(stacks), L), dtype=np.intp)
    offsets = np.zeros((len(stacks) + 2 * len(turning), n, 2))
    off_rows = np.repeat(seg[:, None], 2, axis=1)
    for q, (j, fold_offsets, sigma_d) in enumerate(turning):
        row = len(stacks) + 2 * q
        offsets[row], offsets[row + 1], off_rows[j] = fold_offsets, sigma_d, (row, row + 1)
    avoid = np.zeros(len(stacks), dtype=AVOIDANCE).view(np.recarray)
    for g, ((top, above, args), oa) in enumerate(zip(packed, avoidance, strict=True)):
        codes[g, :top] = above
        if args:
            codes[g, top:] = args[0]
            if len(args[2]):
                offsets[g] = args[2]
        if oa is not None:     # the obstacle task's kernel arguments: d, λ_o, speed, advancing, …, robots
            avoid[g] = (oa[0], oa[1], oa[2], float(oa[3]), int(oa[7]))
    b, cc = ctrl.barrier, ctrl.command_check
    safe = pack_record(BarrierRecord(
        float(ctrl.escape is not None), b.radius if b else 0.0, b.margin if b else 0.0,
        b.period if b else 1.0, b.max_speed if b else np.inf, float(bool(b and b.avoid_robots))))
    check = pack_record(CheckRecord(
        cc.radius if cc else 0.0, cc.margin if cc else 0.0, cc.period if cc else 1.0,
        float(bool(cc and cc.avoid_robots)), cc.samples if cc else 1, float(cc is not None)))
    tops = np.array([top for top, _, _ in packed], dtype=np.intp)
    return _Plan(
        mission, model, pack_record(compiled), steps, seg, tops, codes,
        np.array(scal_rows), offsets, off_rows, avoid, obstacles,
        verts, vptr, safe, check,
        [[t.name for t in st] for st in stacks], levels, values, phase, monitor,
        None if ctrl.guide is None else next(t.name for t in mission.tasks if t.spec.formation() is not None),
        ctrl.guide, slots, phase_starts)


def _redrawn(plan: _Plan, mission: Mission) -> _Plan | None:
    """The plan of ``mission``, another draw of the layout of ``plan``'s mission, from ``plan``:
    the steps' stacks, targets, slots and logged values do not depend on where the obstacles lie,
    only the packed obstacles, the monitor and the guide do (their grid); None unless both draws
    have obstacles (then :func:`_plan` plans it whole)."""
    ctrl = MissionController(mission, plan.model)
    if not ctrl.obstacles or not len(plan.obstacles[0]):
        return None
    obstacles, verts, vptr = _obstacle_arrays(ctrl.obstacles)
    return replace(plan, mission=mission, obstacles=obstacles, verts=verts, vptr=vptr,
                   monitor=monitor_args(ctrl, plan.model), guide=ctrl.guide)


def _obstacle_arrays(obstacles: list[Obstacle]) -> tuple[tuple[NDArray[np.intp], FloatArray, FloatArray],
                                                         FloatArray, NDArray[np.intp]]:
    """The obstacles as the kernels take them: packed (shapes, params, edges), their vertices and
    where each one's start; :class:`NotBatchable` for a shape the kernels do not take."""
    pk = ObstacleField(obstacles).packed if obstacles else None
    if obstacles and pk is None:
        raise NotBatchable("the batch runs the built-in obstacle shapes")
    packed = ((pk.shapes, pk.params, pk.edges) if pk is not None else
              (np.zeros((0, 3), dtype=np.intp), np.zeros((0, 7)), np.zeros((1, 6))))
    verts = [np.asarray(ob.vertices, dtype=np.float64).reshape(-1, 2) for ob in obstacles]
    vptr = np.cumsum([0] + [len(x) for x in verts]).astype(np.intp)
    return packed, np.concatenate(verts) if verts else np.zeros((0, 2)), vptr


def _above_the_fold(levels: list[Task], ctrl: MissionController) -> list[tuple[int, FoldOp | None]]:
    """The codes (and ops) of the levels above the fold: the barrier on top, then a level whose
    op nests with the trap escape (the obstacle task's); anything else is not batched (the
    lowest such level is named: the fold stopped there)."""
    codes: list[tuple[int, FoldOp | None]] = []
    for k, task in enumerate(levels):
        op = (task.escape_op(ctrl.damping) if k == len(levels) - 1 and ctrl.escape is not None
              and trusts_op(type(task), "escape_op") else None)
        if task is ctrl.barrier and k == 0:
            codes.append((_batch.BARRIER, None))
        elif op is not None and op.code == FOLD_AVOID:
            codes.append((_batch.AVOID_ESCAPE, op))
        else:
            codes.append((-1, None))
    if (-1, None) in codes:
        blocker = levels[len(codes) - 1 - [c for c, _ in codes][::-1].index(-1)]
        raise NotBatchable(f"task {blocker.name!r} has no compiled form (the batch runs the stacks "
                           "whose levels fold, under the safe law's barrier and escape)")
    return codes


def _draw_count(total: int, per_control: int, per_measure: int) -> int:
    """How many measurements a run draws: the first, then the newest of each period that has one."""
    count, tick = 1, 0
    while tick < total:
        S = min(per_control, total - tick)
        if (tick + S) // per_measure * per_measure > tick:
            count += 1
        tick += S
    return count


def simulate_batch(mission: Mission, seeds: list[int], threads: bool = False,
                   rngs: list[np.random.Generator] | None = None) -> list[SimulationResult]:
    """``simulate(mission.model_copy(update={"seed": s}))`` for every seed ``s``, in one compiled
    loop (``threads``: the runs on numba's threads); ``rngs``: a generator per run instead of its
    seed's, as ``simulate``'s ``rng``. The runs go in groups of at most :data:`MEMORY` bytes of
    arrays. Raises :class:`NotBatchable` when :func:`batch_reason` finds a reason. A mission with
    a layout has obstacles of its own in every run, so each run is a batch of its own
    (:func:`each_draw`)."""
    if mission.layout:
        out: list[SimulationResult] = []
        for res in each_draw(mission, seeds, threads, rngs):
            if isinstance(res, MissionError):
                raise res
            out.append(res)
        return out
    plan = _plan(mission)
    if rngs is not None and len(rngs) != len(seeds):
        raise ArgumentError("rngs", f"one generator per seed ({len(seeds)})", f"{len(rngs)}")
    group = max(1, int(MEMORY // _bytes_per_run(plan)))
    results: list[SimulationResult] = []
    for k in range(0, len(seeds), group):
        results += _run_group(plan, seeds[k:k + group], threads, None if rngs is None else rngs[k:k + group])
    return results


def each_draw(mission: Mission, seeds: list[int], threads: bool = False,
              rngs: list[np.random.Generator] | None = None) -> Iterator[SimulationResult | MissionError]:
    """The runs of a mission with a layout, seed by seed, as :func:`simulate_batch` makes them
    (each a batch of its own: its packed obstacles, monitor and guide its own, the rest of the
    first draw's plan shared, :func:`_redrawn`); a seed whose layout cannot be drawn gives the
    :class:`MissionError` that says so in its place, and the next seeds run."""
    if len(seeds) > 1:
        _plan(mission)  # what cannot be batched cannot be, whatever the layout: before any run
    first: _Plan | None = None
    for k, s in enumerate(seeds):
        m = mission.model_copy(update={"seed": int(s)})
        rng = None if rngs is None else rngs[k]
        try:    # drawn from a copy: the run itself spawns the same streams from the generator
            drawn = resolve_layout(m, run_streams(m, None if rng is None else copy.deepcopy(rng))[3])
        except MissionError as why:
            yield why
            continue
        plan = _redrawn(first, drawn) if first is not None else None
        if plan is None:
            plan = first = _plan(drawn)
        yield from _run_group(plan, [int(s)], threads, None if rng is None else [rng])


def _timing(mission: Mission) -> tuple[float, int, int, int, int]:
    """The physics step (s) and, in physics steps, the control and measurement periods, the
    command latency and the duration."""
    tm = mission.timing
    dt = tm.physics_step
    return (dt, round(tm.control_period / dt), round(tm.measurement_period / dt),
            round(tm.command_latency / dt), round(mission.duration / dt))


def _segment(plan: _Plan) -> int:
    """Control steps per kernel call: the whole run for a small team (its monitor sees the run at
    once), else enough periods for a trajectory buffer of about TRAJECTORY_BYTES (the monitor of a
    large team sees it period by period, as the loop feeds it)."""
    n = plan.mission.robots.count
    if n <= DENSE_PAIRS_MAX:
        return plan.steps
    per_control = _timing(plan.mission)[1]
    return max(1, min(plan.steps, TRAJECTORY_BYTES // (16 * n * per_control)))


def _capacity(plan: _Plan) -> int:
    """Room for a run's active obstacle records in one kernel call: ACTIVE_ROOM per robot and step
    on average (shipped missions: 0.02-0.9); a run that needs more is run again on the loop."""
    n = plan.mission.robots.count
    return int(_segment(plan) * n * min(len(plan.obstacles[0]) + n - 1, ACTIVE_ROOM) + ACTIVE_SLACK)


def _bytes_per_run(plan: _Plan) -> int:
    """The arrays of one run in a group: its trajectory buffer, its log, its records."""
    n, J, L = plan.mission.robots.count, plan.steps, plan.codes.shape[1]
    ticks = (_segment(plan) + 1) * _timing(plan.mission)[1]
    return int(8 * (2 * ticks * n + 17 * J * n + 2 * J * L * (n + 1) + 6 * _capacity(plan)))


@dataclass
class _Batch:
    """The arrays of a group of runs: what they share and draw, fill and carry."""

    runs: list[Mission]
    kept: list[list[np.random.Generator]]   # each run's streams, for a run that must go on the loop
    start: FloatArray                       # (R, n, 3)
    inputs: Inputs
    out: Outputs
    state: State
    monitors: list[SafetyMonitor]
    active: list[ActiveRecords]
    overflow: NDArray[np.bool_]


def _batch_arrays(plan: _Plan, runs: list[Mission], streams: list[list[np.random.Generator]]) -> _Batch:
    """The arrays of the runs ``runs`` of ``plan`` on their streams (run_streams'), which give
    their initial poses and noise draws here."""
    mission, model = plan.mission, plan.model
    n, R, J = mission.robots.count, len(runs), plan.steps
    dt, per_control, per_measure, latency, total = _timing(mission)
    noise = mission.sensing.noise
    D = _draw_count(total, per_control, per_measure)
    start = np.empty((R, n, 3))
    draws = np.zeros((R, D, n, 3))
    kept = []
    for r, m in enumerate(runs):
        kept.append(copy.deepcopy(streams[r]))
        init_rng, noise_rng, _, _ = streams[r]
        start[r] = initial_poses(m, init_rng)
        # one call draws what the single run draws one measurement at a time, in the same order
        if noise.kind == "uniform":
            draws[r] = noise_rng.uniform(-1.0, 1.0, (D, n, 3))
        elif noise.kind != "none":
            draws[r] = noise_rng.standard_normal((D, n, 3))
    scale = np.array([noise.position, noise.position, np.deg2rad(noise.heading_deg)])
    timing = pack_record(Timing(dt, per_control, per_measure, latency, total, mission.timing.command_latency,
                           GRID_MIN_ROBOTS, GRID_MIN_PAIRS))
    L = plan.codes.shape[1]
    shapes, params, edges = plan.obstacles
    capacity, segment = _capacity(plan), _segment(plan)
    out = Outputs(
        traj=np.empty((R, (segment + 1) * per_control, n, 2)), pose=np.empty((R, J, n, 3)),
        measured=np.empty((R, J, n, 3)), u=np.empty((R, J, n, 2)), v=np.empty((R, J, n)),
        omega=np.empty((R, J, n)), wheels=np.empty((R, J, n, 2)),
        units=np.zeros((R, J, n, 2), dtype=np.int64),
        sat_v=np.zeros((R, J, n), dtype=np.bool_), sat_w=np.zeros((R, J, n), dtype=np.bool_),
        age=np.empty((R, J, n)), err=np.full((R, J, L), np.nan), rerr=np.full((R, J, L, n), np.nan),
        terr=np.full((R, J, L), np.nan), trerr=np.full((R, J, L, n), np.nan),
        act=np.zeros((R, capacity, 5), dtype=np.intp), act_dist=np.zeros((R, capacity)),
        act_count=np.zeros(R, dtype=np.intp))
    state = State(np.empty((R, n, 3)), np.empty((R, n, 3)), np.zeros((R, n, 2)), np.zeros((R, n, 2)),
                  np.full((R, n, 4), -1, dtype=np.intp), np.zeros((R, n), dtype=np.bool_),
                  np.zeros((R, 4), dtype=np.int64))
    inputs = Inputs(start, draws, scale, noise.kind != "none", plan.kernel_model, model.has_units, timing,
                    plan.seg, plan.tops, plan.codes, plan.scal, plan.offsets, plan.off_rows, plan.avoid,
                    shapes, params, edges, plan.verts, plan.vptr, plan.safe, plan.check)
    return _Batch(runs, kept, start, inputs, out, state, [SafetyMonitor(*plan.monitor) for _ in range(R)],
                  [ActiveRecords(J, n) for _ in range(R)], np.zeros(R, dtype=bool))


def _call(plan: _Plan, b: _Batch, threads: bool, j0: int, j1: int, read: bool = True) -> None:
    """Control steps j0:j1 of every run of ``b``, integrated up to step j1, then (``read``) what
    the monitors and the active records take from them and the calls before since the last read."""
    (_batch.run_threads if threads else _batch.run_serial)(b.inputs, b.out, b.state, j0, j1)
    if read:
        _read(plan, b)


def _read(plan: _Plan, b: _Batch) -> None:
    """Give the monitors the trajectory and the active records the rows the kernel has written
    since the last read, and start both buffers afresh."""
    dt, per_control = _timing(plan.mission)[:2]
    capacity = b.out.act.shape[1]
    for r in range(len(b.runs)):
        first, now = int(b.state.counters[r, 3]), int(b.state.counters[r, 0])
        _observe(b.monitors[r], b.out.traj[r, :now - first], first, dt, per_control)
        count = int(b.out.act_count[r])
        b.overflow[r] |= count > capacity
        if not b.overflow[r] and count:
            cols = b.out.act[r, :count]       # by step, then robot
            b.active[r].add_columns(cols[:, 0], cols[:, 1], cols[:, 2], cols[:, 3],
                                    b.out.act_dist[r, :count], cols[:, 4])
        b.state.counters[r, 3], b.out.act_count[r] = now, 0


def _run_group(plan: _Plan, seeds: list[int], threads: bool,
               rngs: list[np.random.Generator] | None) -> list[SimulationResult]:
    wall = time.perf_counter()
    runs = [plan.mission.model_copy(update={"seed": int(s)}) for s in seeds]
    b = _batch_arrays(plan, runs, [run_streams(m, None if rngs is None else rngs[r])
                                   for r, m in enumerate(runs)])
    J, segment = plan.steps, _segment(plan)
    at_start = [False] * len(runs)
    if plan.guide is not None and plan.guided is not None:
        _call(plan, b, threads, 0, 0)      # the first measurement: whose guide acts from the start
        at_start = [plan.guide.starts_any(plan.model.control_points(b.state.measured[r]), plan.slots[0])
                    for r in range(len(runs))]
    if not all(at_start):
        for j0 in range(0, J, segment):
            _call(plan, b, threads, j0, min(j0 + segment, J))
    if (plan.guide is not None or plan.mission.metrics.check_feasibility) and \
            getattr(_batch.run_serial, "signatures", None) and not _kernels.distances_loaded():
        # compiled (not read as Python): the free-space grids of the guide and of the feasibility
        # check (the obstacles' distance at every cell) on the distance kernel rather than numpy,
        # the same bits, 20-45 ms less a run of a layout mission
        _kernels.load_distances()
    share = (time.perf_counter() - wall) / max(len(seeds), 1)
    level = _watched(plan)
    results = []
    for r, m in enumerate(runs):
        if at_start[r]:
            results.append(_guided_run(plan, m, b.kept[r], 0))
            continue
        if b.overflow[r]:
            results.append(simulate_streams(m, b.kept[r]))
            continue
        # until the guide takes a robot guidance does nothing, so a run in which it never would is
        # the guided run; one in which it would runs again, guided from that step on
        first = None if plan.guide is None or level is None else first_guided(
            plan.guide, b.out.rerr[r, np.arange(J), level], b.out.measured[r, :, :, :2],
            _points_at(plan.model, b.out.measured[r]), plan.slots, plan.phase)
        if first is not None:
            results.append(_guided_run(plan, m, b.kept[r], first))
            continue
        results.append(_result(plan, m, r, b.start[r], b.out, b.monitors[r], b.active[r],
                               time.perf_counter() - share))
    return results


def _watched(plan: _Plan) -> NDArray[np.intp] | None:
    """Each step's level of the formation whose errors the guide watches (None without a guide)."""
    if plan.guide is None or plan.guided is None:
        return None
    return np.array([names.index(plan.guided) for names in plan.names], dtype=np.intp)[plan.seg]


def _guided_run(plan: _Plan, mission: Mission, streams: list[np.random.Generator],
                first: int) -> SimulationResult:
    """The guided run of one seed (on its streams) whose guide first acts at control step
    ``first``: the kernel runs the steps before it at once (they are the unguided run's), then
    one step at a time; between two calls the mission's controller makes the step's references
    from its measurement (:meth:`~nsbcontrol.control.controller.MissionController.guide_step`, as
    the loop does) and the step's fold reads them: the formation's offsets, the barycenter's
    target and the robots that escape no obstacle. The loop's run; a turning formation, a stack
    whose shape the references would change and a run with more active records than the room
    for them go on the loop."""
    wall = time.perf_counter()
    n, J, G = mission.robots.count, plan.steps, len(plan.tops)
    ctrl = MissionController(mission, plan.model)
    guide, level = ctrl.guide, _watched(plan)
    if guide is None or plan.guide is None or level is None or len(plan.offsets) > G:
        return simulate_streams(mission, copy.deepcopy(streams))
    # the mission's grid and ways, made already
    guide.adopt(plan.guide)
    b = _batch_arrays(plan, [mission], [copy.deepcopy(streams)])
    scal, off_rows = plan.scal.copy(), plan.off_rows.copy()
    offsets = np.concatenate([plan.offsets, np.zeros((J, n, 2))])      # row G + j: step j's, when guided
    b.inputs = b.inputs._replace(scal=scal, offsets=offsets, off_rows=off_rows)
    values = {name: {k: v.copy() for k, v in vals.items()} for name, vals in plan.values.items()}
    dt, per_control = _timing(mission)[:2]
    exempt = b.state.exempt[0]
    p0 = np.zeros((n, 2))
    one_level = bool((level == level[0]).all())
    phase_step = 0
    for j in range(first):          # the unguided steps' events, as the loop applies them
        if _apply_due(ctrl, j * per_control * dt):
            phase_step = j
    segment = _segment(plan)
    for j0 in range(0, max(first, 1), segment):     # up to step ``first``: its measurement is in
        _call(plan, b, False, j0, min(j0 + segment, first))
    j = first
    while j < J:
        if j > first and not guide.guided and not guide.yielding and guide.leading is None and segment == J:
            # nobody is guided: run ahead, unguided, to where the guide would act next
            k = _run_ahead(plan, b, guide, level, j)
            if k is None:
                break
            for jj in range(j, k):
                if _apply_due(ctrl, jj * per_control * dt):
                    phase_step = jj
            j = k
        t = j * per_control * dt
        points = plan.model.control_points(b.state.measured[0])
        due = _apply_due(ctrl, t)
        if due:
            phase_step = j
        if one_level:       # a view: no copy of the phase's rows at every period
            errors = b.out.rerr[0, phase_step:j, level[0]]
        else:
            rows = np.arange(phase_step, j)
            errors = b.out.rerr[0, rows, level[rows]]
        ctrl.guide_step(t, points, errors, b.out.measured[0, phase_step:j, :, :2], due)
        if ctrl.references or ctrl.led:
            stack, g = ctrl.stack(), plan.seg[j]
            top, args = fold_args(stack, p0, t, ctrl.damping)
            if args is None or top != plan.tops[g] or not np.array_equal(args[0], plan.codes[g, top:]) \
                    or not len(args[2]):
                return simulate_streams(mission, copy.deepcopy(streams))
            scal[j, top:] = args[1]
            offsets[G + j] = args[2]
            off_rows[j] = G + j
            for task in stack:
                for key, value in task.log_values(t).items():
                    if task.name in values and key in values[task.name]:
                        values[task.name][key][j] = value
        exempt[:] = False
        if ctrl.escape is not None and ctrl.escape.exempt:
            exempt[sorted(ctrl.escape.exempt)] = True
        _call(plan, b, False, j, j + 1, read=(j + 1 - first) % segment == 0 or j + 1 == J)
        j += 1
    if b.overflow[0]:
        return simulate_streams(mission, copy.deepcopy(streams))
    guided = replace(plan, values=values)
    return _result(guided, mission, 0, b.start[0], b.out, b.monitors[0], b.active[0], wall)


def _run_ahead(plan: _Plan, b: _Batch, guide: Guide, level: NDArray[np.intp], j: int) -> int | None:
    """Run the one run of ``b`` from step ``j``, where nobody is guided or makes way, towards its
    end (``level``: each step's level of the formation whose errors the guide watches), a stretch
    of :data:`AHEAD` steps at a time: the guide acts next at the step :func:`first_guided` finds
    from ``j`` on, the run's own until then. None when it never does (the run is done); else the
    run is back at the start of that step's stretch and run up to the step, which is returned."""
    J = plan.steps
    s = j
    while s < J:
        e = min(s + AHEAD, J)
        _read(plan, b)
        saved = [a.copy() for a in b.state]
        _call(plan, b, False, s, e, read=False)
        # a step's stall looks at the steps before it, its start at its own measurement: the
        # stretch's rows decide every step in it
        k = first_guided(guide, b.out.rerr[0, np.arange(e), level[:e]], b.out.measured[0, :e, :, :2],
                         _points_at(plan.model, b.out.measured[0]), plan.slots[:e], plan.phase[:e],
                         since=s)
        if k is not None:
            for now, then in zip(b.state, saved, strict=True):
                now[...] = then
            b.out.act_count[0] = 0
            for errors in (b.out.err, b.out.rerr, b.out.terr, b.out.trerr):
                errors[0, s:] = np.nan      # the kernel keeps a step's largest obstacle error: afresh
            if k > s:
                _call(plan, b, False, s, k, read=False)
            return k
        s = e
    _read(plan, b)
    return None


def _apply_due(ctrl: MissionController, t: float) -> bool:
    """Apply the timed events due at ``t`` (the batch has no others); whether a phase starts."""
    due = ctrl.due_events(t)
    for ev in due:
        ctrl.apply(ev)
    return bool(due)


def _points_at(model: RobotModel, measured: FloatArray) -> Callable[[int], FloatArray]:
    """A run's controlled points at step j (n, 2), from its measured poses, made when asked for."""
    def at(j: int) -> FloatArray:
        points: FloatArray = model.control_points(measured[j])
        return points
    return at


def _observe(monitor: SafetyMonitor, traj: FloatArray, first: int, dt: float, per_control: int) -> None:
    """The trajectory from tick ``first`` on: a small team's at once (its fixed pairs make this the
    loop's period-by-period report), a large team's a control period at a time, as the loop feeds
    it (its cell grid of pairs is made per block)."""
    if not len(traj):
        return
    if traj.shape[1] <= DENSE_PAIRS_MAX:
        monitor.observe(first * dt, dt, traj)
        return
    for k in range(0, len(traj), per_control):
        monitor.observe((first + k) * dt, dt, traj[k:k + per_control])


def _result(plan: _Plan, mission: Mission, r: int, start: FloatArray, out: Outputs,
            monitor: SafetyMonitor, active: ActiveRecords, wall: float) -> SimulationResult:
    """Run ``r`` of the batch as the single run's result: its log, monitor and summary."""
    J, n = plan.steps, mission.robots.count
    tick_dt, per_control = _timing(mission)[:2]
    levels: dict[str, LevelLog] = {}
    for name, lv in plan.levels.items():
        levels[name] = LevelLog(lv.kind, lv.set_based, lv.per_robot, lv.error.copy(), lv.robot_error.copy(),
                                lv.true_error.copy(), lv.true_robot_error.copy(),
                                {k: v.copy() for k, v in plan.values[name].items()})
    err, rerr, terr, trerr = out.err[r], out.rerr[r], out.terr[r], out.trerr[r]
    for g, names in enumerate(plan.names):
        rows = np.flatnonzero(plan.seg == g)
        for L, name in enumerate(names):
            rec = levels.get(name)
            if rec is None:
                continue
            rec.error[rows] = err[rows, L]
            if rec.per_robot:
                rec.robot_error[rows] = rerr[rows, L]
            if not rec.set_based:
                rec.true_error[rows] = terr[rows, L]
                if rec.per_robot:
                    rec.true_robot_error[rows] = trerr[rows, L]
    units = out.units[r] if plan.model.has_units else None
    times = np.asarray(np.arange(J) * per_control * tick_dt, dtype=np.float64)    # ControlLoop.time
    log = Log(times, out.pose[r], out.measured[r], out.u[r], out.v[r], out.omega[r],
              out.wheels[r], units, out.sat_v[r], out.sat_w[r], np.zeros((J, n), dtype=bool),
              plan.phase.copy(), active, levels, True, out.age[r])
    summary = summarize(mission, log, monitor.report(), list(plan.phase_starts), [], plan.model.kind,
                        start, wall, feasibility=feasibility_record(mission, start))
    return SimulationResult(mission, log, summary, "batch")


def warm_up(threads: bool = False) -> None:
    """Compile the batched loop for the argument types the library passes (or load it from numba's
    cache): a two-step batch of the shipped paper mission under the safe law."""
    from ...mission import load_example

    mission = load_example("paper")
    simulate_batch(mission.model_copy(update={"duration": 0.4, "events": []}), [0], threads)
