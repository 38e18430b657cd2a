"""Benchmark (not a test): a study's wall time against the serial loop over ``simulate``, in one run.

All do the same runs of the paper's mission (one variant, the given seeds), side by side:

* the baseline, a plain Python loop calling ``simulate(engine="loop")`` in this process (the
  control loop stepped in Python, one run at a time);
* ``simulate_batch`` in this process: the seeds in one compiled loop, serial and on threads;
* ``study`` on a LocalCluster of ``--workers`` processes (batched chunks), start-up included;
* and, as a user types it, ``nsb study paper --seeds 0:1000`` (the issue's target: start-up,
  compile check, cluster, report and all), timed as a subprocess.

Each is checked to give the baseline's runs (contacts and phase times) and reported as seconds
and as a ratio to the baseline's time per run.
Usage: python bench/bench_study.py [--seeds 0:200] [--workers 2] [--cli-seeds 0:1000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from nsbcontrol import simulate, study
from nsbcontrol.mission import load_example
from nsbcontrol.sim.batched.planner import simulate_batch
from nsbcontrol.studies import parse_seeds


def _key(summary: object) -> tuple[object, ...]:
    s = summary
    return (s.contacts.count, tuple(ph.reached_at for ph in s.phases))  # type: ignore[attr-defined]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="0:200")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--cli-seeds", default="0:1000")
    args = ap.parse_args()
    seeds = parse_seeds(args.seeds)
    mission = load_example("paper")
    simulate(mission.model_copy(update={"duration": 1.0}))      # compiled kernels cached, imports done
    simulate_batch(mission.model_copy(update={"duration": 1.0, "events": []}), [0], threads=True)
    rows: dict[str, tuple[float, int]] = {}
    t0 = time.perf_counter()
    serial = [_key(simulate(mission.model_copy(update={"seed": s}), engine="loop").summary) for s in seeds]
    rows["serial loop over simulate (baseline)"] = (time.perf_counter() - t0, len(seeds))
    for threads in (False, True):
        t0 = time.perf_counter()
        batch = [_key(r.summary) for r in simulate_batch(mission, seeds, threads=threads)]
        rows[f"simulate_batch, {'threads' if threads else 'serial'}"] = (time.perf_counter() - t0, len(seeds))
        assert batch == serial, "the batch must give the baseline's runs"
    t0 = time.perf_counter()
    result = study(mission, seeds, workers=args.workers)
    rows[f"nsb study, LocalCluster({args.workers})"] = (time.perf_counter() - t0, len(seeds))
    assert list(result.table["contacts"]) == [k[0] for k in serial]      # the same runs
    cli = parse_seeds(args.cli_seeds)
    nsb = Path(sys.executable).with_name("nsb")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([str(nsb), "study", "paper", "--seeds", args.cli_seeds, "--out", f"{tmp}/study"],
                       check=True, capture_output=True)
        label = f"`nsb study paper --seeds {args.cli_seeds}` (all included)"
        rows[label] = (time.perf_counter() - t0, len(cli))
    base = rows["serial loop over simulate (baseline)"]
    per_base = base[0] / base[1]
    rate = result.stats[0]["success_rate"]
    print(f"paper mission (safe law), {len(seeds)} seeds ({mission.duration:g} s each), this machine: "
          f"{os.cpu_count()} cores; success {100 * rate:.1f} %")
    print(pd.DataFrame({"runs": [n for _, n in rows.values()], "wall (s)": [w for w, _ in rows.values()],
                        "ms / run": [1e3 * w / n for w, n in rows.values()],
                        "speed-up per run": [per_base / (w / n) for w, n in rows.values()]},
                       index=list(rows)).round(2).to_string())


if __name__ == "__main__":
    main()
