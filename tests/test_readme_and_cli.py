"""The README's quick start, the maths page's example (run as written: the paper's law), the CLI's exit codes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks() -> list[str]:
    text = (ROOT / "docs" / "maths.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_quick_start_has_two_commands() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## Quick start\s+```sh\n(.*?)```", text, flags=re.S)
    assert block is not None
    assert [ln for ln in block.group(1).splitlines() if ln.strip()] == ["make demo", "make test"]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^demo:.*\n(\t.*\n)*\t.*nsb run", makefile, flags=re.M)


def test_the_readmes_python_example_runs_as_written_and_is_the_cli_run(tmp_path: Path) -> None:
    import contextlib
    import io
    import json

    from .test_missions import nsb

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"## In Python\s+```python\n(.*?)```", text, flags=re.S)
    assert block is not None and len([ln for ln in block.group(1).splitlines() if ln.strip()]) == 5
    out = io.StringIO()
    ns: dict[str, object] = {}
    here = Path.cwd()
    os.chdir(tmp_path)          # the example writes paths.png where it runs
    try:
        with contextlib.redirect_stdout(out):
            exec(block.group(1), ns)
    finally:
        os.chdir(here)
    from PIL import Image

    with Image.open(tmp_path / "paths.png") as im:
        assert im.size[0] >= 600 and im.size[1] >= 300
    mission = ns["mission"]
    assert mission.controller.law == "paper" and mission.seed == 3  # type: ignore[attr-defined]
    cli = nsb("run", "paper", "--set", "controller.law=paper", "--seed", "3", "--out", str(tmp_path / "r"),
              "--quiet", "--no-report", "--no-mcap")
    assert cli.returncode == 0, cli.stderr
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    settling, contacts = out.getvalue().split()
    expected = summary["phases"][0]["settling_time"]
    assert (settling == "None") if expected is None else float(settling) == expected
    assert int(contacts) == summary["contacts"]["count"]


def test_readme_example_gives_eq6() -> None:
    blocks = _python_blocks()
    ns: dict[str, object] = {}
    exec(blocks[0], ns)
    v, p = np.asarray(ns["v"]), np.asarray(ns["p"])
    assert v.shape == (5, 2)
    # independent: eq. (6) with numpy's pinv on the paper's matrices (no obstacle is within 16 cm)
    n = 5
    A = np.eye(n) - 1 / n
    J_b = np.tile(np.eye(2), (1, n)) / n
    J_f = np.kron(A, np.eye(2))
    a = np.deg2rad(-25)
    off = np.array([[(i - 2) * 0.3 * np.cos(a), (i - 2) * 0.3 * np.sin(a)] for i in range(n)])
    sigma_b = p.mean(axis=0)
    sigma_f = (p - sigma_b).reshape(-1)
    v_b = np.linalg.pinv(J_b) @ (np.array([0.8, 1.5]) - sigma_b)
    v_f = np.linalg.pinv(J_f) @ (off.reshape(-1) - sigma_f)
    expected = v_b + (np.eye(2 * n) - np.linalg.pinv(J_b) @ J_b) @ v_f
    np.testing.assert_allclose(v.reshape(-1), expected, atol=1e-12)
    # the user-task example extends the stack and still composes
    exec(blocks[1], ns)
    from nsbcontrol import nsb_velocity

    v2 = nsb_velocity(ns["stack"], p)  # type: ignore[arg-type]
    np.testing.assert_allclose(v2, v, atol=1e-12)   # lowest level: J_f-null-space is translations only


def test_cli_usage_error_exits_2() -> None:
    out = subprocess.run([sys.executable, "-m", "nsbcontrol", "run", "--bogus"], capture_output=True,
                         text=True, timeout=120, env={"PATH": "", "COLUMNS": "120"})
    assert out.returncode == 2
    assert "Traceback" not in out.stderr


def test_a_folder_named_like_a_shipped_mission_does_not_hide_it(tmp_path: Path) -> None:
    """`nsb study paper --out paper` leaves a folder `paper`; `nsb validate paper` there still
    means the shipped mission, while a file of that name would be read."""
    (tmp_path / "paper").mkdir()
    out = subprocess.run([sys.executable, "-m", "nsbcontrol", "validate", "paper"], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0 and "'paper'" in out.stdout, out.stderr


def test_with_every_kernel_cached_a_run_loads_them_as_it_goes_and_a_live_run_before_it_starts() -> None:
    """`nsb run` prepares nothing when numba's cache holds every kernel: the run loads each one at
    its first call (a warm-up run before it cost 0.4 s). `nsb live` loads the control step's
    kernels before any robot is connected, so that its loop never waits for one."""
    probe = (
        "import sys\n"
        "from numba.core.dispatcher import Dispatcher\n"
        "from nsbcontrol import _kernels, cli\n"
        "from nsbcontrol.sim import compiling\n"
        "from nsbcontrol.sim.batched import kernels as batch\n"
        "from nsbcontrol.mission import load_example\n"
        "assert not compiling.missing(compiling.needed(False, True)), 'numba cache must hold the kernels'\n"
        "with cli._compiled(load_example('paper'), batched=sys.argv[1] == 'batch', interpret=sys.argv[1] != 'live',\n"
        "                   preload=sys.argv[1] == 'live'):\n"
        "    pass\n"
        "print(' '.join(sorted(n for m in (_kernels, batch) for n, o in vars(m).items()\n"
        "                      if isinstance(o, Dispatcher) and o.signatures)))\n")
    # this process (a test worker) fills numba's cache with every kernel warm_up names, and the batch's
    from nsbcontrol import _kernels
    from nsbcontrol.sim.batched import planner

    _kernels.warm_up()
    planner.warm_up()
    loaded = {}
    for mode in ("batch", "loop", "live"):
        out = subprocess.run([sys.executable, "-c", probe, mode], capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr
        assert "compil" not in out.stderr and "Python" not in out.stderr, out.stderr
        loaded[mode] = set(out.stdout.split())
    assert loaded["batch"] == loaded["loop"] == set()
    assert {k.__name__ for k in _kernels.warmed()} <= loaded["live"]


def test_a_scheduler_that_is_no_address_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from .test_missions import nsb_here

    code, _, err = nsb_here(capsys, "study", "paper", "--seeds", "0:2", "--scheduler", "garbage://x")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "--scheduler garbage://x: not a scheduler address" in lines[0]


def test_the_emulator_refuses_a_folder_to_write_and_a_baud_rate_of_zero(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from .test_missions import nsb_here

    code, _, err = nsb_here(capsys, "robots", "emulate", "--count", "1", "--write", str(tmp_path))
    assert code == 2 and f"--write {tmp_path}: cannot write ROBOTS.yaml there (Is a directory)" in err
    code, _, err = nsb_here(capsys, "robots", "emulate", "--baud", "0")
    assert code == 2 and "--baud" in err and "Traceback" not in err


def test_a_full_disk_is_one_line_and_leaves_no_file_that_looks_whole(tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture[str],
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import errno
    import os

    from nsbcontrol import files

    from .test_missions import nsb_here

    real = os.fdopen

    class Full:
        def __init__(self, fd: int, mode: str) -> None:
            self.f = real(fd, mode)

        def __enter__(self) -> Full:
            return self

        def __exit__(self, *exc: object) -> None:
            self.f.close()

        def write(self, data: bytes) -> int:
            self.f.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fdopen", Full)
    out = tmp_path / "run"
    code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--set", "duration=0.4", "--set", "events=[]",
                            "--out", str(out))
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "No space left on device" in lines[0], err
    assert not [p for p in out.rglob("*") if p.is_file()]          # nothing half-written stays


def test_an_animation_of_too_many_frames_is_refused_before_the_run(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from nsbcontrol.viz.animate import MAX_FRAMES

    from .test_missions import nsb_here

    code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--animate", "--fps", "60", "--speed", "0.01",
                            "--out", str(tmp_path / "run"))
    assert code == 2 and f"makes {100 * 60 * 100 + 1} frames of 100 s; at most {MAX_FRAMES}" in err
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_help_read_from_a_pipe_is_not_cut() -> None:
    """`nsb CMD --help | less`: no line of any command's help ends cut with "…" (rich's default
    off a terminal is 80 columns)."""
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("COLUMNS", "LINES")}
    for command in (["run"], ["study"], ["report"], ["live"], ["validate"], ["robots", "emulate"], []):
        out = subprocess.run([sys.executable, "-m", "nsbcontrol", *command, "--help"], capture_output=True,
                             text=True, timeout=120, env=env)
        assert out.returncode == 0 and "Usage" in out.stdout
        cut = [ln for ln in out.stdout.splitlines() if re.search(r"\w…\s*│?\s*$", ln)]
        assert not cut, (command, cut)


def test_ctrl_c_of_a_run_says_what_is_kept(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C (Python's KeyboardInterrupt) while the simulation runs, then while the figures are
    drawn: exit 130 and one line saying what the folder holds — nothing, then the run whole but
    some figures, which `nsb report` makes."""
    import importlib

    from nsbcontrol import sim

    from .test_missions import nsb_here

    render = importlib.import_module("nsbcontrol.viz.render")    # the module (the package exports the function)

    def interrupted(*args: object, **kw: object) -> None:
        raise KeyboardInterrupt

    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(sim, "simulate", interrupted)
        code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--set", "duration=0.4", "--set", "events=[]",
                                "--out", str(out))
    assert code == 130 and f"interrupted: nothing was written to {out}" in " ".join(err.split()), err
    assert not out.exists() or not any(out.iterdir())
    monkeypatch.setattr(render, "render", interrupted)
    code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--set", "duration=0.4", "--set", "events=[]",
                            "--out", str(out))
    said = " ".join(err.split())
    assert code == 130 and f"interrupted: {out} holds the run's mission, log and summary" in said, err
    assert f"`nsb report {out}` makes them" in said and (out / "log.parquet").is_file()
