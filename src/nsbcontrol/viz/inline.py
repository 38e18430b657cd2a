"""A finished simulation shown inline in a notebook: its verdict, summary tables and main figures."""

from __future__ import annotations

import base64
import html
import io
from typing import TYPE_CHECKING

from ..run.summary import summary_sections
from .figures import DPI, fig_formation_errors, fig_paths, fig_task_errors, verdict_color

if TYPE_CHECKING:
    from ..sim.result import SimulationResult


def _png(fig: object) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI // 2)  # type: ignore[attr-defined]
    return base64.b64encode(buf.getvalue()).decode("ascii")


def result_html(result: SimulationResult) -> str:
    """HTML for ``SimulationResult._repr_html_``: verdict, the summary sections, Figs. 5, 6 and the
    task errors."""
    from ..run.folder import RunData

    run = RunData.from_result(result)
    s, m = result.summary, result.mission
    ok, text = s.verdict()
    sections = summary_sections(s, m)
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(a)}</th><td>{html.escape(b)}</td></tr>"
                   for a, b in sections["safety"])
    head, *body = sections["phases"]
    phases = ("<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
              + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body))
    figs = "".join(f"<img style='max-width:48%' alt='{name}' src='data:image/png;base64,{_png(make(run))}'>"
                   for name, make in (("paths", fig_paths), ("formation errors", fig_formation_errors),
                                      ("task errors", fig_task_errors)))
    color = verdict_color(ok, s.stalls.count)
    return (f"<div><p style='font-weight:600;color:{color}'>{html.escape(m.name)} (seed {m.seed}): "
            f"{html.escape(text)}</p><table>{phases}</table><table>{rows}</table>{figs}</div>")
