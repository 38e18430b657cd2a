"""Mission files: bad files give one clear message and exit 2; the reference is current; runs write
their folder; the resolved mission repeats the run."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from nsbcontrol.mission import example_names, example_text, load_mission, loads_mission
from nsbcontrol.mission.reference import reference
from nsbcontrol.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
BAD = sorted((ROOT / "tests" / "missions" / "bad").glob("*.yaml"))


def nsb(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "nsbcontrol", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd, env={"MPLBACKEND": "Agg", "PATH": "", "COLUMNS": "200"})


def nsb_here(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """The `nsb` entry point in this process: (exit code, stdout, stderr)."""
    from nsbcontrol.cli import main

    old = sys.argv
    sys.argv = ["nsb", *args]
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = old
    out = capsys.readouterr()
    return code, out.out, out.err


def test_there_are_bad_files() -> None:
    assert len(BAD) >= 10


def _check_bad(path: Path, code: int, stderr: str) -> None:
    expect = path.read_text().splitlines()[0].removeprefix("# expect: ")
    assert code == 2, stderr
    assert "Traceback" not in stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert re.search(expect, lines[0]), f"{lines[0]!r} does not match {expect!r}"
    assert str(path.name) in lines[0]


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_mission_gives_its_message_and_exit_2(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("validate", "run"):
        code, _, err = nsb_here(capsys, command, str(path), *(["--quiet"] if command == "run" else []))
        _check_bad(path, code, err)


def test_bad_mission_in_a_real_process_exits_2() -> None:
    """One end-to-end check of the console script's exit code and stderr (the rest run in-process)."""
    path = next(p for p in BAD if p.stem == "negative_gain")
    out = nsb("run", str(path))
    _check_bad(path, out.returncode, out.stderr)


def test_missing_file_and_bad_option_exit_2(tmp_path: Path) -> None:
    out = nsb("run", str(tmp_path / "nope.yaml"))
    assert out.returncode == 2 and "nope.yaml: no such file" in out.stderr
    out = nsb("run", "--seed", "-4")
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_reference_doc_is_current() -> None:
    doc = (ROOT / "docs" / "missions.md").read_text(encoding="utf-8")
    assert doc == reference(), "regenerate: python -m nsbcontrol.mission.reference > docs/missions.md"


def test_every_schema_field_is_documented() -> None:
    doc = reference()
    for name in ("physics_step", "safety_distance", "angle_deg", "waypoints", "permute", "stall_time"):
        assert f"`{name}`" in doc


def test_examples_list_and_print() -> None:
    out = nsb("examples")
    assert out.returncode == 0
    for name in example_names():
        assert name in out.stdout
    printed = nsb("examples", "paper")
    assert printed.returncode == 0
    assert printed.stdout == "# yaml-language-server: $schema=nsb-mission.schema.json\n" + example_text("paper")
    assert loads_mission(printed.stdout).name == "paper"
    wrong = nsb("examples", "papr")
    assert wrong.returncode == 2 and "did you mean 'paper'" in wrong.stderr


def test_run_writes_the_folder_and_the_resolved_mission_repeats_it(tmp_path: Path) -> None:
    mission = tmp_path / "short.yaml"
    mission.write_text(example_text("paper").replace("duration: 100.0", "duration: 6.0")
                       .replace("at: 50.0", "at: 3.0"))
    out = nsb("run", str(mission), "--seed", "11", "--out", str(tmp_path / "run"), "--quiet", "--svg")
    assert out.returncode == 0, out.stderr
    run = tmp_path / "run"
    names = {p.name for p in run.iterdir()}
    assert {"mission.yaml", "log.parquet", "summary.json", "report.html", "log.mcap", "fig4_snapshots.png",
            "fig5_paths.svg", "fig6_formation_errors.png", "fig7_barycenter.png"} <= names
    assert not any(n.startswith(".") for n in names), "no temporary files left behind"
    resolved = load_mission(run / "mission.yaml")
    assert resolved.seed == 11 and resolved.nsbcontrol is not None
    assert "nsbcontrol" in (run / "mission.yaml").read_text().splitlines()[0]
    summary = json.loads((run / "summary.json").read_text())
    for key in ("phases", "min_robot_distance", "min_obstacle_clearance", "contacts", "intrusions", "stalls",
                "final_errors", "final_robot_errors"):
        assert key in summary
    assert all({"start", "reached_at"} <= set(ph) for ph in summary["phases"])
    assert summary["schema_version"] == 2
    table = pq.read_table(run / "log.parquet")
    assert table.num_rows == 5 * 30       # 5 robots × 6 s / 0.2 s
    again = simulate(resolved)
    assert again.log.table().equals(table)
    np.testing.assert_allclose(np.array(summary["initial_poses"]), again.summary.initial_poses)


def test_fail_on_contact_exits_1(tmp_path: Path) -> None:
    crash = tmp_path / "crash.yaml"
    crash.write_text("""
name: crash
duration: 3
robots: {model: point, count: 2, initial: {poses: [[0, 0], [0.5, 0]]}}
sensing: {noise: {kind: none}}
tasks: [{rigid_formation: {shape: {offsets: [[-0.01, 0], [0.01, 0]]}}}]   # drives them together
""")
    ok = nsb("run", str(crash), "--out", str(tmp_path / "a"), "--quiet", "--no-report")
    assert ok.returncode == 0 and "1 contact(s)" in ok.stdout
    fail = nsb("run", str(crash), "--out", str(tmp_path / "b"), "--quiet", "--no-report", "--fail-on-contact")
    assert fail.returncode == 1
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["contacts"]["count"] == 1


def test_a_run_never_mixes_with_the_run_already_in_its_folder(tmp_path: Path) -> None:
    """`nsb run --out` onto a folder that holds a run: refused with exit 2 and the folder as it
    was; with --replace the folder holds the new run alone, as a fresh folder would."""
    first = tmp_path / "x"
    assert nsb("run", "paper", "--seed", "3", "--out", str(first), "--quiet", "--no-mcap").returncode == 0
    before = {p.name: p.read_bytes() for p in first.iterdir() if p.is_file()}
    (first / "notes.txt").write_text("mine")
    refused = nsb("run", "paper", "--seed", "4", "--out", str(first), "--quiet", "--no-report", "--no-mcap")
    assert refused.returncode == 2
    assert "holds files already" in refused.stderr and "--replace" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert {p.name: p.read_bytes() for p in first.iterdir() if p.is_file() and p.name != "notes.txt"} == before
    replaced = nsb("run", "paper", "--seed", "4", "--out", str(first), "--quiet", "--no-report", "--no-mcap",
                   "--replace")
    assert replaced.returncode == 0
    fresh = tmp_path / "fresh"
    assert nsb("run", "paper", "--seed", "4", "--out", str(fresh), "--quiet", "--no-report",
               "--no-mcap").returncode == 0
    assert sorted(p.name for p in first.iterdir()) == sorted(p.name for p in fresh.iterdir())
    assert (first / "log.parquet").read_bytes() == (fresh / "log.parquet").read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # nothing left beside it
    empty = tmp_path / "empty"
    empty.mkdir()
    assert nsb("run", "paper", "--out", str(empty), "--quiet", "--no-report", "--no-mcap").returncode == 0


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_special_files_get_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A device, a FIFO (read, it would block for ever), a folder, NUL bytes, non-UTF-8 bytes, a
    control character and an oversized file: one line naming the file, exit 2, nothing hangs."""
    from nsbcontrol.yamlfile import MAX_BYTES

    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    nul, latin, ctrl, big = (tmp_path / n for n in ("nul.yaml", "latin.yaml", "ctrl.yaml", "big.yaml"))
    nul.write_bytes(b"\0\0duration: 10\n")
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    ctrl.write_bytes(b"duration: 10\x01\n")
    with big.open("wb") as f:
        f.truncate(MAX_BYTES + 1)
    cases = {"/dev/zero": "is a device, not a file", str(fifo): "is a pipe, not a file",
             str(tmp_path): "is a folder, not a file", str(nul): "holds NUL bytes",
             str(latin): "is not UTF-8 text", str(ctrl): "not valid YAML: special characters",
             str(big): "a mission file is at most 16 MiB"}
    for path, expected in cases.items():
        if not Path(path).exists():
            continue
        code, _, err = nsb_here(capsys, "validate", path)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and expected in lines[0] and path in lines[0], (path, err)


def test_yaml_1_2_numbers_are_numbers_and_quoted_ones_are_not() -> None:
    from nsbcontrol.errors import MissionError

    text = Path(ROOT / "src" / "nsbcontrol" / "mission" / "examples" / "paper.yaml").read_text()
    m = loads_mission(text.replace("duration: 100.0", "duration: 1e2"))
    assert m.duration == 100.0 and isinstance(m.duration, float)
    assert loads_mission(text.replace("duration: 100.0", "duration: 1.0e+2")).duration == 100.0
    with pytest.raises(MissionError, match=r"duration: Input should be a valid number"):
        loads_mission(text.replace("duration: 100.0", 'duration: "100"'))


def test_a_long_set_value_is_a_value_not_a_file_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    name = "x" * 400
    code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--no-report", "--no-mcap", "--set",
                            "duration=0.4", "--set", "events=[]", "--set", f"name={name}", "--out",
                            str(tmp_path / "run"))
    assert code == 0, err
    assert (tmp_path / "run" / "mission.yaml").read_text().count(name) == 1
    from nsbcontrol.run.folder import default_run_dir

    folder = default_run_dir(name, tmp_path)
    assert folder.name.startswith("x" * 64 + "-") and len(folder.name) < 100
    assert default_run_dir("../..", tmp_path).parent == tmp_path
    code, _, err = nsb_here(capsys, "run", "paper", "--quiet", "--set", "name=&a [*a, *a]")
    assert code == 2 and "--set name: cannot read the values" in err and "Traceback" not in err


def test_a_start_that_cannot_be_drawn_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The region is valid on paper but an obstacle covers it: found only when the poses are
    drawn, and still named after the file (not "mission")."""
    path = tmp_path / "covered.yaml"
    path.write_text("duration: 10\n"
                    "robots: {count: 3, initial: {random: {region: [[0, 0], [1, 1]], min_spacing: 0.2}}}\n"
                    "obstacles: [{circle: {center: [0.5, 0.5], radius: 2.0}}]\n"
                    "tasks: [{barycenter: {target: [0.5, 0.5]}}]\n")
    for command in (["validate", str(path)], ["run", str(path), "--quiet", "--out", str(tmp_path / "r")]):
        code, _, err = nsb_here(capsys, *command)
        last = [ln for ln in err.splitlines() if ln.strip()][-1]
        assert code == 2 and last.startswith(f"error: {path}: robots.initial.random: could place only 0 of 3"), err


def test_the_mission_schema_takes_every_shipped_mission_and_flags_plain_mistakes(tmp_path: Path) -> None:
    """`nsb schema --out` (what an editor's YAML language server reads): every shipped mission
    validates, and a file's plain mistakes do not (jsonschema, an independent validator; its
    Draft 7 reading, which cffconvert's pin allows, skips the 2020-12 tuple items)."""
    import jsonschema
    import yaml

    path = tmp_path / "nsb-mission.schema.json"
    out = nsb("schema", "--out", str(path))
    assert out.returncode == 0, out.stderr
    schema = json.loads(path.read_text())
    assert schema["$schema"].endswith("2020-12/schema") and "Mission" not in schema.get("title", "")
    check = jsonschema.Draft7Validator(schema)
    for name in example_names():
        errors = [e.message for e in check.iter_errors(yaml.safe_load(example_text(name)))]
        assert not errors, (name, errors[:3])
    paper = yaml.safe_load(example_text("paper"))
    mistakes = {
        "an unknown key": {**paper, "robots": {**paper["robots"], "modle": "khepera2"}},
        "a negative gain": {**paper, "tasks": [paper["tasks"][0], {"barycenter": {"target": [0.8, 1.5], "gain": -1}},
                                               paper["tasks"][2]]},
        "no duration": {k: v for k, v in paper.items() if k != "duration"},
        "two obstacle kinds": {**paper, "obstacles": [{"point": [0, 0], "segment": [[0, 0], [1, 0]]}]},
        "an unknown task": {**paper, "tasks": [{"fly": {}}]},
        "a count of true": {**paper, "robots": {**paper["robots"], "count": True}},
        "a duration beyond 1e9": {**paper, "duration": 1e12},
    }
    for what, doc in mistakes.items():
        assert list(check.iter_errors(doc)), what


def test_a_mujoco_mission_without_mujoco_is_refused_before_anything_runs(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """On a machine without MuJoCo, `nsb run` and `nsb study` of a MuJoCo world say how to get it,
    exit 2, and neither claim a folder nor start workers; the mission file itself stays readable."""
    import importlib.util

    find = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mujoco" else find(name, *a))
    for args in (["run", "paper", "--set", "world=mujoco", "--out", str(tmp_path / "run")],
                 ["study", "paper", "--seeds", "0:4", "--set", "world=kinematic,mujoco", "--workers", "0",
                  "--out", str(tmp_path / "study")]):
        code, _, err = nsb_here(capsys, *args)
        assert code == 2 and "pip install 'nsbcontrol[mujoco]'" in err and "Traceback" not in err, err
    assert not (tmp_path / "run").exists() and not (tmp_path / "study").exists()
    code, out, _ = nsb_here(capsys, "validate", "paper", "--set", "world=mujoco")
    assert code == 0, out
