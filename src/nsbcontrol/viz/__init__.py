"""Seeing a run: the paper's figures, the safety plots, the HTML report and animations."""

from pathlib import Path

from .data import RunData
from .figures import FIGURES, write_figures
from .report import build_report, write_report


def render(folder: str | Path, mcap: bool = True) -> list[Path]:
    """Rebuild every figure, report.html and (``mcap``) log.mcap of a run folder from its files."""
    run = RunData.load(folder)
    written = write_figures(run)
    written.append(write_report(run))
    if mcap:
        from ..export.mcap import write_mcap

        written.append(write_mcap(run))
    return written


__all__ = ["FIGURES", "RunData", "build_report", "render", "write_figures", "write_report"]
