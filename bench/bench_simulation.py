"""Benchmark (not a test): wall time of the paper's 100 s mission, reported as a ratio to real time.

Side by side in one run: the default simulation, and the same mission with the obstacle task on the
numpy reference path (`controller: {compiled: false}` in the mission), the baseline that shows what
the compiled kernel buys in the whole loop. Usage: python bench/bench_simulation.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    duration = load_example("paper").duration
    fast = wall(args.repeats, compiled=True)
    numpy = wall(args.repeats, compiled=False)
    print(f"paper mission, {duration:g} s simulated (5 robots, 5 ms physics, 200 ms control)")
    print(f"{'path':>10} {'wall (s)':>9} {'real time / wall':>17}")
    print(f"{'default':>10} {fast:9.3f} {duration / fast:16.0f}×")
    print(f"{'numpy':>10} {numpy:9.3f} {duration / numpy:16.0f}×")
    print(f"numpy / default: {numpy / fast:.2f}×")


if __name__ == "__main__":
    main()
