"""Monte Carlo studies and parameter sweeps: many (variant, seed) runs of a mission on Dask, with statistics.

``study(mission, seeds, variants)`` runs the Cartesian product of the ``--set`` variants × seeds
on a Dask cluster — a ``LocalCluster`` on this machine by default (one process per core, loopback
only), an existing scheduler when given a ``Client`` or address, or in this process with
``workers=0`` — in chunks of seeds. The result does not depend on the cluster: every run is seeded
by its own seed and rows are sorted by (variant, seed). With ``out``, each finished chunk is written
at once (atomically) under ``out/parts``, so ``resume=True`` finishes a study that was killed
without redoing what was done; then ``results.parquet``, ``study.json`` and (``report``)
``study.html`` with its plots.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import NSBError, RecoveryWarning
from ..files import json_safe, write_atomic, write_json
from ..mission import Mission
from ..mission.changes import Setting, parse_set
from ..sim.physics import require
from .runner import run_chunk
from .stats import MAIN_METRICS, Z95, describe, rate_text, wilson
from .variants import Variant
from .variants import variants as make_variants

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

__all__ = ["Setting", "StudyResult", "Variant", "make_variants", "parse_seeds", "parse_set", "study",
           "wilson"]

#: Columns that lead results.parquet, in this order (then the settings, the metrics, the wall times).
LEAD = ("variant", "seed", "success", "reason", "error")
Progress = Callable[[int, int, int], None]


@dataclass
class StudyResult:
    """A finished study: one row per run (:attr:`table`), the variants and their statistics."""

    table: pd.DataFrame
    variants: list[Variant]
    stats: list[dict[str, Any]]
    seeds: list[int]
    out: Path | None = None
    commands: list[str] = field(default_factory=list)

    def failing(self) -> pd.DataFrame:
        """The runs that did not succeed, with their reason."""
        return self.table[~self.table["success"].astype(bool)]

    def rows(self, feasibility: bool | None = None) -> tuple[list[str], list[list[str]]]:
        """The variants' statistics as a table a person reads: (header, rows), one row per
        variant; ``feasibility`` adds the infeasible runs counted apart (default: when any is)."""
        if feasibility is None:
            feasibility = any(st.get("infeasible_runs") for st in self.stats)
        head = ["variant", "success (95 % interval)", "contact runs", "first phase not reached", "errors"]
        out = []
        for st in self.stats:
            out.append([st["label"], f"{st['successes']}/{st['runs']} = "
                        f"{rate_text(st['successes'], st['runs'], st['interval_95'])}",
                        str(st["contact_runs"]), str(st["phase0_not_reached"]), str(st["errors"]),
                        *([str(st.get("infeasible_runs", 0))] if feasibility else [])])
        return head + (["infeasible runs (apart)"] if feasibility else []), out

    def __repr__(self) -> str:
        _, rows = self.rows(False)
        return (f"StudyResult({len(self.variants)} variant(s) × {len(self.seeds)} seeds: "
                + "; ".join(f"{r[0]} {r[1]}" for r in rows) + ")")

    def _repr_html_(self) -> str:
        import html

        head, rows = self.rows()
        cells = "".join(f"<th>{html.escape(c)}</th>" for c in head)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
        where = f"<p>study folder: <code>{html.escape(str(self.out))}</code></p>" if self.out else ""
        return (f"<div><p><b>{len(self.seeds)} seeds per variant</b>, {len(self.table)} runs</p>"
                f"<table><tr>{cells}</tr>{body}</table>{where}</div>")


#: Seeds a study runs at most (a million runs of the paper's mission take days on one machine).
MAX_SEEDS = 10_000_000


def parse_seeds(text: str) -> list[int]:
    """``A:B`` (A to B−1), ``N`` (0 to N−1) or ``a,b,c``."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            lo, hi = int(a or 0), int(b)
            count = hi - lo
        elif "," in text:
            picked = [int(s) for s in text.split(",")]
            count = len(picked)
        else:
            lo, hi = 0, int(text)
            count = hi
    except ValueError:
        raise NSBError(f"--seeds: expected A:B, N or a,b,c (whole numbers ≥ 0), got {text!r}") from None
    if count > MAX_SEEDS:
        raise NSBError(f"--seeds {text}: {count} seeds; a study runs at most {MAX_SEEDS} (split it, "
                       "or run it on a cluster in parts)")
    seeds = picked if "," in text else list(range(lo, hi))
    return check_seeds(seeds, f"--seeds {text}")


def check_seeds(seeds: object, what: str = "seeds") -> list[int]:
    """``seeds`` as a list of distinct whole numbers ≥ 0 (a range, list or tuple of ints), or an
    NSBError naming ``what``."""
    if isinstance(seeds, str) or not isinstance(seeds, (range, list, tuple)):
        raise NSBError(f"{what}: expected a list or range of whole numbers ≥ 0 (parse_seeds reads "
                       f"'A:B'), got {type(seeds).__name__}")
    out = list(seeds)
    if not out:
        raise NSBError(f"{what}: no seeds; give at least one")
    if len(out) > MAX_SEEDS:
        raise NSBError(f"{what}: {len(out)} seeds; a study runs at most {MAX_SEEDS}")
    bad = next((s for s in out if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0), None)
    if bad is not None:
        raise NSBError(f"{what}: expected whole numbers ≥ 0, got {bad!r}")
    if len(set(out)) != len(out):
        raise NSBError(f"{what}: expected distinct seeds, {len(out) - len(set(out))} repeated")
    return [int(s) for s in out]


def _chunks(seeds: list[int], size: int) -> list[list[int]]:
    return [seeds[k:k + size] for k in range(0, len(seeds), size)]


@contextmanager
def _cluster(client: Client | str | None, workers: int | None,
             dashboard: bool) -> Iterator[Client | None]:
    """The Dask client to use: the one given, one for a scheduler address, or a LocalCluster on
    this machine (loopback only; ``workers=0``: none, the runs go in this process)."""
    if workers == 0 and client is None:
        yield None
        return
    from distributed import Client, LocalCluster

    if client is not None and not isinstance(client, str):
        yield client
        return
    if isinstance(client, str):
        try:
            c = Client(client, timeout="10s")
        except OSError as exc:
            raise NSBError(f"--scheduler {client}: cannot reach the scheduler ({exc})") from None
        except (ValueError, TypeError) as exc:      # not an address: an unknown scheme, no port
            raise NSBError(f"--scheduler {client}: not a scheduler address such as tcp://host:8786 "
                           f"({exc})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or os.cpu_count() or 1
    # without a dashboard the scheduler still serves /health and /metrics, by default on 8787:
    # a free port instead, so two studies (or a study and the tests) on one machine do not collide
    quiet = None if dashboard else {"dashboard": False, "dashboard_address": "127.0.0.1:0"}
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":8787" if dashboard else None, scheduler_kwargs=quiet) as cluster, \
            Client(cluster) as c:
        yield c


def _load_parts(parts: Path) -> dict[tuple[int, int], dict[str, Any]]:
    """The finished runs in ``parts``; a part a kill or a full disk damaged (not JSON, or not a
    list of runs) is set aside as ``<name>.damaged``, with a warning naming it, and its runs are
    done again."""
    rows: dict[tuple[int, int], dict[str, Any]] = {}
    for f in sorted(parts.glob("*.json")):
        try:
            found = json.loads(f.read_text(encoding="utf-8"))
            if not isinstance(found, list) or not found or not all(
                    isinstance(r, dict) and type(r.get("variant")) is int and type(r.get("seed")) is int
                    and isinstance(r.get("success"), bool) for r in found):
                raise ValueError("not a list of runs")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            aside = f.with_name(f.name + ".damaged")
            f.replace(aside)
            why = "not JSON" if isinstance(exc, json.JSONDecodeError | UnicodeDecodeError) else str(exc)
            warnings.warn(f"{f}: damaged ({why}); set aside as {aside.name}, its runs are done again",
                          RecoveryWarning, stacklevel=3)
            continue
        for row in found:
            rows[(row["variant"], row["seed"])] = row
    return rows


def _flock(handle: Any, folder: Path) -> None:
    """Take the advisory lock on the open ``handle`` or refuse the folder (where the system has no
    advisory locks, Windows, the folder is not guarded)."""
    try:
        import fcntl
    except ImportError:
        return
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise NSBError(f"--out {folder}: another study is running in it; wait for it to end, "
                       "or choose another folder") from None


@contextmanager
def _locked(folder: Path | None) -> Iterator[None]:
    """Hold the study folder ``folder`` (made if need be) for this study alone: a second study
    into it is refused while this one runs (an advisory lock on ``folder/.lock``)."""
    if folder is None:
        yield
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = (folder / ".lock").open("a")
    except OSError as exc:
        raise NSBError(f"--out {folder}: cannot make the study folder there "
                       f"({exc.strerror or exc})") from None
    try:
        _flock(handle, folder)
        yield
    finally:
        handle.close()


def study(mission: Mission, seeds: list[int], variants: list[Setting] | list[str] | None = None, *,
          client: Client | str | None = None, workers: int | None = None, out: str | Path | None = None,
          resume: bool = False, report: bool = True, chunk: int | None = None,
          progress: Progress | None = None, mission_ref: str | None = None,
          dashboard: bool = False) -> StudyResult:
    """Run ``mission`` at every seed for every variant (``--set`` settings, Cartesian product).

    ``client``: a ``distributed.Client`` or a scheduler address; default a LocalCluster of
    ``workers`` processes (default one per core); ``workers=0`` runs in this process.
    ``progress(done, total, failures)`` is called as chunks finish. ``mission_ref`` is how the
    mission is named on the command line, for the commands that reproduce failing runs.
    """
    if not isinstance(mission, Mission):
        raise NSBError(f"study: expected a Mission (load_mission reads a file), got {type(mission).__name__}")
    seeds = check_seeds(seeds)
    for what, value, low in (("workers", workers, 0), ("chunk", chunk, 1)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
            raise NSBError(f"{what}: expected a whole number ≥ {low} or None, got {value!r}")
    settings = [parse_set(s) if isinstance(s, str) else s for s in (variants or [])]
    vs = make_variants(mission, settings)
    for v in vs:            # a variant's world must be there before any worker starts
        require(v.mission)
    total = len(vs) * len(seeds)
    folder = Path(out) if out is not None else None
    if folder is not None and not resume and folder.is_dir() \
            and any(p.name != ".lock" for p in folder.iterdir()):
        what = "a study already; --resume finishes it" if (folder / "study-spec.json").exists() \
            else "files already"
        raise NSBError(f"--out {folder}: holds {what}, or choose another folder")
    with _locked(folder):
        spec = {"mission": mission.model_dump(mode="json", exclude_none=True), "seeds": seeds,
                "settings": [{"path": s.path, "values": list(s.values)} for s in settings]}
        done: dict[tuple[int, int], dict[str, Any]] = {}
        if folder is not None:
            parts = folder / "parts"
            spec_file = folder / "study-spec.json"
            if resume:
                if not spec_file.is_file():
                    raise NSBError(f"--resume: {folder} holds no study to resume (no study-spec.json)")
                try:
                    found = json.loads(spec_file.read_text(encoding="utf-8"))
                except (OSError, UnicodeDecodeError, ValueError):
                    found = None
                if not (isinstance(found, dict) and set(found) == set(spec)):
                    raise NSBError(f"--resume: {spec_file} is damaged (not a study's spec): the study "
                                   "cannot be resumed; run it again into another --out") from None
                if found != json_safe(spec):
                    raise NSBError(f"--resume: the study in {folder} has another mission, seeds or --set; "
                                   "give the same ones, or another --out")
                done = _load_parts(parts)
            parts.mkdir(parents=True, exist_ok=True)
            write_json(spec_file, spec)
        size = chunk or max(1, min(25, math.ceil(len(seeds) / (4 * max(1, workers or os.cpu_count() or 1)))))
        pending = [(v, c) for v in vs for c in _chunks([s for s in seeds if (v.index, s) not in done], size)
                   if c]
        failures = sum(not r["success"] for r in done.values())

        def finished(v: Variant, rows: list[dict[str, Any]]) -> None:
            nonlocal failures
            for r in rows:
                done[(r["variant"], r["seed"])] = r
            failures += sum(not r["success"] for r in rows)
            if folder is not None:
                write_atomic(folder / "parts" / f"v{v.index:04d}-s{rows[0]['seed']:08d}.json",
                             json.dumps(json_safe(rows)))
            if progress is not None:
                progress(len(done), total, failures)

        if progress is not None:
            progress(len(done), total, failures)
        if pending:
            with _cluster(client, workers, dashboard) as c:
                if c is None:
                    for v, seeds_chunk in pending:
                        finished(v, run_chunk(_data(v), v.index, seeds_chunk))
                else:
                    from distributed import as_completed

                    futures = {c.submit(run_chunk, _data(v), v.index, sc, pure=False, retries=1): (v, sc)
                               for v, sc in pending}
                    for fut in as_completed(futures):
                        v, sc = futures[fut]
                        try:
                            rows = fut.result()
                        except Exception as exc:   # e.g. the chunk's workers kept dying (KilledWorker)
                            rows = [{"variant": v.index, "seed": s, "success": False, "reason": "error",
                                     "error": f"{type(exc).__name__}: {exc}", "wall_time": None,
                                     "wall_per_step": None} for s in sc]
                        finished(v, rows)
        table = _table([done[(v.index, s)] for v in vs for s in seeds], vs, settings)
        stats = [_variant_stats(v, table[table["variant"] == v.index]) for v in vs]
        ref = mission_ref or "MISSION"
        commands = [" ".join(["nsb run", ref, f"--seed {int(r.seed)}", *vs[int(r.variant)].set_options()])
                    for r in table[~table["success"].astype(bool)].itertuples()]
        result = StudyResult(table, vs, stats, seeds, folder, commands)
        if folder is not None:
            _write(result, mission, report)
        return result


def _data(v: Variant) -> dict[str, Any]:
    return v.mission.model_dump(mode="json", exclude_none=True)


def _table(rows: list[dict[str, Any]], vs: list[Variant], settings: list[Setting]) -> pd.DataFrame:
    """One row per run, sorted by (variant, seed), in a fixed column order."""
    import pandas as pd

    df = pd.DataFrame.from_records(rows)
    for s in settings:
        values = [dict(v.values)[s.path] for v in vs]
        if len({type(x) for x in values}) > 1 or any(isinstance(x, list | dict) for x in values):
            values = [json.dumps(x) for x in values]
        df[f"set.{s.path}"] = [values[int(k)] for k in df["variant"]]
    df = df.sort_values(["variant", "seed"], kind="stable").reset_index(drop=True)
    lead = [c for c in LEAD if c in df.columns] + [f"set.{s.path}" for s in settings]
    timing = [c for c in ("wall_time", "wall_per_step") if c in df.columns]
    rest = sorted(c for c in df.columns if c not in lead and c not in timing)
    df = df[[*lead, *rest, *timing]]
    df["success"] = df["success"].astype(bool)
    return df


def _variant_stats(v: Variant, rows: pd.DataFrame) -> dict[str, Any]:
    """A variant's success over its feasible runs (all its runs where feasibility is not checked),
    the infeasible ones counted apart."""
    infeasible = 0
    if "feasible" in rows:
        checked = rows["feasible"].notna()
        bad = checked & ~rows["feasible"].fillna(True).astype(bool)
        infeasible = int(bad.sum())
        rows = rows[~bad]
    n = len(rows)
    k = int(rows["success"].sum())
    lo, hi = wilson(k, n)
    out: dict[str, Any] = {
        "variant": v.index, "label": v.label(), "settings": dict(v.values), "runs": n,
        "infeasible_runs": infeasible,
        "successes": k, "success_rate": k / n if n else None, "interval_95": [lo, hi],
        "errors": int(rows["error"].notna().sum()) if "error" in rows else 0,
        "contact_runs": int((rows.get("contacts", 0) > 0).sum()) if "contacts" in rows else 0,
        "phase0_not_reached": (int(rows["phase0_reached_at"].isna().sum()) if "phase0_reached_at" in rows
                               else n),
        "reasons": {str(r): int(c) for r, c in rows["reason"].value_counts().sort_index().items() if r},
    }
    out["metrics"] = {m: describe(rows[m].to_numpy(dtype=float, na_value=float("nan")))
                      for m in MAIN_METRICS if m in rows}
    return out


def _write(result: StudyResult, mission: Mission, report: bool) -> None:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..run.folder import write_mission
    from ..version import __version__

    folder = result.out
    assert folder is not None    # only called with an output folder
    write_mission(mission, folder / "mission.yaml",
                  f"# Base mission of a study written by nsbcontrol {__version__}.\n")
    table = pa.Table.from_pandas(result.table, preserve_index=False)
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    write_atomic(folder / "results.parquet", buf.getvalue())
    write_json(folder / "study.json", {
        "nsbcontrol": __version__, "mission": mission.name, "seeds": _seed_text(result.seeds),
        "runs": len(result.table), "confidence": 0.95, "z": Z95, "variants": result.stats,
        "failing": result.commands})
    write_atomic(folder / "failing.txt", "".join(c + "\n" for c in result.commands))
    if report:
        from .report import write_study_report

        write_study_report(result, mission)


def _seed_text(seeds: list[int]) -> str:
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}:{seeds[-1] + 1}"
    return ",".join(map(str, seeds))
