"""The hostile corpus (tests/hostile): every case of every class gets its careful answer — one
line and exit 2 for a refusal, no traceback, no hang, no silent wrong result, nothing lost."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .hostile import corpus

ROOT = Path(__file__).resolve().parents[1]
GROUPS = sorted({c.group for c in corpus.everything()})


def test_the_corpus_is_large_and_covers_every_class() -> None:
    cases = corpus.everything()
    assert len(cases) >= 300
    assert set(GROUPS) == {"missions", "arguments", "run folders", "studies", "api", "live"}
    names = [(c.group, c.name) for c in cases]
    assert len(names) == len(set(names)), "two cases of one name"


@pytest.mark.parametrize("group", GROUPS)
def test_every_hostile_case_gets_a_careful_answer(group: str, tmp_path: Path) -> None:
    """The group's cases in a fresh process (each in a child forked from it, under a timeout)."""
    out = tmp_path / "outcomes.json"
    env = {**os.environ, "MPLBACKEND": "Agg", "COLUMNS": "200"}
    done = subprocess.run([sys.executable, "-m", "tests.hostile", group, "--json", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1200)
    assert out.exists(), done.stderr[-3000:]
    rows = json.loads(out.read_text())
    assert rows and all(r["group"] == group for r in rows)
    bad = [f"{r['name']}: {r['outcome']}: {r['detail']}" for r in rows if r["outcome"] != "ok"]
    assert not bad, "\n".join(bad)
