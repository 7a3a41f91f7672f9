"""Sweeps and Monte Carlo: families of runs of one loop on dask.distributed.

``aicosim sweep LOOP --vary comp.var=... --seeds N --metric rms:last-half`` runs
the product of the varied values and the seeds, each run in its own task.
Python FMUs hold the GIL, so parallelism is across processes: by default a
``LocalCluster`` of worker processes with one thread each, sized to the
machine; ``--scheduler ADDRESS`` uses an existing Dask cluster instead.  Every
task loads the loop from the built ``.ssp`` archive (sent to the workers as
bytes and read from memory: no copy of it is written), so a worker needs only numpy, scipy and fmpy; for an external cluster
the ``aicosim`` package itself is uploaded to the workers as a zip.

Rows are reproducible: each run is defined by its overrides (the varied
values and the seed values, which are written in the row), so the same sweep
gives the same rows, and a row equals what ``aicosim run LOOP --set ...``
gives for the same settings.  A failing run (divergence, FMU error) is a row
with status ``failed``, its message and the time it failed.  The result file
is rewritten (atomically) after every finished run, so an interrupted sweep
leaves the finished rows on disk.

Seeds: ``--seeds N`` gives run ``s`` (0..N-1) of every grid point independent
seed values for every Integer parameter named ``seed`` (or only those named by
``--seed-param comp.seed``), drawn from ``numpy.random.SeedSequence(base,
spawn_key=(s,))``; ``base`` is ``--seed-base`` (default 0).
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import math
import os
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aicosim.errors import UserError

STATUS_OK, STATUS_FAILED = "ok", "failed"


# --------------------------------------------------------------- the grid
@dataclass
class Axis:
    target: str              # comp.var
    values: list[str]        # textual values, as given to --set


def parse_vary(text: str) -> Axis:
    """``comp.var=v1,v2,...`` or ``comp.var=start:stop:num[:log]``."""
    target, eq, spec = text.partition("=")
    target = target.strip()
    if not eq or "." not in target or not spec.strip():
        raise UserError(f"--vary {text!r}: expected comp.var=v1,v2,... or comp.var=start:stop:num[:log]")
    spec = spec.strip()
    if ":" in spec:
        parts = spec.split(":")
        try:
            start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
        except (ValueError, IndexError):
            raise UserError(f"--vary {text!r}: a range is start:stop:num[:log]") from None
        log = len(parts) > 3 and parts[3] == "log"
        if num < 1 or (log and (start <= 0 or stop <= 0)):
            raise UserError(f"--vary {text!r}: need num >= 1 (and positive ends for log)")
        vals = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
        values = [repr(float(v)) for v in vals]
    else:
        values = [v.strip() for v in spec.split(",") if v.strip()]
    return Axis(target, values)


@dataclass
class Run:
    index: int
    point: tuple[str, ...]          # values of the axes
    seed_index: int | None
    overrides: list[str] = field(default_factory=list)
    seeds: dict[str, int] = field(default_factory=dict)


def seed_values(targets: list[str], base: int, s: int) -> dict[str, int]:
    ss = np.random.SeedSequence(base, spawn_key=(s,))
    vals = ss.generate_state(max(1, len(targets)), dtype=np.uint32)
    return {t: int(v % 2_147_483_647) for t, v in zip(targets, vals)}


def make_runs(axes: list[Axis], seed_targets: list[str], n_seeds: int | None, base: int) -> list[Run]:
    runs = []
    seed_range = range(n_seeds) if n_seeds else [None]
    for point in itertools.product(*[a.values for a in axes]) if axes else [()]:
        for s in seed_range:
            over = [f"{a.target}={v}" for a, v in zip(axes, point)]
            seeds = seed_values(seed_targets, base, s) if s is not None else {}
            over += [f"{t}={v}" for t, v in seeds.items()]
            runs.append(Run(len(runs), tuple(point), s, over, seeds))
    return runs


def seed_parameters(system) -> list[str]:
    """Every Integer parameter named ``seed`` in the loop, as comp.var."""
    return [f"{c.name}.{v.name}" for c in system.components for v in c.md.modelVariables
            if v.causality == "parameter" and v.type == "Integer" and v.name == "seed"]


# ------------------------------------------------------------ one run
_EXIT_HOOK = []


def _exit_quietly_at_shutdown() -> None:
    """In a worker process that loads FMUs: end with os._exit once Python's own atexit work is done.

    pythonfmu 0.7's FMU libraries destroy their interpreter state twice in the
    C exit handlers (see :func:`aicosim.cli.console_main`); the worker's results
    are long delivered by then, so it skips them.
    """
    if _EXIT_HOOK:
        return
    _EXIT_HOOK.append(True)
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return                          # not a Dask worker (a serial run in the caller's process)
    import atexit

    atexit.register(os._exit, 0)     # registered late, so it runs first; the interpreter is shutting down


class _KeepWarnings:
    """Collect the ``aicosim.fmu`` log lines of one run (instead of printing them in the worker).

    The caller prints them with the run they come from (see :func:`sweep`).
    """

    def __enter__(self):
        import logging

        self.lines: list[str] = []
        self.logger = logging.getLogger("aicosim.fmu")
        self.handler = logging.Handler(logging.WARNING)
        self.handler.emit = lambda record: self.lines.append(f"{record.levelname.lower()}: {record.getMessage()}")
        self.propagate = self.logger.propagate
        self.logger.addHandler(self.handler)
        self.logger.propagate = False
        return self

    def __exit__(self, *exc):
        self.logger.removeHandler(self.handler)
        self.logger.propagate = self.propagate


def run_one(ssp: bytes | str, digest: str, overrides: list[str], options: dict, metrics: list[str],
            pairs: list[tuple[str, str]], name: str = "sweep.ssp") -> dict:
    """Run one point and compute its metrics (executed on a worker).

    ``ssp``: the archive's bytes (``name`` names it in messages) or its path.
    The FMUs' warnings of the run are returned (``"warnings"``), not printed.
    """
    from aicosim.errors import SimulationError
    from aicosim.errors import UserError as _UserError
    from aicosim.metrics import compute
    from aicosim.stepping import simulate

    _exit_quietly_at_shutdown()
    data = bytes(ssp) if isinstance(ssp, (bytes, bytearray)) else None
    path = name if data is not None else ssp
    record = sorted({c for pair in pairs for c in pair})
    t0 = time.perf_counter()
    with _KeepWarnings() as kept:
        try:
            result = simulate(path, overrides=overrides, record=record, data=data, **options)
        except SimulationError as e:
            return {"status": STATUS_FAILED, "error": str(e), "fail_time": e.time,
                    "wall": time.perf_counter() - t0, "warnings": kept.lines}
        except _UserError as e:
            return {"status": STATUS_FAILED, "error": str(e), "fail_time": None,
                    "wall": time.perf_counter() - t0, "warnings": kept.lines}
    values = {}
    for spec in metrics:
        for j, (r, y) in enumerate(pairs):
            values[_metric_column(spec, j, len(pairs))] = compute(result, spec, r, y)
    return {"status": STATUS_OK, "error": "", "fail_time": None, "metrics": values,
            "wall": time.perf_counter() - t0, "warnings": kept.lines}


def run_label(run: Run) -> str:
    """``run 3 (plant.k=0.1, noise.seed=123)``: how a sweep names one of its runs."""
    return f"run {run.index} ({', '.join(run.overrides)})" if run.overrides else f"run {run.index}"


def _metric_column(spec: str, j: int, n: int) -> str:
    return spec if n == 1 else f"{spec}[{j + 1}]"


# --------------------------------------------------------------- results
def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def write_rows(path: Path, header: list[str], rows: dict[int, list]) -> None:
    """Rewrite the result CSV atomically with the rows finished so far (in run order)."""
    from aicosim.observing import _atomic_target

    tmp = _atomic_target(path)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for i in sorted(rows):
        w.writerow([_fmt(v) for v in rows[i]])
    tmp.write_text(buf.getvalue())
    os.replace(tmp, path)


# ----------------------------------------------------------------- sweep
@dataclass
class SweepSpec:
    ssp: Path
    axes: list[Axis]
    metrics: list[str]
    pairs: list[tuple[str, str]]
    seed_targets: list[str]
    n_seeds: int | None
    seed_base: int = 0
    options: dict = field(default_factory=dict)
    fixed: list[str] = field(default_factory=list)      # --set overrides applied to every run


def header_of(spec: SweepSpec) -> list[str]:
    cols = ["run"] + [a.target for a in spec.axes]
    cols += ["seed_index"] + spec.seed_targets if spec.n_seeds else []
    cols += ["status", "fail_time", "error"]
    cols += [_metric_column(m, j, len(spec.pairs)) for m in spec.metrics for j in range(len(spec.pairs))]
    return cols


def row_of(spec: SweepSpec, run: Run, out: dict) -> list:
    row = [run.index] + list(run.point)
    if spec.n_seeds:
        row += [run.seed_index] + [run.seeds[t] for t in spec.seed_targets]
    row += [out["status"], out.get("fail_time"), out.get("error", "").replace("\n", " | ")]
    m = out.get("metrics") or {}
    row += [m.get(_metric_column(s, j, len(spec.pairs)), float("nan"))
            for s in spec.metrics for j in range(len(spec.pairs))]
    return row


def prepare_sweep(system, ssp: Path, *, name: str, vary: list[str], metrics: list[str] | None = None,
                  reference: str | None = None, output_signal: str | None = None, n_seeds: int | None = None,
                  seed_params: list[str] | None = None, seed_base: int = 0, fixed: list[str] = (),
                  options: dict | None = None, workers: int | None = None) -> tuple[SweepSpec, list[Run]]:
    """Check a sweep of ``system`` (loaded from ``ssp``, named ``name`` in messages) before it starts.

    ``vary``: the ``--vary`` texts; ``metrics`` (default ``rms:last-half``) on the tracking pair
    ``reference``/``output_signal`` or, without them, on the SSD's tracking pairs; ``n_seeds``
    runs per grid point over the seed parameters ``seed_params`` (default: every Integer parameter
    named ``seed``).  Every value of every axis, the seeds, the metrics and their signals are
    checked on the loaded system (UserError naming the bad one); with ``workers`` (local
    processes) a sweep whose runs cannot fit in memory is refused.  Returns the spec and its runs.
    """
    from aicosim.loading import apply_override
    from aicosim.metrics import parse as parse_metric
    from aicosim.plotting import read_plot_spec

    axes = [parse_vary(v) for v in vary]
    metrics = list(metrics or ["rms:last-half"])
    for m in metrics:
        parse_metric(m)
    if reference or output_signal:
        if not (reference and output_signal):
            raise UserError("give both --reference and --output-signal")
        pairs = [(reference, output_signal)]
    else:
        spec_plot = read_plot_spec(system.ssd_file)
        pairs = [(t.reference, t.output) for t in (spec_plot.tracking if spec_plot else [])]
        if not pairs:
            raise UserError(f"{name}: the SSD names no tracking pair; give --reference and --output-signal")
    seeds = seed_params or (seed_parameters(system) if n_seeds else [])
    if n_seeds and not seeds:
        raise UserError(f"{name}: --seeds given but the loop has no Integer parameter named 'seed'")
    options = dict(options or {})
    spec = SweepSpec(ssp=Path(ssp), axes=axes, metrics=metrics, pairs=pairs, seed_targets=seeds,
                     n_seeds=n_seeds, seed_base=seed_base, fixed=list(fixed), options=options)
    runs = make_runs(axes, seeds, n_seeds, seed_base)
    # fail early on a bad target or value: every value of every axis, and the seeds
    for o in [f"{a.target}={v}" for a in axes for v in a.values] + runs[0].overrides + runs[-1].overrides:
        apply_override(system, o)
    signals = {c for p in pairs for c in p}
    for col in signals:
        comp, _, var = col.partition(".")
        if var not in system.component(comp).variables:
            raise UserError(f"metric signal {col!r}: component {comp!r} has no variable {var!r}")
    if workers is not None:
        check_memory(system, options, len(signals), workers)
    return spec, runs


def check_memory(system, options: dict, n_signals: int, workers: int) -> None:
    """Each local worker keeps its run's metric signals in memory: refuse, before starting, what cannot fit."""
    from aicosim.clock import check_timing
    from aicosim.stepping import available_memory

    stop = options.get("stop_time", system.stop_time)
    step = options.get("step_size", system.step_size)
    if stop is None or step is None:
        return                                  # the run reports it
    steps, _ = check_timing(system, system.start_time, stop, step)
    need = 2 * 8 * (steps + 1) * (n_signals + 1) * workers
    avail = available_memory()
    if avail is not None and need > avail:
        raise UserError(f"sweep of {system.name}: each run keeps {steps + 1} rows x {n_signals + 1} columns in "
                        f"memory; {workers} workers need about {need / 2**30:.3g} GiB, more than the "
                        f"{avail / 2**30:.3g} GiB available; use fewer --workers or shorter runs")


def sweep(spec: SweepSpec, output: Path, *, workers: int | None = None, scheduler: str | None = None,
          progress: bool = True, warn=None) -> tuple[list[Run], dict[int, list], dict[int, dict]]:
    """Run the sweep on Dask; write rows to ``output`` as they finish; return (runs, rows, raw outputs).

    ``warn(text)`` receives the FMUs' warnings of each finished run, prefixed with
    :func:`run_label` (default: printed on stderr above the progress bar).
    """
    import sys
    from dask.distributed import Client, as_completed

    runs = make_runs(spec.axes, spec.seed_targets, spec.n_seeds, spec.seed_base)
    header = header_of(spec)
    blob = spec.ssp.read_bytes()
    digest = hashlib.sha256(blob).hexdigest()
    rows: dict[int, list] = {}
    raw: dict[int, dict] = {}
    write_rows(output, header, rows)
    stack = ExitStack()
    if scheduler:
        client = stack.enter_context(Client(scheduler))
        _upload_package(client)
    else:
        client = stack.enter_context(local_client("sweep", workers or os.cpu_count() or 1))
    bar = None
    try:
        blob_f = client.scatter(blob, broadcast=True)
        futures = {client.submit(run_one, blob_f, digest, spec.fixed + r.overrides, spec.options, spec.metrics,
                                 spec.pairs, str(spec.ssp), key=f"aicosim-run-{digest[:8]}-{r.index}-{time.time_ns()}",
                                 pure=False): r for r in runs}
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(runs), unit="run", disable=None, leave=False)
        for fut in as_completed(futures):
            r = futures[fut]
            try:
                out = fut.result()
            except Exception as e:  # noqa: BLE001 - a worker died: the run is a failed row
                out = {"status": STATUS_FAILED, "error": f"task failed: {e!r}", "fail_time": None}
            raw[r.index] = out
            for line in out.get("warnings", ()):
                text = f"aicosim: {run_label(r)}: {line}"
                if warn is not None:
                    warn(text)
                elif bar is not None:
                    bar.write(text, file=sys.stderr)
                else:
                    print(text, file=sys.stderr, flush=True)
            rows[r.index] = row_of(spec, r, out)
            write_rows(output, header, rows)
            if bar:
                bar.update(1)
    finally:
        if bar:
            bar.close()
        stack.close()
    return runs, rows, raw


_DASK_LOGGERS = ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                 "distributed.http.proxy", "distributed.worker")


@contextmanager
def local_client(kind: str, workers: int):
    """A Dask client of a ``LocalCluster`` of ``workers`` one-thread worker processes, for
    ``aicosim sweep``, ``reproduce`` and ``jacobi``: quiet (errors only), its scratch space in a
    private folder of :mod:`aicosim.safety` (``aicosim_<kind>.*``, removed with the cluster, or by
    the next run if this process is killed) instead of ``dask-scratch-space`` in the temp folder."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    from aicosim.safety import private_dir

    for name in _DASK_LOGGERS:
        logging.getLogger(name).setLevel(logging.ERROR)
    with private_dir(kind) as scratch, dask.config.set({"temporary-directory": str(scratch)}), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                         silence_logs=logging.ERROR, local_directory=str(scratch)) as cluster, \
            Client(cluster) as client:
        yield client


def _upload_package(client) -> None:
    """Send the aicosim package (pure Python) to the workers of an external cluster."""
    import zipfile

    import aicosim

    from aicosim.safety import private_dir

    pkg = Path(aicosim.__file__).parent
    with private_dir("pkg") as tmp:
        path = tmp / "aicosim.zip"
        with zipfile.ZipFile(path, "w") as zf:
            for f in pkg.rglob("*.py"):
                zf.write(f, f"aicosim/{f.relative_to(pkg)}")
        client.upload_file(str(path))


# ------------------------------------------------------ summary and plot
def summarise(spec: SweepSpec, runs: list[Run], raw: dict[int, dict]) -> list[dict]:
    """Per grid point: runs, failures, mean/std/min/max of each metric over the seeds."""
    groups: dict[tuple, list[int]] = {}
    for r in runs:
        groups.setdefault(r.point, []).append(r.index)
    table = []
    for point, idx in groups.items():
        entry = {"point": point, "runs": len(idx),
                 "failed": sum(raw.get(i, {}).get("status") != STATUS_OK for i in idx)}
        for m in spec.metrics:
            for j in range(len(spec.pairs)):
                col = _metric_column(m, j, len(spec.pairs))
                vals = np.array([raw[i]["metrics"][col] for i in idx
                                 if i in raw and raw[i].get("status") == STATUS_OK])
                entry[col] = (float(vals.mean()), float(vals.std()), float(vals.min()), float(vals.max())) \
                    if vals.size else None
        table.append(entry)
    return table


def format_summary(spec: SweepSpec, table: list[dict]) -> str:
    cols = [_metric_column(m, j, len(spec.pairs)) for m in spec.metrics for j in range(len(spec.pairs))]
    names = [a.target for a in spec.axes] or ["(single point)"]
    lines = ["  ".join(f"{n:>14}" for n in names) + f"  {'runs':>4} {'fail':>4}  "
             + "  ".join(f"{c + ' mean (std)':>26}" for c in cols)]
    for e in table:
        pt = "  ".join(f"{v:>14}" for v in (e["point"] or ("-",)))
        ms = []
        for c in cols:
            s = e[c]
            ms.append(f"{'-':>26}" if s is None else f"{s[0]:>15.6g} ({s[1]:.3g})".rjust(26))
        lines.append(f"{pt}  {e['runs']:>4} {e['failed']:>4}  " + "  ".join(ms))
    return "\n".join(lines)


def plot_sweep(spec: SweepSpec, table: list[dict], path: Path, title: str = "",
               raw: dict[int, dict] | None = None) -> Path | None:
    """Metric against the first varied parameter (log axis if the values span > 2 decades).

    Without a varied parameter (a Monte Carlo over seeds only) each metric's
    distribution over the runs is drawn as a histogram (``raw`` needed).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    cols = [_metric_column(m, j, len(spec.pairs)) for m in spec.metrics for j in range(len(spec.pairs))]
    if not cols:
        return None
    fig, axes = plt.subplots(len(cols), 1, figsize=(7, 2.8 * len(cols)), squeeze=False)
    if not spec.axes and raw is not None:
        for ax, col in zip(axes[:, 0], cols):
            vals = np.array([o["metrics"][col] for o in raw.values() if o.get("status") == STATUS_OK])
            if vals.size == 0:
                ax.text(0.5, 0.5, "no successful run", transform=ax.transAxes, ha="center")
                continue
            mean = float(np.mean(vals))
            if np.ptp(vals) <= 1e-12 * max(1.0, abs(mean)):
                # a point mass: every run gave the same value (say so rather than draw a fake spread)
                ax.bar([mean], [vals.size], width=max(abs(mean), 1e-12) * 0.02, color="tab:blue")
                ax.set_title(f"all {vals.size} runs equal: {mean:.10g} (spread {np.ptp(vals):.2g})", fontsize=9)
            else:
                ax.hist(vals, bins=max(5, min(30, vals.size // 2)), color="tab:blue", alpha=0.8)
            ax.axvline(mean, color="k", lw=1, label=f"mean {mean:.6g}")
            ax.set_xlabel(col)
            ax.set_ylabel("runs")
            ax.legend(fontsize=7)
        fig.suptitle(title or f"distribution over {len(raw)} runs", fontsize=10)
        fig.tight_layout()
        try:
            return atomic_savefig(fig, path)
        finally:
            plt.close(fig)
    numeric = bool(spec.axes)
    try:
        xs = [float(e["point"][0]) for e in table] if numeric else list(range(len(table)))
    except ValueError:
        numeric, xs = False, list(range(len(table)))
    for ax, col in zip(axes[:, 0], cols):
        stats = [e[col] for e in table]
        x = np.array([xv for xv, s in zip(xs, stats) if s is not None])
        if x.size:
            m = np.array([s[0] for s in stats if s is not None])
            lo = np.array([s[2] for s in stats if s is not None])
            hi = np.array([s[3] for s in stats if s is not None])
            sd = np.array([s[1] for s in stats if s is not None])
            ax.fill_between(x, lo, hi, alpha=0.2, label="min..max over seeds")
            ax.errorbar(x, m, yerr=sd, fmt="o-", ms=3, capsize=2, label="mean +- std")
        failed = [xv for xv, e in zip(xs, table) if e["failed"]]
        for xv in failed:
            ax.axvline(xv, color="tab:red", lw=0.8, alpha=0.6)
        ax.set_ylabel(col)
        if numeric and x.size and x.min() > 0 and x.max() / x.min() > 100:
            ax.set_xscale("log")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(spec.axes[0].target if spec.axes else "grid point")
    fig.suptitle(title or "sweep", fontsize=10)
    fig.tight_layout()
    try:
        return atomic_savefig(fig, path)
    finally:
        plt.close(fig)
