"""The ``nsb`` command line: a thin layer over the public API; user errors exit 2 with one message."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from . import numbering
from .errors import NSBError
from .mission import Mission, example_names, example_text, load_example, load_mission
from .run.summary import RunSummary, summary_sections
from .version import __version__

if TYPE_CHECKING:
    from .export.foxglove import Stream
    from .viz.helper import FigureHelper

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Null-Space-based Behavioral control of multi-robot teams.")
console = Console()
err_console = Console(stderr=True)


def _print_version(value: bool) -> None:
    if value:
        console.print(f"nsbcontrol {__version__}")
        raise typer.Exit()


@app.callback()
def _options(version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="Print the package version and exit.")] = False) -> None:
    """Null-Space-based Behavioral control of multi-robot teams."""


PluginOption = Annotated[list[str] | None, typer.Option(
    "--plugin", help="Import a plug-in first (a .py file or a module) so its tasks, obstacles or "
                     "robot models can be used; repeatable. Installed plug-ins load by themselves.")]


SetOption = Annotated[list[str] | None, typer.Option(
    "--set", help="Change the mission: PATH=VALUE, a dotted path into the file "
                  "(tasks.0.obstacle_avoidance.activation=distance); repeatable.")]


SvgOption = Annotated[bool, typer.Option(
    "--svg", help="Also write every figure as SVG (vector, for a paper; the PNGs are what report.html "
                  "shows).")]


class _Interrupt:
    """What Ctrl-C leaves behind, said on the way out (exit 130): the command updates ``note`` as
    its work reaches the disk."""

    def __init__(self, note: str) -> None:
        self.note = note

    def __enter__(self) -> _Interrupt:
        return self

    def __exit__(self, kind: object, exc: object, tb: object) -> None:
        if kind is KeyboardInterrupt:
            err_console.print(f"interrupted: {self.note}", highlight=False, markup=False, soft_wrap=True)
            raise typer.Exit(130)


def _with_sets(m: Mission, sets: list[str] | None) -> Mission:
    """The mission with ``--set PATH=VALUE`` options applied (one value each), validated."""
    if not sets:
        return m
    from .studies import make_variants, parse_set

    settings = [parse_set(s) for s in sets]
    for s in settings:
        if len(s.values) != 1:
            raise NSBError(f"--set {s.path}: one value here (`nsb study` takes several)")
    return make_variants(m, settings)[0].mission


def _mission(ref: str | None, plugins: list[str] | None = None) -> Mission:
    """A mission file, or the name of a shipped mission; the paper's mission by default."""
    from .registry import load_plugin

    for plugin in plugins or ():
        load_plugin(plugin)
    if ref is None:
        _SOURCE[:] = ["paper (shipped)"]
        return load_example("paper")
    if not ref.strip():
        raise NSBError(f"mission: expected a mission file or a shipped mission's name, got {ref!r}")
    path = Path(ref)
    # a shipped mission's name, unless a file of that name is here (a folder of that name, such as
    # the study folder `nsb study paper --out paper` wrote, does not hide it)
    if not path.is_file() and not path.suffix and ref in example_names():
        _SOURCE[:] = [f"{ref} (shipped)"]
        return load_example(ref)
    _SOURCE[:] = [str(path)]
    return load_mission(path)


def _folder(out: str | None) -> Path | None:
    """The folder an ``--out`` names (an empty one names none: as a path it would be this folder)."""
    if out is None:
        return None
    if not out.strip():
        raise NSBError(f"--out: expected a folder, got {out!r}")
    return Path(out)


#: The mission file this command read: a problem found later, while running it (no start pose
#: can be drawn), is named after it rather than after "mission".
_SOURCE: list[str] = []


def _compiled(m: Mission, batched: bool = False, elsewhere: bool = False,
              interpret: bool = True, preload: bool = False) -> contextlib.AbstractContextManager[None]:
    """The compiled kernels for a run of ``m`` (``batched``: and the batched simulator's, when
    it runs ``m``), loaded before it starts; returns the context to run it in.

    When numba's cache lacks one (once per install) and ``interpret``, a small run reads them as
    Python (the returned context: the same results) while they compile in the background for
    later runs; otherwise they are compiled here first, saying which and how far, so that the wait
    is not mistaken for a hang. ``elsewhere``: the runs go in other processes, so only compile
    them if numba's cache lacks them (loading them here too cost a study 1.1 s of its 21).
    ``preload``: load cached kernels now rather than at their first call (a live run, whose loop
    must not wait for them; a simulation loads them as it goes, which its warm-up run cost
    `nsb run` 0.4 s more)."""
    from . import _jit, _kernels
    from .sim import compiling
    from .startup import importing

    threads = m.robots.count >= _kernels.PARALLEL_MIN
    in_batch = elsewhere      # a study's workers run the batch wherever it runs a variant
    if batched and not elsewhere:
        from .sim.batched import planner as batch

        in_batch = batch.batch_reason(m) is None
    # numba's hundreds of modules load here, with the collector held off (nsbcontrol.startup)
    with importing():
        lacking = compiling.missing(compiling.needed(threads, in_batch))
        if not lacking and not elsewhere:
            _jit.ready()
            if preload:
                _kernels.warm_up(threads=threads)
    if not lacking:
        return contextlib.nullcontext()
    steps = round(m.duration / m.timing.control_period)
    # a small run reads them as Python (saying so, as a warning) while they compile elsewhere
    as_python = compiling.interpreting(m.robots.count, steps, in_batch) if interpret and not elsewhere \
        else None
    if as_python is not None:
        return as_python
    _compile_now(threads, in_batch)
    return contextlib.nullcontext()


def _compile_now(threads: bool, batched: bool) -> float:
    """Compile the kernels here, with a bar naming the one being compiled; returns the seconds."""
    from .sim import compiling

    err_console.print("compiling the numba kernels: once per install (numba caches them), a few minutes "
                      "on 2 cores …", style="dim", highlight=False)
    began = time.perf_counter()
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TextColumn("[dim]{task.fields[name]}"), TimeElapsedColumn(), console=err_console,
                  transient=True) as bar:
        task = bar.add_task("compiling", total=None, name="")
        compiling.compile_kernels(threads, batched, lambda done, total, name: bar.update(
            task, completed=done, total=total, name=name))
    took = time.perf_counter() - began
    err_console.print(f"compiled in {took:.0f} s; later runs load them", style="dim", highlight=False)
    return took


@app.command("compile")
def compile_cmd(
    threads: Annotated[bool, typer.Option(
        help="Also the threaded variants, which teams of 2048 robots and more run on.")] = False,
) -> None:
    """Compile the numba kernels now (once per install): until then a small run reads them as
    Python and a larger one, a study or a live run compiles them first."""
    from .mission.schema import counted
    from .sim import compiling

    if compiling.compiling_elsewhere():
        err_console.print("waiting for the background compile to finish …", style="dim", highlight=False)
        with Progress(TextColumn("waiting"), TimeElapsedColumn(), console=err_console, transient=True) as bar:
            bar.add_task("waiting", total=None)
            with compiling.compile_lock(wait=True):
                pass
    kernels = compiling.needed(threads, True)
    lacking = compiling.missing(kernels)
    if not lacking:
        console.print(f"all {len(kernels)} kernels are compiled and in numba's cache")
        return
    with compiling.compile_lock(wait=True):
        took = _compile_now(threads, True)
    console.print(f"compiled {counted(len(lacking), 'kernel')} in {took:.0f} s")


class _ProgressLines:
    """Progress as a line now and then (every ``every`` s, and at the end) when stderr is not a
    terminal, where the progress bar draws nothing: a piped or logged study says how far it is."""

    def __init__(self, what: str, every: float = 10.0) -> None:
        self.what, self.every, self.clock = what, every, time.monotonic
        self.start = self.last = self.clock()
        self.on = not err_console.is_terminal

    def __call__(self, done: int, total: int, fails: int) -> None:
        now = self.clock()
        if self.on and (now - self.last >= self.every or done == total):
            self.last = now
            err_console.print(f"{self.what}: {done}/{total} runs, {fails} failure{'' if fails == 1 else 's'},"
                              f" {now - self.start:.0f} s", highlight=False, markup=False, soft_wrap=True)


@app.command()
def version() -> None:
    """Print the package version."""
    console.print(f"nsbcontrol {__version__}")


@app.command()
def run(
    mission: Annotated[str | None, typer.Argument(
        help="Mission file, or a shipped mission's name (see `nsb examples`). Default: the paper's.")] = None,
    seed: Annotated[int | None, typer.Option(min=0, help="Override the mission's seed.")] = None,
    out: Annotated[str | None, typer.Option(help="Run folder (default runs/<name>-<time>/).")] = None,
    fail_on_contact: Annotated[bool, typer.Option(help="Exit 1 if any contact occurred.")] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
    report: Annotated[bool, typer.Option(help="Write the figures (PNG) and report.html.")] = True,
    svg: SvgOption = False,
    animate: Annotated[bool, typer.Option(help="Also write an animation.")] = False,
    video: Annotated[str, typer.Option(help="Animation format: gif, or mp4 (needs ffmpeg).")] = "gif",
    csv: Annotated[bool, typer.Option(help="Also write log.csv.")] = False,
    mcap: Annotated[bool, typer.Option(help="Write log.mcap (ROS 2, for Foxglove, ros2 bag).")] = True,
    fps: Annotated[int, typer.Option(min=1, help="Animation frames per second.")] = 10,
    speed: Annotated[float | None, typer.Option(
        min=0.01, help="Simulated seconds per second of animation (default 4) and of the --foxglove "
                       "stream (default 1: real time).")] = None,
    foxglove: FoxgloveOption = None,
    engine: Annotated[str, typer.Option(
        help="Simulator: auto (the batched engine where it runs the mission, else the loop), loop "
             "(the Python control loop, the reference the live runner shares) or batch.")] = "auto",
    plugin: PluginOption = None,
    set_: SetOption = None,
    replace: Annotated[bool, typer.Option(
        help="Replace an --out folder that holds files (the new run is written beside it, then "
             "renamed in its place).")] = False,
) -> None:
    """Simulate a mission; write mission.yaml, log.parquet, summary.json, figures and report.html."""
    from .run.folder import RunData, claim_run_dir, default_run_dir, replace_run_dir, write_run
    from .sim import simulate
    from .sim.engine import ENGINES
    from .sim.physics import require
    from .viz.render import render

    if video not in ("gif", "mp4"):
        raise NSBError(f"--video: expected gif or mp4, got {video!r}")
    if engine not in ENGINES:
        raise NSBError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    with contextlib.ExitStack() as serving:
        # the figures' helper first: its start-up overlaps the mission's checks and its run
        helper = _helper(serving) if report else None
        m = _with_sets(_mission(mission, plugin), set_)
        if seed is not None:
            m = m.model_copy(update={"seed": seed})
        served = _address(foxglove)         # a bad address is refused before the run
        if animate:
            from .viz.animate import check_frames

            check_frames(m.duration, fps, speed or 4.0)      # before the run, not after it
        if engine == "batch":       # refused before any kernel is loaded or compiled for it
            from .errors import NotBatchable
            from .sim.batched.planner import batch_reason

            reason = batch_reason(m)
            if reason is not None:
                raise NotBatchable(reason)
        require(m)      # MuJoCo installed, before anything is claimed, served or compiled
        # the stream's server before the run: a port in use is refused at once, and a viewer may
        # connect while the mission is simulated
        stream = serving.enter_context(_open_stream(m, served)) if served is not None else None
        folder = _folder(out) or default_run_dir(m.name)
        target = claim_run_dir(folder, replace)     # before the run: a folder in use is refused at once
        with _Interrupt(f"nothing was written to {folder}") as stop, _compiled(m, batched=engine != "loop"):
            with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[t]}"),
                          TimeElapsedColumn(), console=err_console, disable=quiet, transient=True) as bar:
                task = bar.add_task(f"{m.name} (seed {m.seed})", total=m.duration, t="")
                result = simulate(m, progress=lambda t, total: bar.update(task, completed=t,
                                                                          t=f"{t:6.1f} / {total:g} s"),
                                  engine=engine)  # type: ignore[arg-type]
            write_run(result, target)
            stop.note = (f"{target} holds the run's mission, log and summary but not all its figures: "
                         f"`nsb report {target}` makes them"
                         + (f" ({folder} is as it was)" if target != folder else ""))
            render(target, report=report, mcap=mcap, csv=csv, animation=video if animate else None, fps=fps,
                   speed=speed or 4.0, svg=svg, helper=helper, run=RunData.from_result(result, target))
            replace_run_dir(target, folder)
        _report(result.summary, m)
        if stream is not None:
            _stream(folder, stream, speed or 1.0)
        console.print(f"run folder: [bold]{folder}[/bold]" + ("  (open report.html)" if report else ""))
        if fail_on_contact and result.summary.contacts.count:
            raise typer.Exit(1)


#: Where a Foxglove user finds the layout for these topics.
LAYOUT_HINT = "foxglove_layout.json in the run folder, docs/foxglove_layout.json for the paper's"

FoxgloveOption = Annotated[str | None, typer.Option(
    metavar="[HOST:]PORT",
    help="Stream to Foxglove over its WebSocket protocol on [HOST:]PORT (host 127.0.0.1 unless "
         "given; port 0: any free one); needs the foxglove extra. `nsb run` streams the run once a "
         "viewer subscribes, paced by --speed; `nsb live`, each step as it is taken.")]


def _address(text: str | None) -> tuple[str, int] | None:
    if text is None:
        return None
    from .export.foxglove import address

    return address(text)


def _open_stream(m: Mission, at: tuple[str, int]) -> Stream:
    """The Foxglove server of a run of ``m`` (its layout drawn as the run draws it) on ``at``."""
    from .export.foxglove import Stream
    from .export.scene import Scene
    from .mission.build import resolve_layout, run_streams

    stream = Stream(Scene.of_mission(resolve_layout(m, run_streams(m, None)[0])), *at)
    console.print(f"foxglove: open {stream.url} in Foxglove (Open connection, Foxglove WebSocket; "
                  f"layout: {LAYOUT_HINT}); the run streams once it is simulated and a viewer subscribes "
                  "(Ctrl+C stops)", highlight=False, soft_wrap=True)
    sys.stdout.flush()
    return stream


def _stream(folder: Path, stream: Stream, speed: float) -> None:
    """Stream a run folder to the viewers of ``stream``, once one subscribes."""
    from .export.foxglove import LINGER, replay
    from .run.folder import RunData

    run = RunData.load(folder)
    try:
        if stream.wait_for_viewer():
            sent = replay(run, stream, speed)
            console.print(f"foxglove: streamed {sent} steps at {speed:g}x real time; serving until the "
                          f"viewers leave, at most {LINGER:g} s more")
    except KeyboardInterrupt:
        console.print("foxglove: stopped")


def _report(s: RunSummary, m: Mission) -> None:
    """The summary on the console: the same sections as report.html."""
    sections = summary_sections(s, m)
    table = Table(title=f"{m.name}: convergence (tolerance {m.metrics.tolerance:g} m)")
    for col in sections["phases"][0]:
        table.add_column(col, justify="right")
    for row in sections["phases"][1:]:
        table.add_row(*row)
    console.print(table)
    safety = Table(title="safety", show_header=False)
    safety.add_column(justify="left")
    safety.add_column(justify="right")
    for label, value in sections["safety"]:
        safety.add_row(label, value)
    console.print(safety)
    ok, text = s.verdict()
    how = "ran" if s.live else "simulated"
    color = "green" if ok else "red"
    console.print(f"verdict: [{color}]{text}[/]   ({how} {s.duration:g} s in {s.wall_time:.2f} s)",
                  highlight=False)


@app.command("report")
def report_cmd(
    run_dir: Annotated[Path, typer.Argument(help="A run folder written by `nsb run`.")],
    animate: Annotated[bool, typer.Option(help="Also write an animation.")] = False,
    video: Annotated[str, typer.Option(help="Animation format: gif, or mp4 (needs ffmpeg).")] = "gif",
    fps: Annotated[int, typer.Option(min=1, help="Animation frames per second.")] = 10,
    speed: Annotated[float, typer.Option(min=0.01, help="Simulated seconds per second of animation.")] = 4.0,
    svg: SvgOption = False,
    plugin: PluginOption = None,
) -> None:
    """Rebuild every figure, report.html and log.mcap of a run folder from its saved log."""
    from .mission import load_mission
    from .registry import load_plugin
    from .run.summary import RunSummary
    from .viz.render import render

    with contextlib.ExitStack() as stack:
        helper = _helper(stack)     # started while the log is read
        for p in plugin or ():
            load_plugin(p)
        _recover_cut_run(run_dir)
        written = render(run_dir, animation=video if animate else None, fps=fps, speed=speed, svg=svg,
                         helper=helper)
    # the summary and mission alone: the log was read by render already (a third of a second)
    _report(RunSummary.load(run_dir / "summary.json"), load_mission(run_dir / "mission.yaml"))
    console.print(f"wrote {len(written)} files into [bold]{run_dir}[/bold]")


def _helper(stack: contextlib.ExitStack) -> FigureHelper | None:
    """A process that draws half the figures (:class:`~nsbcontrol.viz.helper.FigureHelper`),
    stopped when ``stack`` closes; None on a single core."""
    from .viz.helper import FigureHelper

    helper = FigureHelper.start()
    return None if helper is None else stack.enter_context(helper)


def _recover_cut_run(folder: Path) -> None:
    """A live run killed before it wrote summary.json: its summary rebuilt from the log it flushed
    as it went, written beside it, with a warning."""
    import warnings

    from .errors import RecoveryWarning
    from .mission import load_mission
    from .mission.build import build_model
    from .run.log import Log

    if (folder / "summary.json").exists() or not (folder / "log.parquet").is_file() \
            or not (folder / "mission.yaml").is_file():
        return
    mission = load_mission(folder / "mission.yaml")
    path = folder / "log.parquet"
    try:
        table = Log.read_table(path)
    except (OSError, ValueError):
        return              # RunData.load names the damage
    log = Log.from_table(table, mission.robots.count, str(path))
    if log.truth:
        return              # a simulated run writes its summary with its log: not a cut live run
    from .control.loop import summarize_cut_log

    summary = summarize_cut_log(mission, log, build_model(mission.robots))
    summary.save(folder / "summary.json")
    warnings.warn(f"{folder}: no summary.json (the live run was killed); rebuilt from its log, cut at "
                  f"t = {float(log.t[-1]) if log.steps else 0.0:g} s", RecoveryWarning, stacklevel=2)


@app.command("study")
def study_cmd(
    mission: Annotated[str | None, typer.Argument(
        help="Mission file, or a shipped mission's name. Default: the paper's.")] = None,
    seeds: Annotated[str, typer.Option(help="Seeds: A:B (A to B−1), N (0 to N−1) or a,b,c.")] = "0:1000",
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="A variant axis: PATH=V1,V2,… (dotted path into the mission file); repeatable, "
                      "the study runs the Cartesian product.")] = None,
    workers: Annotated[int | None, typer.Option(
        min=0, help="Worker processes of the local cluster (default: one per core; 0: in this "
                    "process).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="A Dask scheduler address (tcp://host:8786) to run on instead; default "
             "$DASK_SCHEDULER_ADDRESS, else a local cluster.")] = None,
    out: Annotated[str | None, typer.Option(
        help="Study folder (default runs/<name>-study-<time>/).")] = None,
    resume: Annotated[bool, typer.Option(
        help="Finish the study in --out without redoing finished runs.")] = False,
    report: Annotated[bool, typer.Option(help="Write study.html and its plots.")] = True,
    dashboard: Annotated[bool, typer.Option(help="Serve the Dask dashboard of the local cluster.")] = False,
    chunk: Annotated[int | None, typer.Option(min=1, help="Seeds per task sent to a worker.")] = None,
    plugin: PluginOption = None,
) -> None:
    """Monte Carlo study or sweep: runs × seeds on Dask; results.parquet, study.json, study.html."""

    from rich.progress import MofNCompleteColumn, TimeRemainingColumn

    from .run.folder import default_run_dir
    from .studies import parse_seeds, study

    m = _mission(mission, plugin)
    seed_list = parse_seeds(seeds)
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    folder = _folder(out) or default_run_dir(f"{m.name}-study")
    if resume and out is None:
        raise NSBError("--resume: give the study's folder with --out")
    # compiled here if numba's cache lacks them, before the workers would compile them side by side
    _compiled(m, batched=True, elsewhere=workers != 0, interpret=False)
    with _Interrupt(f"the finished runs are kept in {folder}: the same command with --resume --out "
                    f"{folder} finishes the study"), \
            Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                     TextColumn("failures {task.fields[failures]}"), TimeElapsedColumn(),
                     TimeRemainingColumn(), console=err_console, transient=True) as bar:
        starting = workers != 0 and address is None
        task = bar.add_task(f"{m.name} study" + (" (starting the workers)" if starting else ""), total=None,
                            failures=0)
        lines = _ProgressLines(f"{m.name} study")
        first: list[int] = []

        def progress(done: int, total: int, fails: int) -> None:
            first.append(done)
            waiting = starting and done == first[0]     # no chunk back yet: the workers start
            bar.update(task, completed=done, total=total, failures=fails,
                       description=f"{m.name} study" + (" (starting the workers)" if waiting else ""))
            lines(done, total, fails)

        result = study(m, seed_list, set_ or [], client=address, workers=workers, out=folder, resume=resume,
                       report=report, chunk=chunk, mission_ref=mission or "paper", dashboard=dashboard,
                       progress=progress)
    table = Table(title=f"{m.name}: {len(seed_list)} seeds per variant (success: {_rule(m)})")
    table.add_column("variant", no_wrap=True)
    checked = any(s.get("infeasible_runs") for s in result.stats) or m.layout or m.metrics.check_feasibility
    head, rows = result.rows(bool(checked))
    for col in head[1:]:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*row)
    console.print(table)
    if result.commands:
        console.print(f"{len(result.commands)} failing runs; to reproduce one: {result.commands[0]}",
                      highlight=False, markup=False)
    console.print(f"study folder: [bold]{folder}[/bold]" + ("  (open study.html)" if report else ""))


def _rule(m: Mission) -> str:
    r = m.metrics.success
    limits = ", ".join("—" if x is None else f"{x:g} s" for x in (r.phase_time_limits or []))
    return (f"every phase reached{f' within {limits}' if limits else ''}, ≤ {r.max_contacts} contacts"
            + (f", ≤ {r.max_stalls} stalls" if r.max_stalls is not None else ""))


@app.command("compare")
def compare_cmd(
    runs: Annotated[list[Path], typer.Argument(help="Two or more run folders.")],
    out: Annotated[str, typer.Option(help="Where to write compare.png/.svg.")] = ".",
) -> None:
    """Compare runs: their metrics side by side and their errors over time in one figure."""
    from .viz.compare import compare

    if len(runs) < 2:
        raise NSBError(f"compare: expected two or more run folders, got {len(runs)}")
    rows, files = compare(runs, _folder(out) or Path("."))
    table = Table(title="runs compared")
    for key in rows[0]:
        table.add_column(key, justify="right")
    for row in rows:
        table.add_row(*("—" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)
                        for v in (row.get(k) for k in rows[0])))
    console.print(table)
    console.print("wrote " + ", ".join(str(f) for f in files))


robots_app = typer.Typer(no_args_is_help=True, help="Real robots: the lab check, emulators for dry runs.")
app.add_typer(robots_app, name="robots")


@robots_app.command("check")
def robots_check(
    robots: Annotated[Path, typer.Argument(help="ROBOTS.yaml: ports and the pose source.")],
    listen_for: Annotated[float, typer.Option("--listen", min=0.0,
                                              help="Listen to the pose source this long, s.")] = 2.0,
    spin: Annotated[bool, typer.Option(help="Spin each robot in place briefly to test its wheels.")] = True,
    min_rate: Annotated[float, typer.Option(min=0.0, help="Poses per second each robot needs.")] = 5.0,
) -> None:
    """The lab check: talk to every robot (firmware, round trip, a short spin of each wheel read
    back through the position counters) and listen to the pose source; exit 1 if anything is wrong."""
    from concurrent.futures import ThreadPoolExecutor

    from .io.labcheck import check_link, listen
    from .io.udp import UdpPoseSource
    from .robots_file import load_robots_file

    cfg = load_robots_file(robots)
    if cfg.ros2:
        raise NSBError(f"{robots}: robots check talks to serial robots; these are on ROS 2 topics")
    ids = sorted(cfg.robots)
    n = max(ids) + 1 if ids else 0
    source = UdpPoseSource(n, cfg.poses.host, cfg.poses.port)
    try:
        with ThreadPoolExecutor(max_workers=max(1, len(ids))) as pool:
            pending = [pool.submit(check_link, i, str(cfg.robots[i].port), cfg.robots[i].baud,
                                   cfg.robots[i].timeout, cfg.robots[i].retries, spin) for i in ids]
            heard = listen(source, ids, listen_for) if listen_for > 0 else {}
            checks = [f.result() for f in pending]
    finally:
        source.close()
    table = Table(title=f"{robots}: lab check (poses on {cfg.poses.host}:{cfg.poses.port})")
    for col in ("robot", "port", "firmware", "round trip", "spin (L, R pulses)", "poses/s", "jitter",
                "verdict"):
        table.add_column(col)
    bad = 0
    for c in checks:
        rate, jitter = heard.get(c.robot, (None, None))
        if listen_for > 0 and (rate is None or rate < min_rate):
            c.problems.append(f"the pose source sent {0.0 if rate is None else rate:.1f} poses/s "
                              f"(need {min_rate:g})")
        bad += not c.ok
        table.add_row(str(c.robot), c.port, c.firmware or "—",
                      "—" if c.round_trip is None else f"{c.round_trip * 1e3:.1f} ms",
                      "—" if c.spin is None else f"{c.spin[0]}, {c.spin[1]}",
                      "—" if rate is None else f"{rate:.1f}",
                      "—" if jitter is None else f"{jitter * 1e3:.1f} ms",
                      "[green]ok[/green]" if c.ok else "[red]" + "; ".join(c.problems) + "[/red]")
    console.print(table)
    if bad:
        err_console.print(f"{bad} of {len(checks)} robot(s) not ready", style="red")
        raise typer.Exit(1)
    console.print(f"[green]all {len(checks)} robots ready[/green]")


@robots_app.command("emulate")
def robots_emulate(
    count: Annotated[int, typer.Option(
        min=1, max=500, help="Number of emulated Khepera II robots (each is a pseudo-terminal and a "
                             "thread; serial links are watched with select(), which stops at 1024 "
                             "file descriptors).")] = 5,
    mission: Annotated[str | None, typer.Option(help="Start at this mission's initial poses.")] = None,
    udp_port: Annotated[int, typer.Option(min=1, max=65535, help="Stream poses to 127.0.0.1:PORT.")] = 5600,
    write: Annotated[Path | None, typer.Option(help="Write a ROBOTS.yaml for `nsb live` here.")] = None,
    noise: Annotated[float, typer.Option(min=0.0, help="Bound of the position noise, m.")] = 0.005,
    link_delay: Annotated[float, typer.Option(min=0.0,
                                              help="Extra time per reply, s (Bluetooth: ~0.045).")] = 0.0,
    baud: Annotated[int, typer.Option(min=300, max=4_000_000,
                                      help="Baud rate the replies take their time at.")] = 115200,
) -> None:
    """Start emulated Khepera II robots on pseudo-terminals; print their ports; run until Ctrl-C."""
    import numpy as np
    import yaml

    from .io.emulator import EmulatedWorld, KheperaEmulator
    from .io.udp import PoseStreamer
    from .live import stop_on_signals
    from .mission.build import build_obstacles
    from .sim.result import start_poses

    poses = np.zeros((count, 3))
    poses[:, 0] = 0.3 * np.arange(count)
    world = EmulatedWorld()
    if mission is not None:
        m = _mission(mission)
        count = m.robots.count
        poses = start_poses(m)
        world.obstacles = build_obstacles(m)
    emus = [KheperaEmulator(tuple(p), baud=baud, link_delay=link_delay, world=world,
                            rng=np.random.default_rng(i)) for i, p in enumerate(poses)]
    streamer = PoseStreamer(lambda: {i: tuple(e.pose) for i, e in enumerate(emus)},
                            ("127.0.0.1", udp_port), noise=noise, rng=np.random.default_rng(0))
    config = {"robots": {i: {"port": e.port} for i, e in enumerate(emus)},
              "poses": {"host": "127.0.0.1", "port": udp_port}}
    for i, e in enumerate(emus):
        console.print(f"{numbering.robot(i)} (ROBOTS.yaml {i}): {e.port}")
    text = yaml.safe_dump(config, sort_keys=False)
    if write is not None:
        from .files import write_atomic

        try:
            write_atomic(write, text)
        except OSError as exc:
            for e in emus:
                e.close()
            streamer.close()
            raise NSBError(f"--write {write}: cannot write ROBOTS.yaml there "
                           f"({exc.strerror or exc})") from None
        console.print(f"wrote {write}")
    else:
        console.print(text)
    console.print(f"streaming poses to 127.0.0.1:{udp_port}; Ctrl-C to stop", style="bold")
    try:
        with stop_on_signals() as stop:     # Ctrl-C or SIGTERM
            stop.wait()
    finally:
        streamer.close()
        for e in emus:
            e.close()


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def live(
    ctx: typer.Context,
    mission: Annotated[str, typer.Argument(help="Mission file or shipped mission's name.")],
    robots: Annotated[Path, typer.Option(help="ROBOTS.yaml: ports, pose source, safety policy.")],
    out: Annotated[str | None, typer.Option(help="Run folder (default runs/<name>-live-<time>/).")] = None,
    duration: Annotated[float | None, typer.Option(
        min=0.0, max=1e9, help="Stop after this many seconds (default: the mission's duration).")] = None,
    foxglove: FoxgloveOption = None,
) -> None:
    """Run a mission on real robots (or emulators): poses over UDP, wheel speeds over serial."""
    from .io.khepera2 import Khepera2
    from .io.serial_robots import RobotIO, SerialRobots
    from .io.udp import UdpPoseSource
    from .live import LiveRunner
    from .mission.build import build_model
    from .robots_file import load_robots_file
    from .run.folder import claim_run_dir, default_run_dir

    m = _mission(mission)
    cfg = load_robots_file(robots, m.robots.count)
    ros_args = list(ctx.args)      # after `--`: ROS arguments (`-- --ros-args -r __ns:=/lab`)
    if ros_args and (not cfg.ros2 or ros_args[0] != "--ros-args"):
        raise NSBError(f"unexpected arguments {ros_args}: only ROS 2 runs take extra arguments, "
                       "after `-- --ros-args`")
    folder = _folder(out) or default_run_dir(f"{m.name}-live")
    served = _address(foxglove)
    claim_run_dir(folder)       # a folder holding another run is refused before any robot is touched
    _compiled(m, interpret=False, preload=True)      # before any robot is connected: nothing compiled
                                                    # or loaded inside the loop
    io: RobotIO
    if cfg.ros2:
        from .io.ros2 import Ros2Robots

        io = Ros2Robots(m.robots.count, [cfg.robots[i].topics() for i in range(m.robots.count)], cfg.ros,
                        ros_args)
        console.print(f"live: {m.name}, {m.robots.count} robots on ROS 2 topics")
    else:
        model = build_model(m.robots)
        source = UdpPoseSource(m.robots.count, cfg.poses.host, cfg.poses.port, cfg.poses.bounds(m),
                               float(getattr(model, "max_speed", 1.0)))
        links: list[Khepera2] = []
        try:
            for i in range(m.robots.count):
                c = cfg.robots[i]
                links.append(Khepera2(str(c.port), c.baud, c.timeout, c.retries, robot=i))
        except NSBError:
            for link in links:
                link.close()
            source.close()
            raise
        io = SerialRobots(links, source)
        host, port = source.address
        console.print(f"live: {m.name}, {m.robots.count} robots, poses on {host}:{port}")
    stream = None
    try:
        if served is not None:
            from .export.foxglove import Stream
            from .export.scene import Scene

            stream = Stream(Scene.of_mission(m), *served)
            console.print(f"foxglove: live on {stream.url} (layout: {LAYOUT_HINT})", highlight=False)
            sys.stdout.flush()
        summary = LiveRunner(m, io, cfg, folder, stream=stream).run(duration)
    finally:
        io.close()
        if stream is not None:
            stream.close()
    if summary.duration > 0:    # a run halted before its first step has no log to report on
        try:
            from .viz.render import render

            render(folder)
        except NSBError as exc:     # the run is over and its files are safe; say why there is no report
            err_console.print(f"no report: {exc}", style="yellow", markup=False)
    _report(summary, m)
    console.print(f"run folder: [bold]{folder}[/bold]")
    if summary.halted:
        err_console.print(f"halted: {summary.halted}", style="red", markup=False, soft_wrap=True)
    if summary.may_be_moving:
        moving = numbering.robots(summary.may_be_moving).upper()
        err_console.print(f"{moving} MAY STILL BE MOVING: their stop was not "
                          f"confirmed ({'; '.join(summary.stop_failures)}). Switch them off by hand.",
                          style="bold red", markup=False, soft_wrap=True)
    elif summary.halted:
        err_console.print(f"{numbering.robots(summary.stopped)} confirmed stopped", markup=False,
                          soft_wrap=True)
    if summary.halted or summary.may_be_moving:
        raise typer.Exit(1)


@app.command()
def validate(mission: Annotated[str, typer.Argument(help="Mission file to check.")],
             plugin: PluginOption = None, set_: SetOption = None) -> None:
    """Check a mission file; print its summary or the first problem, and whether every slot can
    be reached with the clearance d from its seed's start (exit code 1 when one cannot)."""
    from .control.guidance.feasibility import check
    from .mission.build import resolve_layout, run_streams
    from .mission.schema import counted
    from .sim.result import start_poses

    m = _with_sets(_mission(mission, plugin), set_)
    drawn = resolve_layout(m, run_streams(m, None)[3])
    extra = len(drawn.obstacles) - len(m.obstacles)
    console.print(f"[green]ok[/green]: {mission}: {m.name!r}, "
                  f"{counted(m.robots.count, m.robots.model + ' robot')}, {counted(len(m.tasks), 'task')}, "
                  f"{counted(len(drawn.obstacles), 'obstacle')}"
                  + (f" ({extra} drawn from the layout at seed {m.seed})" if m.layout else "")
                  + f", {counted(len(m.events), 'event')}, {m.duration:g} s")
    found = check(drawn, start_poses(m))
    if not found.feasible:
        console.print(f"[yellow]{found.message()}[/yellow]")
        raise typer.Exit(1)
    console.print(found.message())


#: The file name `nsb examples NAME` points editors to (write it with `nsb schema --out`).
SCHEMA_FILE = "nsb-mission.schema.json"


@app.command()
def examples(name: Annotated[str | None, typer.Argument(help="Print this shipped mission.")] = None) -> None:
    """List the shipped missions, or print one to copy and edit (its first line points editors
    with the YAML language server to the schema that `nsb schema --out` writes)."""
    if name is not None:
        text = example_text(name)
        sys.stdout.write(f"# yaml-language-server: $schema={SCHEMA_FILE}\n{text}")
        return
    table = Table(title="shipped missions (nsb examples NAME prints one; nsb run NAME runs it)")
    table.add_column("name")
    table.add_column("what it shows")
    for n in example_names():
        table.add_row(n, load_example(n).description)
    console.print(table)


@app.command()
def schema(out: Annotated[str | None, typer.Option(
        help=f"Write it to this file (e.g. {SCHEMA_FILE} beside your missions) instead of printing "
             "it.")] = None) -> None:
    """The JSON Schema of mission files, for editors: with the YAML language server (VS Code's
    YAML extension, …) a mission whose first line is `# yaml-language-server: $schema=FILE` gets
    its fields completed and its mistakes flagged as it is typed (`nsb validate` checks the rest:
    what one field says about another)."""
    import json

    from .files import write_atomic
    from .mission.schema import Mission

    doc = Mission.model_json_schema()
    doc = {"$schema": "https://json-schema.org/draft/2020-12/schema",
           "title": f"nsbcontrol {__version__} mission", **{k: v for k, v in doc.items() if k != "title"}}
    text = json.dumps(doc, indent=1, ensure_ascii=False) + "\n"
    if out is None:
        sys.stdout.write(text)
        return
    _folder(out)        # not empty
    path = Path(out)
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise NSBError(f"--out {out}: cannot write the schema there ({exc.strerror or exc})") from None
    console.print(f"wrote {path}; missions that begin with `# yaml-language-server: $schema={path.name}` "
                  "use it")


def _one_line_warnings() -> None:
    """The project's warnings as one line on stderr ("warning: …"), others as Python shows them."""
    import warnings

    from .errors import NSBWarning

    shown = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: object = None, line: str | None = None) -> None:
        if issubclass(category, NSBWarning):
            err_console.print(f"warning: {message}", highlight=False, markup=False, style="yellow",
                              soft_wrap=True)
        else:
            shown(message, category, filename, lineno, file, line)  # type: ignore[arg-type]

    warnings.showwarning = show


def _click_error() -> type[Any]:
    """The base class of click's errors (typer ≥ 0.2x carries its own click)."""
    found = getattr(typer, "TyperException", None)
    if found is None:
        import click

        found = click.ClickException
    return found


def main() -> None:
    """Entry point of the ``nsb`` console script: NSB errors become one line and exit code 2."""
    from .heap import keep_heap

    keep_heap()     # this process is ours: large steps reuse their freed memory
    _one_line_warnings()
    _SOURCE.clear()         # this command's mission file, once it has read one
    if not sys.stdout.isatty():
        # help read from a pipe or a file: rich would cut its lines at 80 columns with "…"
        os.environ.setdefault("COLUMNS", "160")
    try:
        code = app(prog_name="nsb", standalone_mode=False)
    except _click_error() as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":       # `nsb` alone: the help
            exc.show()
            sys.exit(exc.exit_code)
        # one line, as every other refusal (click's own is a boxed usage text)
        ctx = getattr(exc, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else ""
        hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
        err_console.print(f"error: {where}{exc.format_message()}{hint}", highlight=False, markup=False,
                          style="red", soft_wrap=True)
        sys.exit(exc.exit_code)
    except typer.Abort:
        sys.exit(1)
    except NSBError as exc:
        from .errors import MissionError

        if isinstance(exc, MissionError) and exc.source is None and _SOURCE:
            exc = MissionError(exc.message, _SOURCE[0], exc.line, exc.field)
        err_console.print(f"error: {exc}", highlight=False, markup=False, style="red", soft_wrap=True)
        sys.exit(2)
    except OSError as exc:
        import errno

        # the machine, not the program: a full disk, a read-only place, no permission, a failing disk
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM,
                             errno.EIO, errno.ENAMETOOLONG, errno.ELOOP, errno.ENOTDIR):
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        err_console.print(f"error: {where}{exc.strerror} (what was written before is kept; files are "
                          "written whole or not at all)", highlight=False, markup=False, style="red",
                          soft_wrap=True)
        sys.exit(2)
    if isinstance(code, int) and code:      # typer.Exit(code) of a command
        sys.exit(code)
