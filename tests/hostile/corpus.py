"""The hostile corpus: what a careless or unlucky user does to missions, CLI arguments, run
folders, studies, the Python API and the live runner, each with the answer a careful tool gives.

`python -m tests.hostile` runs it and prints the outcomes per class; tests/test_hostile.py asserts
every case is answered well."""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

from .runner import Case, Verdict, judge, nsb, raises, snapshot

ROOT = Path(__file__).resolve().parents[2]
BAD = sorted((ROOT / "tests" / "missions" / "bad").glob("*.yaml"))
QUICK = ("--quiet", "--no-report", "--no-mcap")
SHORT = ("--set", "duration=0.4", "--set", "events=[]")


def _paper_text(**changes: str) -> str:
    """The shipped paper mission's text with top-level lines replaced."""
    from nsbcontrol.mission import example_text

    text = example_text("paper")
    for key, line in changes.items():
        lines = text.splitlines()
        text = "\n".join(line if ln.startswith(f"{key}:") else ln for ln in lines) + "\n"
    return text


def _cli(args: Callable[[Path], list[str]], code: int, says: str | None = None,
         check: Callable[[Path], Verdict | None] | None = None) -> Callable[[Path], Verdict]:
    def act(folder: Path) -> Verdict:
        verdict = judge(nsb(*args(folder), cwd=folder), code, says)
        if verdict.outcome == "ok" and check is not None:
            return check(folder) or verdict
        return verdict
    return act


# --- missions: files a user writes -----------------------------------------------------------

def _bad_files() -> Iterator[Case]:
    for path in BAD:
        expect = path.read_text().splitlines()[0].removeprefix("# expect: ")
        says = expect if path.name in expect else f"{re.escape(path.name)}.*{expect}"
        yield Case("missions", f"validate {path.name}", _cli(lambda f, p=path: ["validate", str(p)], 2, says))
        yield Case("missions", f"run {path.name}",
                   _cli(lambda f, p=path: ["run", str(p), *QUICK, "--out", str(f / "r")], 2, says,
                        check=_no_folder("r")))


def _no_folder(name: str) -> Callable[[Path], Verdict | None]:
    def check(folder: Path) -> Verdict | None:
        out = folder / name
        if out.exists() and any(out.iterdir()):
            return Verdict("wrong", f"a refused run left {sorted(p.name for p in out.iterdir())}")
        return None
    return check


#: (dotted path, values that must be refused, what the message must say about it)
FIELDS: list[tuple[str, list[str], str]] = [
    ("duration", [".nan", ".inf", "-1", "0", "true", "abc", "null", "[]", "1e12", "1e-9"], "duration"),
    ("timing.physics_step", [".nan", "-0.005", "0", "true", "1e-300", "0.0031"], "physics_step|timing"),
    ("timing.control_period", [".nan", "-0.2", "0", "false", "0.201"], "control_period|timing"),
    ("timing.measurement_period", [".inf", "-0.06", "0"], "measurement_period|timing"),
    ("seed", ["-1", "true", "1.5", "abc", "1e30"], "seed"),
    ("robots.count", ["0", "-5", "true", "2.5", "1e9", "abc"], "count"),
    ("robots.model", ["khepera3", "7", "null"], "model"),
    ("robots.initial.random.min_spacing", ["-0.2", ".nan", "5"], "min_spacing|initial"),
    ("robots.initial.random.region", ["[[0, 0]]", "[[1, 1], [0, 0]]", "[[0, 0], [1e300, 1]]", "abc"],
     "region"),
    ("sensing.noise.position", ["-0.005", ".nan", "true"], "position"),
    ("sensing.noise.kind", ["laplace", "3"], "kind"),
    ("obstacles.0.segment", ["[[0, 0]]", "[[0, 0], [.nan, 1]]", "[[0, 0], [1e300, 1]]", "7"], "segment|obstacles"),
    ("tasks.0.obstacle_avoidance.safety_distance", ["-0.16", "0", ".nan", "true", "1e300"], "safety_distance"),
    ("tasks.0.obstacle_avoidance.gain", ["-0.5", "0", ".inf", "[1, 2, 3]"], "gain"),
    ("tasks.1.barycenter.target", ["[0.8]", "[.nan, 1.5]", "[1e300, 1.5]", "[true, 1]", "abc", "[1, 2, 3]"],
     "target"),
    ("tasks.1.barycenter.gain", ["-1", "0", ".nan", "[1, 2, 3]", "false"], "gain"),
    ("tasks.2.rigid_formation.shape.line.spacing", ["-0.3", "0", ".nan", "1e300"], "spacing"),
    ("tasks.2.rigid_formation.gain", ["-1", ".inf", "[1, 2]"], "gain"),
    ("events.0.at", ["-1", ".nan", "200", "true"], "at|events"),
    ("events.0.formation.permute", ["sideways", "[0, 0, 1, 2, 3]", "[0, 1]"], "permute|formation"),
    ("metrics.success.phase_time_limits", ["[-1, 30]", "[.nan, 30]", "abc"], "phase_time_limits"),
    ("controller.law", ["unsafe", "7"], "law"),
    ("controller.scheme", ["magic", "null"], "scheme"),
]


def _field_cases() -> Iterator[Case]:
    for path, values, says in FIELDS:
        for value in values:
            args = ["--set", f"{path}={value}"]
            yield Case("missions", f"--set {path}={value}",
                       _cli(lambda f, a=args: ["validate", "paper", *a], 2,
                            rf"^error: --set {re.escape(path)}=.*: .*({says})"))


def _written(name: str, text: str | bytes) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / name
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)  # type: ignore[operator]
        return path
    return make


def _file_cases() -> Iterator[Case]:
    from nsbcontrol.yamlfile import MAX_BYTES

    def made(name: str, how: Callable[[Path], object]) -> Callable[[Path], Path]:
        """A maker of the file ``name`` in the case's folder, made by ``how(path)``."""
        def make(folder: Path) -> Path:
            how(folder / name)
            return folder / name
        return make

    def big(path: Path) -> None:
        with path.open("wb") as f:
            f.truncate(MAX_BYTES + 1)

    fifo = made("pipe.yaml", os.mkfifo)
    loop = made("loop.yaml", lambda p: p.symlink_to(p))
    dangling = made("gone.yaml", lambda p: p.symlink_to(p.parent / "nowhere.yaml"))
    yaml_dir = made("dir.yaml", Path.mkdir)
    makers: dict[str, tuple[Callable[[Path], Path], str]] = {
        "/dev/zero": (lambda f: Path("/dev/zero"), "is a device, not a file"),
        "/dev/null": (lambda f: Path("/dev/null"), "is a device, not a file"),
        "fifo": (fifo, "is a pipe, not a file"),
        "folder named .yaml": (yaml_dir, "is a folder, not a file"),
        "symlink loop": (loop, "loop.yaml"),
        "dangling symlink": (dangling, "no such file"),
        "empty file": (_written("empty.yaml", ""), "empty|expected a mapping"),
        "only a comment": (_written("comment.yaml", "# nothing\n"), "empty|expected a mapping"),
        "NUL bytes": (_written("nul.yaml", b"\0\0duration: 10\n"), "holds NUL bytes"),
        "latin-1": (_written("latin.yaml", "name: caf\xe9\n".encode("latin-1")), "is not UTF-8 text"),
        "control character": (_written("ctrl.yaml", b"duration: 10\x01\n"), "special characters"),
        "UTF-16 with BOM": (_written("u16.yaml", "duration: 10\n".encode("utf-16")), "UTF-8|NUL"),
        "oversized": (made("big.yaml", big), "at most 16 MiB"),
        "a list": (_written("list.yaml", "- 1\n- 2\n"), "expected a mapping|mapping"),
        "a scalar": (_written("scalar.yaml", "42\n"), "expected a mapping|mapping"),
        "tabs": (_written("tabs.yaml", "duration:\t10\n\tseed: 1\n"), "not valid YAML|tab"),
        "unclosed bracket": (_written("open.yaml", "robots: {count: 5\n"), "not valid YAML"),
        "binary": (_written("bin.yaml", bytes(range(1, 256)) * 4), "UTF-8|special characters"),
        "python tag": (_written("tag.yaml", "duration: !!python/object:os.system ls\n"), "not valid YAML|tag"),
        "billion laughs": (_written("laughs.yaml", "a: &a [x, x, x, x, x, x, x, x, x]\n"
                                    + "".join(f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n"
                                              for i in range(8))), "alias"),
        "deep nesting": (_written("deep.yaml", "a: " + "[" * 5000 + "]" * 5000 + "\n"), "deep|nest"),
        "name with spaces and unicode": (_written("mí misión.yaml", "duration: -1\n"), "mí misión.yaml"),
    }
    for name, (make, says) in makers.items():
        for command in ("validate", "run"):
            def act(folder: Path, make: Callable[[Path], Path] = make, says: str = says,
                    command: str = command) -> Verdict:
                path = make(folder)
                extra = [*QUICK, "--out", str(folder / "r")] if command == "run" else []
                return judge(nsb(command, str(path), *extra, cwd=folder), 2, says)
            yield Case("missions", f"{command} {name}", act, timeout=30)


def missions() -> Iterator[Case]:
    yield from _bad_files()
    yield from _field_cases()
    yield from _file_cases()


# --- arguments: what a user types -----------------------------------------------------------

def _args(*args: str) -> Callable[[Path], list[str]]:
    return lambda f: [a.replace("{f}", str(f)) for a in args]


def _plugin(name: str, text: str) -> Callable[[Path], list[str]]:
    def args(folder: Path) -> list[str]:
        (folder / name).write_text(text)
        return ["validate", "paper", "--plugin", str(folder / name)]
    return args


ARGUMENTS: list[tuple[str, Callable[[Path], list[str]], int, str]] = [
    ("run --seed -1", _args("run", "paper", "--seed", "-1", *QUICK), 2, "seed"),
    ("run --seed abc", _args("run", "paper", "--seed", "abc", *QUICK), 2, "seed"),
    ("run --seed 1.5", _args("run", "paper", "--seed", "1.5", *QUICK), 2, "seed"),
    ("run --fps 0", _args("run", "paper", "--fps", "0", *QUICK), 2, "fps"),
    ("run --speed 0", _args("run", "paper", "--speed", "0", *QUICK), 2, "speed"),
    ("run --speed nan", _args("run", "paper", "--speed", "nan", "--animate", *QUICK), 2, "speed"),
    ("run --speed inf", _args("run", "paper", "--speed", "inf", "--animate", *QUICK), 2, "speed"),
    ("run --video avi", _args("run", "paper", "--animate", "--video", "avi", *QUICK, *SHORT, "--out", "{f}/r"),
     2, "video|avi"),
    ("run --engine warp", _args("run", "paper", "--engine", "warp", *QUICK, *SHORT, "--out", "{f}/r"), 2, "engine"),
    ("run --plugin missing.py", _args("run", "paper", "--plugin", "{f}/missing.py", *QUICK), 2, "missing.py"),
    ("run --plugin no.such.module", _args("run", "paper", "--plugin", "no.such.module", *QUICK), 2, "no.such.module"),
    ("run --out at a file", _args("run", "paper", *QUICK, *SHORT, "--out", "/etc/hostname"), 2, "hostname"),
    ("run --out a read-only place", _args("run", "paper", *QUICK, *SHORT, "--out", "/proc/nsb-run"), 2, "/proc/nsb-run"),
    ("run --out a 300-character name", _args("run", "paper", *QUICK, *SHORT, "--out", "{f}/" + "n" * 300), 2,
     "too long|name"),
    ("run --out ''", _args("run", "paper", *QUICK, *SHORT, "--out", ""), 2, "out"),
    ("run --set without =", _args("run", "paper", *QUICK, "--set", "duration"), 2, "--set.*PATH=VALUE.*duration"),
    ("run --set =1", _args("run", "paper", *QUICK, "--set", "=1"), 2, "--set"),
    ("run --set unknown path", _args("run", "paper", *QUICK, "--set", "robots.colour=red"), 2, "colour"),
    ("run --set index beyond", _args("run", "paper", *QUICK, "--set", "tasks.9.barycenter.gain=1"), 2, "tasks.9|tasks"),
    ("run --set negative index", _args("run", "paper", *QUICK, "--set", "tasks.-1.barycenter.gain=2"), 2, "-1"),
    ("run --set alias bomb", _args("run", "paper", *QUICK, "--set", "name=&a [*a, *a]"), 2, "--set name"),
    ("run --set the same path twice", _args("run", "paper", *QUICK, "--set", "seed=1", "--set", "seed=2"), 2, "seed"),
    ("run --set two values", _args("run", "paper", *QUICK, "--set", "duration=1,2"), 2, "one value"),
    ("run --set a newline", _args("run", "paper", *QUICK, "--set", "name=a\nb: 1"), 2, "--set name"),
    ("run --set a NaN gain", _args("run", "paper", *QUICK, "--set", "tasks.1.barycenter.gain=nan"), 2, "gain"),
    ("run --set into a scalar", _args("run", "paper", *QUICK, "--set", "duration.x=1"), 2, "duration"),
    ("run a typo of a shipped name", _args("run", "papr", *QUICK), 2, "papr"),
    ("run ''", _args("run", "", *QUICK), 2, "mission: expected a mission file.*''"),
    ("run a folder", _args("run", "{f}", *QUICK), 2, "folder"),
    ("run too many arguments", _args("run", "paper", "cup", *QUICK), 2, "argument|cup"),
    ("an unknown command", _args("fly", "paper"), 2, "fly"),
    ("an unknown option", _args("run", "paper", "--turbo"), 2, "turbo"),
    ("examples an unknown name", _args("examples", "nope"), 2, "nope"),
    ("report without a folder", _args("report"), 2, "run_dir|argument"),
    ("compare one run", _args("compare", "{f}/nope"), 2, "two or more run folders"),
    ("compare a missing run", _args("compare", "{f}/nope", "{f}/nope2"), 2, "nope"),
    ("an animation of too many frames", _args("run", "paper", "--animate", "--speed", "0.01", "--fps", "60",
                                              "--quiet", "--out", "{f}/r"), 2, "frames"),
    ("emulate --write at a folder", _args("robots", "emulate", "--write", "{f}"), 2, "folder|directory"),
    ("emulate --write a read-only place", _args("robots", "emulate", "--write", "/proc/robots.yaml"), 2, "/proc"),
    ("emulate --baud 0", _args("robots", "emulate", "--baud", "0"), 2, "baud"),
    ("emulate --count 0", _args("robots", "emulate", "--count", "0"), 2, "count"),
    ("emulate --count 5000", _args("robots", "emulate", "--count", "5000"), 2, "count"),
    ("emulate --udp-port 0", _args("robots", "emulate", "--udp-port", "0"), 2, "udp-port"),
    ("emulate --udp-port 70000", _args("robots", "emulate", "--udp-port", "70000"), 2, "udp-port"),
    ("emulate --mission nope", _args("robots", "emulate", "--mission", "nope"), 2, "nope"),
    ("emulate --noise -1", _args("robots", "emulate", "--noise", "-1"), 2, "noise"),
    ("robots check a missing file", _args("robots", "check", "{f}/nope.yaml"), 2, "nope.yaml"),
    ("validate --plugin with a syntax error", _plugin("broken.py", "def (:\n"), 2, "broken.py"),
    ("validate --plugin that raises", _plugin("raises.py", "raise RuntimeError('boom')\n"), 2, "raises.py"),
    ("validate --plugin that exits", _plugin("exits.py", "import sys\nsys.exit(3)\n"), 2, "exits.py"),
    ("validate --plugin of no .py", _plugin("notes.txt", "hello\n"), 2, "notes.txt"),
]


def _big_seed(folder: Path) -> Verdict:
    """A seed beyond 64 bits is a seed (numpy takes any whole number): the run repeats it."""
    seed = 2**64 + 3
    verdict = judge(nsb("run", "paper", "--seed", str(seed), *QUICK, *SHORT, "--out", str(folder / "r"),
                        cwd=folder), 0)
    if verdict.outcome == "ok" and yaml.safe_load((folder / "r" / "mission.yaml").read_text())["seed"] != seed:
        return Verdict("wrong", "mission.yaml does not hold the seed the run used")
    return verdict


def arguments() -> Iterator[Case]:
    for name, args, code, says in ARGUMENTS:
        yield Case("arguments", name, _cli(args, code, says), timeout=60)
    yield Case("arguments", "run --seed 2**64 + 3", _big_seed)


# --- run folders: what a kill, a full disk or a careless copy leaves ---------------------------

def _base_run(folder: Path) -> Path:
    """A copy of the warm-up run (mission.yaml, log.parquet, summary.json) in ``folder``/run."""
    run = folder / "run"
    shutil.copytree(folder.parent / "warm", run)
    return run


def _damage_log(how: str) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        log = run / "log.parquet"
        data = log.read_bytes()
        if how == "truncated":
            log.write_bytes(data[: len(data) // 2])
        elif how == "empty":
            log.write_bytes(b"")
        elif how == "bytes":
            log.write_bytes(os.urandom(4096))
        elif how == "missing":
            log.unlink()
        elif how == "a folder":
            log.unlink()
            log.mkdir()
        elif how == "foreign":
            pq.write_table(pa.table({"a": [1, 2, 3]}), log)
        elif how == "other schema version":
            table = pq.read_table(log)
            meta = dict(table.schema.metadata or {})
            key = next((k for k in meta if b"schema" in k), b"nsbcontrol.schema")
            meta[key] = b"999"
            pq.write_table(table.replace_schema_metadata(meta), log)
        elif how == "another team":
            text = (run / "mission.yaml").read_text().replace("count: 5", "count: 4")
            (run / "mission.yaml").write_text(text)
    return damage


def _damage_file(name: str, how: str) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        path = run / name
        if how == "missing":
            path.unlink()
        elif how == "empty":
            path.write_bytes(b"")
        elif how == "truncated":
            data = path.read_bytes()
            path.write_bytes(data[: len(data) // 2])
        elif how == "bytes":
            path.write_bytes(b"\xff\xfe" + os.urandom(200))
        elif how == "wrong shape":
            path.write_text("[1, 2, 3]\n" if name.endswith(".json") else "- 1\n")
        elif how == "invalid":
            path.write_text(path.read_text().replace("duration:", "duration: -1\nx:"))
    return damage


LOG_DAMAGES = ["truncated", "empty", "bytes", "missing", "a folder", "foreign", "other schema version",
               "another team"]
FILE_DAMAGES = [("summary.json", h) for h in ("empty", "truncated", "bytes", "wrong shape")] + \
               [("mission.yaml", h) for h in ("missing", "empty", "truncated", "bytes", "wrong shape", "invalid")]


def _folder_case(damage: Callable[[Path], None], command: str, says: str) -> Callable[[Path], Verdict]:
    def act(folder: Path) -> Verdict:
        run = _base_run(folder)
        damage(run)
        before = snapshot(run)
        if command == "report":
            answer = nsb("report", str(run), cwd=folder)
        else:
            good = folder / "good"
            shutil.copytree(folder.parent / "warm", good)
            answer = nsb("compare", str(good), str(run), "--out", str(folder / "cmp"), cwd=folder)
        verdict = judge(answer, 2, says)
        if verdict.outcome == "ok" and snapshot(run) != before:
            return Verdict("lost", "a refused report changed the run folder")
        if verdict.outcome == "ok" and (folder / "cmp").exists() and any((folder / "cmp").iterdir()):
            return Verdict("wrong", "a refused comparison wrote files")
        return verdict
    return act


def _refused_overwrite(existing: Callable[[Path], Path], extra: tuple[str, ...] = ()) -> Callable[[Path], Verdict]:
    """`nsb run --out F` onto a folder that holds files: exit 2 and every byte of F as it was."""
    def act(folder: Path) -> Verdict:
        out = existing(folder)
        before = snapshot(out)
        verdict = judge(nsb("run", "paper", *QUICK, *SHORT, "--out", str(out), *extra, cwd=folder), 2,
                        rf"{re.escape(str(out))}.*(holds files|--replace)|{re.escape(str(out))}")
        if snapshot(out) != before:
            return Verdict("lost", "the folder changed")
        return verdict
    return act


def _user_files(folder: Path) -> Path:
    out = folder / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("my work\n")
    return out


def _replace_keeps_on_failure(bad: tuple[str, ...], says: str) -> Callable[[Path], Verdict]:
    """`--replace` of a run folder by a run that fails: the old run stays whole."""
    def act(folder: Path) -> Verdict:
        run = _base_run(folder)
        before = snapshot(run)
        verdict = judge(nsb("run", "paper", *QUICK, *SHORT, *bad, "--out", str(run), "--replace", cwd=folder),
                        2, says)
        if snapshot(run) != before:
            return Verdict("lost", "a failed --replace changed the old run")
        if [p for p in folder.iterdir() if p.name.startswith(".")]:
            return Verdict("wrong", "a failed --replace left a hidden folder beside it")
        return verdict
    return act


def _replace_gives_a_fresh_run(folder: Path) -> Verdict:
    run = _base_run(folder)
    (run / "fig_old.png").write_bytes(b"old")
    verdict = judge(nsb("run", "paper", *QUICK, *SHORT, "--seed", "5", "--out", str(run), "--replace",
                        cwd=folder), 0)
    fresh = folder / "fresh"
    judge(nsb("run", "paper", *QUICK, *SHORT, "--seed", "5", "--out", str(fresh), cwd=folder), 0)
    if verdict.outcome == "ok" and sorted(p.name for p in run.iterdir()) != sorted(p.name for p in fresh.iterdir()):
        return Verdict("wrong", f"{sorted(p.name for p in run.iterdir())} is not a fresh run's folder")
    return verdict


def _file_size_limit(limit: int) -> None:
    """Writes beyond ``limit`` bytes fail (EFBIG) from here on, as on a disk that fills up: Python
    ignores SIGXFSZ, so the write returns the error."""
    import resource

    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))


def _full_disk(args: Callable[[Path], list[str]], out: str, limit: int = 20_000,
               keep: str | None = None) -> Callable[[Path], Verdict]:
    """A command whose writes fail part-way: one line naming the error, exit 2, and no file in
    ``out`` that looks whole (a file is whole only if a complete write made it)."""
    def act(folder: Path) -> Verdict:
        argv = args(folder)
        kept = snapshot(folder / keep) if keep else None
        _file_size_limit(limit)
        answer = nsb(*argv, cwd=folder)
        verdict = judge(answer, 2, "too large|No space left|File too large")
        target = folder / out
        if kept is not None and keep is not None:
            now = snapshot(folder / keep)
            if any(now.get(k) != v for k, v in kept.items()):
                return Verdict("lost", "a file written before the full disk changed")
            half = [k for k, v in now.items() if k not in kept and len(v) >= limit]
        else:
            half = [str(p) for p in target.rglob("*") if p.is_file() and p.stat().st_size >= limit] \
                if target.exists() else []
        hidden = [str(p) for p in target.rglob(".*") if p.is_file() and p.name != ".lock"] \
            if target.exists() else []
        if verdict.outcome == "ok" and (half or hidden):
            return Verdict("wrong", f"half-written files left: {half + hidden}")
        return verdict
    return act


def run_folders() -> Iterator[Case]:
    for how in LOG_DAMAGES:
        says = "log.parquet|mission.yaml" if how != "missing" else "no log.parquet"
        for command in ("report", "compare"):
            yield Case("run folders", f"{command}: log {how}", _folder_case(_damage_log(how), command, says))
    for name, how in FILE_DAMAGES:
        for command in ("report", "compare"):
            yield Case("run folders", f"{command}: {name} {how}", _folder_case(_damage_file(name, how), command, name))
    for what, make in [("a folder", lambda f: f / "nope"), ("a file", lambda f: Path("/etc/hostname")),
                       ("an empty folder", lambda f: (f / "empty").mkdir() or f / "empty"),
                       ("/dev/null", lambda f: Path("/dev/null"))]:
        for command in ("report", "compare"):
            def act(folder: Path, make: Callable[[Path], Path] = make, command: str = command) -> Verdict:
                path = make(folder)
                args = ["report", str(path)] if command == "report" else ["compare", str(path), str(folder.parent / "warm")]
                return judge(nsb(*args, "--out", str(folder / "cmp"), cwd=folder) if command == "compare"
                             else nsb(*args, cwd=folder), 2, re.escape(str(path)))
            yield Case("run folders", f"{command}: {what}", act)
    yield Case("run folders", "run --out onto a run", _refused_overwrite(_base_run))
    yield Case("run folders", "run --out onto a user's folder", _refused_overwrite(_user_files))
    yield Case("run folders", "study --out onto a run", lambda f: _study_onto(f, _base_run(f)))
    yield Case("run folders", "study --out onto a user's folder", lambda f: _study_onto(f, _user_files(f)))
    yield Case("run folders", "--replace by a run refused", _replace_keeps_on_failure(
        ("--set", "duration=-1"), "duration"))
    yield Case("run folders", "--replace by a run whose start cannot be drawn", _replace_keeps_on_failure(
        ("--set", "robots.initial.random.min_spacing=3"), "do not fit"))
    yield Case("run folders", "--replace gives a fresh run", _replace_gives_a_fresh_run)
    yield Case("run folders", "a full disk during run", _full_disk(
        _args("run", "paper", "--quiet", *SHORT, "--out", "{f}/r"), "r"))
    yield Case("run folders", "a full disk during run --replace", _full_disk(_replacing, "run", keep="run"))
    yield Case("run folders", "a full disk during report", _full_disk(
        lambda f: ["report", str(_base_run(f))], "run", keep="run"))
    yield Case("run folders", "a full disk during compare", _full_disk(
        lambda f: ["compare", str(_base_run(f)), str(f.parent / "warm"), "--out", str(f / "cmp")], "cmp"))
    yield Case("run folders", "a full disk during the emulator's --write", _full_disk(
        _args("robots", "emulate", "--write", "{f}/robots.yaml", "--count", "300"), "robots.yaml", limit=2000))


def _replacing(folder: Path) -> list[str]:
    """`nsb run --replace` of a run folder (made here) by a new run."""
    return ["run", "paper", "--quiet", *SHORT, "--out", str(_base_run(folder)), "--replace"]


def _study_onto(folder: Path, out: Path) -> Verdict:
    before = snapshot(out)
    verdict = judge(nsb("study", "paper", "--seeds", "0:2", "--workers", "0", "--no-report", *SHORT,
                        "--out", str(out), cwd=folder), 2, re.escape(str(out)))
    if snapshot(out) != before:
        return Verdict("lost", "the folder changed")
    return verdict


# --- studies ------------------------------------------------------------------------------------

STUDY = ("study", "paper", "--workers", "0", "--no-report", *SHORT)


def _study_folder(folder: Path, seeds: str = "0:4") -> Path:
    out = folder / "study"
    answer = nsb(*STUDY, "--seeds", seeds, "--chunk", "1", "--out", str(out), cwd=folder)
    if answer.code != 0:
        raise RuntimeError(answer.err or answer.raised)
    return out


def _resume_after(damage: Callable[[Path], None], code: int, says: str | None,
                  runs: int | None = 4) -> Callable[[Path], Verdict]:
    """A study damaged as a kill or a disk would leave it, then `--resume`: the answer, and the
    table holding every run exactly once."""
    def act(folder: Path) -> Verdict:
        out = _study_folder(folder)
        damage(out)
        verdict = judge(nsb(*STUDY, "--seeds", "0:4", "--chunk", "1", "--out", str(out), "--resume", cwd=folder),
                        code, says, one_line=False)
        if verdict.outcome == "ok" and code == 0 and runs is not None:
            import pyarrow.parquet as pq

            seeds = sorted(pq.read_table(out / "results.parquet").column("seed").to_pylist())
            if seeds != list(range(runs)):
                return Verdict("wrong", f"the resumed table holds seeds {seeds}")
        return verdict
    return act


def _part(how: str) -> Callable[[Path], None]:
    def damage(out: Path) -> None:
        part = sorted((out / "parts").glob("*.json"))[1]
        if how == "truncated":
            part.write_bytes(part.read_bytes()[:40])
        elif how == "bytes":
            part.write_bytes(os.urandom(300))
        elif how == "wrong shape":
            part.write_text(json.dumps({"rows": 3}))
        elif how == "empty":
            part.write_bytes(b"")
        elif how == "a list of junk":
            part.write_text(json.dumps([{"seed": "x"}, 7]))
        elif how == "a folder":
            part.unlink()
            part.mkdir()
        elif how == "deleted":
            part.unlink()
        (out / "results.parquet").unlink(missing_ok=True)
    return damage


def _spec(how: str) -> Callable[[Path], None]:
    def damage(out: Path) -> None:
        spec = out / "study-spec.json"
        if how == "truncated":
            spec.write_bytes(spec.read_bytes()[:50])
        elif how == "bytes":
            spec.write_bytes(os.urandom(300))
        elif how == "wrong shape":
            spec.write_text("[]")
        elif how == "missing":
            spec.unlink()
        elif how == "empty":
            spec.write_bytes(b"")
    return damage


def _locked(folder: Path) -> Verdict:
    import fcntl

    out = folder / "study"
    out.mkdir()
    with (out / ".lock").open("w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return judge(nsb(*STUDY, "--seeds", "0:2", "--out", str(out), "--resume", cwd=folder), 2,
                     "in use|another study|lock")


SEEDS = ["10:5", "a:b", "", "-1:5", "0:0", "0:1000000000000", "1,1,2", "1,,2", "0:10:2", "x", "3.5",
         "1e3", " ", "0:-3", str(2**70)]


def studies() -> Iterator[Case]:
    for seeds in SEEDS:
        yield Case("studies", f"--seeds {seeds!r}", _cli(_args(*STUDY, "--seeds", seeds, "--out", "{f}/s"), 2, "seeds"))
    for option, says in [(("--workers", "-1"), "workers"), (("--chunk", "0"), "chunk"),
                         (("--scheduler", "garbage://x"), "scheduler|garbage"),
                         (("--scheduler", "tcp://127.0.0.1:1"), "scheduler|127.0.0.1:1"),
                         (("--out", "/etc/hostname"), "hostname"), (("--out", "/proc/nsb-study"), "/proc"),
                         (("--out", "/tmp/" + "s" * 300), "too long|sss"), (("--out", ""), "--out"),
                         (("--set", "controller.law=safe,unsafe"), "law|unsafe"),
                         (("--set", "controller.law"), "--set.*PATH=VALUE.*controller.law"),
                         (("--set", "duration=1", "--set", "duration=2"), "duration"),
                         (("--resume",), "resume|--out"),
                         (("--set", "tasks.1.barycenter.gain=1,-1"), "gain")]:
        yield Case("studies", " ".join(option),
                   _cli(_args(*STUDY, "--seeds", "0:2", *option,
                              *(() if "--out" in option or "--resume" in option else ("--out", "{f}/s"))), 2, says),
                   timeout=90)
    for how in ("truncated", "bytes", "wrong shape", "empty", "a list of junk", "a folder", "deleted"):
        yield Case("studies", f"--resume after a part {how}", _resume_after(
            _part(how), 0, None if how == "deleted" else "warning: .*part|set aside|again"))
    for how in ("truncated", "bytes", "wrong shape", "missing", "empty"):
        yield Case("studies", f"--resume after the spec {how}", _resume_after(_spec(how), 2, "study-spec.json"))
    yield Case("studies", "--resume with other seeds", lambda f: _resume_other(f, ("--seeds", "0:6")))
    yield Case("studies", "--resume with another mission", lambda f: _resume_other(f, ("--set", "sensing.noise.position=0.004")))
    yield Case("studies", "--resume of a folder that holds no study", lambda f: judge(
        nsb(*STUDY, "--seeds", "0:2", "--out", str(_user_files(f)), "--resume", cwd=f), 2, "mine"))
    yield Case("studies", "a study in a folder another study holds", _locked)
    yield Case("studies", "a full disk during a study part", _full_disk(
        _args(*STUDY, "--seeds", "0:3", "--out", "{f}/s"), "s", limit=1500))
    yield Case("studies", "a full disk during the study's report", _full_disk(
        _args("study", "paper", "--workers", "0", *SHORT, "--seeds", "0:3", "--out", "{f}/s"), "s", limit=60_000))


def _resume_other(folder: Path, change: tuple[str, ...]) -> Verdict:
    out = _study_folder(folder)
    args = [*STUDY, "--seeds", "0:4", "--chunk", "1", *change]
    return judge(nsb(*args, "--out", str(out), "--resume", cwd=folder), 2, "resume|spec|study-spec|another|differ")


# --- the Python API -----------------------------------------------------------------------------

def _api() -> dict[str, tuple[Callable[[], object], str]]:
    import numpy as np

    from nsbcontrol import Controller, World, compose, formations, load_mission, nsb_velocity, simulate, study
    from nsbcontrol.mission import load_example, loads_mission, parse_mission
    from nsbcontrol.obstacles import Circle, Point, Polygon, Polyline, Segment
    from nsbcontrol.run.folder import RunData
    from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation

    m = load_example("paper")
    stack = [ObstacleAvoidance([Segment((0.45, 1.0), (0.75, 1.0))], 0.16, 0.5), Barycenter((0.8, 1.5)),
             RigidFormation(formations.line(3, 0.3))]
    p = np.array([[0.2, 0.2], [0.5, 0.3], [0.9, 0.25]])
    cases: dict[str, tuple[Callable[[], object], str]] = {
        "load_mission(42)": (lambda: load_mission(42), "expected the path of a mission file"),  # type: ignore[arg-type]
        "load_mission(None)": (lambda: load_mission(None), "expected the path"),  # type: ignore[arg-type]
        "load_mission('zzz')": (lambda: load_mission("zzz"), "zzz: no such file"),
        "load_mission(a folder)": (lambda: load_mission("/tmp"), "is a folder"),
        "load_mission('/dev/zero')": (lambda: load_mission("/dev/zero"), "is a device"),
        "loads_mission(bytes)": (lambda: loads_mission(b"duration: 1"), "expected the YAML text"),  # type: ignore[arg-type]
        "loads_mission('')": (lambda: loads_mission(""), "empty|mapping"),
        "parse_mission([])": (lambda: parse_mission([]), "mapping"),
        "parse_mission(None)": (lambda: parse_mission(None), "mapping"),
        "load_mission('papr')": (lambda: load_mission("papr"), "papr: no such file, nor a shipped mission; did you mean 'paper'"),
        "with_changes('x')": (lambda: m.with_changes("x"), "with_changes: expected a dict"),  # type: ignore[arg-type]
        "with_changes(unknown path)": (lambda: m.with_changes({"robots.colour": "red"}), "robots.colour: unknown key"),
        "with_changes(bad value)": (lambda: m.with_changes({"tasks.1.barycenter.gain": -1}),
                                    r"with_changes.*tasks\[1\]\.barycenter\.gain: Input should be greater than 0"),
        "with_changes(index beyond)": (lambda: m.with_changes({"tasks.7.barycenter.gain": 1}), "no item 7"),
        "load_example('nope')": (lambda: load_example("nope"), "no shipped mission 'nope'"),
        "load_example(3)": (lambda: load_example(3), "shipped mission"),  # type: ignore[arg-type]
        "simulate('x')": (lambda: simulate("x"), "mission: expected a Mission"),  # type: ignore[arg-type]
        "simulate(None)": (lambda: simulate(None), "mission: expected a Mission"),  # type: ignore[arg-type]
        "simulate(rng=5)": (lambda: simulate(m, rng=5), "rng: expected a numpy.random.Generator"),  # type: ignore[arg-type]
        "simulate(RandomState)": (lambda: simulate(m, rng=np.random.RandomState(0)), "rng"),  # type: ignore[arg-type]
        "simulate(engine='gpu')": (lambda: simulate(m, engine="gpu"), "engine"),  # type: ignore[arg-type]
        "study(seeds='10:5')": (lambda: study(m, "10:5", workers=0), "seeds: expected a list or range"),  # type: ignore[arg-type]
        "study(seeds=[])": (lambda: study(m, [], workers=0), "seeds: no seeds"),
        "study(seeds=[-1])": (lambda: study(m, [-1], workers=0), r"seeds: expected whole numbers ≥ 0, got -1"),
        "study(seeds=[1.5])": (lambda: study(m, [1.5], workers=0), "seeds"),  # type: ignore[list-item]
        "study(seeds=[True])": (lambda: study(m, [True], workers=0), "seeds"),
        "study(seeds=[3, 3])": (lambda: study(m, [3, 3], workers=0), "1 repeated"),
        "study(seeds=range(0))": (lambda: study(m, range(0), workers=0), "no seeds"),  # type: ignore[arg-type]
        "study('paper')": (lambda: study("paper", [0], workers=0), "study: expected a Mission"),  # type: ignore[arg-type]
        "study(variants=['x'])": (lambda: study(m, [0], ["x"], workers=0), "PATH=VALUE"),
        "study(workers=-1)": (lambda: study(m, [0], workers=-1), "workers"),
        "line(10**12)": (lambda: formations.line(10**12, 0.3), "n: expected an integer number of robots from 1"),
        "line(True)": (lambda: formations.line(True, 0.3), "n: expected an integer"),
        "line(3, nan)": (lambda: formations.line(3, float("nan")), "spacing"),
        "line(3, 1e300)": (lambda: formations.line(3, 1e300), "spacing"),
        "polygon(3, radius=-1)": (lambda: formations.polygon(3, radius=-1), "radius"),
        "grid(4, 0, 0.3)": (lambda: formations.grid(4, 0, 0.3), "columns"),
        "permute(…, [0, 0, 1])": (lambda: formations.permute(formations.line(3, 0.3), [0, 0, 1]), "permutation"),
        "explicit(nan)": (lambda: formations.explicit([[0, 0], [np.nan, 1]]), "offsets"),
        "Circle(radius=-1)": (lambda: Circle((0, 0), -1.0), "radius"),
        "Circle(centre nan)": (lambda: Circle((np.nan, 0), 1.0), "center|centre"),
        "Point(3 coordinates)": (lambda: Point((0, 0, 0)), "shape|point"),
        "Segment(nan)": (lambda: Segment((0, 0), (np.nan, 1)), "Segment|finite"),
        "Segment(1e300)": (lambda: Segment((0, 0), (1e300, 1)), "Segment|within"),
        "Polygon(2 vertices)": (lambda: Polygon([[0, 0], [1, 1]]), "Polygon.vertices: expected .* k >= 3"),
        "Polyline(1 vertex)": (lambda: Polyline([[0, 0]]), "Polyline|vertices"),
        "Barycenter(gain=[1, 2, 3])": (lambda: Barycenter([0, 0], gain=[1, 2, 3]),
                                       r"Barycenter.gain: expected a scalar or 2 entries"),
        "Barycenter(target nan)": (lambda: Barycenter([np.nan, 0]), "Barycenter.target"),
        "Barycenter(gain=nan)": (lambda: Barycenter([0, 0], gain=float("nan")), "Barycenter.gain"),
        "Barycenter(gain=True)": (lambda: Barycenter([0, 0], gain=True), "Barycenter.gain"),
        "RigidFormation(offsets nan)": (lambda: RigidFormation([[0, 0], [np.nan, 0]]), "RigidFormation.offsets"),
        "ObstacleAvoidance(d=nan)": (lambda: ObstacleAvoidance([], safety_distance=float("nan")), "safety_distance"),
        "ObstacleAvoidance(d=1e300)": (lambda: ObstacleAvoidance([], safety_distance=1e300), "safety_distance"),
        "nsb_velocity(complex)": (lambda: nsb_velocity(stack, p + 1j), "positions: expected an array of real numbers"),
        "nsb_velocity(strings)": (lambda: nsb_velocity(stack, [["a", "b"]] * 3), "positions"),
        "nsb_velocity(objects)": (lambda: nsb_velocity(stack, np.array([[None, 1]] * 3, dtype=object)), "positions"),
        "nsb_velocity((3, 3))": (lambda: nsb_velocity(stack, np.zeros((3, 3))), "positions"),
        "nsb_velocity(1e300)": (lambda: nsb_velocity(stack, p * 1e300), "positions"),
        "nsb_velocity(inf)": (lambda: nsb_velocity(stack, np.where(p > 0.8, np.inf, p)), "positions"),
        "nsb_velocity(4 robots)": (lambda: nsb_velocity(stack, np.zeros((4, 2))), "positions: expected 3 robots"),
        "nsb_velocity(flat, odd)": (lambda: nsb_velocity(stack, np.zeros(5)), "positions"),
        "nsb_velocity(t=nan)": (lambda: nsb_velocity(stack, p, t=float("nan")), "t: expected a finite time"),
        "compose(stack=None)": (lambda: compose(None, p), "stack"),  # type: ignore[arg-type]
        "compose(stack of strings)": (lambda: compose(["barycenter"], p), r"stack\[0\]"),  # type: ignore[list-item]
        "World('papr')": (lambda: World("papr"), "did you mean 'paper'"),
        "World(3)": (lambda: World(3), "mission: expected a Mission"),  # type: ignore[arg-type]
        "World(seed=1.5)": (lambda: World(m, seed=1.5), "seed: expected a whole number"),  # type: ignore[arg-type]
        "World(rng=5)": (lambda: World(m, rng=5), "rng: expected a numpy.random.Generator"),  # type: ignore[arg-type]
        "World.step(strings)": (lambda: World(m).step([["a", "b"]] * 5), "commands"),
        "World.step(None)": (lambda: World(m).step(None), "commands"),  # type: ignore[arg-type]
        "World.of(not a RobotIO)": (lambda: World.of(m, object(), object()), "RobotIO and a Clock"),  # type: ignore[arg-type]
        "World.summary() undriven": (lambda: World(m).summary(), "a Controller"),
        "Controller(None)": (lambda: Controller(None), "mission: expected a Mission"),  # type: ignore[arg-type]
        "Controller.commands(strings)": (lambda: Controller(m).commands([["a"] * 3] * 5), "poses"),
        "Controller.commands(age -1)": (lambda: Controller(m).commands(np.zeros((5, 3)), age=-np.ones(5)),
                                        "age: expected 5 ages"),
        "Controller.commands(t='now')": (lambda: Controller(m).commands(np.zeros((5, 3)), t="now"),  # type: ignore[arg-type]
                                         "t: expected the next control time"),
        "Controller.log before a call": (lambda: Controller(m).log, "a call of commands"),
        "RunData.load(missing)": (lambda: RunData.load("/nonexistent/run"), "not a run folder"),
        "RunData.load(a file)": (lambda: RunData.load("/etc/hostname"), "not a run folder"),
    }
    return cases


def api() -> Iterator[Case]:
    for name in _api():
        yield Case("api", name, lambda f, name=name: raises(*_api()[name]), timeout=60)


# --- the live runner ---------------------------------------------------------------------------

def _robots_case(robots: dict[str, object] | str | bytes, says: str, extra: tuple[str, ...] = ()) -> Callable[[Path], Verdict]:
    def act(folder: Path) -> Verdict:
        path = folder / "robots.yaml"
        if isinstance(robots, bytes):
            path.write_bytes(robots)
        else:
            path.write_text(robots if isinstance(robots, str) else yaml.safe_dump(robots))
        return judge(nsb("live", "paper", "--robots", str(path), "--out", str(folder / "run"), *extra, cwd=folder),
                     2, says)
    return act


def _ports(**link: object) -> dict[str, object]:
    return {"robots": {i: {"port": f"/dev/nsb-none{i}", **link} for i in range(5)}}


LIVE: list[tuple[str, dict[str, object] | str | bytes, str]] = [
    ("baud 0", _ports(baud=0), "baud"),
    ("baud -9600", _ports(baud=-9600), "baud"),
    ("baud 'fast'", _ports(baud="fast"), "baud"),
    ("baud true", _ports(baud=True), "baud"),
    ("baud 1.5", _ports(baud=1.5), "baud"),
    ("timeout 0", _ports(timeout=0), "timeout"),
    ("timeout -1", _ports(timeout=-1), "timeout"),
    ("timeout nan", _ports(timeout=float("nan")), "timeout"),
    ("timeout 1e300", _ports(timeout=1e300), "timeout"),
    ("retries -1", _ports(retries=-1), "retries"),
    ("retries true", _ports(retries=True), "retries"),
    ("retries 1e9", _ports(retries=10**9), "retries"),
    ("an unknown key in a link", _ports(colour="red"), "colour"),
    ("port ''", {"robots": {i: {"port": ""} for i in range(5)}}, "port"),
    ("port /dev/null (not a serial port)", {"robots": {i: {"port": "/dev/null" if i == 0 else f"/dev/x{i}"}
                                                       for i in range(5)}}, "/dev/null"),
    ("port a folder", {"robots": {i: {"port": "/tmp" if i == 0 else f"/dev/x{i}"} for i in range(5)}}, "/tmp"),
    ("ports that do not exist", _ports(), r"robot 1 \(/dev/nsb-none0\): cannot open the port"),
    ("robots a list", {"robots": ["/dev/a"] * 5}, "robots"),
    ("robots missing", {"udp": {"port": 5600}}, "robots"),
    ("robots empty", {"robots": {}}, "robots|no port"),
    ("robot 'zero'", {"robots": {"zero": {"port": "/dev/a"}}}, "robots"),
    ("a robot twice", "robots:\n  0: {port: /dev/p0}\n  0: {port: /dev/p9}\n", "appears twice"),
    ("a recursive alias", "robots: &r [*r]\n", "alias"),
    ("NUL bytes", b"\0robots: {}\n", "NUL"),
    ("not YAML", "robots: {0: [\n", "not valid YAML"),
    ("an unknown top-level key", {**_ports(), "speed_limit": 3}, "speed_limit"),
    ("stale_periods -1", {**_ports(), "stale_periods": -1}, "stale_periods"),
    ("stale_periods true", {**_ports(), "stale_periods": True}, "stale_periods"),
]


def live() -> Iterator[Case]:
    for name, robots, says in LIVE:
        yield Case("live", f"ROBOTS.yaml: {name}", _robots_case(robots, says), timeout=60)
    for what, extra, says in [("--duration -1", ("--duration", "-1"), "duration"),
                              ("--duration nan", ("--duration", "nan"), "duration"),
                              ("--duration inf", ("--duration", "inf"), "duration")]:
        yield Case("live", what, _robots_case(_ports(), says, extra), timeout=60)
    yield Case("live", "a robots file that is missing", _cli(
        _args("live", "paper", "--robots", "{f}/nope.yaml", "--out", "{f}/run"), 2, "nope.yaml"))
    yield Case("live", "a robots file that is a device", _cli(
        _args("live", "paper", "--robots", "/dev/zero", "--out", "{f}/run"), 2, "/dev/zero.*device"))
    yield Case("live", "a bad mission", _cli(
        _args("live", "{f}/nope.yaml", "--robots", "{f}/nope.yaml", "--out", "{f}/run"), 2, "nope.yaml"))
    yield Case("live", "without --robots", _cli(_args("live", "paper", "--out", "{f}/run"), 2, "robots"))
    yield Case("live", "--out onto a run", _refused_live_out)


def _refused_live_out(folder: Path) -> Verdict:
    run = _base_run(folder)
    before = snapshot(run)
    path = folder / "robots.yaml"
    path.write_text(yaml.safe_dump(_ports()))
    verdict = judge(nsb("live", "paper", "--robots", str(path), "--out", str(run), cwd=folder), 2,
                    rf"{re.escape(str(run))}.*holds files")
    if snapshot(run) != before:
        return Verdict("lost", "the run folder changed")
    return verdict


# --- fuzzed: cases drawn from a seeded generator, each answered within its timeout ---------------

def _any_answer(answer_of: Callable[[Path], tuple[list[str], Path]]) -> Callable[[Path], Verdict]:
    """A fuzzed command: exit 0, 1 or 2, never a traceback; a refusal is one line."""
    def act(folder: Path) -> Verdict:
        argv, cwd = answer_of(folder)
        answer = nsb(*argv, cwd=cwd)
        if answer.raised or "Traceback (most recent call last)" in answer.err + answer.out:
            return Verdict("traceback", f"{argv}: {(answer.raised or answer.err)[-500:]}")
        if answer.code not in (0, 1, 2):
            return Verdict("traceback", f"{argv}: exit {answer.code}: {answer.err[-300:]}")
        if answer.code == 2 and len(answer.lines) != 1:
            return Verdict("wrong", f"{argv}: {len(answer.lines)} lines: {answer.err[-400:]}")
        return Verdict("ok")
    return act


def _mutate(data: bytes, rng: Any) -> bytes:
    """``data`` damaged as a disk, a copy or an editor would: cut, bytes flipped, inserted, zeroed."""
    how = int(rng.integers(5))
    at = int(rng.integers(0, max(1, len(data))))
    if how == 0:
        return data[:at]
    if how == 1:
        out = bytearray(data)
        for k in rng.integers(0, max(1, len(data)), int(rng.integers(1, 20))):
            if out:
                out[int(k)] ^= int(rng.integers(1, 256))
        return bytes(out)
    if how == 2:
        return data[:at] + rng.bytes(int(rng.integers(1, 64))) + data[at:]
    if how == 3:
        return data[:at] + bytes(int(rng.integers(1, 512))) + data[at + 512:]
    return data[:at] + data[max(0, at - 256):at] + data[at:]


def _fuzzed_folder(seed: int) -> Callable[[Path], tuple[list[str], Path]]:
    def make(folder: Path) -> tuple[list[str], Path]:
        import numpy as np

        rng = np.random.default_rng(seed)
        run = _base_run(folder)
        for name in rng.choice(["mission.yaml", "log.parquet", "summary.json"], int(rng.integers(1, 3)),
                               replace=False):
            path = run / str(name)
            path.write_bytes(_mutate(path.read_bytes(), rng))
        return ["compare", str(folder.parent / "warm"), str(run), "--out", str(folder / "cmp")], folder
    return make


#: Pieces of command lines: options of every command, good and bad values, odd text.
TOKENS = ["paper", "cup", "nope", "nope.yaml", "/dev/zero", "/dev/null", "{f}", "{f}/x", "", " ", "-", "--",
          "-1", "0", "1", "1.5", "nan", "inf", "-inf", "1e400", "true", "é", "\x7f", "x" * 300, "a=b",
          "--seed", "--out", "--set", "--fps", "--speed", "--engine", "--plugin", "--video", "--replace",
          "--seeds", "--workers", "--chunk", "--scheduler", "--resume", "--robots", "--duration", "--csv",
          "--animate", "--fail-on-contact", "--help", "--listen", "--spin", "--min-rate", "--version",
          "tasks.0.obstacle_avoidance.gain=2", "seed=3", "controller.law=paper", "name=x", "=", "tasks.x=1",
          "0:3", "3:0", "1,2", "auto", "batch", "loop", "gif", "mp4", "tcp://127.0.0.1:1"]
COMMANDS = [["validate"], ["run"], ["study"], ["report"], ["compare"], ["examples"], ["live"],
            ["robots", "check"], ["version"]]
#: Each command's options that take a value.
OPTIONS = {"run": ["--seed", "--out", "--fps", "--speed", "--engine", "--plugin", "--video", "--set"],
           "study": ["--seeds", "--workers", "--chunk", "--scheduler", "--out", "--set", "--plugin"],
           "report": ["--fps", "--speed", "--video"], "compare": ["--out"],
           "live": ["--robots", "--out", "--duration"], "validate": ["--set", "--plugin"],
           "check": ["--listen", "--min-rate"]}
#: Appended to a fuzzed run or study (options given twice: the last wins), so that each is short.
SHORTEN = {"run": ["--set", "duration=0.4", "--set", "events=[]", "--quiet", "--no-report", "--no-mcap",
                   "--no-animate", "--no-csv"],
           "study": ["--set", "duration=0.4", "--set", "events=[]", "--seeds", "0:2", "--workers", "0",
                     "--no-report", "--no-resume"]}


def _fuzzed_args(seed: int) -> Callable[[Path], tuple[list[str], Path]]:
    def make(folder: Path) -> tuple[list[str], Path]:
        import numpy as np

        rng = np.random.default_rng(10_000 + seed)
        command = COMMANDS[int(rng.integers(len(COMMANDS)))]
        own = OPTIONS.get(command[-1], [])
        words = [TOKENS[int(rng.integers(len(TOKENS)))]] if rng.random() < 0.5 else ["paper"]
        for _ in range(int(rng.integers(0, 4))):     # mostly the command's own options, odd values
            if own and rng.random() < 0.8:
                words.append(own[int(rng.integers(len(own)))])
            words.append(TOKENS[int(rng.integers(len(TOKENS)))])
        words = [w.replace("{f}", str(folder)) for w in words]
        tail = SHORTEN.get(command[0], [])
        if tail and "--set" in words:       # a --set of the fuzz next to the fixed ones: keep it a value
            words = [w for w in words if w != "--set"]
        return [*command, *words, *tail, *(["--out", str(folder / "o")] if tail else [])], folder
    return make


def fuzzed() -> Iterator[Case]:
    for seed in range(40):
        yield Case("run folders", f"fuzzed run folder {seed}", _any_answer(_fuzzed_folder(seed)), timeout=90)
    for seed in range(80):
        yield Case("arguments", f"fuzzed command line {seed}", _any_answer(_fuzzed_args(seed)), timeout=90)


def everything() -> list[Case]:
    return [*missions(), *arguments(), *run_folders(), *studies(), *api(), *live(), *fuzzed()]
