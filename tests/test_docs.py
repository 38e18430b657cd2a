"""The documentation site builds with no warning (its tutorials executed), and the package installs
from its wheel into a fresh environment and runs from there (missing package data shows up)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
import tomllib
import venv
import zipfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 900
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "MPLBACKEND": "Agg", **(env or {})})


def test_site_builds_with_warnings_as_errors_and_runs_every_tutorial(tmp_path: Path) -> None:
    start = time.perf_counter()
    out = _run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
                "-d", str(tmp_path / "doctrees"), "docs", str(tmp_path / "html")], ROOT)
    assert out.returncode == 0, out.stderr[-4000:]
    tutorials = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
    assert len(tutorials) >= 3
    for md in tutorials:
        page = (tmp_path / "html" / "tutorials" / f"{md.stem}.html").read_text(encoding="utf-8")
        # executed: every code cell left an output, every cell that draws a figure its image
        cells = md.read_text(encoding="utf-8").split("```{code-cell}")[1:]
        assert page.count('class="cell_output') == len(cells), md.name
        drawing = sum(("FIGURES[" in c or "plt.subplots(" in c) for c in cells)
        assert page.count("<img") >= drawing > 0, md.name
        assert "Traceback" not in page
    for page in ("api", "missions", "maths", "behaviours", "gallery", "howto/real-robots"):
        assert (tmp_path / "html" / f"{page}.html").is_file()
    print(f"docs built in {time.perf_counter() - start:.0f} s")


def test_version_has_one_source_and_the_citation_follows_it() -> None:
    version = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    import nsbcontrol

    assert nsbcontrol.__version__ == version
    assert yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))["version"] == version
    assert re.search(rf"^## {re.escape(version)}\b", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"),
                     flags=re.M)
    out = _run([str(Path(sys.executable).with_name("cffconvert")), "--validate", "-i", "CITATION.cff"], ROOT,
               timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_wheel_installs_into_a_fresh_environment_and_runs(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    out = _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), "."], ROOT)
    assert out.returncode == 0, out.stderr[-4000:]
    wheel = next(dist.glob("nsbcontrol-*.whl"))
    assert next(dist.glob("nsbcontrol-*.tar.gz")).stat().st_size > 0
    names = zipfile.ZipFile(wheel).namelist()
    assert "nsbcontrol/mission/examples/paper.yaml" in names and "nsbcontrol/py.typed" in names
    # a fresh environment: the dependencies are found on this environment's site-packages as a
    # plain path (so its editable install of nsbcontrol is not), nsbcontrol only from the wheel
    env_dir = tmp_path / "env"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = _run([str(py), "-c", "import site; print(site.getsitepackages()[0])"], tmp_path).stdout.strip()
    ours = next(p for p in sys.path if p.endswith("site-packages"))
    Path(site, "deps.pth").write_text(ours + "\n", encoding="utf-8")
    out = _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-compile", "--quiet",
                "--target", site, str(wheel)], tmp_path)
    assert out.returncode == 0, out.stderr[-4000:]
    where = _run([str(py), "-c", "import nsbcontrol; print(nsbcontrol.__file__)"], tmp_path)
    assert where.stdout.strip().startswith(site), where.stdout + where.stderr
    nsb = [str(py), "-m", "nsbcontrol"]
    val = _run([*nsb, "validate", "paper"], tmp_path, timeout=300)
    assert val.returncode == 0, val.stdout + val.stderr
    # the paper's mission with its kernels run as Python: compiling them again for the wheel's own
    # files took this test 2 of its 2.5 minutes, and the kernels are compiled and tested from the
    # source tree by every other test (the wheel carries the same files)
    run = _run([*nsb, "run", "--no-report", "--quiet", "--out", str(tmp_path / "run")], tmp_path,
               env={"NUMBA_DISABLE_JIT": "1"}, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    for name in ("mission.yaml", "log.parquet", "summary.json"):
        assert (tmp_path / "run" / name).is_file()
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: -1\n", encoding="utf-8")
    assert _run([*nsb, "validate", str(bad)], tmp_path, timeout=300).returncode == 2
