"""Everything a run folder is drawn and exported as: figures, report.html, log.mcap, log.csv, animations.

:func:`render` is the one pipeline behind ``nsb run``, ``nsb report``, ``nsb live`` and the tests.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import NSBError
from ..run.folder import RunData

if TYPE_CHECKING:
    from .helper import FigureHelper


def render(folder: str | Path, *, report: bool = True, mcap: bool = True, csv: bool = False,
           animation: str | None = None, fps: int = 10, speed: float = 4.0, svg: bool = False,
           helper: FigureHelper | None = None, run: RunData | None = None) -> list[Path]:
    """Draw a run folder's figures (PNG; ``svg``: SVG too; with a ``helper``, shared with its
    process) and report.html (``report``), write log.mcap and its Foxglove layout (``mcap``) and
    log.csv (``csv``), and an animation (``animation``: "gif" or "mp4"); returns the files
    written. ``run``: the folder's run already in memory (``RunData.from_result``), not read
    back from it."""
    if not (report or mcap or csv) and animation is None:
        return []           # reading a large run back for nothing took `nsb run` seconds
    if run is None:
        run = RunData.load(folder)
    written: list[Path] = []
    if report:
        from .figures import write_figures
        from .report import write_report

        written += write_figures(run, svg=svg, helper=helper)
        if helper is not None:
            helper.stop()           # it exits while the rest is written
        written.append(write_report(run))
    if mcap:
        from ..export.layout import write_layout
        from ..export.mcap import write_mcap

        written += [write_mcap(run), write_layout(run)]
    if csv:
        from ..export.csv import write_csv

        written.append(write_csv(run))
    if animation is not None:
        if animation not in ("gif", "mp4"):
            raise NSBError(f"--video: expected gif or mp4, got {animation!r}")
        from .animate import animate

        written.append(animate(run, run.folder / f"animation.{animation}", fps=fps, speed=speed))
    return written
