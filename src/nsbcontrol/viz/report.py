"""``report.html``: one self-contained page (images embedded) with the run's summary and figures."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from .. import __version__
from ..files import write_atomic
from ..mission.loader import dump_mission
from .data import RunData
from .figures import FIGURES


def _fmt(x: Any, unit: str = " m", digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}{unit}"


def verdict(summary: dict[str, Any]) -> tuple[bool, str]:
    """(safe and converged, a one-line verdict)."""
    contacts = summary["contacts"]["count"]
    phases = summary.get("phases", [])
    converged = all(ph.get("reached_at") is not None for ph in phases)
    words = ["no contact" if not contacts else f"{contacts} contact(s)",
             "every phase converged" if converged else "not every phase converged"]
    if summary["stalls"]["count"]:
        words.append(f"{summary['stalls']['count']} stall(s)")
    return (not contacts and converged), ", ".join(words)


def _rows(rows: list[tuple[str, str]]) -> str:
    return "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)


def build_report(run: RunData) -> str:
    s, m = run.summary, run.mission
    ok, text = verdict(s)
    phases = "".join(
        f"<tr><td>{k}</td><td>{ph['start']:g}</td><td>{html.escape(ph.get('event') or 'start')}</td>"
        f"<td>{_fmt(ph.get('reached_at'), ' s', 1)}</td>"
        f"<td>{_fmt(ph.get('settling_time'), ' s', 1)}</td></tr>"
        for k, ph in enumerate(s.get("phases", [])))
    mr, mc, it = s.get("min_robot_distance"), s.get("min_obstacle_clearance"), s["intrusions"]
    safety = _rows([
        ("min robot–robot centre distance", "—" if mr is None else
         f"{mr['value']:.3f} m (robots {mr['robots']}, t = {mr['t']:.2f} s)"),
        ("min robot–obstacle clearance (rim)", "—" if mc is None else
         f"{mc['value']:.3f} m (robot {mc['robot']}, obstacle {mc['obstacle']}, t = {mc['t']:.2f} s)"),
        ("contacts", str(s["contacts"]["count"])),
        ("safety-area intrusions",
         f"{it['count']} ({it['total_time']:.1f} s in all, deepest {it['deepest'] * 100:.1f} cm)"),
        ("stalls", str(s["stalls"]["count"])),
        ("saturated commands (v / ω)",
         f"{s['saturations']['v']} / {s['saturations']['omega']} of {s['saturations']['samples']}"),
        ("final formation error (max over robots)", _fmt(s.get("final_formation_error"))),
        ("final barycenter error", _fmt(s.get("final_barycenter_error"))),
    ])
    about = _rows([
        ("mission", m.name), ("description", m.description or "—"), ("seed", str(m.seed)),
        ("robots", f"{m.robots.count} × {m.robots.model}"), ("duration", f"{m.duration:g} s"),
        ("control / measurement / physics",
         f"{m.timing.control_period:g} / {m.timing.measurement_period:g} / {m.timing.physics_step:g} s"),
        ("tasks (highest priority first)", " > ".join(t.name for t in m.tasks)),
        ("nsbcontrol", s.get("nsbcontrol", __version__)),
    ])
    figures = []
    for stem in FIGURES:
        png = run.folder / f"{stem}.png"
        if png.is_file():
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            figures.append(f'<figure><img alt="{stem}" src="data:image/png;base64,{data}">'
                           f"<figcaption>{html.escape(stem)}</figcaption></figure>")
    color = "#1a7f37" if ok else "#b3261e"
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
<table id="phases"><tr><th>phase</th><th>starts (s)</th><th>event</th><th>reached and held at</th>
<th>settling</th></tr>{phases}</table>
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
