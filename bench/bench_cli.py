"""Benchmark (not a test): what a person waits for at the command line, each command a new process.

Warm (numba's cache holds the kernels; the first command, which loads them into the OS's file
cache, is left out), through the ``nsb`` console script beside this Python (``python -m
nsbcontrol`` where there is none). Each command is timed ``--repeat`` times and the best wall
time kept. The baseline beside each: the same command with its figures drawn in one process
(``NSBCONTROL_FIGURE_HELPER=0``); and ``nsb --version``, what every command pays before it does
anything, beside ``python -c 'import nsbcontrol.cli'``, the same import with the garbage
collector on (as a program importing the library makes it).
Usage: python bench/bench_cli.py [--repeat 3] [--mission paper]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def wall(args: list[str], env: dict[str, str] | None = None) -> float:
    start = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True, env={**os.environ, **(env or {})})
    return time.perf_counter() - start


def best(repeat: int, make: object) -> float:
    return min(make() for _ in range(repeat))  # type: ignore[operator]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--mission", default="paper")
    a = ap.parse_args()
    script = Path(sys.executable).with_name("nsb")      # what a user types: the console script
    nsb = [str(script)] if script.is_file() else [sys.executable, "-m", "nsbcontrol"]
    one = {"NSBCONTROL_FIGURE_HELPER": "0"}
    with tempfile.TemporaryDirectory() as tmp:
        runs = iter(range(10_000))

        def run(*extra: str, env: dict[str, str] | None = None) -> float:
            return wall([*nsb, "run", a.mission, "--quiet", "--out", f"{tmp}/r{next(runs)}", *extra], env)

        run("--no-report", "--no-mcap")          # the kernels into the file cache
        folder = f"{tmp}/report"
        wall([*nsb, "run", a.mission, "--quiet", "--out", folder])
        imports = [sys.executable, "-c", "import nsbcontrol.cli"]
        rows = [
            ("python -c 'import nsbcontrol.cli'", best(a.repeat, lambda: wall(imports)), None),
            ("nsb --version", best(a.repeat, lambda: wall([*nsb, "--version"])), None),
            (f"nsb validate {a.mission}", best(a.repeat, lambda: wall([*nsb, "validate", a.mission])), None),
            (f"nsb run {a.mission} --no-report --no-mcap",
             best(a.repeat, lambda: run("--no-report", "--no-mcap")), None),
            (f"nsb run {a.mission} --no-report", best(a.repeat, lambda: run("--no-report")), None),
            (f"nsb run {a.mission}", best(a.repeat, run), best(a.repeat, lambda: run(env=one))),
            (f"nsb report {Path(folder).name}", best(a.repeat, lambda: wall([*nsb, "report", folder])),
             best(a.repeat, lambda: wall([*nsb, "report", folder], one))),
        ]
    print(f"{'command':44s} {'wall':>8s} {'one process':>12s} {'ratio':>6s}")
    for name, t, base in rows:
        print(f"{name:44s} {t:7.2f}s " + (f"{base:11.2f}s {base / t:5.2f}x" if base else ""))


if __name__ == "__main__":
    main()
