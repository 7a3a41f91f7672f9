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
* only the first parameter set of each component is applied, so variants
  (``--variant``) are not compared;
* the real error text of a failed call is in ``get_last_error_message()``.
"""
from __future__ import annotations

from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from pathlib import Path

import numpy as np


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
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    refs = {}
    for comp, var in variables:
        idx = ex.slave_index_from_instance_name(comp)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        obs.start_time_series(idx, vr, CosimVariableType.REAL)
        refs[f"{comp}.{var}"] = (idx, vr)
    n_steps = int(round(stop / step))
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


def compare(ours: np.ndarray, theirs: dict, rtol: float = 1e-12) -> dict[str, float]:
    """Largest difference per column, relative to the column's magnitude; asserts <= rtol.

    ``ours`` is our master's result in Jacobi mode; row i is tick i.
    """
    worst = {}
    for name, (steps, values) in theirs.items():
        assert steps.size > 0, f"libcosim recorded no samples of {name}"
        mine = ours[name][steps]
        scale = max(1.0, float(np.max(np.abs(mine))), float(np.max(np.abs(values))))
        diff = float(np.max(np.abs(mine - values))) / scale
        worst[name] = diff
        assert diff <= rtol, (f"{name}: libcosim and aicosim differ by {diff:.3g} (relative); first "
                              f"mismatch at step {int(steps[np.argmax(np.abs(mine - values))])}")
    return worst


def compare_with_libcosim(ssp: Path, rtol: float = 1e-12, stop_time: float | None = None):
    """Run ``ssp`` in our master (Jacobi) and in libcosim; compare every recorded connector."""
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system:
        with Execution(system, algorithm="jacobi", stop_time=stop_time) as ex:
            ex.advance()
            ours = ex.result()
            step, stop = ex.h, ex.stop
        variables = [tuple(n.split(".", 1)) for n in ours.dtype.names[1:]]
    theirs = libcosim_run(ssp, step, stop, variables)
    return compare(ours, theirs, rtol)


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
#   the next step), so only outputs are compared;
# * its command-line tool writes CSV with six decimals (``%f``), so the 1e-9
#   comparison goes through ecospy's library (the same engine, in process),
#   and the command-line run - the C/C++ host, with nothing preloaded and no
#   Python on PATH (our FMUs' shim loads the Python that built them) - is
#   compared to the CSV's precision.
# * the command-line host can abort at exit ("corrupted double-linked list" in
#   OpenBLAS's thread shutdown, after the FMU libraries are unloaded; seen on
#   gdnn_ex2_map, depends on heap layout): it runs with OPENBLAS_NUM_THREADS=1.


def ecos_run(ssp: Path, step: float, stop: float, variables: list[tuple[str, str]]):
    """Run ``ssp`` through ecospy (in process); return {"comp.var": values at ticks 0..N}."""
    from ecospy.EcosSimulation import EcosSimulation

    n_steps = int(round(stop / step))
    sim = EcosSimulation(ssp_path=str(ssp), step_size=step)
    try:
        sim.init(parameter_set="default")
        names = [f"{c}::{v}" for c, v in variables]
        out = np.empty((n_steps + 1, len(names)))
        out[0] = [sim.get_real(n) for n in names]
        for k in range(1, n_steps + 1):
            sim.step()
            out[k] = [sim.get_real(n) for n in names]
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


def compare_with_ecos(ssp: Path, stop_time: float | None = None, rtol: float = 1e-9):
    """Our Jacobi (ecos's decimation) against ecospy, every connector output; returns worst differences."""
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system:
        outputs = [f"{c.name}.{n}" for c in system.components for n, k in c.connectors.items()
                   if k == "output" and c.variables[n].type == "Real"]
        with Execution(system, algorithm="jacobi", stop_time=stop_time, record=outputs,
                       slow_outputs="start", clock="accumulate") as ex:
            ex.advance()
            ours = ex.result()
            step, stop = ex.h, ex.stop
    theirs = ecos_run(ssp, step, stop, [tuple(n.split(".", 1)) for n in outputs])
    return compare(ours, theirs, rtol), ours
