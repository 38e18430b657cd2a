"""``log.csv``: the columns of log.parquet as a flat table, for spreadsheets and tools without Parquet."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..files import write_atomic

if TYPE_CHECKING:
    from ..run.folder import RunData


def write_csv(run: RunData, path: Path | None = None) -> Path:
    """Write ``log.csv`` (active obstacle tasks as ``source:index`` joined by ';') and return its path."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    table = run.log.table()
    lists: list[Any] = table.column("active_obstacles").to_pylist()
    flat = pa.array([";".join(f"{a['source']}:{a['index']}" for a in x) for x in lists])
    table = table.set_column(table.schema.get_field_index("active_obstacles"), "active_obstacles", flat)
    buf = io.BytesIO()
    pacsv.write_csv(table, buf)
    path = run.folder / "log.csv" if path is None else path
    write_atomic(path, buf.getvalue())
    return path
