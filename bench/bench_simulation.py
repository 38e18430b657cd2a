"""Benchmark (not a test): wall time of the shipped missions, reported as a ratio to real time.

Side by side in one run: the default simulation of the paper's 100 s mission, and the same mission
with the obstacle task on the numpy reference path (`controller: {compiled: false}`), the baseline
that shows what the compiled kernels buy in the whole loop; then `circle_100` and (``--large``)
`grid_10000`; then the start-up of the command line: `nsb run paper` as a user types it (no report,
no MCAP), beside the simulate() call inside it.
Usage: python bench/bench_simulation.py [--repeats 5] [--large]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from nsbcontrol.mission import load_example
from nsbcontrol.sim import simulate


def wall(repeats: int, compiled: bool) -> float:
    paper = load_example("paper")
    controller = paper.controller.model_copy(update={"compiled": compiled})
    mission = paper.model_copy(update={"controller": controller})
    simulate(mission)                       # warm-up: kernel cache, imports
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(mission)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def mission_wall(name: str, repeats: int) -> tuple[float, float]:
    """Median wall time of simulate() on a shipped mission, and its simulated duration."""
    mission = load_example(name)
    simulate(mission)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(mission)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), mission.duration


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
    args = ap.parse_args()
    duration = load_example("paper").duration
    fast = wall(args.repeats, compiled=True)
    numpy = wall(args.repeats, compiled=False)
    print(f"paper mission, {duration:g} s simulated (5 robots, 5 ms physics, 200 ms control)")
    print(f"{'path':>10} {'wall (s)':>9} {'real time / wall':>17}")
    print(f"{'default':>10} {fast:9.3f} {duration / fast:16.0f}×")
    print(f"{'numpy':>10} {numpy:9.3f} {duration / numpy:16.0f}×")
    print(f"numpy / default: {numpy / fast:.2f}×")
    for name in ["circle_100"] + (["grid_10000"] if args.large else []):
        w, duration = mission_wall(name, args.repeats if name == "circle_100" else 1)
        print(f"{name}: {duration:g} s simulated in {w:.2f} s: {duration / w:.1f}× real time")
    cli = startup(args.repeats)
    print(f"nsb run paper (new process, no report): {cli:.2f} s, of which simulate() {fast:.2f} s: "
          f"start-up and files {cli - fast:.2f} s")


if __name__ == "__main__":
    main()
