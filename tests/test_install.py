"""An installed aicosim (a wheel in a fresh venv) lists and runs the paper loops from any folder.

The wheel is built from a copy of the distribution's sources, installed into a
fresh virtual environment that sees this environment's packages
(``--system-site-packages``; ``--no-index``, so the declared dependencies must
all be satisfied offline), and run from an empty folder with no ``PYTHONPATH``
and ``HOME`` pointing into the test's folder.  It must find its loops, build
into ``$AICOSIM_CACHE`` and write nothing into site-packages.  About 30 s
(wheel 15 s with build isolation, venv 0.5 s, install 7 s, the commands 8 s);
``-m "not install"`` leaves it out.
"""
from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.install


def _sources(dst: Path) -> None:
    """What the distribution is built from (no fmus/, tests/ or caches of this checkout)."""
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, dst / name)
    for name in ("aicosim", "controllers", "plants", "ssp"):
        shutil.copytree(ROOT / name, dst / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("install")
    src = base / "src"
    src.mkdir()
    _sources(src)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AICOSIM_CACHE", "XDG_CACHE_HOME")}
    env["TMPDIR"] = str(base)       # private temporary folder (builds stage there)
    # the running environment's setuptools can build without fetching one, if it is new enough
    setuptools = importlib.metadata.version("setuptools")
    isolation = [] if int(setuptools.split(".")[0]) >= 77 else None
    wheel_args = [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(base / "dist"), str(src)]
    if isolation is not None:
        wheel_args.insert(4, "--no-build-isolation")
    r = subprocess.run(wheel_args, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    (wheel,) = (base / "dist").glob("aicosim-*.whl")
    # no pip inside the venv (ensurepip costs 8 s): this environment's pip installs into it
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", "--system-site-packages", str(base / "venv")],
                   check=True, timeout=300, env=env)
    py = base / "venv" / "bin" / "python"
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet", "--no-index",
                        "--no-deps", "--force-reinstall", "--disable-pip-version-check", str(wheel)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True, env=env).stdout.strip())
    home = base / "home"
    home.mkdir()
    work = base / "work"
    work.mkdir()
    env.update(HOME=str(home), AICOSIM_CACHE=str(base / "cache"))
    return {"wheel": wheel, "py": py, "bin": base / "venv" / "bin", "site": site, "env": env, "work": work,
            "home": home, "cache": base / "cache"}


def test_the_wheel_puts_only_aicosim_into_site_packages(installed):
    from packaging.requirements import Requirement

    with zipfile.ZipFile(installed["wheel"]) as zf:
        names = zf.namelist()
        meta = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    import aicosim

    assert {n.split("/")[0] for n in names} == {"aicosim", f"aicosim-{aicosim.__version__}.dist-info"}
    loops = sorted(p.parent.name for p in (ROOT / "ssp").glob("*/SystemStructure.ssd"))
    assert sorted(n.split("/")[2] for n in names if n.endswith("/SystemStructure.ssd")) == loops
    assert "aicosim/controllers/lnt_fmu.py" in names and "aicosim/plants/signals_fmu.py" in names
    assert "aicosim/ssp/jacobi.json" in names               # what `aicosim info LOOP` says about Jacobi
    for pkg in ("controllers", "plants", "ssp", "fmus"):
        assert not (installed["site"] / pkg).exists(), pkg
    # every dependency it declares is satisfied where it runs (a pip resolution would cost 12 s more)
    reqs = [Requirement(line.split(":", 1)[1].strip()) for line in meta.splitlines()
            if line.startswith("Requires-Dist:")]
    needed = [q for q in reqs if q.marker is None or q.marker.evaluate({"extra": ""})]
    assert "platformdirs" in {q.name for q in needed}
    for q in needed:
        assert q.specifier.contains(importlib.metadata.version(q.name), prereleases=True), q


def test_installed_lists_and_runs_a_loop_from_any_folder(installed, project_build, tmp_path):
    from fmpy.util import read_csv

    from aicosim.stepping import simulate

    env, work, aicosim = installed["env"], installed["work"], str(installed["bin"] / "aicosim")
    before = _tree(installed["site"])
    r = subprocess.run([str(installed["py"]), "-c", "import aicosim.plants.signals as m; print(m.__file__)"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == str(installed["site"] / "aicosim" / "plants" / "signals.py"), r.stderr

    r = subprocess.run([aicosim, "list"], cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    loops = sorted(p.parent.name for p in (ROOT / "ssp").glob("*/SystemStructure.ssd"))
    assert [line.split()[0] for line in r.stdout.splitlines()] == loops   # 28 loops today

    r = subprocess.run([aicosim, "run", "lnt_ex2_map", "--stop-time", "1", "-o", "x.csv"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = read_csv(str(work / "x.csv"))
    # the same rows as the checkout's run of the same loop (same code, so bit-identical)
    here = simulate(project_build.ssps["lnt_ex2_map"], stop_time=1.0)
    assert len(rows) == len(here) == 1001
    assert rows.dtype.names == here.dtype.names
    for name in here.dtype.names:
        np.testing.assert_array_equal(rows[name], here[name], err_msg=name)

    # info prints the loop's row of the Jacobi table from the installed package data
    from aicosim.jacobi import load, rows_of

    r = subprocess.run([aicosim, "info", "lnt_ex2_map"], cwd=work, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    verdict = rows_of(load(ROOT / "ssp"), "lnt_ex2_map")[0]["text"]
    assert f"    default: {verdict}" in r.stdout.splitlines(), r.stdout

    # built into $AICOSIM_CACHE (the FMUs, the loop, and .native: the compiled C shim of the FMU
    # binaries), nothing into site-packages, nothing under HOME, nothing else in the folder
    assert sorted(p.name for p in installed["cache"].iterdir()) == [
        ".build.lock", ".native", "LNTController.fmu", "NoisyNonlinearMap.fmu", "SineSource.fmu", "lnt_ex2_map.ssp"]
    assert _tree(installed["site"]) == before
    assert list(installed["home"].rglob("*")) == []
    assert sorted(p.name for p in work.iterdir()) == ["x.csv"]
