"""Run a built .ssp in an independent importer (libcosim) and compare with our master.

libcosim (libcosimpy) is the reference: an independent C++ SSP importer whose
fixed-step algorithm is Jacobi with decimation.  The comparison is generic:
every variable our master records by default (every connector of the SSD) is
recorded in libcosim too and compared sample for sample over libcosim's time
grid (a component with a step-size hint is sampled only at its own steps).

Known libcosim behaviours handled here, not in the loops:

* all times are int64 nanoseconds (a float step size of 1e-3 becomes 0);
* its Python helper for time-series samples trims the result by counting
  zero step numbers, which drops a real sample at step 0 (or the last one);
  we call the C function ourselves and use the count it returns;
* only the first parameter set of each component is applied, and there is
  no way to choose a variant: a variant (``--variant``) is compared by giving
  libcosim (and ecos) a copy of the SSP in which the variant's values are the
  components' own parameter sets (:func:`variant_ssp`), while our master runs
  the original SSP with ``variant=``;
* its default time-series observer keeps only the last 10,000 samples
  (measured: a 20,000-step run returned steps 10,001..20,000); the observer
  is created with a buffer for the whole run;
* the real error text of a failed call is in ``get_last_error_message()``.

Neither libcosim nor ecos converts units (measured: a connection from 90 deg to
an input in rad with a transformation factor 2, offset 0.1 delivers 180.1 in
both, pi + 0.1 in ours, as SSP 1.0 says).  The loops compared here declare no
units, so nothing depends on it; ``tests/test_units.py`` checks the conversions
in our master and in the exported FMU.

What is asserted, per importer (the README states the same):

* libcosim: every recorded connector (inputs and outputs), every sample of
  libcosim's time grid, equal to our Jacobi run (integer-nanosecond clock,
  slow outputs published when their interval ends) within ``rtol`` relative to
  ``max(1, |column|)``; the tests use 1e-9;
* ecos (ecospy): every connector output at every tick, and every connector
  input one tick later (see below), equal within ``rtol`` to our Jacobi run
  with ecos's clock and decimation; the tests use 1e-9;
* the exported container FMU (``aicosim export --container``) run by fmpy:
  every container output at every output point, with as many rows as our run,
  within ``rtol`` (1e-9 in the tests), against our Jacobi run;
* the loop FMU (the default ``aicosim export``: our master inside one FMU) run
  by fmpy, libcosim and ecos (:func:`compare_with_loop_fmu`): every output at
  every tick, with as many rows as our run, against our default Gauss-Seidel
  run (``aicosim run``) within ``rtol`` (1e-12 in the tests).

Compared runs are whole default runs or their first :data:`LONG_STEPS` base
steps, whichever is shorter (:func:`compared_stop`).
"""
from __future__ import annotations

import zipfile
from contextlib import contextmanager
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from pathlib import Path

import numpy as np

#: compared runs: the whole default run, or this many base steps if that is shorter
LONG_STEPS = 20_000


def compared_stop(system) -> float:
    """Stop time of a compared run: the default run or LONG_STEPS base steps, whichever is shorter."""
    n = round((system.stop_time - system.start_time) / system.step_size)
    return system.start_time + min(n, LONG_STEPS) * system.step_size


def _value_element(value) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        return "Real", repr(value)
    return "String", str(value)


def variant_ssp(ssp: Path, variant: str, out: Path) -> Path:
    """A copy of ``ssp`` whose parameter sets hold the values of ``variant`` (for importers that
    cannot choose one).

    Every component the variant sets gets one inline parameter set named
    ``default`` with all its values (the SSD's, its ``.ssv`` files' and the
    variant's, as our loader resolved them); the other components are unchanged.
    """
    from lxml import etree

    from aicosim.loading import NS, load_system

    with load_system(ssp, variant=variant) as system:
        touched = {}
        for c in system.components:
            if any(origin.startswith(f"{system.path}: variants/") for _v, origin in c.values.values()):
                touched[c.name] = dict(c.values)
    with zipfile.ZipFile(ssp) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    root = etree.fromstring(members["SystemStructure.ssd"])
    ssd, ssv = "{%s}" % NS["ssd"], "{%s}" % NS["ssv"]
    for comp in root.iter(ssd + "Component"):
        values = touched.get(comp.get("name"))
        if values is None:
            continue
        for old in comp.findall(ssd + "ParameterBindings"):
            comp.remove(old)
        bindings = etree.Element(ssd + "ParameterBindings")
        # ssd:ParameterBindings comes after ssd:Connectors (and before annotations) in the schema
        connectors = comp.find(ssd + "Connectors")
        comp.insert(0 if connectors is None else comp.index(connectors) + 1, bindings)
        pv = etree.SubElement(etree.SubElement(bindings, ssd + "ParameterBinding"), ssd + "ParameterValues")
        ps = etree.SubElement(pv, ssv + "ParameterSet", version="1.0", name="default")
        params = etree.SubElement(ps, ssv + "Parameters")
        for name, (value, _origin) in values.items():
            typ, text = _value_element(value)
            etree.SubElement(etree.SubElement(params, ssv + "Parameter", name=name), ssv + typ, value=text)
    members["SystemStructure.ssd"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return out


def libcosim_run(ssp: Path, step: float, stop: float, variables: list[tuple[str, str]]):
    """Run ``ssp`` in libcosim; return {"comp.var": (steps, values)}."""
    from libcosimpy._internal import get_last_error_message, libcosimc, wrap_function
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    if ex is None:
        raise RuntimeError(f"libcosim cannot load {ssp}: {get_last_error_message()}")
    n_steps = int(round(stop / step))
    # the default time-series observer keeps only the last 10,000 samples: size it for the whole run
    obs = CosimObserver.create_time_series(buffer_size=n_steps + 2)
    ex.add_observer(obs)
    refs = {}
    for comp, var in variables:
        idx = ex.slave_index_from_instance_name(comp)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        obs.start_time_series(idx, vr, CosimVariableType.REAL)
        refs[f"{comp}.{var}"] = (idx, vr)
    if not ex.simulate_until(n_steps * step_ns):
        raise RuntimeError(f"libcosim failed: {get_last_error_message()}")
    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples", restype=c_int64,
                        argtypes=[type(obs.ptr()), c_int, c_uint32, c_int64, c_size_t,
                                  POINTER(c_double), POINTER(c_int64), POINTER(c_int64)])
    out = {}
    cap = n_steps + 2
    for name, (idx, vr) in refs.items():
        values = (c_double * cap)()
        steps = (c_int64 * cap)()
        times = (c_int64 * cap)()
        n = get(obs.ptr(), idx, vr, 0, cap, values, steps, times)
        if n < 0:
            raise RuntimeError(f"libcosim samples of {name}: {get_last_error_message()}")
        out[name] = (np.array(steps[:n]), np.array(values[:n]))
    return out


def compare(ours: np.ndarray, theirs: dict, rtol: float = 1e-12, shift: dict | None = None) -> dict[str, float]:
    """Largest difference per column, relative to the column's magnitude; asserts <= rtol.

    ``ours`` is our master's result in Jacobi mode; row i is tick i.
    ``shift[name] = s`` compares their sample at step k with our row k + s
    (their samples whose row k + s does not exist are dropped).
    """
    worst = {}
    for name, (steps, values) in theirs.items():
        s = (shift or {}).get(name, 0)
        if s:
            keep = steps + s < len(ours)
            steps, values = steps[keep] + s, values[keep]
        assert steps.size > 0, f"the importer recorded no samples of {name}"
        mine = ours[name][steps]
        scale = max(1.0, float(np.max(np.abs(mine))), float(np.max(np.abs(values))))
        diff = float(np.max(np.abs(mine - values))) / scale
        worst[name] = diff
        assert diff <= rtol, (f"{name}: libcosim and aicosim differ by {diff:.3g} (relative); first "
                              f"mismatch at step {int(steps[np.argmax(np.abs(mine - values))])}")
    return worst


def compare_with_libcosim(ssp: Path, rtol: float = 1e-12, stop_time: float | None = None,
                          variant: str | None = None, workdir: Path | None = None, importers=None):
    """Run ``ssp`` in our master (Jacobi) and in libcosim; compare every recorded connector.

    ``stop_time=None``: the compared run (:func:`compared_stop`).  A
    ``variant`` needs a ``workdir`` for libcosim's copy of the SSP.
    ``importers``: an :class:`Importers` process that runs libcosim while this
    process runs our master.
    """
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, variant=variant) as system:
        stop_time = compared_stop(system) if stop_time is None else stop_time
        with Execution(system, algorithm="jacobi", stop_time=stop_time) as ex:
            variables = [tuple(n.split(".", 1)) for n in ex.record_names]
            theirs = _run("libcosim", importers, ssp=ssp, step=ex.h, stop=ex.stop, variables=variables,
                          variant=variant, workdir=workdir)
            ex.advance()
            ours = ex.result()
    theirs = theirs()
    for name, (steps, _v) in theirs.items():    # the whole run: first and last tick sampled
        assert steps.size and steps[0] == 0 and steps[-1] == len(ours) - 1, \
            f"{name}: libcosim sampled steps {steps[:1]}..{steps[-1:]}, our run has {len(ours)} rows"
    return compare(ours, theirs, rtol)


def _libcosim_job(ssp, step, stop, variables, variant=None, workdir=None):
    if variant is not None:
        ssp = variant_ssp(Path(ssp), variant, Path(workdir) / f"{variant}.ssp")
    return libcosim_run(Path(ssp), step, stop, [tuple(v) for v in variables])


# ------------------------------------------------------------------- ecos
#
# ecos (the ``ecospy`` wheel) is a second independent C++ SSP importer.  Known
# behaviours handled here:
#
# * it applies parameter sets only on request, by name; every parameter set
#   in our SSDs is therefore named "default" (tests/test_exchange.py checks it);
# * a slow component's outputs are visible right after it steps, not when its
#   interval ends as in libcosim: compare with our Jacobi run with
#   ``slow_outputs="start"`` (identical for single-rate loops);
# * its time is a float sum, t_k+1 = t_k + h (libcosim's and ours come from an
#   integer tick): an FMU sees times that differ in the last bits, which a
#   sensitive loop (Newton-Raphson decisions, an unstable plant) amplifies;
#   compare with our Jacobi run with ``clock="accumulate"``;
# * its parallel stepping (the default) crashes at exit with Python FMUs
#   (heap corruption when the interpreter is finalised while its worker threads
#   still hold thread states); the command-line run uses ``--noParallel``;
# * inputs are reported after the transfer that follows a step (the value for
#   the next step), where we (and libcosim) record the value used in the step
#   just taken: ecos's input at tick k is compared with our row k + 1 (its
#   last sample has no counterpart);
# * its command-line tool writes CSV with six decimals (``%f``), so the 1e-9
#   comparison goes through ecospy's library (the same engine, in process),
#   and the command-line run - the C/C++ host, with nothing preloaded and no
#   Python on PATH (our FMUs' shim loads the Python that built them) - is
#   compared to the CSV's precision.
# * the command-line host can abort at exit ("corrupted double-linked list" in
#   OpenBLAS's thread shutdown, after the FMU libraries are unloaded; seen on
#   gdnn_ex2_map, depends on heap layout): it runs with OPENBLAS_NUM_THREADS=1.


#: what ecos left in its private TMPDIRs (names), for the test that it honours TMPDIR
ECOS_UNPACKED: list[str] = []


@contextmanager
def ecos_tmpdir():
    """A private TMPDIR for ecos, removed afterwards.

    ecos unpacks every SSP it loads into ``$TMPDIR/ecos_ssp_<uuid>`` and never removes it
    (measured: 1418 such folders, 5.6 MB each, were left in /tmp by one day of test runs);
    its C++ code reads TMPDIR when it unpacks, so the variable is set around the run.
    """
    import os
    import shutil
    import tempfile

    d = tempfile.mkdtemp(prefix="ecos_tmp.")
    old = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = d
    try:
        yield d
    finally:
        ECOS_UNPACKED.extend(os.listdir(d))
        if old is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old
        shutil.rmtree(d, ignore_errors=True)


def ecos_run(ssp: Path, step: float, stop: float, variables: list[tuple[str, str]]):
    """Run ``ssp`` through ecospy (in process, unpacking into a private TMPDIR);
    return {"comp.var": values at ticks 0..N}."""
    with ecos_tmpdir():
        return _ecos_run(ssp, step, stop, variables)


def _ecos_run(ssp: Path, step: float, stop: float, variables: list[tuple[str, str]]):
    from ecospy.EcosSimulation import EcosSimulation

    from ctypes import byref

    n_steps = int(round(stop / step))
    sim = EcosSimulation(ssp_path=str(ssp), step_size=step)
    try:
        sim.init(parameter_set="default")
        names = [f"{c}::{v}".encode() for c, v in variables]
        out = np.empty((n_steps + 1, len(names)))
        # EcosSimulation.get_real's own C call with the identifiers encoded once (it encodes
        # and allocates per call: most of the comparison's time on loops with many connectors)
        get, handle, val = sim._get_real, sim.sim, c_double()
        ref = byref(val)

        def row(k):
            for j, n in enumerate(names):
                if not get(handle, n, ref):
                    raise RuntimeError(f"ecos get_real {n.decode()}: {sim.get_real(n.decode())}")
                out[k, j] = val.value

        row(0)
        for k in range(1, n_steps + 1):
            sim.step()
            row(k)
        sim.terminate()
    finally:
        sim.free()
    return {f"{c}.{v}": (np.arange(n_steps + 1), out[:, j]) for j, (c, v) in enumerate(variables)}


def ecos_binary() -> Path:
    import ecospy

    exe = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not exe.stat().st_mode & 0o111:
        exe.chmod(exe.stat().st_mode | 0o755)
    return exe


def libpython() -> str:
    import os
    import sysconfig

    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))


def ssp_fmus_have_shim(ssp: Path) -> bool:
    """True if every FMU in ``ssp`` carries aicosim's shim (``<model>_pythonfmu.so`` beside ``<model>.so``)."""
    import io
    import zipfile

    with zipfile.ZipFile(ssp) as z:
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
        for n in fmus:
            with zipfile.ZipFile(io.BytesIO(z.read(n))) as f:
                if not any(m.endswith("_pythonfmu.so") for m in f.namelist()):
                    return False
    return bool(fmus)


def bare_env() -> dict[str, str]:
    """An environment with no Python in it: no LD_PRELOAD, LD_LIBRARY_PATH, PYTHON*, nor our venv on PATH."""
    import os

    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "LD_LIBRARY_PATH", "VIRTUAL_ENV") and not k.startswith("PYTHON")}
    env["PATH"] = "/usr/bin:/bin"
    return env


def ecos_cli_run(ssp: Path, step: float, stop: float, workdir: Path) -> np.ndarray:
    """Run the ecos command-line tool (a C++ host) on ``ssp``; return its CSV as a structured array.

    Nothing is preloaded and no Python is on PATH: our FMUs' shim finds Python itself.  Only FMUs
    built without a C compiler (pythonfmu's own binary) get the old fallback: libpython preloaded
    and this Python first on PATH.
    """
    import os
    import sys

    env = bare_env()
    shim = ssp_fmus_have_shim(ssp)
    if not shim:
        env.update(LD_PRELOAD=libpython(), PATH=os.path.dirname(sys.executable) + os.pathsep + env["PATH"])
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cmd = [str(ecos_binary()), "simulate", "--path", str(ssp), "--stopTime", repr(stop), "--stepSize", repr(step),
           "--parameterSet", "default", "--logLevel", "info", "--noParallel"]
    import subprocess

    with ecos_tmpdir() as tmp:                  # ecos leaves its unpacked SSP behind
        env["TMPDIR"] = tmp
        r = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True, timeout=600)
    # Without the shim, a crash *after* ecos wrote its CSV is pythonfmu 0.7's exit-time double
    # destruction (the library destructor assigns to a static shared_ptr already destroyed by the
    # exit handlers; see docs/using-the-fmus.md): the run itself is complete, so its CSV is
    # compared.  The shim resets that pointer first, so with it ecos must exit cleanly.
    finished = "Wrote CSV data to file" in r.stdout
    if r.returncode != 0 and (shim or not finished):
        raise RuntimeError(f"ecos failed ({r.returncode}): {r.stdout[-2000:]} {r.stderr[-2000:]}")
    csvs = sorted(workdir.glob("*.csv"))
    if not csvs:
        raise RuntimeError(f"ecos wrote no CSV: {r.stdout[-2000:]}")
    raw = np.genfromtxt(csvs[-1], delimiter=",", names=True, dtype=float, deletechars="")
    names = {n: n.strip().replace("::", ".").replace("[REAL]", "") for n in raw.dtype.names}
    out = {names[n]: raw[n] for n in raw.dtype.names}
    return out


def compare_with_ecos(ssp: Path, stop_time: float | None = None, rtol: float = 1e-9,
                      variant: str | None = None, workdir: Path | None = None, importers=None):
    """Our Jacobi (ecos's clock and decimation) against ecospy: every connector output at every tick,
    every connector input one tick later (see above); returns (worst differences, our result).

    ``stop_time=None``: the compared run (:func:`compared_stop`).  A
    ``variant`` needs a ``workdir`` for ecos's copy of the SSP.
    """
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, variant=variant) as system:
        stop_time = compared_stop(system) if stop_time is None else stop_time
        outputs = [f"{c.name}.{n}" for c in system.components for n, k in c.connectors.items()
                   if k == "output" and c.variables[n].type == "Real"]
        inputs = [f"{c.name}.{n}" for c in system.components for n, k in c.connectors.items()
                  if k == "input" and c.variables[n].type == "Real"]
        with Execution(system, algorithm="jacobi", stop_time=stop_time, record=outputs + inputs,
                       slow_outputs="start", clock="accumulate") as ex:
            theirs = _run("ecos", importers, ssp=ssp, step=ex.h, stop=ex.stop,
                          variables=[tuple(n.split(".", 1)) for n in outputs + inputs], variant=variant,
                          workdir=workdir)
            ex.advance()
            ours = ex.result()
    theirs = theirs()
    assert all(len(v) == len(ours) for _s, v in theirs.values()), "ecos's row count differs from ours"
    return compare(ours, theirs, rtol, shift={n: 1 for n in inputs}), ours


def _ecos_job(ssp, step, stop, variables, variant=None, workdir=None):
    if variant is not None:
        ssp = variant_ssp(Path(ssp), variant, Path(workdir) / f"{variant}.ssp")
    return ecos_run(Path(ssp), step, stop, [tuple(v) for v in variables])


def compare_with_export(ssp: Path, workdir: Path, stop_time: float | None = None, rtol: float = 1e-9,
                        variant: str | None = None, importers=None):
    """Export the loop as one container FMU, check it validates, run it in fmpy and compare every
    container output with our Jacobi run of the loop; returns the worst differences.

    Known differences of fmpy's container, handled here: it steps its components at
    ``t = k*h`` with a step size of exactly ``h`` (measured with TestCounter: every t_last is
    k*h, every h_last is h), compared with our ``clock="container"`` run (with ``clock="float"``,
    fmpy's own step sizes ``(k+1)*h - k*h``, honn_scalar's Newton-Raphson decisions part at step
    4167 of 20,000: measured); a slow component steps by its ``decimation`` parameter and
    publishes right after it steps (``slow_outputs="start"``).  Linear transformations and unit
    conversions run through the LinearTransform FMU without delay (``aicosim/exporting.py``), so
    the Jacobi semantics are the loop's.
    """
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, variant=variant) as system:
        stop = compared_stop(system) if stop_time is None else stop_time
        multirate = any(c.step_hint for c in system.components)
        theirs = _run("fmu", importers, ssp=ssp, variant=variant, stop=stop, workdir=workdir)
        with Execution(system, algorithm="jacobi", stop_time=stop, clock="container",
                       slow_outputs="start" if multirate else "end") as ex:
            ex.advance()
            ours = ex.result()
    problems, theirs = theirs()
    assert problems == [], problems
    assert len(theirs) == len(ours), f"the exported FMU gave {len(theirs)} rows, our run {len(ours)}"
    names = theirs.dtype.names[1:]
    assert names and set(names) <= set(ours.dtype.names), names
    steps = np.arange(len(ours))
    return compare(ours, {n: (steps, theirs[n]) for n in names}, rtol)


def _fmu_job(ssp, variant, stop, workdir):
    """Export (with the variant's values), validate, run in fmpy: (validation messages, result)."""
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from aicosim.exporting import export_container
    from aicosim.loading import load_system

    with load_system(Path(ssp), variant=variant) as system:
        out = Path(workdir) / f"{system.name}{'_' + variant if variant else ''}.fmu"
        export_container(system, out, stop_time=stop)
        step = system.step_size
    return validate_fmu(str(out)), simulate_fmu(str(out), stop_time=stop, output_interval=step)


# ------------------------------------------------------------ the loop FMU
#
# ``aicosim export LOOP`` (default) makes the loop FMU: our master inside one pythonfmu FMU
# (aicosim/loopfmu.py).  Its outputs must equal ``aicosim run LOOP`` (Gauss-Seidel, integer-ns
# clock) in every host, whatever the host's own clock: it steps its inner FMUs on its own clock
# and only checks that the host's time is the one it has reached.  libcosim and ecos take SSPs,
# so they get a one-component SSP holding the loop FMU (:func:`loop_fmu_ssp`).


def loop_fmu_ssp(fmu: Path, out: Path, step: float, stop: float) -> Path:
    """A one-component SSP (component ``loop``) holding the loop FMU ``fmu``, every output a connector."""
    from fmpy import read_model_description

    from aicosim.ssdwrite import Comp, ssd_text

    md = read_model_description(str(fmu))
    model = md.coSimulation.modelIdentifier
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    with zipfile.ZipFile(out, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd_text(md.modelName, [Comp("loop", model, [], outs)], [],
                                                    stop=stop, step=step))
        zf.write(fmu, f"resources/{model}.fmu")
    return out


def fmpy_steps(fmu: Path, stop: float, step: float, workdir: Path, every: int = 1) -> dict:
    """Run ``fmu`` with fmpy's FMU2Slave (times ``k * H``, ``H = every * step``); {output: values}.

    A step that fails ends the run: the rows before it are returned (as ``aicosim run`` keeps them).
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    unzipped = extract(str(fmu), unzipdir=str(Path(workdir) / f"{Path(fmu).stem}_fmpy"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="loop")
    s.instantiate()
    n = int(round(stop / (every * step)))
    rows = np.empty((n + 1, len(outs)))
    try:
        s.setupExperiment(startTime=0.0, stopTime=stop)
        s.enterInitializationMode()
        s.exitInitializationMode()
        vrs, h = [v.valueReference for v in outs], every * step
        rows[0] = s.getReal(vrs)
        for k in range(n):
            try:
                s.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            except Exception:  # noqa: BLE001 - fmpy raises a plain Exception on fmi2Discard/fmi2Error
                rows = rows[:k + 1]
                break
            rows[k + 1] = s.getReal(vrs)
        s.terminate()
    finally:
        s.freeInstance()
    return {v.name: rows[:, j] for j, v in enumerate(outs)}


def compare_with_loop_fmu(ssp: Path, workdir: Path, hosts=("fmpy",), stop_time: float | None = None,
                          rtol: float = 1e-12, variant: str | None = None, importers=None):
    """Export the loop FMU (the default export), check it validates, run it in each host and compare
    every output with our default run (``aicosim run``: Gauss-Seidel, integer-ns clock) over the whole
    default run (or ``stop_time``); returns {host: worst differences}.

    Hosts: ``fmpy`` (FMU2Slave), ``libcosim`` (libcosimpy) and ``ecos`` (ecospy) with the loop FMU in
    a one-component SSP (:func:`loop_fmu_ssp`).  Every host must give one row per tick.
    A run that fails (a loop that diverges, as ``aicosim run lnt_ex1_arm`` does at 20.5 s) must fail in the
    loop FMU at the same step, with the same rows before it.
    """
    from aicosim.errors import SimulationError
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, variant=variant) as system:
        stop = system.stop_time if stop_time is None else stop_time
        outputs = [f"{c.name}.{n}" for c in system.components for n, k in c.connectors.items()
                   if k == "output" and c.variables[n].type == "Real"]
        theirs = _run("loop", importers, ssp=ssp, variant=variant, stop=stop, workdir=workdir, hosts=list(hosts))
        with Execution(system, stop_time=stop) as ex:     # aicosim run's defaults
            try:
                ex.advance()
                ours = ex.result()
            except SimulationError as e:                  # a loop that diverges: the rows before
                ours = e.result
    problems, results = theirs()
    assert problems == [], problems
    assert set(results) == set(hosts)
    worst = {}
    steps = np.arange(len(ours))
    for host, res in results.items():
        assert set(res) == set(outputs), f"{host}: the loop FMU's outputs are not the loop's connector outputs"
        assert all(len(v) == len(ours) for v in res.values()), f"{host}: row count differs from ours ({len(ours)})"
        worst[host] = compare(ours, {n: (steps, v) for n, v in res.items()}, rtol)
    return worst


def _loop_job(ssp, variant, stop, workdir, hosts):
    """Export the default loop FMU (with the variant's values), validate, run it in each host."""
    from fmpy.validation import validate_fmu

    from aicosim.exporting import export_loop
    from aicosim.loading import load_system

    with load_system(Path(ssp), variant=variant) as system:
        fmu = Path(workdir) / f"{system.name}{'_' + variant if variant else ''}_loop.fmu"
        export_loop(system, fmu)
        step = system.step_size
    problems, out = validate_fmu(str(fmu)), {}
    if "fmpy" in hosts:
        out["fmpy"] = fmpy_steps(fmu, stop, step, Path(workdir))
    if "libcosim" in hosts or "ecos" in hosts:
        from fmpy import read_model_description

        names = [v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]
        one = loop_fmu_ssp(fmu, fmu.with_suffix(".ssp"), step, stop)
        for host, run in (("libcosim", libcosim_run), ("ecos", ecos_run)):
            if host in hosts:
                got = run(one, step, stop, [("loop", n) for n in names])
                out[host] = {n: got[f"loop.{n}"][1] for n in names}
    return problems, out


# --------------------------------------------------------- a second process
_JOBS = {"libcosim": _libcosim_job, "ecos": _ecos_job, "fmu": _fmu_job, "loop": _loop_job}


def _run(kind: str, importers, **kw):
    """Start an importer job (in ``importers``' process if given); returns a function giving its result.

    Without a second process the job runs when its result is asked for, after our run.
    """
    if importers is None:
        return lambda: _JOBS[kind](**kw)
    return importers.submit(kind, **kw)


class Importers:
    """A second Python process that runs importer jobs while this process runs our master.

    Each comparison is two independent, single-threaded runs of the same FMUs
    (every FMI call holds the GIL, so the two cannot share a process): in two
    processes on two cores a comparison takes the longer of the two runs
    instead of their sum.  Requests go as JSON lines to the worker's stdin,
    results come back as pickles in the job's ``workdir`` (announced on a
    private pipe, so whatever an importer prints cannot disturb it); the worker
    leaves with ``os._exit`` (pythonfmu's exit-time defect).  Jobs run in the
    order submitted, one at a time.
    """

    def __init__(self):
        import os
        import subprocess
        import sys

        self._r, w = os.pipe()
        env = dict(os.environ)
        here = str(Path(__file__).resolve().parent)
        env["PYTHONPATH"] = os.pathsep.join([here, str(Path(here).parent)]
                                            + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        self._proc = subprocess.Popen(
            [sys.executable, "-c", f"import cosim_harness; cosim_harness._worker({w})"],
            stdin=subprocess.PIPE, stdout=2, pass_fds=(w,), env=env, text=True)
        os.close(w)
        self._replies = os.fdopen(self._r, "r")
        self._n = 0
        self._done: dict[int, dict] = {}

    def submit(self, kind: str, **kw):
        import json

        self._n += 1
        ticket = self._n
        kw = {k: (str(v) if isinstance(v, Path) else v) for k, v in kw.items()}
        self._proc.stdin.write(json.dumps({"id": ticket, "kind": kind, "kw": kw}) + "\n")
        self._proc.stdin.flush()
        return lambda: self._result(ticket)

    def _result(self, ticket: int):
        import json
        import os
        import pickle

        while ticket not in self._done:
            line = self._replies.readline()
            if not line:
                raise RuntimeError(f"the importer process ended (exit status {self._proc.wait()})")
            msg = json.loads(line)
            self._done[msg["id"]] = msg
        msg = self._done.pop(ticket)
        if "error" in msg:
            raise RuntimeError("importer job failed in the second process:\n" + msg["error"])
        with open(msg["file"], "rb") as f:
            data = pickle.load(f)
        os.remove(msg["file"])
        return data

    def close(self) -> None:
        import subprocess

        try:
            self._proc.stdin.close()
            self._proc.wait(timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            self._proc.kill()
            self._proc.wait()
        self._replies.close()


def _worker(fd: int) -> None:
    """The second process of :class:`Importers`."""
    import json
    import os
    import pickle
    import sys
    import tempfile
    import traceback

    from aicosim.fmi import exit_process

    replies = os.fdopen(fd, "w")
    for line in sys.stdin:
        req = json.loads(line)
        try:
            data = _JOBS[req["kind"]](**req["kw"])
            fdp, name = tempfile.mkstemp(suffix=".pkl", dir=req["kw"].get("workdir"))
            with os.fdopen(fdp, "wb") as f:
                pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
            reply = {"id": req["id"], "file": name}
        except Exception:  # noqa: BLE001 - the text goes back to the test
            reply = {"id": req["id"], "error": traceback.format_exc()}
        replies.write(json.dumps(reply) + "\n")
        replies.flush()
    exit_process(0)
