"""The kernels read as Python are the compiled kernels, and a first run does not wait for the compiler."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numba
import pyarrow.parquet as pq
import pytest

from nsbcontrol import _kernels
from nsbcontrol.mission import load_example
from nsbcontrol.run.folder import write_run
from nsbcontrol.sim import compiling, simulate
from nsbcontrol.sim.batched import kernels as batch_kernels

from .test_batch import _assert_same_run


@pytest.mark.parametrize(("name", "engine"), [("paper", "batch"), ("paper", "loop"), ("discs", "batch"),
                                              ("square_to_line", "batch"), ("cup", "loop"),
                                              ("escort", "loop")])
def test_the_kernels_read_as_python_give_the_compiled_runs_bit_for_bit(name: str, engine: str) -> None:
    """The same source run by the interpreter and by numba: every logged number equal, not close
    (the wheel units quantize the commands, so one bit apart would change the run)."""
    mission = load_example(name)
    compiled = simulate(mission, engine=engine)  # type: ignore[arg-type]
    with compiling.interpreted():
        assert not isinstance(_kernels._fold_serial, numba.core.registry.CPUDispatcher)
        python = simulate(mission, engine=engine)  # type: ignore[arg-type]
    assert python.engine == compiled.engine == engine
    _assert_same_run(python, compiled, tol=0.0)


def test_interpreted_puts_every_compiled_kernel_back() -> None:
    before = {name: getattr(module, name) for module in (_kernels, batch_kernels)
              for name in compiling._dispatchers(module)}
    assert "run_serial" in before and "_fold_serial" in before and "_command" in before
    with pytest.raises(RuntimeError), compiling.interpreted():
        assert batch_kernels.run_serial is before["run_serial"].py_func
        raise RuntimeError("a run that fails inside the block")
    after = {name: getattr(module, name) for module in (_kernels, batch_kernels)
             for name in compiling._dispatchers(module)}
    assert after == before


def _nsb(*args: str, env: dict[str, str], timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "nsbcontrol", *args], capture_output=True, text=True,
                          env=env, timeout=timeout, check=False)


def _wait_until(condition: object, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.5)
    return False


def test_a_first_run_reads_the_kernels_as_python_while_they_compile_in_the_background(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An install whose numba cache is empty (its own cache folder): the first `nsb run` does not
    wait for the compiler and says why it is slower; its run is the compiled run, bit for bit;
    `nsb compile` waits for the background compile; the next run loads the compiled kernels
    without a word about compiling, and is the same run again."""
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "MPLBACKEND": "Agg", "COLUMNS": "200"}
    env.pop(compiling.ENV, None)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))      # the lock of that cache, for this process
    reference = tmp_path / "reference"
    compiled = write_run(simulate(load_example("paper")), tmp_path / "compiled")

    first = _nsb("run", "paper", "--no-report", "--no-mcap", "--out", str(reference), env=env)
    assert first.returncode == 0, first.stderr
    said = " ".join(first.stderr.split())
    assert "reads them as Python" in said and "compile in the background" in said, said
    assert "compiled in" not in said
    _assert_same_run_on_disk(reference, compiled)

    assert _wait_until(compiling.compiling_elsewhere, 60), "no background compile took the lock"
    waited = _nsb("compile", env=env)
    assert waited.returncode == 0, waited.stderr
    assert "waiting for the background compile" in waited.stderr
    assert "kernels are compiled" in waited.stdout, waited.stdout
    assert not compiling.compiling_elsewhere() and compiling.last_failure() is None
    assert list(cache.rglob("*.nbi")), "the background compile wrote nothing into numba's cache"

    again = _nsb("run", "paper", "--no-report", "--no-mcap", "--out", str(tmp_path / "again"), env=env)
    assert again.returncode == 0, again.stderr
    assert "compil" not in again.stderr and "Python" not in again.stderr, again.stderr
    _assert_same_run_on_disk(tmp_path / "again", compiled)
    settled = _nsb("compile", env=env)
    assert settled.returncode == 0 and "kernels are compiled" in settled.stdout, settled.stdout


def _assert_same_run_on_disk(folder: Path, compiled: Path) -> None:
    """The run written in ``folder`` is the one in ``compiled``, every number exactly."""
    mine, theirs = pq.read_table(folder / "log.parquet"), pq.read_table(compiled / "log.parquet")
    assert mine.column_names == theirs.column_names
    for name in theirs.column_names:
        assert mine[name].equals(theirs[name]), name
    a, b = (json.loads((f / "summary.json").read_text()) for f in (folder, compiled))
    a.pop("wall_time"), b.pop("wall_time")
    assert a == b


def test_a_library_run_in_an_empty_cache_warns_and_is_the_compiled_run(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """simulate() in a new install (an empty numba cache): a CompileWarning, the kernels read as
    Python, the compiled run's numbers, and the compile started in the background."""
    import signal

    cache = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    probe = ("import sys, warnings\n"
             "from nsbcontrol import load_mission, simulate\n"
             "from nsbcontrol.errors import CompileWarning\n"
             "from nsbcontrol.run.folder import write_run\n"
             "with warnings.catch_warnings(record=True) as caught:\n"
             "    warnings.simplefilter('always')\n"
             "    result = simulate(load_mission('paper'))\n"
             "assert [w.category for w in caught] == [CompileWarning], [str(w.message) for w in caught]\n"
             "assert 'reads them as Python' in str(caught[0].message)\n"
             "write_run(result, sys.argv[1])\n")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop(compiling.ENV, None)
    out = subprocess.run([sys.executable, "-c", probe, str(tmp_path / "python")], capture_output=True, text=True,
                         env=env, timeout=600, check=False)
    try:
        assert out.returncode == 0, out.stderr
        _assert_same_run_on_disk(tmp_path / "python", write_run(simulate(load_example("paper")), tmp_path / "c"))
        assert _wait_until(compiling.compiling_elsewhere, 60), "no background compile took the lock"
    finally:
        pid = compiling.holder()
        if pid is not None and compiling.compiling_elsewhere():
            os.kill(pid, signal.SIGTERM)      # this cache is thrown away: no need to finish it
