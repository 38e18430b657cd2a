"""Benchmark (not a test): wall time of the shipped missions, reported as a ratio to real time.

Side by side in one run: the default simulation of the paper's 100 s mission (the batched engine,
one compiled loop), the same on the Python control loop (``engine="loop"``, the baseline the
batched engine is measured against) and on the loop with the obstacle task on the numpy reference
path (`controller: {compiled: false}`), which shows what the compiled kernels buy inside the loop;
with ``--mujoco`` the paper's mission in MuJoCo (``world: mujoco``, on the loop); then
`circle_100` and (``--large``)
`grid_10000`; then guided runs of the layout missions `cup` and `mixed` over seeds (the batched
engine with the guide between its kernel calls, beside the same seeds with `guidance: none` and
guided on the loop); then the start-up of the command line: `nsb run paper` as a user types it (no
report, no MCAP), beside the simulate() call inside it.
Usage: python bench/bench_simulation.py [--repeats 5] [--large] [--mujoco]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import heap_option

from nsbcontrol.mission import load_example
from nsbcontrol.sim import simulate
from nsbcontrol.sim.engine import Engine


def wall(repeats: int, compiled: bool, engine: Engine = "auto") -> float:
    paper = load_example("paper")
    controller = paper.controller.model_copy(update={"compiled": compiled})
    mission = paper.model_copy(update={"controller": controller})
    simulate(mission, engine=engine)        # warm-up: kernel cache, imports
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(mission, engine=engine)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def wall_world(repeats: int, world: str) -> float:
    """Median wall time of the paper's mission on the loop in ``world``."""
    mission = load_example("paper").with_changes({"world": world})
    simulate(mission.with_changes({"duration": 1.0, "events": []}))       # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(mission)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def mission_wall(name: str, repeats: int, engine: Engine = "auto",
                 changes: dict[str, object] | None = None) -> tuple[float, float]:
    """Median wall time of simulate() on a shipped mission (with ``changes``, as --set makes
    them), and its simulated duration."""
    mission = load_example(name).with_changes(changes or {})
    simulate(mission.model_copy(update={"duration": 1.0, "events": []}), engine=engine)    # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(mission, engine=engine)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), mission.duration


def guided_wall(name: str, seeds: int) -> dict[str, float]:
    """Mean wall time per run of simulate() over seeds 0…seeds−1 of a shipped layout mission:
    guided on the batched engine (the default), with ``guidance: none``, and guided on the loop."""
    guided = load_example(name)
    variants = {"guided, batch": (guided, "auto"),
                "guidance none, batch": (guided.with_changes({"controller.guidance": "none"}), "auto"),
                "guided, loop": (guided, "loop")}
    out = {}
    for label, (mission, engine) in variants.items():
        simulate(mission.model_copy(update={"seed": seeds}), engine=engine)     # warm-up
        t0 = time.perf_counter()
        for s in range(seeds):
            simulate(mission.model_copy(update={"seed": s}), engine=engine)
        out[label] = (time.perf_counter() - t0) / seeds
    return out


def startup(repeats: int) -> float:
    """Median wall time of `nsb run paper --quiet --no-report --no-mcap` in a new process."""
    nsb = Path(sys.executable).parent / "nsb"
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats + 1):       # the first run loads the kernel cache from disk
            t0 = time.perf_counter()
            subprocess.run([str(nsb), "run", "paper", "--quiet", "--no-report", "--no-mcap",
                            "--out", f"{tmp}/r{k}"], check=True, capture_output=True)
            if k:
                times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--large", action="store_true", help="also grid_10000 (about a minute a run)")
    ap.add_argument("--mujoco", action="store_true", help="also the paper in MuJoCo (the mujoco extra)")
    heap_option.add(ap)
    args = ap.parse_args()
    heap_option.apply(args)
    duration = load_example("paper").duration
    fast = wall(args.repeats, compiled=True)
    loop = wall(args.repeats, compiled=True, engine="loop")
    numpy = wall(args.repeats, compiled=False, engine="loop")
    print(f"paper mission, {duration:g} s simulated (5 robots, 5 ms physics, 200 ms control, safe law)")
    print(f"{'engine':>22} {'wall (s)':>9} {'real time / wall':>17} {'ratio to default':>17}")
    for label, w in (("default (batch)", fast), ("loop", loop), ("loop, numpy obstacles", numpy)):
        print(f"{label:>22} {w:9.4f} {duration / w:16.0f}× {w / fast:16.1f}×")
    if args.mujoco:     # the same mission in MuJoCo, beside the kinematic world on the same loop
        mj = wall_world(args.repeats, "mujoco")
        print(f"{'loop, world: mujoco':>22} {mj:9.4f} {duration / mj:16.0f}× {mj / fast:16.1f}× "
              f"({mj / loop:.1f}× the kinematic loop)")
    # circle_100 assigns its slots by distance, on the loop; with robot i on slot i (fixed) it is
    # the batch's large team, beside the same on the loop
    fixed: dict[str, object] = {"tasks.2.rigid_formation.assign": "fixed"}
    w, duration = mission_wall("circle_100", args.repeats)
    print(f"circle_100: {duration:g} s simulated in {w:.2f} s: {duration / w:.1f}× real time (loop)")
    for name in ["circle_100"] + (["grid_10000"] if args.large else []):
        repeats = args.repeats if name == "circle_100" else 1
        changes = fixed if name == "circle_100" else None
        w, duration = mission_wall(name, repeats, changes=changes)
        w_loop, _ = mission_wall(name, repeats, engine="loop", changes=changes)
        label = f"{name}, fixed slots" if changes else name
        print(f"{label}: {duration:g} s simulated in {w:.2f} s: {duration / w:.1f}× real time "
              f"(loop: {w_loop:.2f} s, {duration / w_loop:.1f}×; loop / default {w_loop / w:.1f}×)")
    for name in ("cup", "mixed"):
        walls = guided_wall(name, 4 * args.repeats)
        base = walls["guidance none, batch"]
        print(f"{name}, seeds 0-{4 * args.repeats - 1}, per run: " + "; ".join(
            f"{label} {w:.3f} s ({w / base:.1f}x)" for label, w in walls.items()))
    cli = startup(args.repeats)
    print(f"nsb run paper (new process, no report): {cli:.2f} s, of which simulate() {fast:.2f} s: "
          f"start-up and files {cli - fast:.2f} s")


if __name__ == "__main__":
    main()
