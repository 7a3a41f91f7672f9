"""Exchange with other tools: every loop and every FMU runs elsewhere with identical results.

Generic: every loop in ``ssp/`` (and the test loops in ``tests/ssp``) is covered
without new test code.  Each is run for a short stop time (at most 2000 base
steps) in

* libcosim (libcosimpy), compared with our Jacobi run (libcosim's decimation);
* ecos through ecospy's library, compared with our Jacobi run with ecos's
  decimation (``slow_outputs="start"``), to 1e-9 relative;
* the ecos command-line tool, a C++ host with nothing preloaded and no Python on
  PATH (the FMUs' shim loads Python), compared to the precision of the CSV it
  writes (six decimals), and it must exit cleanly;
* fmpy, as one container FMU made by ``aicosim export`` (single-rate loops;
  a multi-rate loop is refused with a clear message).

And every project FMU runs in a fresh virtual environment that has only
numpy, scipy and fmpy, from a copy outside the project, with results equal
to the same FMU run here.  Importer defects the comparisons work around are
documented in ``tests/cosim_harness.py``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from aicosim.loading import NS, load_system

ROOT = Path(__file__).resolve().parent.parent
MAX_STEPS = 2000
LOOP_DIRS = sorted(p.parent for p in (ROOT / "ssp").glob("*/SystemStructure.ssd"))
TEST_LOOPS = sorted(p.parent.name for p in (ROOT / "tests" / "ssp").glob("*/SystemStructure.ssd"))
ALL = [("ssp", d.name) for d in LOOP_DIRS] + [("tests", n) for n in TEST_LOOPS]


@pytest.fixture(scope="module")
def built(test_build, project_build):
    return {("tests", k): v for k, v in test_build.ssps.items()} | {("ssp", k): v
                                                                    for k, v in project_build.ssps.items()}


def _short_stop(ssp: Path) -> float:
    with load_system(ssp) as s:
        return min(s.stop_time, MAX_STEPS * s.step_size)


def test_every_loop_names_its_parameter_sets_default():
    """ecos applies parameter sets by name only; all our sets share the name 'default'."""
    files = [p for d in LOOP_DIRS + [ROOT / "tests" / "ssp"] for p in d.rglob("*.ss[dv]")]
    for f in files:
        if "variants" in f.parts:
            continue
        for ps in etree.parse(str(f)).getroot().iter("{%s}ParameterSet" % NS["ssv"]):
            assert ps.get("name") == "default", f"{f}: parameter set named {ps.get('name')!r}"


@pytest.mark.parametrize("where, loop", ALL)
def test_libcosim_equals_our_jacobi(built, where, loop):
    from cosim_harness import compare_with_libcosim

    ssp = built[(where, loop)]
    worst = compare_with_libcosim(ssp, rtol=1e-9, stop_time=_short_stop(ssp))
    assert worst


@pytest.mark.parametrize("where, loop", ALL)
def test_ecos_equals_our_jacobi(built, where, loop, tmp_path):
    from cosim_harness import compare_with_ecos, ecos_cli_run

    ssp = built[(where, loop)]
    stop = _short_stop(ssp)
    worst, ours = compare_with_ecos(ssp, stop_time=stop, rtol=1e-9)
    assert worst
    # the command-line tool: a C++ host process, CSV with six decimals, drops the last sample
    cli = ecos_cli_run(ssp, float(ours["time"][1] - ours["time"][0]), stop, tmp_path)
    n = len(cli["time"])
    assert n >= len(ours) - 1
    for name in ours.dtype.names[1:]:
        mine = ours[name][:n]
        assert np.max(np.abs(cli[name][:len(mine)] - mine)) <= 5.1e-7 + 1e-9 * np.max(np.abs(mine)), name


@pytest.mark.parametrize("where, loop", ALL)
def test_exported_container_fmu_equals_our_jacobi(built, where, loop, tmp_path):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from aicosim.errors import UserError
    from aicosim.exporting import export_container
    from aicosim.stepping import Execution

    ssp = built[(where, loop)]
    stop = _short_stop(ssp)
    with load_system(ssp) as system:
        multirate = any(c.step_hint for c in system.components)
        transformed = any((c.factor, c.offset) != (1.0, 0.0) for c in system.connections)
        out = tmp_path / f"{loop}.fmu"
        if transformed:
            with pytest.raises(UserError, match="linear transformation"):
                export_container(system, out)
            return
        export_container(system, out, stop_time=stop)
        step = system.step_size
    assert validate_fmu(str(out)) == []
    theirs = simulate_fmu(str(out), stop_time=stop, output_interval=step)
    # fmpy and the container count time as k*h; slow components (decimation) publish when they step
    with load_system(ssp) as system, Execution(system, algorithm="jacobi", stop_time=stop, clock="float",
                                               slow_outputs="start" if multirate else "end") as ex:
        ex.advance()
        ours = ex.result()
    names = theirs.dtype.names[1:]
    assert names
    for n in names:
        m = min(len(theirs), len(ours))
        scale = max(1.0, float(np.max(np.abs(ours[n][:m]))))
        assert np.max(np.abs(theirs[n][:m] - ours[n][:m])) <= 1e-9 * scale, n


@pytest.fixture(scope="module")
def bare_venv(tmp_path_factory):
    """A virtual environment with only numpy, scipy and fmpy (no aicosim, no pythonfmu)."""
    d = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(d / "env")], check=True, timeout=300)
    py = d / "env" / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "numpy", "scipy", "fmpy"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return py


_RUNNER = textwrap.dedent('''
    import importlib.util, json, sys
    for mod in ("aicosim", "pythonfmu", "controllers", "plants", "testfmus"):
        assert importlib.util.find_spec(mod) is None, mod + " is importable"
    from fmpy import read_model_description, simulate_fmu
    out = {}
    for path in sys.argv[1:]:
        md = read_model_description(path)
        h = float(md.defaultExperiment.stepSize)
        res = simulate_fmu(path, stop_time=10 * h, output_interval=h)
        out[path.rsplit("/", 1)[-1]] = {n: res[n].tolist() for n in res.dtype.names}
    print(json.dumps(out), flush=True)
    import os; os._exit(0)   # skip pythonfmu's exit-time double destruction
    ''')


def test_every_fmu_runs_in_a_bare_environment_like_here(bare_venv, project_build, tmp_path):
    from fmpy import read_model_description, simulate_fmu

    copies = []
    for name, fmu in sorted(project_build.fmus.items()):
        dst = tmp_path / f"{name}.fmu"
        shutil.copy(fmu, dst)
        copies.append(str(dst))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}     # a worktree's PYTHONPATH
    r = subprocess.run([str(bare_venv), "-c", _RUNNER, *copies], cwd=tmp_path, capture_output=True,
                       text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    there = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(there) == {Path(c).name for c in copies}
    for c in copies:
        md = read_model_description(c)
        h = float(md.defaultExperiment.stepSize)
        here = simulate_fmu(c, stop_time=10 * h, output_interval=h)
        got = there[Path(c).name]
        for n in here.dtype.names:
            assert np.array_equal(np.asarray(got[n]), here[n]), f"{Path(c).name}: {n}"
