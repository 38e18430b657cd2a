"""Runs the hostile corpus: each case in a forked child under a timeout, its outcome sorted into
ok, traceback, hang, wrong (a silent wrong result) or lost (data lost)."""

from __future__ import annotations

import contextlib
import io
import json
import multiprocessing
import os
import re
import sys
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# each case runs in a child forked from a parent that has run the kernels; GNU OpenMP, numba's
# default threading layer here, aborts a forked child that uses it (its workqueue layer does not)
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

OUTCOMES = ("ok", "traceback", "hang", "wrong", "lost")
PROGRESS = re.compile(r"^\S+ study: \d+/\d+ runs, \d+ failures?, \d+ s$")


@dataclass(frozen=True)
class Verdict:
    outcome: str
    detail: str = ""


@dataclass(frozen=True)
class Case:
    """One hostile case: ``act(folder)`` does what the user would and judges it."""

    group: str
    name: str
    act: Callable[[Path], Verdict]
    timeout: float = 60.0


@dataclass
class Answer:
    """What the `nsb` entry point did in this process."""

    code: int
    out: str
    err: str
    raised: str = ""          # a traceback that escaped main() (never should)

    @property
    def lines(self) -> list[str]:
        """stderr's lines but a study's progress lines (printed off a terminal as it goes)."""
        return [ln for ln in self.err.splitlines() if ln.strip() and not PROGRESS.match(ln)]


def nsb(*args: str, cwd: Path | None = None) -> Answer:
    """`nsb ARGS` in this process, its stdout and stderr captured."""
    from nsbcontrol.cli import main

    out, err = io.StringIO(), io.StringIO()
    old_argv, old_cwd = sys.argv, os.getcwd()
    sys.argv = ["nsb", *args]
    raised = ""
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except BaseException:
                raised = traceback.format_exc()
                code = -1
    finally:
        sys.argv = old_argv
        os.chdir(old_cwd)
    return Answer(code, out.getvalue(), err.getvalue(), raised)


def judge(answer: Answer, code: int, says: str | None = None, *, one_line: bool = True) -> Verdict:
    """The CLI's answer against what a careful tool answers: exit ``code`` and, for a refusal, one
    line on stderr matching ``says`` (a regex)."""
    if answer.raised or "Traceback (most recent call last)" in answer.err + answer.out:
        return Verdict("traceback", (answer.raised or answer.err)[-600:])
    if answer.code not in (0, 1, 2):
        return Verdict("traceback", f"exit {answer.code}: {answer.err[-300:]}")
    if answer.code != code:
        return Verdict("wrong", f"exit {answer.code}, expected {code}: {answer.err[-300:] or answer.out[-300:]}")
    if says is not None:
        if one_line and len(answer.lines) != 1:
            return Verdict("wrong", f"{len(answer.lines)} lines on stderr: {answer.err[-400:]}")
        if not any(re.search(says, ln) for ln in (answer.lines if not one_line else answer.lines[-1:])):
            return Verdict("wrong", f"{answer.lines!r} does not say {says!r}")
    return Verdict("ok")


def raises(call: Callable[[], Any], says: str) -> Verdict:
    """An API call that must raise the project's own error, its message matching ``says``."""
    from nsbcontrol.errors import NSBError

    try:
        call()
    except NSBError as exc:
        if "\n" in str(exc) or not re.search(says, str(exc)):
            return Verdict("wrong", f"{exc!s} does not say {says!r}")
        return Verdict("ok")
    except BaseException:
        return Verdict("traceback", traceback.format_exc()[-600:])
    return Verdict("wrong", "no error raised")


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` and its bytes (to prove nothing already written was lost)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _child(case: Case, folder: Path, conn: Any) -> None:
    try:
        verdict = case.act(folder)
    except BaseException:
        verdict = Verdict("traceback", traceback.format_exc()[-600:])
    conn.send((verdict.outcome, verdict.detail))
    conn.close()


def run_case(case: Case, folder: Path) -> Verdict:
    """The case in a forked child (so a hang is a timeout, and no case's state leaks into the next)."""
    folder.mkdir(parents=True, exist_ok=True)
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(case, folder, child))
    proc.start()
    child.close()
    try:
        if parent.poll(case.timeout):
            outcome, detail = parent.recv()
            proc.join(10)
            return Verdict(outcome, detail)
        return Verdict("hang", f"no answer within {case.timeout:g} s")
    except EOFError:
        proc.join(10)
        return Verdict("traceback", f"the case's process died (exit {proc.exitcode})")
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join(10)


@dataclass
class Report:
    rows: list[tuple[Case, Verdict]] = field(default_factory=list)

    def counts(self) -> dict[str, dict[str, int]]:
        table: dict[str, dict[str, int]] = {}
        for case, verdict in self.rows:
            table.setdefault(case.group, dict.fromkeys(OUTCOMES, 0))[verdict.outcome] += 1
        return table

    def bad(self) -> list[tuple[Case, Verdict]]:
        return [(c, v) for c, v in self.rows if v.outcome != "ok"]

    def markdown(self) -> str:
        counts = self.counts()
        lines = ["| class | cases | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * (len(OUTCOMES) + 1)]
        total = dict.fromkeys(OUTCOMES, 0)
        for group, row in counts.items():
            lines.append(f"| {group} | {sum(row.values())} | " + " | ".join(str(row[o]) for o in OUTCOMES) + " |")
            for o in OUTCOMES:
                total[o] += row[o]
        lines.append(f"| all | {sum(total.values())} | " + " | ".join(str(total[o]) for o in OUTCOMES) + " |")
        return "\n".join(lines)


def warm(root: Path) -> None:
    """Load the CLI and the kernels once in the parent, so every forked case finds them in memory."""
    answer = nsb("run", "paper", "--quiet", "--no-report", "--no-mcap", "--set", "duration=0.4",
                 "--set", "events=[]", "--out", str(root / "warm"))
    if answer.code != 0:
        raise RuntimeError(f"the warm-up run failed: {answer.err or answer.raised}")


def run(cases: Iterable[Case], root: Path, progress: bool = False) -> Report:
    warm(root)
    report = Report()
    for i, case in enumerate(cases):
        verdict = run_case(case, root / f"{i:04d}")
        report.rows.append((case, verdict))
        if progress and verdict.outcome != "ok":
            print(f"{case.group} / {case.name}: {verdict.outcome}: {verdict.detail}", file=sys.stderr)
    return report


def as_json(report: Report) -> str:
    return json.dumps([{"group": c.group, "name": c.name, "outcome": v.outcome, "detail": v.detail}
                       for c, v in report.rows])
