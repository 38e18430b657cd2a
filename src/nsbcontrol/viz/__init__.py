"""Seeing a run: the paper's figures, the safety plots, the HTML report and animations;
:func:`render` draws all of them (and the exports) for a run folder."""

from ..run.folder import RunData
from .figures import FIGURES, write_figures
from .render import render
from .report import build_report, write_report

__all__ = ["FIGURES", "RunData", "build_report", "render", "write_figures", "write_report"]
