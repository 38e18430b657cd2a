"""`python -m tests.hostile [GROUP …]`: run the hostile corpus, print what was not answered well and
the outcomes per class (markdown); `--json FILE` also writes every case's outcome."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from . import corpus
from .runner import as_json, run

parser = argparse.ArgumentParser(prog="python -m tests.hostile")
parser.add_argument("groups", nargs="*", help="only these classes (default: every class)")
parser.add_argument("--json", type=Path, help="write every case's outcome here")
args = parser.parse_args()
cases = [c for c in corpus.everything() if not args.groups or c.group in args.groups]
with tempfile.TemporaryDirectory(prefix="nsb-hostile-") as tmp:
    report = run(cases, Path(tmp), progress=True)
if args.json:
    args.json.write_text(as_json(report))
print(report.markdown())
sys.exit(1 if report.bad() else 0)
