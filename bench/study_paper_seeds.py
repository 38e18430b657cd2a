"""Study (not a test): the paper's mission over many seeds — who reaches both formations in time,
who touches, who stalls. Usage: python bench/study_paper_seeds.py [--seeds 0 50] [--skip 7]"""

from __future__ import annotations

import argparse
from collections import Counter

from nsbcontrol.mission import load_example
from nsbcontrol.sim import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs=2, default=[0, 51], metavar=("FIRST", "END"))
    ap.add_argument("--skip", type=int, nargs="*", default=[7], help="seeds left out (the default one)")
    args = ap.parse_args()
    base = load_example("paper")
    seeds = [s for s in range(*args.seeds) if s not in args.skip]
    tally: Counter[str] = Counter()
    print(f"{'seed':>5} {'first (s)':>10} {'second (s)':>11} {'contacts':>9} {'stalls':>7} {'min dist':>9}")
    for seed in seeds:
        s = simulate(base.model_copy(update={"seed": seed})).summary
        first, second = s.phases[0], s.phases[1]
        ok1 = first.reached_at is not None and first.reached_at <= 25.0
        ok2 = second.settling_time is not None and second.settling_time <= 30.0
        tally["both formations"] += ok1 and ok2
        tally["first formation"] += ok1
        tally["second formation"] += ok2
        tally["contact"] += s.contacts.count > 0
        tally["stall"] += s.stalls.count > 0
        f = "—" if first.reached_at is None else f"{first.reached_at:.1f}"
        g = "—" if second.settling_time is None else f"{second.settling_time:.1f}"
        d = "—" if s.min_robot_distance is None else f"{s.min_robot_distance.value:.3f}"
        print(f"{seed:>5} {f:>10} {g:>11} {s.contacts.count:>9} {s.stalls.count:>7} {d:>9}", flush=True)
    print(f"\n{len(seeds)} seeds: " + ", ".join(f"{k}: {v}" for k, v in tally.items()))


if __name__ == "__main__":
    main()
