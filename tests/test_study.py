"""nsb study: the same table in this process, on a LocalCluster and on a scheduler with workers of its
own; a worker killed mid-study; a killed study resumed; --set errors; Wilson intervals; the commands
that reproduce failing runs."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from nsbcontrol import study
from nsbcontrol.errors import MissionError
from nsbcontrol.mission import example_text, loads_mission
from nsbcontrol.studies import parse_seeds, wilson
from nsbcontrol.studies.stats import Z95

from .cases import wait_until
from .test_missions import nsb_here

SHORT = (example_text("paper").replace("duration: 100.0", "duration: 8.0").replace("at: 50.0", "at: 4.0")
         .replace("phase_time_limits: [25.0, 30.0]", "phase_time_limits: [3.0, 3.0]"))
SETS = ["tasks.0.obstacle_avoidance.activation=advancing,distance"]
SEEDS = list(range(6))


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["wall_time", "wall_per_step"])


@pytest.fixture(scope="module")
def mission_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("m") / "short.yaml"
    path.write_text(SHORT)
    return path


@pytest.fixture(scope="module")
def serial(mission_file: Path, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("serial") / "study"
    return study(loads_mission(SHORT), SEEDS, SETS, workers=0, out=out, mission_ref=str(mission_file))


def test_serial_study_writes_its_files(serial) -> None:  # type: ignore[no-untyped-def]
    out = serial.out
    for name in ("results.parquet", "study.json", "study.html", "failing.txt", "mission.yaml",
                 "study_success.png", "study_ecdfs.svg", "study_failures.png", "study_contacts.png"):
        assert (out / name).is_file(), name
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 2 * len(SEEDS)
    assert list(table[["variant", "seed"]].itertuples(index=False, name=None)) == \
        [(v, s) for v in (0, 1) for s in SEEDS]
    assert set(table["set.tasks.0.obstacle_avoidance.activation"]) == {"advancing", "distance"}
    info = json.loads((out / "study.json").read_text())
    for v in info["variants"]:
        k, n = v["successes"], v["runs"]
        assert n == len(SEEDS) and v["interval_95"] == pytest.approx(list(wilson(k, n)))
        assert v["contact_runs"] == int((table[table.variant == v["variant"]].contacts > 0).sum())
    assert (~table.success).sum() == len(info["failing"]) > 0


def test_failing_run_command_reproduces_its_row(serial, capsys: pytest.CaptureFixture[str],
                                                tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    row = serial.failing().iloc[-1]
    command = serial.commands[-1].split()
    assert command[:2] == ["nsb", "run"] and f"--seed {int(row.seed)}" in " ".join(command)
    code, _, err = nsb_here(capsys, *command[1:], "--out", str(tmp_path / "again"), "--quiet", "--no-report",
                              "--no-mcap")
    assert code == 0, err
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again["contacts"]["count"] == row.contacts
    assert again["phases"][0]["reached_at"] == (None if pd.isna(row.phase0_reached_at) else row.phase0_reached_at)


def test_local_cluster_and_separate_scheduler_give_the_serial_table(serial, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    m = loads_mission(SHORT)
    local = study(m, SEEDS, SETS, workers=2, chunk=2)
    pd.testing.assert_frame_equal(_comparable(local.table), _comparable(serial.table))
    with dask_cluster(tmp_path, workers=2) as (address, _):
        remote = study(m, SEEDS, SETS, client=address, chunk=1)
    pd.testing.assert_frame_equal(_comparable(remote.table), _comparable(serial.table))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class dask_cluster:
    """`dask scheduler` and `dask worker` processes on 127.0.0.1, stopped afterwards."""

    def __init__(self, tmp: Path, workers: int) -> None:
        self.tmp, self.n = tmp, workers
        self.procs: list[subprocess.Popen[bytes]] = []

    def __enter__(self) -> tuple[str, list[subprocess.Popen[bytes]]]:
        dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or "dask"
        port = _free_port()
        address = f"tcp://127.0.0.1:{port}"
        env = {**os.environ, "MPLBACKEND": "Agg"}
        self.procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                            "--no-dashboard"], stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL, env=env, cwd=self.tmp))
        workers = [subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard",
                                     "--host", "127.0.0.1", "--no-nanny"], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, env=env, cwd=self.tmp)
                   for _ in range(self.n)]
        self.procs += workers
        from distributed import Client

        try:
            with Client(address, timeout="30s") as c:
                c.wait_for_workers(self.n, timeout=60)
        except BaseException:
            self.__exit__()
            raise
        return address, workers

    def __exit__(self, *exc: object) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:   # a worker still closing gracefully: stop it now
                p.kill()
                p.wait(timeout=15)


def test_a_worker_killed_during_a_study_loses_no_run(serial, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    m = loads_mission(SHORT)
    seen: list[int] = []
    with dask_cluster(tmp_path, workers=2) as (address, workers):
        def progress(done: int, total: int, failures: int) -> None:
            seen.append(done)
            if done >= 2 and workers[0].poll() is None:
                workers[0].kill()                      # a worker dies with chunks on it
        result = study(m, SEEDS, SETS, client=address, chunk=1, progress=progress)
    assert workers[0].poll() is not None
    assert seen[-1] == 2 * len(SEEDS)
    pd.testing.assert_frame_equal(_comparable(result.table), _comparable(serial.table))
    assert result.table["error"].isna().all()


def test_a_study_whose_every_run_was_lost_still_writes_its_table_and_report(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every chunk comes back as the error rows of a worker that kept dying (no metric at all):
    the table, study.json and study.html are written, every run counted as an error."""
    import nsbcontrol.studies as studies

    def dead(mission: dict[str, object], variant: int, seeds: list[int]) -> list[dict[str, object]]:
        return [{"variant": variant, "seed": s, "success": False, "reason": "error",
                 "error": "KilledWorker: all those workers died", "wall_time": None, "wall_per_step": None}
                for s in seeds]

    monkeypatch.setattr(studies, "run_chunk", dead)
    result = study(loads_mission(SHORT), [0, 1, 2], workers=0, out=tmp_path / "s")
    assert result.stats[0]["errors"] == 3 and result.stats[0]["successes"] == 0
    assert len(result.commands) == 3                   # the command that reproduces each
    assert result.commands[0] in (tmp_path / "s" / "study.html").read_text(encoding="utf-8")
    assert json.loads((tmp_path / "s" / "study.json").read_text())["runs"] == 3
    assert pd.read_parquet(tmp_path / "s" / "results.parquet")["error"].notna().all()


def test_a_killed_study_resumes_without_redoing_runs(serial, mission_file: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "study"
    proc = subprocess.Popen([sys.executable, "-m", "nsbcontrol", "study", str(mission_file), "--seeds", "0:6",
                             "--set", SETS[0], "--workers", "0", "--chunk", "1", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "MPLBACKEND": "Agg"})
    parts = out / "parts"
    assert wait_until(lambda: parts.is_dir() and len(list(parts.glob("*.json"))) >= 3, timeout=120)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    before = {p.name: p.stat().st_mtime_ns for p in parts.glob("*.json")}
    assert 3 <= len(before) < 12 and not (out / "results.parquet").exists()
    result = study(loads_mission(SHORT), SEEDS, SETS, workers=0, out=out, resume=True, report=False)
    after = {p.name: p.stat().st_mtime_ns for p in parts.glob("*.json")}
    assert all(after[name] == t for name, t in before.items()), "finished chunks are not redone"
    assert len(after) == 12
    pd.testing.assert_frame_equal(_comparable(result.table), _comparable(serial.table))
    with pytest.raises(Exception, match="another mission, seeds or --set"):
        study(loads_mission(SHORT), [0, 1], SETS, workers=0, out=out, resume=True)


@pytest.mark.parametrize("damage", ["truncated", "bytes", "wrong_shape"])
def test_a_damaged_part_is_set_aside_named_and_its_runs_done_again(serial, damage: str,  # type: ignore[no-untyped-def]
                                                                  tmp_path: Path) -> None:
    from nsbcontrol.errors import RecoveryWarning

    out = tmp_path / "study"
    shutil.copytree(serial.out, out)
    (out / "results.parquet").unlink()
    victim = sorted((out / "parts").glob("*.json"))[1]
    text = victim.read_text(encoding="utf-8")
    {"truncated": lambda: victim.write_text(text[: len(text) // 2], encoding="utf-8"),
     "bytes": lambda: victim.write_bytes(bytes(range(256))),
     "wrong_shape": lambda: victim.write_text(json.dumps({"variant": 0, "seed": 1}), encoding="utf-8")}[damage]()
    with pytest.warns(RecoveryWarning, match=rf"{victim.name}: damaged .*set aside as {victim.name}.damaged"):
        result = study(loads_mission(SHORT), SEEDS, SETS, workers=0, out=out, resume=True, report=False)
    assert (out / "parts" / f"{victim.name}.damaged").is_file()
    pd.testing.assert_frame_equal(_comparable(result.table), _comparable(serial.table))


def test_a_damaged_study_spec_is_named_in_one_line(serial, tmp_path: Path,  # type: ignore[no-untyped-def]
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "study"
    shutil.copytree(serial.out, out)
    (out / "study-spec.json").write_text('{"mission": ', encoding="utf-8")
    code, _, err = nsb_here(capsys, "study", "--resume", "--out", str(out), "--seeds", "0:3", "--workers", "0")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "study-spec.json is damaged (not a study's spec)" in lines[0], err


def test_a_study_folder_in_use_by_another_study_is_refused(tmp_path: Path) -> None:
    fcntl = pytest.importorskip("fcntl")
    from nsbcontrol.errors import NSBError

    out = tmp_path / "study"
    out.mkdir()
    with (out / ".lock").open("a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)       # as a running study holds it
        with pytest.raises(NSBError, match="another study is running in it"):
            study(loads_mission(SHORT), [0], workers=0, out=out, report=False)
    assert not (out / "parts").exists()
    study(loads_mission(SHORT), [0], workers=0, out=out, report=False)       # free again
    assert (out / "results.parquet").is_file()


def test_study_out_at_a_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "a-file"
    target.write_text("x")
    code, _, err = nsb_here(capsys, "study", "--out", str(target), "--seeds", "0:2", "--workers", "0")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "cannot make the study folder there" in lines[0], err


def test_ctrl_c_stops_a_study_with_a_word_on_how_to_finish_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C (a KeyboardInterrupt, as Python raises it on SIGINT) after the first chunk: exit 130,
    the finished part kept, and a word on how to finish the study."""
    from nsbcontrol import studies

    real = studies.run_chunk
    calls = []

    def interrupted(mission: dict[str, object], variant: int, seeds: list[int]) -> list[dict[str, object]]:
        calls.append(seeds)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(mission, variant, seeds)

    monkeypatch.setattr(studies, "run_chunk", interrupted)
    out = tmp_path / "study"
    code, _, err = nsb_here(capsys, "study", "paper", "--seeds", "0:4", "--chunk", "1", "--workers", "0",
                            "--out", str(out), "--no-report")
    assert code == 130
    assert f"interrupted: the finished runs are kept in {out}" in " ".join(err.split()) and "--resume" in err
    assert len(list((out / "parts").glob("*.json"))) == 1 and not (out / "results.parquet").exists()


@pytest.mark.parametrize(("option", "expected"), [
    ("tasks.7.obstacle_avoidance.gain=1", r"--set tasks.7.obstacle_avoidance.gain: no item 7 at tasks "
                                          r"\(the list has 3, numbered 0 to 2\)"),
    ("tasks.-1.gain=2", r"--set tasks.-1.gain: no item -1 at tasks \(the list has 3, numbered 0 to 2\)"),
    ("timing.control_period=-1", r"timing.control_period: Input should be greater than 0"),
    ("tasks.0.obstacle_avoidance.activation=sideways", r"activation: Input should be 'advancing' or 'distance'"),
    ("timng.control_period=0.06", r"unknown key 'timng'; did you mean 'timing'"),
    ("robots.count", r"expected PATH=VALUE"),
])
def test_set_errors_exit_2_with_one_line(option: str, expected: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import re

    for command in ("study", "run"):
        code, _, err = nsb_here(capsys, command, "paper", "--set", option, "--seeds" if command == "study" else
                                "--quiet", *(["0:2"] if command == "study" else []))
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and re.search(expected, lines[0]), (command, err)


def test_one_path_set_twice_is_refused_naming_it(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = nsb_here(capsys, "study", "paper", "--set", "seed=1", "--set", "seed=2", "--seeds", "0:2")
    assert code == 2 and "--set seed: given twice" in err and "Traceback" not in err


def test_wilson_interval_closed_form() -> None:
    z2 = Z95 ** 2
    assert wilson(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))      # k = 0: [0, z²/(n + z²)]
    assert wilson(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    lo, hi = wilson(230, 500)                                           # the 46 %: 41.7–50.4 %
    assert round(100 * lo, 1) == 41.7 and round(100 * hi, 1) == 50.4
    assert wilson(0, 0) == (0.0, 1.0)


def test_a_rate_short_of_100_percent_never_reads_as_100_0() -> None:
    from nsbcontrol.studies.stats import percent, rate_text

    z2 = Z95 ** 2
    # 10 000 of 10 000: the interval's lower end is n / (n + z²) = 99.9616 %, not "100.0"
    assert rate_text(10000, 10000, wilson(10000, 10000)) == \
        f"100.0 % ({100 * 10000 / (10000 + z2):.2f}–100.0 %)" == "100.0 % (99.96–100.0 %)"
    assert rate_text(0, 1000, wilson(0, 1000)) == f"0.0 % (0.0–{100 * z2 / (1000 + z2):.1f} %)"
    assert percent(1e-4) == "0.01" and percent(0.99999) == "99.999" and percent(0.482) == "48.2"
    assert percent(1.0) == "100.0" and percent(0.0) == "0.0"


def test_seed_ranges() -> None:
    assert parse_seeds("0:1000") == list(range(1000))
    assert parse_seeds("5") == list(range(5)) and parse_seeds("3,1,2") == [3, 1, 2]
    for bad in ("a:b", "3:3", "1,1", "-2:3"):
        with pytest.raises(Exception, match="--seeds"):
            parse_seeds(bad)
    with pytest.raises(MissionError):
        study(loads_mission(SHORT), [0], ["robots.count=0"], workers=0)


def test_a_piped_study_says_how_far_it_is_every_ten_seconds_and_at_the_end(capsys: pytest.CaptureFixture[str]) -> None:
    from nsbcontrol import cli

    lines = cli._ProgressLines("paper study", every=10.0)
    times = iter([3.0, 9.9, 10.1, 12.0, 25.0])
    lines.start = lines.last = 0.0
    lines.clock = lambda: next(times)
    lines.on = True                             # stderr is not a terminal
    for done, fails in [(25, 0), (50, 1), (75, 1), (100, 2), (200, 2)]:
        lines(done, 200, fails)
    said = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert said == ["paper study: 75/200 runs, 1 failure, 10 s", "paper study: 200/200 runs, 2 failures, 25 s"]


def test_a_study_where_no_run_failed_says_so_instead_of_an_empty_plot(tmp_path: Path) -> None:
    from nsbcontrol.mission import load_example

    result = study(load_example("paper"), [0, 1], workers=0, out=tmp_path / "s")
    assert result.table["success"].all()
    page = (tmp_path / "s" / "study.html").read_text()
    assert "No run failed" in page and not (tmp_path / "s" / "study_failures.png").exists()
    assert re.search(r'<pre id="failing">none</pre>', page)


def test_the_failure_map_frames_a_discs_rim_not_only_its_centre() -> None:
    from nsbcontrol.mission import load_example, parse_mission
    from nsbcontrol.studies import StudyResult
    from nsbcontrol.studies.report import fig_failures

    m = load_example("paper").model_dump(mode="json")
    m["obstacles"] = [{"circle": {"center": [3.0, 3.0], "radius": 1.0}}]
    mission = parse_mission(m)
    table = pd.DataFrame({"success": [True], "reason": [""], "fail_x": [None], "fail_y": [None]})
    fig = fig_failures(StudyResult(table, [], [], [0]), mission)
    (ax,) = fig.axes
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 <= 2.0 and x1 >= 4.0 and y0 <= 2.0 and y1 >= 4.0      # the whole disc, rim and all


def test_a_chunk_with_a_layout_that_cannot_be_drawn_batches_its_other_seeds() -> None:
    """Six discs 0.36 m apart do not fit the region at seeds 2 and 3: those rows are errors that
    say so, and the chunk's other seeds still run on the batched engine, each its own run."""
    from nsbcontrol.mission import load_example
    from nsbcontrol.sim import simulate
    from nsbcontrol.studies.runner import metrics_row, run_chunk

    m = load_example("discs").with_changes({"layout.0.discs.count": 6, "layout.0.discs.gap": 0.36})
    rows = run_chunk(m.model_dump(mode="json"), 0, [1, 2, 3, 4])
    assert [r["seed"] for r in rows] == [1, 2, 3, 4]
    for r in rows[1:3]:
        assert r["reason"] == "error" and "could place only 5 of 6 discs" in r["error"]
    for r in (rows[0], rows[3]):
        assert r["error"] is None and r["simulator"] == "batch"
        alone = metrics_row(simulate(m.model_copy(update={"seed": r["seed"]}), engine="loop"))
        for key, value in alone.items():      # the batch's fold and the loop's numpy: to rounding
            if isinstance(value, float):
                assert r[key] == pytest.approx(value, rel=0, abs=1e-9, nan_ok=True), key
            else:
                assert r[key] == value, key
