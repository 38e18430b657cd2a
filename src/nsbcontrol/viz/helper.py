"""A second process that draws some of a run's figures while this one draws the others.

matplotlib draws on one core; a run's eight figures take it a couple of seconds. ``nsb run`` and
``nsb report`` start a :class:`FigureHelper` before the work that precedes the figures (the
simulation, reading the log), so the helper's own start-up (Python, numpy, matplotlib: about a
second) is over by the time there is something to draw. The figures are then shared out one at a
time: this process takes them from the start of the list, the helper from the end, until none is
left. A figure is the same bytes whichever process draws it. A helper that fails (a plug-in's
obstacle it cannot load, a process that died) leaves its figures to this process.

The helper is ``python -m nsbcontrol.viz.helper``, a process of its own that reads one job a line
on its standard input and answers each on its standard output (JSON), so nothing of this
process's state, nor its ``__main__``, is copied or run again there.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: ``NSBCONTROL_FIGURE_HELPER=0`` draws every figure in the process that asks for it.
ENV = "NSBCONTROL_FIGURE_HELPER"
#: How long this process waits for the helper's last figure once its own are drawn, s.
STALL = 300.0


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not on Linux
        return os.cpu_count() or 1


class FigureHelper:
    """The helper process, ready to draw figures of run folders; a context manager that stops it."""

    def __init__(self) -> None:
        self._proc = subprocess.Popen([sys.executable, "-m", "nsbcontrol.viz.helper"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, bufsize=1)
        self._shares = 0        # each share reads its run afresh

    @classmethod
    def start(cls) -> FigureHelper | None:
        """A helper, or None on a single core (it would only take turns with this process), where
        no process can be started, or with ``NSBCONTROL_FIGURE_HELPER=0`` in the environment."""
        if _cores() < 2 or os.environ.get(ENV, "") == "0":
            return None
        try:
            return cls()
        except OSError:
            return None

    def __enter__(self) -> FigureHelper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stop(self) -> None:
        """Tell the helper there is nothing more to draw: it exits while this process goes on."""
        try:
            if self._proc.stdin is not None:
                self._proc.stdin.close()
        except OSError:
            pass                    # it is gone already

    def close(self) -> None:
        """Stop the helper now, however far it got (every figure it was given is written, and
        atomically: nothing half-drawn is left; one still starting has nothing to finish)."""
        self.stop()
        if self._proc.poll() is None:
            self._proc.terminate()
        self._proc.wait()
        if self._proc.stdout is not None:
            self._proc.stdout.close()

    def _ask(self, job: dict[str, Any]) -> list[Path] | None:
        """One job done by the helper: the files it wrote, or None when it could not."""
        proc = self._proc
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(job) + "\n")
            proc.stdin.flush()
            answer = json.loads(proc.stdout.readline() or "{}")
        except (OSError, ValueError):
            return None
        paths = answer.get("written")
        return None if paths is None else [Path(p) for p in paths]

    def share(self, stems: Sequence[str], draw: Callable[[str], list[Path]], folder: Path, out: Path,
              formats: tuple[str, ...]) -> dict[str, list[Path]]:
        """The files of every figure of ``stems``: this process draws them from the start with
        ``draw`` while the helper takes them from the end (reading the run from ``folder``,
        writing into ``out``); what the helper fails to draw is drawn here."""
        self._shares += 1
        left = deque(stems)
        lock = threading.Lock()
        theirs: dict[str, list[Path]] = {}
        failed: list[str] = []

        def feed() -> None:
            while True:
                with lock:
                    if not left:
                        return
                    stem = left.pop()
                written = self._ask({"share": self._shares, "folder": str(folder), "out": str(out),
                                     "stem": stem, "formats": list(formats)})
                if written is None:
                    failed.append(stem)
                    return          # a helper that failed once is not trusted with more
                theirs[stem] = written

        helping = threading.Thread(target=feed, name="figure-helper", daemon=True)
        helping.start()
        done: dict[str, list[Path]] = {}
        while True:
            with lock:
                if not left:
                    break
                stem = left.popleft()
            done[stem] = draw(stem)
        helping.join(timeout=STALL)
        if helping.is_alive():      # hung: stopped, and its figure is drawn here
            self._proc.kill()
            helping.join()
        for stem in failed:
            done[stem] = draw(stem)
        return {**done, **theirs}


def _serve() -> None:
    """The helper's side: import what a figure needs, load matplotlib's fonts, then draw each job."""
    import io

    from ..startup import importing, own

    own()
    with importing():
        import pyarrow.parquet  # noqa: F401  (reading the log)

        from ..run.folder import RunData
        from .figures import FIGURES, new_figure, save_figure

        fig, ax = new_figure(figsize=(1, 1))
        ax.set_title("0.1 (m)")
        fig.savefig(io.BytesIO(), format="png")
    loaded: dict[str, Any] = {}
    for line in sys.stdin:
        try:
            job = json.loads(line)
            if loaded.get("share") != job["share"]:
                loaded.update(share=job["share"], run=RunData.load(job["folder"]))
            written = save_figure(FIGURES[job["stem"]](loaded["run"]), Path(job["out"]), job["stem"],
                                  tuple(job["formats"]))
            answer: dict[str, Any] = {"written": [str(p) for p in written]}
        except Exception as exc:    # whatever it is, the figure is drawn by the process that asked
            answer = {"error": f"{type(exc).__name__}: {exc}"}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    _serve()
