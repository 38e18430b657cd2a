"""Run folders: the resolved mission, the log and the summary, each written atomically."""

from __future__ import annotations

import io
import re
from datetime import datetime
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import NSBError
from ..files import write_atomic, write_json
from ..mission.loader import dump_mission
from .engine import SimulationResult


def default_run_dir(name: str, root: str | Path = "runs") -> Path:
    """``runs/<name>-<YYYYmmdd-HHMMSS>`` (a numeric suffix if it exists already)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "mission"
    base = Path(root) / f"{safe}-{datetime.now():%Y%m%d-%H%M%S}"
    out, k = base, 1
    while out.exists():
        out, k = base.with_name(f"{base.name}-{k}"), k + 1
    return out


def write_run(result: SimulationResult, out: str | Path) -> Path:
    """Write ``mission.yaml``, ``log.parquet`` and ``summary.json`` into ``out`` (created)."""
    import pyarrow.parquet as pq

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NSBError(f"--out {out}: cannot create the run folder ({exc.strerror})") from None
    mission = result.mission.model_copy(update={"nsbcontrol": __version__})
    header = (f"# Resolved mission written by nsbcontrol {__version__} (seed {mission.seed}).\n"
              "# Every default is filled in: `nsb run` on this file repeats the run exactly.\n")
    write_atomic(out / "mission.yaml", dump_mission(mission, header))
    buf = io.BytesIO()
    pq.write_table(result.log.table(), buf, compression="zstd")
    write_atomic(out / "log.parquet", buf.getvalue())
    write_summary(out / "summary.json", result.summary)
    return out


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """``summary.json``, JSON-safe (NaN and inf as null), written atomically."""
    write_json(path, summary)


def write_csv(result: SimulationResult, out: str | Path) -> Path:
    """``log.csv``: the columns of log.parquet, flat (active obstacle tasks joined by ';')."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    table = result.log.table()
    lists: list[Any] = table.column("active_obstacles").to_pylist()
    flat = pa.array([";".join(x) for x in lists])
    table = table.set_column(table.schema.get_field_index("active_obstacles"), "active_obstacles", flat)
    buf = io.BytesIO()
    pacsv.write_csv(table, buf)
    path = Path(out) / "log.csv"
    write_atomic(path, buf.getvalue())
    return path
