"""Benchmark (not a test): a study's wall time against the serial loop over ``simulate``, in one run.

Both do the same runs of the paper's mission (one variant, the given seeds): the baseline is a plain
Python loop calling ``simulate`` in this process; the study runs on a LocalCluster of ``--workers``
processes, start-up included. Reported as seconds and as a ratio.
Usage: python bench/bench_study.py [--seeds 0:200] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import time

import pandas as pd

from nsbcontrol import simulate, study
from nsbcontrol.mission import load_example
from nsbcontrol.studies import parse_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="0:200")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    args = ap.parse_args()
    seeds = parse_seeds(args.seeds)
    mission = load_example("paper")
    simulate(mission.model_copy(update={"duration": 1.0}))      # compiled kernels cached, imports done
    t0 = time.perf_counter()
    serial = [simulate(mission.model_copy(update={"seed": s})).summary.contacts.count for s in seeds]
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = study(mission, seeds, workers=args.workers)
    t_study = time.perf_counter() - t0
    assert list(result.table["contacts"]) == serial      # the same runs
    rate = result.stats[0]["success_rate"]
    print(f"paper mission, {len(seeds)} seeds ({mission.duration:g} s each), this machine: "
          f"{os.cpu_count()} cores; success {100 * rate:.1f} %")
    print(pd.DataFrame({"wall (s)": [t_serial, t_study],
                        "runs / s": [len(seeds) / t_serial, len(seeds) / t_study]},
                       index=["serial loop over simulate", f"nsb study, LocalCluster({args.workers})"])
          .round(2).to_string())
    print(f"study / serial wall time: {t_study / t_serial:.2f}  (speed-up {t_serial / t_study:.2f}x)")


if __name__ == "__main__":
    main()
