"""One chunk of a study's runs, as a worker runs it: missions in, one flat row of metrics per run out.

This module is what Dask ships to the workers, so it takes plain data (the mission as a dict, seeds)
and returns plain rows; a run that raises becomes a row with its error message.
"""

from __future__ import annotations

import time
import traceback
from typing import Any

import numpy as np

from ..heap import keep_heap
from ..mission import Mission, parse_mission
from ..run.summary import RunSummary
from ..sim import simulate
from ..sim.batched.planner import each_draw, simulate_batch
from ..sim.result import SimulationResult


def metrics_row(result: SimulationResult) -> dict[str, Any]:
    """The summary of a run, flattened into one row (SI units; None where it does not apply)."""
    s: RunSummary = result.summary
    m: Mission = result.mission
    ok, reason = s.judge(m)
    mr, mc = s.min_robot_distance, s.min_obstacle_clearance
    row: dict[str, Any] = {
        "success": ok, "reason": reason,
        "contacts": s.contacts.count,
        "contacts_robot_robot": s.contacts.robot_robot.count,
        "contacts_robot_obstacle": s.contacts.robot_obstacle.count,
        "contact_depth": max(s.contacts.robot_robot.deepest, s.contacts.robot_obstacle.deepest),
        "contact_time": s.contacts.robot_robot.total_time + s.contacts.robot_obstacle.total_time,
        "intrusions": s.intrusions.count, "intrusion_time": s.intrusions.total_time,
        "intrusion_depth": s.intrusions.deepest,
        "stalls": s.stalls.count,
        "stall_time": float(sum(e.duration for e in s.stalls.episodes)),
        "min_robot_distance": None if mr is None else mr.value,
        "min_obstacle_clearance": None if mc is None else mc.value,
        "saturated_v": s.saturations.v / max(s.saturations.samples, 1),
        "saturated_omega": s.saturations.omega / max(s.saturations.samples, 1),
        "saturated_v_count": s.saturations.v, "saturated_omega_count": s.saturations.omega,
        "failed_robots": len(s.failed),
    }
    row["path_length"], row["control_effort"] = _path_and_effort(result)
    for k, ph in enumerate(s.phases):
        row[f"phase{k}_reached_at"] = ph.reached_at
        row[f"phase{k}_settling_time"] = ph.settling_time
        for name, err in ph.mean_errors.items():
            row[f"phase{k}_mean_error.{name}"] = err
    for name, err in s.final_errors.items():
        row[f"final_error.{name}"] = err
    if s.observer:
        row["observer_final_error"] = s.observer.get("final_error")
        row["observer_mean_error"] = s.observer.get("mean_error")
        row["observer_converged_at"] = s.observer.get("converged_at")
        sent = s.observer.get("messages", {}).get("sent", 0)
        row["messages_lost"] = s.observer.get("messages", {}).get("lost", 0) / max(sent, 1)
    # a run whose slots cannot all be reached with clearance d is counted apart from the others
    f = s.feasibility
    row["feasible"] = bool(f["feasible"]) if f else None
    row["narrowest_way"] = f.get("narrowest") if f else None
    row["fail_x"], row["fail_y"] = _failure_positions(result, ok)
    return row


def _path_and_effort(result: SimulationResult) -> tuple[float, float]:
    """The robots' mean path length (m, from the poses at the control rate) and the control effort
    ``Σ_j Σ_i ‖u_ij‖ T`` (m: the distance the commanded point velocities ask for)."""
    log = result.log
    pose = log.pose if log.truth else log.measured
    steps = np.diff(pose[:, :, :2], axis=0)
    path = float(np.nansum(np.hypot(steps[..., 0], steps[..., 1]), axis=0).mean()) if len(steps) else 0.0
    T = result.mission.timing.control_period
    effort = float(np.nansum(np.hypot(log.u[..., 0], log.u[..., 1])) * T)
    return path, effort


def _failure_positions(result: SimulationResult, ok: bool) -> tuple[list[float], list[float]]:
    """Where a failed run failed: the robots of its first contact where they touched, else the
    robots that did not reach their targets where they ended (empty for a success)."""
    if ok:
        return [], []
    s, log = result.summary, result.log
    pose = log.pose if log.truth else log.measured
    firsts = s.contacts.robot_robot.first + s.contacts.robot_obstacle.first
    if firsts:
        first = min(firsts, key=lambda f: f["t"])
        j = int(np.clip(np.searchsorted(log.t, first["t"]) - 1, 0, len(log.t) - 1))
        robots = first.get("robots") or first.get("robot_obstacle", [])[:1]
        xy = pose[j, robots, :2]
    else:
        tol = result.mission.metrics.tolerance
        bad = np.zeros(log.n, dtype=bool)
        for lv in log.levels.values():
            if lv.per_robot and not lv.set_based:
                per = lv.true_robot_error if log.truth else lv.robot_error
                bad |= np.nan_to_num(per[-1], nan=0.0) >= tol
        xy = pose[-1, bad if bad.any() else slice(None), :2]
    return [float(x) for x in xy[:, 0]], [float(y) for y in xy[:, 1]]


def run_chunk(mission: dict[str, Any], variant: int, seeds: list[int]) -> list[dict[str, Any]]:
    """Simulate ``mission`` (plain data, as validated by the schema) at each seed; one row per run:
    ``variant``, ``seed``, the metrics, ``error`` (None, or the exception of a run that raised),
    ``simulator`` ("batch" when the run went in the batched simulator, "single" on the loop),
    ``wall_time`` (s; a batch's share per run) and ``wall_per_step`` (s per control step)."""
    keep_heap()         # a worker process is the study's own (a no-op after its first chunk)
    base = parse_mission(mission, "study")
    steps = max(round(base.duration / base.timing.control_period), 1)
    t0 = time.perf_counter()
    try:    # a seed whose layout cannot be drawn is an error row; the others still run batched
        batch = list(each_draw(base, seeds)) if base.layout else simulate_batch(base, seeds)
    except Exception:   # not batchable (or a batch that raised): run by run, each error its own row
        batch = None
    if batch is not None:
        each = (time.perf_counter() - t0) / max(len(seeds), 1)
        rows = []
        for seed, res in zip(seeds, batch, strict=True):
            if isinstance(res, Exception):
                got = _error(res) | {"simulator": "single"}
            else:
                got = metrics_row(res) | {"error": None,
                                          "simulator": "single" if res.engine == "loop" else "batch"}
            rows.append({"variant": variant, "seed": int(seed), **got, "wall_time": each,
                         "wall_per_step": each / steps})
        return rows
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        row: dict[str, Any] = {"variant": variant, "seed": int(seed)}
        try:
            row.update(metrics_row(simulate(base.model_copy(update={"seed": int(seed)}), engine="loop")))
            row["error"] = None
        except Exception as exc:  # a run that raises is a result too: the study goes on
            row.update(_error(exc))
        row["simulator"] = "single"
        row["wall_time"] = time.perf_counter() - t0
        row["wall_per_step"] = row["wall_time"] / steps
        rows.append(row)
    return rows


def _error(exc: BaseException) -> dict[str, Any]:
    """The row of a run that raised ``exc``: failed, and the exception with where it was raised."""
    last = traceback.extract_tb(exc.__traceback__)[-1:]
    where = f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})" if last else ""
    return {"success": False, "reason": "error", "error": f"{type(exc).__name__}: {exc}{where}"}
