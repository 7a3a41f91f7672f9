"""The ``aicosim`` command line: build, run, sweep, export, info, validate, list, docs, reproduce.

Exit codes: 0 success; 2 user error (bad option, file, SSD, parameter); 1 the
simulation failed (an FMU error, a NaN or Inf) or an internal error (shown
with a traceback, the only case that shows one); 130 interrupted.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from pathlib import Path

# Before numpy is imported anywhere: one BLAS thread.  The models' matrices are tiny, and
# OpenBLAS's thread pool was seen to corrupt the heap at exit next to Python FMUs.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from aicosim.errors import AicoError, SimulationError, UserError


def _root():
    from aicosim.building import project_root

    return project_root()


# -------------------------------------------------------------------- build
def cmd_build(args) -> int:
    from aicosim.building import build

    root = _root()
    out = Path(args.out) if args.out else None

    def progress(path, rebuilt):
        if rebuilt or args.verbose:
            print(f"{'built' if rebuilt else 'up to date'}: {path}")

    report = build(root, out, force=args.force, only=args.names or None, progress=progress)
    n = len(report.fmus) + len(report.ssps)
    print(f"{len(report.rebuilt)} of {n} artefacts rebuilt "
          f"({len(report.fmus)} FMUs, {len(report.ssps)} SSPs) in {out or root / 'fmus'}")
    return 0


# ---------------------------------------------------------------------- run
def resolve_loop(arg: str, build_first: bool = True) -> tuple[Path, list[Path]]:
    """A loop argument -> (path to load, FMU folders); builds project loops first."""
    from aicosim.building import build
    from aicosim.loading import find_loop

    root = _root()
    fmus = root / "fmus"
    path = find_loop(arg, [root / "ssp"])
    resolved = path.resolve()
    project_loop = resolved.parent == (root / "ssp").resolve() and resolved.is_dir()
    if project_loop and build_first:
        report = build(root, fmus, only=[resolved.name])
        return report.ssps[resolved.name], [fmus]
    return path, [fmus]


def cmd_run(args) -> int:
    from aicosim.loading import load_system
    from aicosim.observing import check_writable, write_csv
    from aicosim.plotting import plot_result, read_plot_spec
    from aicosim.stepping import Execution

    path, fmu_dirs = resolve_loop(args.loop)
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem or 'result'}.csv")
    check_writable(out)
    if args.plot:
        check_writable(Path(args.plot))
    real_time = args.real_time
    with load_system(path, fmu_dirs=fmu_dirs, variant=args.variant, overrides=args.set) as system:
        ex = Execution(system, algorithm=args.algorithm, start_time=args.start_time,
                       stop_time=args.stop_time, step_size=args.step_size, record=args.record)
        spec = read_plot_spec(system.ssd_file)
        failure: AicoError | None = None
        interrupted = False
        with ex, _GracefulInterrupt() as stop:
            bar = _progress_bar(ex.n_steps, args.quiet)
            try:
                ex.advance(progress=bar.update if bar else None, real_time=real_time,
                           interrupted=stop.requested)
                result = ex.result()
            except SimulationError as e:
                failure, result = e, e.result
            except KeyboardInterrupt:
                interrupted = True
                try:
                    result = ex.result()
                except SimulationError as e:
                    result = e.result
            finally:
                if bar:
                    bar.close()
        write_csv(out, result)
        if args.plot and len(result) > 1:
            note = None
            if failure is not None:
                note = f"run stopped at t = {failure.time:g} s: see the console"
            elif interrupted:
                note = "run interrupted"
            plot_result(result, Path(args.plot), spec, title=system.name, note=note)
        if ex.real_time is not None:
            print(ex.real_time)
        span = f"t = {result['time'][0]:g} .. {result['time'][-1]:g} s" if len(result) else "no rows"
        if failure is not None:
            print(f"aicosim: simulation failed: {failure}", file=sys.stderr)
            print(f"results so far ({len(result)} rows, {span}) written to {out}", file=sys.stderr)
            return failure.exit_code
        if interrupted:
            print(f"aicosim: interrupted; results so far ({len(result)} rows, {span}) written to {out}",
                  file=sys.stderr)
            return 130
        if not args.quiet:
            print(f"{system.name}: {len(result)} rows ({span}, {args.algorithm}) written to {out}"
                  + (f"; plot {args.plot}" if args.plot else ""))
    return 0


class _GracefulInterrupt:
    """Ctrl-C sets a flag the master polls between chunks; a second Ctrl-C interrupts at once."""

    def __enter__(self):
        import signal

        self._flag = False
        self._old = signal.getsignal(signal.SIGINT)

        def handler(signum, frame):
            if self._flag:
                raise KeyboardInterrupt
            self._flag = True

        try:
            signal.signal(signal.SIGINT, handler)
            self._installed = True
        except ValueError:       # not in the main thread
            self._installed = False
        return self

    def requested(self) -> bool:
        return self._flag

    def __exit__(self, *exc):
        import signal

        if self._installed:
            signal.signal(signal.SIGINT, self._old)


def _progress_bar(total: int, quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm

    # shown only if the run lasts longer than 1.5 s, and only on a terminal
    return tqdm(total=total, unit="step", unit_scale=True, delay=1.5, disable=None,
                file=sys.stderr, leave=False, dynamic_ncols=True)


# --------------------------------------------------------------------- info
def cmd_info(args) -> int:
    from aicosim.loading import load_system

    p = Path(args.path)
    if p.suffix == ".fmu":
        return _info_fmu(p)
    path, fmu_dirs = resolve_loop(args.path)
    with load_system(path, fmu_dirs=fmu_dirs) as system:
        _info_system(system)
    return 0


def _info_fmu(p: Path) -> int:
    from fmpy import read_model_description

    if not p.is_file():
        raise UserError(f"{p}: no such FMU")
    try:
        md = read_model_description(str(p), validate=True)
    except Exception as e:  # noqa: BLE001
        raise UserError(f"{p}: cannot read modelDescription.xml: {e}") from e
    print(f"{md.modelName}  (FMI {md.fmiVersion} co-simulation, {md.generationTool})")
    if md.description:
        print(f"  {md.description}")
    de = md.defaultExperiment
    if de is not None:
        print(f"  default experiment: start {de.startTime}, stop {de.stopTime}, step {de.stepSize}")
    deps = {u.variable.name: u.dependencies for u in md.outputs}
    print(f"  {'name':<18} {'causality':<10} {'type':<8} {'unit':<10} {'start':<12} depends on / description")
    for v in md.modelVariables:
        extra = ""
        if v.causality == "output":
            d = deps.get(v.name)
            extra = "(all inputs) " if d is None else ("(state only) " if not d else
                                                       "[" + ", ".join(x.name for x in d) + "] ")
        print(f"  {v.name:<18} {v.causality:<10} {v.type:<8} {v.unit or '':<10} "
              f"{'' if v.start is None else v.start:<12} {extra}{v.description or ''}")
    return 0


def _info_system(system) -> None:
    from aicosim.ordering import gauss_seidel_order

    print(f"{system.name}: {system.description or ''}")
    print(f"  SSD: {system.ssd}")
    print(f"  default experiment: start {system.start_time:g} s, stop "
          f"{system.stop_time if system.stop_time is not None else '-'} s, base step "
          f"{system.step_size if system.step_size is not None else '-'} s")
    print("  components:")
    for c in system.components:
        hint = f", step {c.step_hint:g} s" if c.step_hint else ""
        print(f"    {c.name:<14} {c.model_name} ({c.source}{hint})")
        for n, (v, origin) in c.values.items():
            print(f"      {n} = {v!r}   [{origin}]")
    print("  connections:")
    for conn in system.connections:
        lt = f"  (x{conn.factor:g} {conn.offset:+g})" if (conn.factor, conn.offset) != (1.0, 0.0) else ""
        print(f"    {conn}{lt}")
    if system.variants:
        print(f"  variants: {', '.join(system.variants)}")
    try:
        order = gauss_seidel_order(system)
        print(f"  Gauss-Seidel order: {' -> '.join(order.names)} (state outputs latched at the start of each step)")
    except UserError as e:
        print(f"  Gauss-Seidel order: none ({e})")


# ----------------------------------------------------------------- validate
def cmd_validate(args) -> int:
    from fmpy.validation import validate_fmu

    from aicosim.loading import load_system
    from aicosim.ordering import gauss_seidel_order

    root = _root()
    paths = [Path(p) for p in args.paths]
    if not paths:
        from aicosim.building import build, loop_dirs

        build(root)
        paths = sorted((root / "fmus").glob("*.fmu")) + loop_dirs(root / "ssp")
    problems = 0
    for p in paths:
        if p.suffix == ".fmu":
            if not p.is_file():
                print(f"FAIL {p}: no such file")
                problems += 1
                continue
            found = validate_fmu(str(p))
            problems += len(found)
            print(f"{'ok  ' if not found else 'FAIL'} {p}" + "".join(f"\n     {m}" for m in found))
            continue
        try:
            path, fmu_dirs = resolve_loop(str(p), build_first=False)
            with load_system(path, fmu_dirs=fmu_dirs) as system:
                gauss_seidel_order(system)
            print(f"ok   {p}")
        except UserError as e:
            problems += 1
            print(f"FAIL {p}: {e}")
    if problems:
        print(f"{problems} problem(s)")
        return 2
    return 0


# --------------------------------------------------------------------- list
def cmd_list(args) -> int:
    from lxml import etree

    from aicosim.building import loop_dirs
    from aicosim.loading import NS

    root = _root()
    loops = loop_dirs(root / "ssp")
    width = max((len(d.name) for d in loops), default=4)
    for d in loops:
        try:
            el = etree.parse(str(d / "SystemStructure.ssd")).getroot()
            sysel = el.find("ssd:System", NS)
            desc = (sysel.get("description") if sysel is not None else None) or el.get("description") or ""
        except etree.XMLSyntaxError:
            desc = "(malformed SSD)"
        variants = sorted(p.stem for p in (d / "variants").glob("*.ssv")) if (d / "variants").is_dir() else []
        more = f"  [variants: {', '.join(variants)}]" if variants else ""
        print(f"{d.name:<{width}}  {desc}{more}")
    return 0


# ------------------------------------------------------------------- export
def cmd_export(args) -> int:
    from fmpy.validation import validate_fmu

    from aicosim.exporting import export_container
    from aicosim.loading import load_system
    from aicosim.observing import check_writable

    path, fmu_dirs = resolve_loop(args.loop)
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem}.fmu")
    check_writable(out)
    with load_system(path, fmu_dirs=fmu_dirs, variant=args.variant, overrides=args.set) as system:
        export_container(system, out, step_size=args.step_size, stop_time=args.stop_time)
    problems = validate_fmu(str(out))
    if problems:
        raise AicoError(f"{out}: the exported FMU does not validate: " + "; ".join(problems))
    print(f"{out}: loop {system.name} as one co-simulation FMU ({len(system.components)} components)")
    return 0


# --------------------------------------------------------------------- docs
def cmd_docs(args) -> int:
    from aicosim.building import build
    from aicosim.fmudocs import update

    root = _root()
    report = build(root)
    doc = root / "docs" / "using-the-fmus.md"
    ok = update(doc, list(report.fmus.values()), check=args.check)
    if args.check:
        if not ok:
            print(f"{doc} is out of date with the FMUs; run: aicosim docs", file=sys.stderr)
            return 1
        print(f"{doc} is up to date ({len(report.fmus)} FMUs)")
    else:
        print(f"{doc}: {'unchanged' if ok else 'updated'} ({len(report.fmus)} FMUs)")
    return 0


# -------------------------------------------------------------------- sweep
def cmd_sweep(args) -> int:
    from aicosim.loading import apply_override, load_system
    from aicosim.plotting import read_plot_spec
    from aicosim.sweeping import (SweepSpec, format_summary, make_runs, parse_vary, plot_sweep, seed_parameters,
                                  summarise, sweep)
    from aicosim.metrics import parse as parse_metric

    path, fmu_dirs = resolve_loop(args.loop)
    if not str(path).endswith(".ssp"):
        raise UserError(f"{args.loop}: a sweep runs a built .ssp archive (a loop name in ssp/ or an .ssp file)")
    axes = [parse_vary(v) for v in args.vary]
    metrics = args.metric or ["rms:last-half"]
    for m in metrics:
        parse_metric(m)
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem}_sweep.csv")
    from aicosim.observing import check_writable

    check_writable(out)
    if args.plot:
        check_writable(Path(args.plot))
    with load_system(path, variant=args.variant, overrides=args.set) as system:
        if args.reference or args.output_signal:
            if not (args.reference and args.output_signal):
                raise UserError("give both --reference and --output-signal")
            pairs = [(args.reference, args.output_signal)]
        else:
            spec_plot = read_plot_spec(system.ssd_file)
            pairs = [(t.reference, t.output) for t in (spec_plot.tracking if spec_plot else [])]
            if not pairs:
                raise UserError(f"{args.loop}: the SSD names no tracking pair; give --reference and --output-signal")
        seeds = args.seed_param or (seed_parameters(system) if args.seeds else [])
        if args.seeds and not seeds:
            raise UserError(f"{args.loop}: --seeds given but the loop has no Integer parameter named 'seed'")
        spec = SweepSpec(ssp=Path(path), axes=axes, metrics=metrics, pairs=pairs, seed_targets=seeds,
                         n_seeds=args.seeds, seed_base=args.seed_base, fixed=list(args.set),
                         options={k: v for k, v in (("stop_time", args.stop_time), ("step_size", args.step_size),
                                                    ("algorithm", args.algorithm), ("variant", args.variant))
                                  if v is not None})
        runs = make_runs(axes, seeds, args.seeds, args.seed_base)
        for o in runs[0].overrides + runs[-1].overrides:     # fail early on a bad target or value
            apply_override(system, o)
        for col in {c for p in pairs for c in p}:
            comp, _, var = col.partition(".")
            if var not in system.component(comp).variables:
                raise UserError(f"metric signal {col!r}: component {comp!r} has no variable {var!r}")
    print(f"sweep of {system.name}: {len(runs)} runs ({len(runs) // max(1, args.seeds or 1)} grid points"
          f"{f' x {args.seeds} seeds' if args.seeds else ''}) -> {out}")
    t0 = __import__("time").perf_counter()
    try:
        runs, rows, raw = sweep(spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"aicosim: sweep interrupted; the finished rows are in {out}", file=sys.stderr)
        return 130
    wall = __import__("time").perf_counter() - t0
    table = summarise(spec, runs, raw)
    print(format_summary(spec, table))
    failed = sum(1 for o in raw.values() if o["status"] != "ok")
    print(f"{len(raw)} runs, {failed} failed, {wall:.1f} s wall; rows in {out}")
    if args.plot:
        plot_sweep(spec, table, Path(args.plot), title=f"{system.name}: sweep", raw=raw)
        print(f"plot {args.plot}")
    return 0


# ---------------------------------------------------------------- reproduce
def cmd_reproduce(args) -> int:
    """Regenerate (or with --check compare) the marked numbers of docs/reproduction.md."""
    from aicosim.reproducing import reproduce

    root = _root()
    doc = Path(args.doc) if args.doc else root / "docs" / "reproduction.md"
    if not doc.is_file():
        raise UserError(f"reproduce: {doc} does not exist")
    out = reproduce(doc, args.names, check=args.check, fast=args.fast, workers=args.workers,
                    figures=root / "docs" / "figures", progress=not args.quiet)
    for p in out.problems:
        print(f"aicosim: {p}", file=sys.stderr)
    for f in out.failures:
        print(f"aicosim: {f}", file=sys.stderr)
    for c in out.changes:
        print(f"updated {c}")
    for paper, w in sorted(out.walls.items()):
        print(f"{paper}: {w:.1f} s of experiment wall time")
    if args.check and not args.quiet and out.unconverted:
        print(f"{len(out.unconverted)} table rows are not converted yet (numbers without markers):")
        for r in out.unconverted:
            print(f"  line {r.line}: {r.section}, {r.label}")
    if out.problems or out.failures:
        return 1
    print("check passed" if args.check else f"{doc}: {len(out.changes)} values changed")
    return 0


# --------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aicosim", description="Adaptive inverse tracking controllers as FMUs: "
                                "build FMUs and SSP loops, run and inspect them.")
    p.add_argument("-v", "--verbose", action="store_true", help="show FMU info messages too")
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build FMUs (controllers/, plants/) and SSPs (ssp/) incrementally")
    b.add_argument("names", nargs="*", help="only these FMUs or loops (default: all)")
    b.add_argument("--out", help="output folder (default: fmus/ in the project)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_build)

    r = sub.add_parser("run", help="run a loop (name in ssp/, loop folder or .ssp file)")
    r.add_argument("loop")
    r.add_argument("--start-time", type=float, help="default: the SSD's DefaultExperiment")
    r.add_argument("--stop-time", type=float, help="default: the SSD's DefaultExperiment")
    r.add_argument("--step-size", type=float, help="base communication step (default: the SSD's)")
    r.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    r.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override a parameter or input start value (repeatable)")
    r.add_argument("--variant", help="apply the loop's variants/<VARIANT>.ssv parameter set")
    r.add_argument("--record", action="append", metavar="PATTERN",
                   help="record variables matching a glob on component.variable (repeatable; "
                        "default: every connector)")
    r.add_argument("-o", "--output", help="CSV file (default: <loop>.csv)")
    r.add_argument("--plot", help="PNG file with reference, output, control and error")
    r.add_argument("--real-time", type=float, nargs="?", const=1.0, metavar="FACTOR",
                   help="pace the run to the wall clock (FACTOR x real time, default 1) and report overruns")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    r.set_defaults(func=cmd_run)

    i = sub.add_parser("info", help="describe an FMU or a loop")
    i.add_argument("path")
    i.set_defaults(func=cmd_info)

    v = sub.add_parser("validate", help="validate FMUs (fmpy) and loops (SSP schemas + semantic checks)")
    v.add_argument("paths", nargs="*", help="FMU files or loops (default: everything built and in ssp/)")
    v.set_defaults(func=cmd_validate)

    sw = sub.add_parser("sweep", help="run a family of runs of a loop (grid x seeds) on Dask, with metrics")
    sw.add_argument("loop")
    sw.add_argument("--vary", action="append", default=[], metavar="COMP.VAR=V1,V2,...|START:STOP:NUM[:log]",
                    help="a grid axis (repeatable; several axes combine as a product)")
    sw.add_argument("--seeds", type=int, help="runs per grid point with independent seeds for every seed parameter")
    sw.add_argument("--seed-param", action="append", metavar="COMP.VAR",
                    help="vary only these seed parameters (repeatable)")
    sw.add_argument("--seed-base", type=int, default=0, help="base of the seed sequence (default 0)")
    sw.add_argument("--metric", action="append", metavar="NAME[:WINDOW]",
                    help="rms, mse, max, mean, sigma, settling [:all|last-half|last-S|from-T|T0-T1] "
                         "(repeatable; default rms:last-half)")
    sw.add_argument("--reference", help="reference signal comp.var (default: the SSD's tracking pairs)")
    sw.add_argument("--output-signal", help="output signal comp.var (default: the SSD's tracking pairs)")
    sw.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE", help="fixed override")
    sw.add_argument("--variant")
    sw.add_argument("--stop-time", type=float)
    sw.add_argument("--step-size", type=float)
    sw.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"])
    sw.add_argument("-o", "--output", help="result CSV (default: <loop>_sweep.csv)")
    sw.add_argument("--plot", help="PNG: metric against the first varied parameter, spread over seeds")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler instead")
    sw.add_argument("-q", "--quiet", action="store_true")
    sw.set_defaults(func=cmd_sweep)

    ex = sub.add_parser("export", help="pack a loop into one co-simulation FMU (fmpy container, Jacobi)")
    ex.add_argument("loop")
    ex.add_argument("-o", "--output", help="FMU file (default: <loop>.fmu)")
    ex.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                    help="override a parameter before export (repeatable)")
    ex.add_argument("--variant")
    ex.add_argument("--step-size", type=float, help="the container's fixed step (default: the SSD's base step)")
    ex.add_argument("--stop-time", type=float, help="the FMU's DefaultExperiment stop time")
    ex.set_defaults(func=cmd_export)

    dc = sub.add_parser("docs", help="regenerate the FMU list in docs/using-the-fmus.md from the FMUs")
    dc.add_argument("--check", action="store_true", help="only check that the document is up to date")
    dc.set_defaults(func=cmd_docs)

    rp = sub.add_parser("reproduce", help="rerun the experiments behind docs/reproduction.md and fill in its numbers")
    rp.add_argument("names", nargs="*", metavar="PAPER", help="papers (lnt, ...) or experiments (lnt.open_loop); "
                    "default: all")
    rp.add_argument("--check", action="store_true", help="rewrite nothing; fail naming the row when a committed "
                    "number differs from the regenerated one beyond its printed precision")
    rp.add_argument("--fast", action="store_true", help="only the fast experiments (the CI subset)")
    rp.add_argument("--workers", type=int, help="parallel worker processes (default: one per core; 1: in-process)")
    rp.add_argument("--doc", help="the document (default: docs/reproduction.md of the project)")
    rp.add_argument("-q", "--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)

    lst = sub.add_parser("list", help="the loops in ssp/")
    lst.set_defaults(func=cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s", stream=sys.stderr)
    try:
        return args.func(args)
    except AicoError as e:
        print(f"aicosim: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("aicosim: interrupted", file=sys.stderr)
        return 130
    except Exception:  # noqa: BLE001 - internal error: show everything
        traceback.print_exc()
        print("aicosim: internal error (the traceback above is a bug; please report it)", file=sys.stderr)
        return 1


def console_main() -> None:
    """Entry point of the ``aicosim`` command: :func:`main`, then an exit that skips C exit handlers.

    pythonfmu 0.7's FMU libraries destroy their interpreter state twice when a
    process exits normally (a static ``shared_ptr`` is destroyed by the exit
    handlers, then the library destructor assigns to it; valgrind shows the
    use after free, glibc sometimes aborts with "corrupted double-linked list"
    after all output was written).  Once every file is written and the streams
    are flushed, the command leaves with ``os._exit``, which runs neither.
    """
    from aicosim.fmi import exit_process

    exit_process(main())


if __name__ == "__main__":
    console_main()
