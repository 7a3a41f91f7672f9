"""``aicosim crosscheck``: our FMUs and three importers' results in the FMI cross-check layout.

The FMI cross-check (https://github.com/modelica/fmi-cross-check) shows conformance as a
vendor tree::

    DIR/fmus/2.0/cs/linux64/aicosim/<version>/<Model>/
        <Model>.fmu  <Model>_ref.csv  <Model>_ref.opt  [<Model>_in.csv]  ReadMe.txt
    DIR/results/2.0/cs/linux64/<importer>/<importer version>/aicosim/<version>/<Model>/
        passed | failed   <Model>_out.csv   ReadMe.txt

For every FMU, the experiment is ``STEPS`` communication steps of its default step
size from t = 0.  Each Real input is driven by a sine around its start value
(``_in.csv``, sampled on the step grid; an importer reads the input at the start of
each step, so a grid-sampled CSV and a connected source give the same values).  The
reference (``_ref.csv``, at most ``MAX_VARS`` outputs, as the rules ask) is our own
master's run of the FMU with its inputs connected to ``SineSource`` FMUs (Jacobi: the
sources are state outputs, so the FMU reads the value at the start of each step).
The amplitude is 0.5, else 0.1, else 0.02, else 0 (inputs held): a smaller one is
used when the model refuses the inputs (a workspace, a range) or when its run
depends on the last bits of time (checked by running the reference also with time
as a float sum, as ecos counts it: an adaptive controller driven unstable by the test
inputs amplifies them, and no importer can reproduce that).  The ReadMe says which.

Importers: **fmpy** (``simulate_fmu`` with the ``_in.csv``), **libcosim**
(libcosimpy, the SSP of the FMU and its sources) and the **ecos command-line tool**
(the same SSP, run with nothing preloaded and no Python on ``PATH``: a C++ host).
Each result is validated with fmpy's cross-check signal validation
(``fmpy.cross_check.validate_result``: the output must lie in a band around the
reference) and marked ``passed`` or ``failed``; an importer that is not installed is
skipped with a message.  ``python -m fmpy.cross_check.validate_vendor_repo DIR``
checks the tree.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aicosim.errors import UserError

STEPS = 200
MAX_VARS = 10
AMPLITUDE = 0.5
AMPLITUDES = (0.5, 0.1, 0.02)   # tried in turn (see reference)
IMPORTERS = ("fmpy", "libcosim", "ecos")


@dataclass
class Case:
    model: str
    fmu: Path
    step: float
    stop: float
    inputs: dict[str, float]          # Real input -> start value
    outputs: list[str]                # recorded: every Real output, then the <= MAX_VARS of the reference
    amplitude: float = AMPLITUDE


#: FMUs left out of the default tree, and why
NOT_CROSSCHECKED = {
    "LinearTransform": "not a model but the connection transformation of exported loops; its output is "
                       "evaluated when read, so an importer that reads outputs after setting the next "
                       "inputs (the ecos command-line tool) sees it one sample early; the export tests "
                       "check it where it is used",
}


def _version() -> str:
    from aicosim import __version__

    return __version__


def make_case(fmu: Path) -> Case:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    step = float(md.defaultExperiment.stepSize)
    inputs = {v.name: float(v.start or 0.0) for v in md.modelVariables
              if v.causality == "input" and v.type == "Real"}
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return Case(md.modelName, fmu, step, STEPS * step, inputs, outputs)


def _input_value(case: Case, i: int, start: float, t):
    """Input i: start + A sin(2 pi t / P + 0.7 i), P = half the run."""
    return start + case.amplitude * np.sin(2 * math.pi * t / (case.stop / 2) + 0.7 * i)


def input_table(case: Case) -> np.ndarray:
    t = np.arange(STEPS + 1) * case.step
    cols = [("time", t)] + [(n, _input_value(case, i, s, t)) for i, (n, s) in enumerate(case.inputs.items())]
    arr = np.zeros(len(t), dtype=[(n, float) for n, _ in cols])
    for n, v in cols:
        arr[n] = v
    return arr


def loop_folder(case: Case, folder: Path, sine_fmu: Path) -> Path:
    """An SSP folder: the FMU as ``model``, each Real input fed by its own SineSource."""
    from aicosim.ssdwrite import Comp, write_loop

    (folder / "resources").mkdir(parents=True, exist_ok=True)
    shutil.copy(case.fmu, folder / "resources" / f"{case.model}.fmu")
    comps = [Comp("model", case.model, inputs=list(case.inputs), outputs=case.outputs)]
    conns = []
    if case.inputs:
        if case.model != "SineSource":
            shutil.copy(sine_fmu, folder / "resources" / "SineSource.fmu")
        for i, (n, s) in enumerate(case.inputs.items()):
            comps.append(Comp(f"in{i}", "SineSource", outputs=["y"],
                              params={"offset": s, "a[1]": case.amplitude, "T[1]": case.stop / 2,
                                      "phi[1]": 0.7 * i}))
            conns.append((f"in{i}.y", f"model.{n}"))
    return write_loop(folder, "crosscheck", comps, conns, stop=case.stop, step=case.step)


def pack(folder: Path, ssp: Path) -> Path:
    with zipfile.ZipFile(ssp, "w") as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, str(p.relative_to(folder)))
    return ssp


def _table(names: list[str], columns: list[np.ndarray]) -> np.ndarray:
    arr = np.zeros(len(columns[0]), dtype=[(n, float) for n in names])
    for n, c in zip(names, columns):
        arr[n] = c
    return arr


class Sensitive(Exception):
    """The run depends on the last bits of time: importers cannot be expected to reproduce it."""


def reference(case: Case, ssp: Path) -> np.ndarray:
    """Our master's run; keeps the first ``MAX_VARS`` outputs an importer can resolve.

    An output whose magnitude stays below 1e-6 without being exactly zero (rounding noise
    such as a drift term of 1e-16) is left out: ecos's CSV has six decimals.  The run is
    repeated with time as a float sum (ecos's clock, and fmpy's inputs interpolated at such
    times); if the two differ by more than 1e-6 (an adaptive controller driven unstable by the
    test inputs amplifies the last bits), :class:`Sensitive` is raised and a smaller input
    amplitude is tried.
    """
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    runs = []
    for clock in ("nanoseconds", "accumulate"):
        with load_system(ssp) as system, Execution(system, algorithm="jacobi", clock=clock,
                                                   record=[f"model.{o}" for o in case.outputs]) as ex:
            ex.advance()
            runs.append(ex.result())
    res, other = runs
    keep = []
    for o in case.outputs:
        y = res[f"model.{o}"]
        peak = float(np.max(np.abs(y)))
        if not np.isfinite(peak) or 0.0 < peak < 1e-6:
            continue
        if np.max(np.abs(other[f"model.{o}"] - y)) > 1e-6 * max(1.0, peak):
            raise Sensitive(f"output {o} depends on the last bits of time")
        keep.append(o)
    case.outputs = keep[:MAX_VARS]
    return _table(["time"] + case.outputs, [res["time"]] + [res[f"model.{o}"] for o in case.outputs])


# ---------------------------------------------------------------- importers
def run_fmpy(case: Case, fmu: Path, inputs: np.ndarray | None) -> np.ndarray:
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fmu), start_time=0.0, stop_time=case.stop, step_size=case.step,
                       output_interval=case.step, input=inputs, output=case.outputs)
    return _table(["time"] + case.outputs, [res["time"]] + [res[o] for o in case.outputs])


def run_libcosim(case: Case, ssp: Path) -> np.ndarray:
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy._internal import get_last_error_message, libcosimc, wrap_function
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(case.step * 1e9))       # libcosim's time is int64 nanoseconds
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    if ex is None:
        raise RuntimeError(f"libcosim cannot load the SSP: {get_last_error_message()}")
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    idx = ex.slave_index_from_instance_name("model")
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    for o in case.outputs:
        obs.start_time_series(idx, vrs[o], CosimVariableType.REAL)
    if not ex.simulate_until(STEPS * step_ns):
        raise RuntimeError(f"libcosim failed: {get_last_error_message()}")
    # libcosimpy's own sample reader trims by counting zero step numbers (drops step 0): call the C function
    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples", restype=c_int64,
                        argtypes=[type(obs.ptr()), c_int, c_uint32, c_int64, c_size_t,
                                  POINTER(c_double), POINTER(c_int64), POINTER(c_int64)])
    cols, time = [], None
    cap = STEPS + 2
    for o in case.outputs:
        values, steps, times = (c_double * cap)(), (c_int64 * cap)(), (c_int64 * cap)()
        n = get(obs.ptr(), idx, vrs[o], 0, cap, values, steps, times)
        if n < 0:
            raise RuntimeError(f"libcosim samples of {o}: {get_last_error_message()}")
        cols.append(np.array(values[:n]))
        time = np.array(times[:n]) * 1e-9
    return _table(["time"] + case.outputs, [time] + cols)


def ecos_executable() -> Path:
    import ecospy

    exe = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if not os.access(exe, os.X_OK):
        exe.chmod(exe.stat().st_mode | 0o755)
    return exe


def bare_environment() -> dict[str, str]:
    """No LD_PRELOAD, LD_LIBRARY_PATH, PYTHON* variables, and no Python on PATH: a plain C/C++ host's."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "LD_LIBRARY_PATH", "VIRTUAL_ENV") and not k.startswith("PYTHON")}
    env["PATH"] = "/usr/bin:/bin"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def run_ecos(case: Case, ssp: Path, work: Path) -> np.ndarray:
    work.mkdir(parents=True, exist_ok=True)
    # the command-line tool drops the last sample: run one step longer and cut
    cmd = [str(ecos_executable()), "simulate", "--path", str(ssp), "--stopTime", repr(case.stop + case.step),
           "--stepSize", repr(case.step), "--noParallel", "--logLevel", "warn"]
    if case.inputs:
        cmd += ["--parameterSet", "default"]
    from aicosim.safety import private_dir

    # ecos unpacks the SSP into $TMPDIR/ecos_ssp_<uuid> and never removes it: a private folder, removed
    with private_dir("ecos") as tmp:
        r = subprocess.run(cmd, cwd=work, env=dict(bare_environment(), TMPDIR=str(tmp)), capture_output=True,
                           text=True, timeout=600)
    csvs = sorted(work.glob("*.csv"))
    if r.returncode != 0 or not csvs:
        raise RuntimeError(f"ecos exited with {r.returncode}: {(r.stdout + r.stderr)[-1500:]}")
    raw = np.genfromtxt(csvs[-1], delimiter=",", names=True, dtype=float, deletechars="", autostrip=True)
    names = {n.strip(): n for n in raw.dtype.names}
    keep = raw["time"] <= case.stop + 0.5 * case.step
    cols = []
    for o in case.outputs:
        key = f"model::{o}[REAL]"
        if key not in names:
            raise RuntimeError(f"ecos did not record {o}")
        cols.append(raw[names[key]][keep])
    return _table(["time"] + case.outputs, [raw["time"][keep]] + cols)


def importer_versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for imp, dist in (("fmpy", "fmpy"), ("libcosim", "libcosimpy"), ("ecos", "ecospy")):
        try:
            out[imp] = version(dist)
        except PackageNotFoundError:
            out[imp] = None
    return out


# ------------------------------------------------------------------- writing
def _write_csv(path: Path, table: np.ndarray) -> None:
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in table.dtype.names) + "\n")
        for row in table:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def _readme_fmu(case: Case, held: str) -> str:
    from aicosim.requirements import read_needs

    ins = (", ".join(case.inputs) + f": start value + {case.amplitude} sin(2 pi t / {case.stop / 2:g} s "
           "+ 0.7 i) for the i-th input (i from 0), sampled at every step" if case.inputs else "none")
    return (f"{case.model}: an aicosim {_version()} FMI 2.0 co-simulation FMU (pythonfmu).\n\n"
            f"Experiment: t = 0 to {case.stop:g} s, communication step {case.step:g} s ({STEPS} steps), "
            "default parameters.\n"
            f"Inputs (_in.csv): {ins}.{held}\n"
            f"Reference (_ref.csv): aicosim's co-simulation master (Jacobi) with the inputs connected to "
            f"SineSource FMUs; {len(case.outputs)} outputs.\n\n"
            f"The host needs: {read_needs(case.fmu) or '?'}.\n"
            "The FMU's Linux binary finds that Python by itself (nothing to preload); see its "
            "documentation/_main.html.\n")


def crosscheck(out: Path, fmus: dict[str, Path], sine_fmu: Path, importers=IMPORTERS, log=print) -> dict:
    """Write the vendor tree for ``fmus`` ({model: path}) under ``out``; returns {(importer, model): passed}."""
    from fmpy.cross_check import validate_result

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: not a folder")
    versions = importer_versions()
    for imp in importers:
        if imp not in IMPORTERS:
            raise UserError(f"unknown importer {imp!r}; choose from {', '.join(IMPORTERS)}")
        if versions[imp] is None:
            log(f"{imp}: not installed, skipped")
    importers = [i for i in importers if versions[i] is not None]
    ver = _version()
    verdicts = {}
    with tempfile.TemporaryDirectory(prefix="aicosim_crosscheck_") as tmp:
        tmp = Path(tmp)
        for model, fmu in sorted(fmus.items()):
            case = make_case(fmu)
            d = out / "fmus" / "2.0" / "cs" / "linux64" / "aicosim" / ver / case.model
            held = ""
            ref = None
            everything = list(case.outputs)
            for attempt in ((*AMPLITUDES, 0.0) if case.inputs else (0.0,)):
                case.amplitude = attempt
                case.outputs = list(everything)
                work = tmp / f"{case.model}_{attempt}"
                ssp = pack(loop_folder(case, work / "loop", sine_fmu), work / "crosscheck.ssp")
                try:
                    ref = reference(case, ssp)
                    break
                except Exception as e:  # noqa: BLE001 - the model refused these inputs: smaller ones
                    if attempt == 0.0:
                        raise UserError(f"{model}: the reference run failed: {e}") from e
                    why = "it is sensitive to the last bits of time" if isinstance(e, Sensitive) else \
                        f"the model refused them: {str(e).splitlines()[0][:200]}"
                    held += f" (Amplitude {attempt} was not used: {why}.)"
            d.mkdir(parents=True, exist_ok=True)
            shutil.copy(fmu, d / f"{case.model}.fmu")
            _write_csv(d / f"{case.model}_ref.csv", ref)
            (d / f"{case.model}_ref.opt").write_text(
                f"StepSize,{case.step!r}\nStartTime,0.0\nStopTime,{case.stop!r}\nRelTol,0.0001\n")
            inputs = None
            if case.inputs:
                inputs = input_table(case)
                _write_csv(d / f"{case.model}_in.csv", inputs)
            (d / "ReadMe.txt").write_text(_readme_fmu(case, held))
            for imp in importers:
                rd = (out / "results" / "2.0" / "cs" / "linux64" / imp / versions[imp] / "aicosim" / ver
                      / case.model)
                rd.mkdir(parents=True, exist_ok=True)
                for old in ("passed", "failed", f"{case.model}_out.csv"):
                    (rd / old).unlink(missing_ok=True)
                try:
                    if imp == "fmpy":
                        res = run_fmpy(case, d / f"{case.model}.fmu", inputs)
                    elif imp == "libcosim":
                        res = run_libcosim(case, ssp)
                    else:
                        res = run_ecos(case, ssp, work / "ecos")
                    problem = validate_result(result=res, reference=ref, t_start=0.0, t_stop=case.stop)
                    _write_csv(rd / f"{case.model}_out.csv", res)
                except Exception as e:  # noqa: BLE001 - the importer failed: a 'failed' result with its reason
                    problem = f"the run failed: {e}"
                ok = problem is None
                (rd / ("passed" if ok else "failed")).write_text("" if ok else problem + "\n")
                (rd / "ReadMe.txt").write_text(
                    f"{case.model} imported by {imp} {versions[imp]}: "
                    + {"fmpy": "fmpy.simulate_fmu with the _in.csv as input.",
                       "libcosim": "libcosimpy, the FMU in an SSP with its inputs fed by SineSource FMUs.",
                       "ecos": "the ecos command-line tool (a C++ host; nothing preloaded, no Python on PATH), "
                               "the FMU in an SSP with its inputs fed by SineSource FMUs."}[imp]
                    + "\nValidated against _ref.csv with fmpy.cross_check.validate_result: "
                    + ("passed." if ok else f"failed: {problem}") + "\n")
                verdicts[(imp, case.model)] = ok
                log(f"{case.model:<34} {imp:<9} {'passed' if ok else 'FAILED: ' + problem}")
    return verdicts
