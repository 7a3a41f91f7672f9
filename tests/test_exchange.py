"""Exchange with other tools: every loop and every FMU runs elsewhere with identical results.

Generic: every loop in ``ssp/`` (and the test loops in ``tests/ssp``), and
every variant of each (``variants/*.ssv``), is covered without new test code.
Each is run over its whole default run or its first 20,000 base steps,
whichever is shorter (``cosim_harness.compared_stop``), in

* libcosim (libcosimpy), compared with our Jacobi run (libcosim's decimation):
  every recorded connector, inputs and outputs, to 1e-9 relative to
  ``max(1, |column|)``;
* ecos through ecospy's library, compared with our Jacobi run with ecos's
  clock and decimation (``slow_outputs="start"``): every connector output, and
  every connector input one tick later (ecos reports an input after the
  transfer that follows a step), to 1e-9 relative;
* fmpy, as one container FMU made by ``aicosim export`` (multi-rate loops by
  the components' ``decimation`` parameters, linear transformations through
  the LinearTransform FMU): it validates with no messages and every container
  output equals our Jacobi run (the container's clock: t = k*h, steps of exactly
  h) to 1e-9 relative, with equal row counts (``aicosim export --container``);
* the loop FMU, the default ``aicosim export`` (our master inside one FMU,
  ``aicosim/loopfmu.py``), in fmpy for every loop and variant and in libcosim
  and ecos for one loop per paper: every output equals ``aicosim run``'s
  Gauss-Seidel run to 1e-12 relative (measured 0 where printed), over the whole
  default run of honn_dcmotor and imc_heating (whose Jacobi runs diverge) and the
  first 2,000 base steps of the others (every whole default run with
  ``AICOSIM_EXCHANGE_WHOLE=1``); and a C host and the ecos command line run it
  (nested pythonfmu) and exit cleanly.

Variants reach libcosim and ecos, which cannot choose a parameter set, as a
copy of the SSP whose parameter sets hold the variant's values
(``cosim_harness.variant_ssp``); our master runs the original with
``variant=``.  The ecos command-line tool, a C++ host with nothing preloaded
and no Python on PATH (the FMUs' shim loads Python), runs each loop for at most
2000 base steps, is compared to the precision of the CSV it writes (six
decimals), and must exit cleanly.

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
CLI_STEPS = 2000
LOOP_DIRS = sorted(p.parent for p in (ROOT / "ssp").glob("*/SystemStructure.ssd"))
TEST_LOOP_DIRS = sorted(p.parent for p in (ROOT / "tests" / "ssp").glob("*/SystemStructure.ssd"))
ALL = [("ssp", d.name) for d in LOOP_DIRS] + [("tests", d.name) for d in TEST_LOOP_DIRS]
#: every loop with its default parameters (variant None) and with each of its variants
CASES = [(where, d.name, v) for where, dirs in (("ssp", LOOP_DIRS), ("tests", TEST_LOOP_DIRS)) for d in dirs
         for v in [None] + sorted(p.stem for p in (d / "variants").glob("*.ssv"))]
CASE_IDS = [f"{where}-{loop}" + (f"-{v}" if v else "") for where, loop, v in CASES]
RTOL = 1e-9


@pytest.fixture(scope="module")
def built(test_build, project_build):
    return {("tests", k): v for k, v in test_build.ssps.items()} | {("ssp", k): v
                                                                    for k, v in project_build.ssps.items()}


@pytest.fixture(scope="module")
def importers():
    """A second process for the importers' runs, so that a comparison uses both cores (see
    ``cosim_harness.Importers``); ``AICOSIM_EXCHANGE_SERIAL=1`` runs them in this process."""
    import os

    from cosim_harness import Importers

    if os.environ.get("AICOSIM_EXCHANGE_SERIAL") == "1":
        yield None
        return
    pool = Importers()
    yield pool
    pool.close()


def test_every_loop_names_its_parameter_sets_default():
    """ecos applies parameter sets by name only; all our sets share the name 'default'."""
    files = [p for d in LOOP_DIRS + [ROOT / "tests" / "ssp"] for p in d.rglob("*.ss[dv]")]
    for f in files:
        if "variants" in f.parts:
            continue
        for ps in etree.parse(str(f)).getroot().iter("{%s}ParameterSet" % NS["ssv"]):
            assert ps.get("name") == "default", f"{f}: parameter set named {ps.get('name')!r}"


@pytest.mark.parametrize("where, loop, variant", CASES, ids=CASE_IDS)
def test_libcosim_equals_our_jacobi(built, importers, where, loop, variant, tmp_path):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(built[(where, loop)], rtol=RTOL, variant=variant, workdir=tmp_path,
                                  importers=importers)
    assert worst


@pytest.mark.parametrize("where, loop, variant", CASES, ids=CASE_IDS)
def test_ecos_equals_our_jacobi(built, importers, where, loop, variant, tmp_path):
    from cosim_harness import compare_with_ecos

    worst, _ours = compare_with_ecos(built[(where, loop)], rtol=RTOL, variant=variant, workdir=tmp_path,
                                     importers=importers)
    assert worst


@pytest.mark.parametrize("where, loop", ALL)
def test_ecos_command_line_equals_our_jacobi(built, where, loop, tmp_path):
    """The command-line tool: a C++ host process, CSV with six decimals, drops the last sample."""
    from aicosim.stepping import Execution
    from cosim_harness import ECOS_UNPACKED, ecos_cli_run

    ssp = built[(where, loop)]
    with load_system(ssp) as system:
        stop = min(system.stop_time, CLI_STEPS * system.step_size)
        outputs = [f"{c.name}.{n}" for c in system.components for n, k in c.connectors.items()
                   if k == "output" and c.variables[n].type == "Real"]
        with Execution(system, algorithm="jacobi", stop_time=stop, record=outputs, slow_outputs="start",
                       clock="accumulate") as ex:
            ex.advance()
            ours = ex.result()
    ECOS_UNPACKED.clear()
    cli = ecos_cli_run(ssp, ex.h, stop, tmp_path)
    # ecos unpacked the SSP into the private TMPDIR the harness gave it (and removed), not into /tmp
    assert any(name.startswith("ecos_ssp_") for name in ECOS_UNPACKED), ECOS_UNPACKED
    n = len(cli["time"])
    assert n >= len(ours) - 1
    for name in ours.dtype.names[1:]:
        mine = ours[name][:n]
        assert np.max(np.abs(cli[name][:len(mine)] - mine)) <= 5.1e-7 + 1e-9 * np.max(np.abs(mine)), name


@pytest.mark.parametrize("where, loop, variant", CASES, ids=CASE_IDS)
def test_exported_container_fmu_equals_our_jacobi(built, importers, where, loop, variant, tmp_path):
    from cosim_harness import compare_with_export

    worst = compare_with_export(built[(where, loop)], tmp_path, rtol=RTOL, variant=variant, importers=importers)
    assert worst


#: the loop FMU in libcosim and ecos too: one loop per paper, among them honn_dcmotor and imc_heating,
#: whose Jacobi runs (libcosim's, ecos's, the container's) diverge from the Gauss-Seidel one
LOOP_FMU_HOSTS = ["backstepping_scalar", "gdnn_ex2_map", "honn_dcmotor", "imc_heating", "laf_rem42_linear",
                  "lffc_heatex_pi", "lnt_ex2_map", "ma3000_stab", "robot_pid_load"]
LOOP_RTOL = 1e-12


#: the loop FMU's CI comparison: its first base steps, the whole default run of the two whose Jacobi diverges
LOOP_FMU_STEPS = 2000
LOOP_FMU_WHOLE = {"honn_dcmotor", "imc_heating"}


def loop_fmu_stop(ssp, loop: str, variant: str | None) -> float | None:
    """Stop time of the loop FMU's comparison: the whole default run (None) of honn_dcmotor and
    imc_heating, and of every loop with ``AICOSIM_EXCHANGE_WHOLE=1`` (measured 2026-12-15: all 45 pass,
    about 25 minutes of test time on two shared cores); else the first :data:`LOOP_FMU_STEPS` base steps (the loop FMU runs the
    master's own code: what can differ is the wrapping - parameters, variants, outputs, clock, step
    multiples - which shows from the first steps)."""
    if os.environ.get("AICOSIM_EXCHANGE_WHOLE") == "1" or (loop in LOOP_FMU_WHOLE and variant is None):
        return None
    with load_system(ssp) as system:
        n = round((system.stop_time - system.start_time) / system.step_size)
        return None if n <= LOOP_FMU_STEPS else system.start_time + LOOP_FMU_STEPS * system.step_size


@pytest.mark.parametrize("where, loop, variant", CASES, ids=CASE_IDS)
def test_exported_loop_fmu_equals_our_run(built, importers, where, loop, variant, tmp_path):
    """``aicosim export LOOP`` (the loop FMU, our master inside) equals ``aicosim run LOOP`` (Gauss-Seidel)
    to 1e-12 relative (measured 0 wherever printed: honn_dcmotor, lnt_ex2_map, lnt_ex1_arm, ma3000_stab,
    robot_lffc_load) in fmpy, and for one loop per paper in libcosim and ecos
    too, over the whole default run of honn_dcmotor and imc_heating and the first 2,000 base steps of
    the others (their whole default runs with ``AICOSIM_EXCHANGE_WHOLE=1``, see :func:`loop_fmu_stop`)."""
    from cosim_harness import compare_with_loop_fmu

    ssp = built[(where, loop)]
    hosts = ("fmpy", "libcosim", "ecos") if where == "ssp" and loop in LOOP_FMU_HOSTS and variant is None \
        else ("fmpy",)
    worst = compare_with_loop_fmu(ssp, tmp_path, hosts=hosts, stop_time=loop_fmu_stop(ssp, loop, variant),
                                  rtol=LOOP_RTOL,
                                  variant=variant, importers=importers)
    assert set(worst) == set(hosts) and all(worst.values())


@pytest.fixture(scope="module")
def short_loop_fmu(built, tmp_path_factory):
    """honn_dcmotor's loop FMU for 0.5 s (50 base steps), and our run of the same."""
    from aicosim.exporting import export_loop
    from aicosim.stepping import simulate

    ssp = built[("ssp", "honn_dcmotor")]
    out = tmp_path_factory.mktemp("loopfmu") / "honn_dcmotor.fmu"
    with load_system(ssp) as system:
        export_loop(system, out, stop_time=0.5)
        h = system.step_size
    return out, h, simulate(ssp, stop_time=0.5)


def test_loop_fmu_in_a_c_host_and_the_ecos_command_line(short_loop_fmu, tmp_path):
    """Nested pythonfmu: a C host and the ecos command line (no Python in either) load the loop FMU, whose
    shim starts Python, whose master loads the inner FMUs, whose shims find Python running; both exit
    cleanly and leave no temporary folder.  The C host saves, serialises and restores the state midway."""
    import zipfile

    from fmpy import read_model_description

    from cosim_harness import bare_env, ecos_cli_run, loop_fmu_ssp

    fmu, h, ours = short_loop_fmu
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path / "c_host"
    subprocess.run([cc, "-O1", "-o", str(exe), str(ROOT / "tests" / "c_host.c"), "-ldl"], check=True, timeout=120)
    md = read_model_description(str(fmu))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    zipfile.ZipFile(fmu).extractall(tmp_path / "unzipped")
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    env = dict(bare_env(), TMPDIR=str(scratch))
    r = subprocess.run([str(exe), str(tmp_path / "unzipped"), md.coSimulation.modelIdentifier, md.guid, repr(h), "50"]
                       + [str(v.valueReference) for v in outs], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    assert rows.shape == (51, len(outs) + 1)
    for j, v in enumerate(outs):
        assert np.array_equal(rows[:, j + 1], ours[v.name]), v.name        # bit for bit
    assert list(scratch.iterdir()) == []
    one = loop_fmu_ssp(fmu, tmp_path / "one.ssp", h, 0.5)
    (tmp_path / "ecos").mkdir()
    cli = ecos_cli_run(one, h, 0.5, tmp_path / "ecos")        # raises unless ecos exits with 0
    n = len(cli["time"])
    assert n >= 50
    for v in outs:
        assert np.max(np.abs(cli[f"loop.{v.name}"] - ours[v.name][:n])) <= 5.1e-7 * max(1, np.max(np.abs(ours[v.name])))


def test_loop_fmu_steps_by_whole_multiples_only(short_loop_fmu, tmp_path):
    """A communication step of 5 base steps gives every 5th row of our run; 1.5 base steps is an FMI error
    that names the step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from aicosim.fmi import LogSink
    from cosim_harness import fmpy_steps

    fmu, h, ours = short_loop_fmu
    got = fmpy_steps(fmu, 0.5, h, tmp_path, every=5)
    for name, values in got.items():
        assert np.array_equal(values, ours[name][::5]), name
    md = read_model_description(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp_path / "u")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="loop")
    sink = LogSink()
    s.instantiate(callbacks=sink.callbacks, loggingOn=True)
    s.setupExperiment(startTime=0.0, stopTime=0.5)
    s.enterInitializationMode()
    s.exitInitializationMode()
    with pytest.raises(Exception):
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * h)
    said = " ".join(t for _n, st, _c, t in sink.messages if st >= 3)
    assert f"communication step {1.5 * h!r} s is not a whole multiple of the loop's base step {h!r} s" in said
    s.terminate()
    s.freeInstance()
    # a bad parameter fails initialisation with the inner FMU's words
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(tmp_path / "u"), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="loop2")
    sink = LogSink()
    s.instantiate(callbacks=sink.callbacks, loggingOn=True)
    s.setupExperiment(startTime=0.0, stopTime=0.5)
    s.setInteger([next(v.valueReference for v in md.modelVariables if v.name == "honn.order")], [0])
    s.enterInitializationMode()
    with pytest.raises(Exception):
        s.exitInitializationMode()
    said = " ".join(t for _n, st, _c, t in sink.messages if st >= 3)
    assert "initialisation failed" in said and "honn" in said and "order = 0" in said, said


def test_loop_fmu_rolls_back(short_loop_fmu, tmp_path):
    """fmi2GetFMUstate at step 10, on to step 30, fmi2SetFMUstate: steps 11..30 again give the same outputs
    (our run's, bit for bit); a state is also restored from its serialised bytes."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu, h, ours = short_loop_fmu
    md = read_model_description(str(fmu))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    outs = [v for v in md.modelVariables if v.causality == "output"]
    vrs = [v.valueReference for v in outs]
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp_path / "u")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="loop")
    s.instantiate()
    s.setupExperiment(startTime=0.0, stopTime=0.5)
    s.enterInitializationMode()
    s.exitInitializationMode()

    def run(k0, k1):
        rows = []
        for k in range(k0, k1):
            s.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            rows.append(s.getReal(vrs))
        return np.array(rows)

    run(0, 10)
    state = s.getFMUstate()
    data = s.serializeFMUstate(state)
    first = run(10, 30)
    s.setFMUstate(state)
    again = run(10, 30)
    restored = s.deSerializeFMUstate(data)
    s.setFMUstate(restored)
    third = run(10, 30)
    s.freeFMUstate(state)
    s.freeFMUstate(restored)
    expected = np.array([[ours[v.name][k] for v in outs] for k in range(11, 31)])
    assert np.array_equal(first, expected) and np.array_equal(again, expected) and np.array_equal(third, expected)
    s.terminate()
    s.freeInstance()


def test_loop_fmu_runs_its_own_master(short_loop_fmu, tmp_path):
    """The master the loop FMU runs is the copy in its resources, not this process's aicosim."""
    import sys

    from cosim_harness import fmpy_steps

    fmu, h, _ours = short_loop_fmu
    fmpy_steps(fmu, 0.1, h, tmp_path)
    masters = [m for name, m in sys.modules.items() if name.startswith("aicomaster_") and name.endswith(".stepping")]
    # one copy per master code in a process: the first loop FMU's unpacked resources (perhaps another test's)
    assert masters and all(Path(m.__file__).parent.parent.name == "resources"
                           and (Path(m.__file__).parent.parent / "aicosim_loop.json").is_file()
                           for m in masters), [m.__file__ for m in masters]


def test_export_command_makes_the_loop_fmu_and_on_request_the_container(built, capsys, tmp_path):
    from fmpy import read_model_description

    from aicosim.cli import main

    ssp = built[("tests", "chain")]
    assert main(["export", str(ssp), "-o", str(tmp_path / "a.fmu")]) == 0
    assert "our master inside, gauss-seidel" in capsys.readouterr().out
    md = read_model_description(str(tmp_path / "a.fmu"))
    assert md.coSimulation.modelIdentifier == "chain" and "Gauss-Seidel" in md.description
    assert main(["export", str(ssp), "--container", "-o", str(tmp_path / "b.fmu")]) == 0
    assert "fmpy container, Jacobi" in capsys.readouterr().out
    assert read_model_description(str(tmp_path / "b.fmu")).coSimulation.modelIdentifier == "container_fmu"
    # bad input: exit 2, a message, nothing written
    for args, words in ((["--container", "--algorithm", "gauss-seidel"], "--container steps the loop Jacobi only"),
                        (["--step-size", "0.003"], "does not divide"),
                        (["--set", "nope.k=1"], "nope")):
        assert main(["export", str(ssp), "-o", str(tmp_path / "c.fmu"), *args]) == 2
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, err
        assert not (tmp_path / "c.fmu").exists()
    assert main(["export", str(tmp_path / "missing.ssp"), "-o", str(tmp_path / "c.fmu")]) == 2
    assert "missing.ssp" in capsys.readouterr().err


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


def test_every_fmu_runs_in_a_bare_environment_like_here(bare_venv, project_build, short_loop_fmu, tmp_path):
    from fmpy import read_model_description, simulate_fmu

    copies = []
    for name, fmu in sorted(project_build.fmus.items()):
        dst = tmp_path / f"{name}.fmu"
        shutil.copy(fmu, dst)
        copies.append(str(dst))
    loop_fmu = tmp_path / "honn_dcmotor_loop.fmu"      # the loop FMU: its master runs without aicosim
    shutil.copy(short_loop_fmu[0], loop_fmu)
    copies.append(str(loop_fmu))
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
