"""Writing files so that nothing already written is lost: atomic replaces, JSON without NaN."""

from __future__ import annotations

import json
import math
import os
import tempfile
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any


def write_atomic(path: str | os.PathLike[str], text: str | bytes) -> None:
    """Write a file so a reader never sees it half-written (temporary file, fsync, then rename)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text.encode("utf-8") if isinstance(text, str) else text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)     # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def json_safe(value: Any, aside: Callable[[list[Any] | tuple[Any, ...]], Any] | None = None) -> Any:
    """NaN and inf become null (JSON has neither); tuples become lists. ``aside`` may take a list
    in place of this walk: what it returns, when not None, stands for the list."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v, aside) for k, v in value.items()}
    if isinstance(value, list | tuple):
        taken = aside(value) if aside is not None else None
        return [json_safe(v, aside) for v in value] if taken is None else taken
    return value


#: A list of more records (dicts, or lists) than this is written a record a line.
RECORDS_PER_LINE = 64


def json_text(data: Any) -> str:
    """``data`` as indented JSON (NaN and inf as null), where a long list of records takes a line
    per record: json indents with its Python encoder (15 MB of a 10 000-robot run's summary in
    1.7 s) and encodes such a list at once with its C one, and the file reads as easily."""
    held: dict[str, str] = {}
    token = f"records-{uuid.uuid4().hex}-"

    def hold(rows: list[Any] | tuple[Any, ...]) -> str | None:     # a long list of records
        lines = _records(rows) if len(rows) > RECORDS_PER_LINE else None
        if lines is None:
            return None
        held[key := f"{token}{len(held)}"] = lines
        return key

    text = json.dumps(json_safe(data, hold), indent=2)
    for key, lines in held.items():
        at = text.index(f'"{key}"')
        line = text[text.rfind("\n", 0, at) + 1:at]
        pad = " " * (len(line) - len(line.lstrip(" ")) + 2)
        text = f"{text[:at]}[\n{pad}{lines.replace(_NEXT, ',' + chr(10) + pad)}\n{pad[2:]}]" \
            f"{text[at + len(key) + 2:]}"
    return text


#: What joins the records until they are indented: JSON text holds no raw NUL.
_NEXT = "\x00"


def _records(rows: list[Any] | tuple[Any, ...]) -> str | None:
    """Records (all dicts, or all lists) as compact JSON joined by ``_NEXT``, or None when they
    are not records."""
    if all(type(row) is dict for row in rows):
        opens, closes = "{", "}"
    elif all(type(row) in (list, tuple) for row in rows):
        opens, closes = "[", "]"
    else:
        return None
    try:
        blob = json.dumps(rows, allow_nan=False)
    except ValueError:                      # a NaN or an inf in them
        blob = json.dumps(json_safe(rows))
    parts = blob[2:-2].split(f"{closes}, {opens}")
    # each record ends where "}, {" is, and nowhere else when there are as many parts as records
    # (inside one, a string or a nested record may hold it too: then it is left to json)
    if len(parts) != len(rows):
        return None
    return _NEXT.join(f"{opens}{p}{closes}" for p in parts)


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """``data`` as indented JSON (NaN and inf as null, :func:`json_text`), written atomically."""
    write_atomic(path, json_text(data) + "\n")
