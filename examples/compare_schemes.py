"""The README's "How NSB compares": a table and a figure from a study over controller schemes.

    nsb study paper --seeds 0:1000 --set controller.scheme=nsb,weighted,competitive,cbf_qp,orca \\
        --out runs/schemes-paper
    python examples/compare_schemes.py runs/schemes-paper --figure docs/images/schemes_paper.png

Prints a Markdown table, one row per scheme: success rate with its 95 % Wilson interval, runs with
a contact and the deepest contact, time to the first and second formation (median / 95th
percentile over the runs that reached it), mean path length per robot, control effort ∑‖u‖T,
saturated commands, and the controller's wall time per control step.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

SCHEME = "set.controller.scheme"


def _q(values: pd.Series | None, q: float) -> str:
    """The q-th percentile of the finite values, s; — when none (no run got there, or the
    mission has no such phase)."""
    if values is None:
        return "—"
    v = values.to_numpy(dtype=float, na_value=np.nan)
    v = v[np.isfinite(v)]
    return f"{np.percentile(v, q):.1f}" if v.size else "—"


def table(study: Path) -> tuple[str, pd.DataFrame, list[dict]]:
    df = pd.read_parquet(study / "results.parquet")
    stats = {s["settings"].get("controller.scheme", s["label"]): s
             for s in json.loads((study / "study.json").read_text())["variants"]}
    head = ("| scheme | success (95 % interval) | contact runs (deepest) "
            "| first formation (from t = 0), median / p95 | second formation (from its event), median / p95 "
            "| path per robot | effort ∑‖u‖T | saturated v | wall per step |")
    lines = [head, "|" + "---|" * 9]
    for scheme, rows in df.groupby(SCHEME, sort=False):
        s = stats[scheme]
        lo, hi = s["interval_95"]
        contact = rows["contacts"] > 0
        depth = rows.loc[contact, "contact_depth"].max() if contact.any() else 0.0
        lines.append(
            f"| `{scheme}` | {s['successes']}/{s['runs']} = {100 * s['success_rate']:.1f} % "
            f"({100 * lo:.1f}–{100 * hi:.1f} %) | {int(contact.sum())} ({100 * depth:.1f} cm) | "
            f"{_q(rows['phase0_reached_at'], 50)} / {_q(rows['phase0_reached_at'], 95)} s "
            f"({int(rows['phase0_reached_at'].notna().sum())} reached) | "
            f"{_q(rows.get('phase1_settling_time'), 50)} / {_q(rows.get('phase1_settling_time'), 95)} s | "
            f"{rows['path_length'].mean():.2f} m | {rows['control_effort'].mean():.1f} m | "
            f"{100 * rows['saturated_v'].mean():.1f} % | {1e3 * rows['wall_per_step'].median():.2f} ms |")
    return "\n".join(lines), df, list(stats.values())


def figure(df: pd.DataFrame, stats: list[dict], out: Path, title: str) -> None:
    schemes = list(dict.fromkeys(df[SCHEME]))
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 0.9 + 0.5 * len(schemes)), sharey=True)
    y = np.arange(len(schemes))
    by = {s["settings"].get("controller.scheme"): s for s in stats}
    rate = np.array([100 * by[k]["success_rate"] for k in schemes])
    lo = np.array([100 * by[k]["interval_95"][0] for k in schemes])
    hi = np.array([100 * by[k]["interval_95"][1] for k in schemes])
    a.errorbar(rate, y, xerr=np.maximum(0, [rate - lo, hi - rate]), fmt="o", color="k", capsize=4)
    a.set_xlim(0, 104)
    a.set_xlabel("success (%), 95 % Wilson interval")
    a.grid(alpha=0.3, axis="x")
    data = [df.loc[df[SCHEME] == k, "phase0_reached_at"].dropna().to_numpy() for k in schemes]
    b.boxplot([d if d.size else [np.nan] for d in data], positions=y, orientation="horizontal", widths=0.5,
              whis=(5, 95), showfliers=False)
    b.set_xlabel("time to the first formation (s): runs that reached it, 5–95 %")
    b.grid(alpha=0.3, axis="x")
    a.set_yticks(y, schemes)          # after the box plot, which sets its own ticks
    a.set_ylim(len(schemes) - 0.5, -0.5)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", type=Path, help="a study folder (results.parquet, study.json)")
    ap.add_argument("--figure", type=Path, help="write the figure (PNG) here")
    args = ap.parse_args()
    text, df, stats = table(args.study)
    print(text)
    if args.figure is not None:
        spec = json.loads((args.study / "study.json").read_text())
        figure(df, stats, args.figure, f"{spec['mission']}: seeds {spec['seeds']}, {spec['runs']} runs")


if __name__ == "__main__":
    main()
