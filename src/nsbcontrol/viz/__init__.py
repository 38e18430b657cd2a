"""Seeing a run: the paper's figures, the safety plots, the HTML report and animations (see also
:func:`nsbcontrol.rundir.render`, which draws all of them for a run folder)."""

from ..rundir import RunData, render
from .figures import FIGURES, write_figures
from .report import build_report, write_report

__all__ = ["FIGURES", "RunData", "build_report", "render", "write_figures", "write_report"]
