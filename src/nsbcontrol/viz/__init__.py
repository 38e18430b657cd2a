"""Seeing a run: the paper's figures, the safety plots, the HTML report and animations;
:func:`render` draws all of them (and the exports) for a run folder.

The names load when first used: ``nsb run --no-report`` writes no figure and never imports
matplotlib (0.6 s).
"""

from __future__ import annotations

import importlib
from typing import Any

# eager, and light (it imports the figures when it draws them): the function shadows its module
from .render import render

__all__ = ["FIGURES", "RunData", "build_report", "render", "write_figures", "write_report"]

_WHERE = {"FIGURES": "figures", "write_figures": "figures", "build_report": "report",
          "write_report": "report"}


def __getattr__(name: str) -> Any:
    if name == "RunData":
        from ..run.folder import RunData

        return RunData
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
