"""``report.html``: one self-contained page (images embedded) with the run's summary and figures."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from ..files import write_atomic
from ..mission.loader import dump_mission
from ..run.folder import RunData
from ..run.summary import summary_sections
from .figures import FIGURES, caption, verdict_color


def _rows(rows: list[list[str]]) -> str:
    return "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)


def _table(rows: list[list[str]]) -> str:
    """A header row, then data rows."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
    return f"<tr>{head}</tr>{body}"


def _duration(ran: float, planned: float) -> str:
    """What was run (a live run may halt early, or be cut short), beside what the mission asked."""
    return f"{ran:g} s" if abs(ran - planned) < 1e-9 else f"{ran:g} s (of the mission's {planned:g} s)"


def build_report(run: RunData) -> str:
    s, m = run.summary, run.mission
    ok, text = s.verdict()
    sections = summary_sections(s, m)
    phases = _table(sections["phases"])
    safety = _rows(sections["safety"])
    about = _rows([list(row) for row in [
        ("mission", m.name), ("description", m.description or "—"), ("seed", str(m.seed)),
        ("robots", f"{m.robots.count} × {m.robots.model}"), ("duration", _duration(s.duration, m.duration)),
        ("control / measurement / physics",
         f"{m.timing.control_period:g} / {m.timing.measurement_period:g} / {m.timing.physics_step:g} s"),
        ("tasks (highest priority first)", " > ".join(t.name for t in m.tasks)),
        ("nsbcontrol", s.nsbcontrol),
    ]])
    figures = []
    for stem in FIGURES:
        png = run.folder / f"{stem}.png"
        if png.is_file():
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            words = html.escape(caption(stem))
            figures.append(f'<figure><img alt="{words}" src="data:image/png;base64,{data}">'
                           f"<figcaption>{words} ({stem}.png)</figcaption></figure>")
    color = verdict_color(ok, s.stalls.count)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(m.name)} — nsbcontrol report</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5rem 0 1.5rem; }}
th, td {{ border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }}
th {{ background: #f3f3f3; font-weight: 600; }}
.verdict {{ font-size: 1.2rem; font-weight: 600; color: {color}; }}
figure {{ margin: 1rem 0; }} img {{ max-width: 100%; border: 1px solid #eee; }}
pre {{ background: #f7f7f7; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }}
</style></head><body>
<h1>{html.escape(m.name)}</h1>
<p class="verdict" id="verdict">Verdict: {html.escape(text)}</p>
<h2>Mission</h2><table id="mission">{about}</table>
<h2>Convergence</h2>
<table id="phases">{phases}</table>
<h2>Safety</h2><table id="safety">{safety}</table>
<h2>Figures</h2>
{"".join(figures)}
<h2>Resolved mission</h2><pre>{html.escape(dump_mission(m))}</pre>
</body></html>
"""


def write_report(run: RunData) -> Path:
    path = run.folder / "report.html"
    write_atomic(path, build_report(run))
    return path
