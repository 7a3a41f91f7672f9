"""The ``aicosim`` command line: build, run, sweep, export, info, validate, list, docs, reproduce.

Exit codes: 0 success; 2 user error (bad option, file, SSD, parameter; also a run
that cannot fit, refused before it starts); 1 the simulation failed (an FMU error,
a NaN or Inf) or an internal error (shown with a traceback, the only case that
shows one); 128 + the signal number when interrupted: 130 SIGINT (Ctrl-C, once or
repeatedly), 143 SIGTERM, 129 SIGHUP.  An interrupted run stops at a step
boundary and writes the rows so far; no temporary file is left.
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import traceback
from contextlib import contextmanager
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
    from aicosim.building import build, build_dir

    root = _root()
    out = Path(args.out) if args.out else None

    def progress(path, rebuilt):
        if rebuilt or args.verbose:
            print(f"{'built' if rebuilt else 'up to date'}: {path}")

    report = build(root, out, force=args.force, only=args.names or None, progress=progress)
    n = len(report.fmus) + len(report.ssps)
    print(f"{len(report.rebuilt)} of {n} artefacts rebuilt "
          f"({len(report.fmus)} FMUs, {len(report.ssps)} SSPs) in {out or build_dir(root)}")
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------- run
def resolve_loop(arg: str, build_first: bool = True, quiet: bool = False) -> tuple[Path, list[Path]]:
    """A loop argument -> (path to load, FMU folders); builds project loops first (progress on stderr)."""
    from aicosim.building import build, build_dir, ssp_dir
    from aicosim.loading import find_loop

    root = _root()
    fmus = build_dir(root)
    path = find_loop(arg, [ssp_dir(root)])
    resolved = path.resolve()
    project_loop = resolved.parent == ssp_dir(root).resolve() and resolved.is_dir()
    if project_loop and build_first:
        from aicosim.console import BuildProgress

        announce = BuildProgress(f"the FMUs and the SSP of {resolved.name}", quiet=quiet)
        report = build(root, fmus, only=[resolved.name], announce=announce)
        announce.done()
        return report.ssps[resolved.name], [fmus]
    return path, [fmus]


def check_outputs(system, outputs: list[tuple[str, str | None]]) -> None:
    """Exit 2 before anything runs if an output is an input of the run or not a regular file.

    The inputs are the files the load read (the archive, or the loop folder's
    files and the FMUs it uses) and, for a project loop run from its built
    archive, the source folder ``ssp/<loop>``.
    """
    from aicosim.safety import check_outputs as check

    dirs = list(system.input_dirs)
    root = _root()
    p = Path(system.path)
    if p.suffix == ".ssp" and p.resolve().parent == (root / "fmus").resolve() and (root / "ssp" / p.stem).is_dir():
        dirs.append(root / "ssp" / p.stem)
    check([(o, Path(v)) for o, v in outputs if v], system.inputs, dirs)


def cmd_run(args) -> int:
    from aicosim.loading import load_system
    from aicosim.observing import check_writable
    from aicosim.plotting import check_plot_path, plot_result, read_plot_spec
    from aicosim.stepping import run

    path, fmu_dirs = resolve_loop(args.loop, quiet=args.quiet)
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem or 'result'}.csv")
    check_writable(out)
    if args.plot:
        check_writable(Path(args.plot))
    real_time = args.real_time
    if real_time is not None and not (real_time > 0 and math.isfinite(real_time)):
        raise UserError(f"--real-time factor must be a positive number (got {real_time})")
    signals = getattr(args, "signals", None) or _Signals()
    # From here FMU code runs in this process: a signal only sets a flag, polled between chunks of
    # steps (pythonfmu makes an exception raised inside an FMU's Python code fatal).
    with signals.deferred() as stop, load_system(path, fmu_dirs=fmu_dirs, variant=args.variant,
                                                 overrides=args.set) as system:
        check_outputs(system, [("--output", str(out)), ("--plot", args.plot)])
        if args.plot:
            check_plot_path(Path(args.plot))
        spec = read_plot_spec(system.ssd_file)
        bar = _Bar(args.quiet)
        try:
            outcome = run(system, output=out, progress=bar, interrupted=stop.requested, real_time=real_time,
                          algorithm=args.algorithm, start_time=args.start_time, stop_time=args.stop_time,
                          step_size=args.step_size, record=args.record, record_every=args.record_every)
        finally:
            bar.close()
        failure, rows, span = outcome.failure, outcome.rows, outcome.span
        interrupted = stop.signum
        # after SIGTERM or SIGHUP the process is expected to end promptly: no plot
        if args.plot and len(outcome.result) > 1 and interrupted in (None, signal.SIGINT):
            note = None
            if failure is not None:
                note = f"run stopped at t = {getattr(failure, 'time', None) or span[1]:g} s: see the console"
            elif interrupted is not None:
                note = "run interrupted"
            plot_result(outcome.result, Path(args.plot), spec, title=system.name, note=note)
        if outcome.real_time is not None:
            print(outcome.real_time)
        span_text = f"t = {span[0]:g} .. {span[1]:g} s" if span else "no rows"
        if failure is not None:
            what = "simulation failed" if isinstance(failure, SimulationError) else "error"
            print(f"aicosim: {what}: {failure}", file=sys.stderr)
            print(f"results so far ({rows} rows, {span_text}) written to {out}", file=sys.stderr)
            return failure.exit_code
        if interrupted is not None:
            print(f"aicosim: interrupted ({_signal_name(interrupted)}); results so far ({rows} rows, "
                  f"{span_text}) written to {out}", file=sys.stderr)
            return 128 + interrupted
        if not args.quiet:
            print(f"{system.name}: {rows} rows ({span_text}, {args.algorithm}) written to {out}"
                  + (f"; plot {args.plot}" if args.plot else ""))
    return 0


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class _Signals:
    """SIGINT, SIGTERM and SIGHUP end a command with exit code 128 + signal number (130, 143, 129).

    By default the first of them raises :class:`Interrupted` (a KeyboardInterrupt) where the
    program is, so that ``finally`` blocks remove temporary files; repeats are ignored, so that a
    second Ctrl-C cannot interrupt that cleanup.  Inside :meth:`deferred` (while FMU code runs
    in the process) a signal only records itself: the run polls :meth:`requested` between
    chunks of steps, stops at a step boundary, writes the rows so far and cleans up.
    """

    NAMES = ("SIGINT", "SIGTERM", "SIGHUP")

    def __init__(self):
        self.signum: int | None = None
        self._defer = 0
        self._old: dict = {}
        self._entered = False

    def __enter__(self):
        self._entered = True
        for name in self.NAMES:
            sig = getattr(signal, name, None)
            if sig is None:
                continue
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:          # not in the main thread: leave the signals alone
                break
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}
        self._entered = False

    def _handler(self, signum, frame):
        if self.signum is not None:
            return
        self.signum = signum
        if not self._defer:
            raise Interrupted(signum)

    def requested(self) -> bool:
        return self.signum is not None

    @contextmanager
    def deferred(self):
        enter = not self._entered       # used without being entered (cmd_run called directly): enter now
        if enter:
            self.__enter__()
        try:
            if self.signum is not None:     # arrived before: stop now, nothing started yet
                raise Interrupted(self.signum)
            self._defer += 1
            try:
                yield self
            finally:
                self._defer -= 1
        finally:
            if enter:
                self.__exit__()


class Interrupted(KeyboardInterrupt):
    """A SIGINT, SIGTERM or SIGHUP; the command exits with 128 + ``signum``."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _Bar:
    """The progress bar of a run (``progress`` of :func:`aicosim.stepping.run`): made when the run
    knows its number of steps, shown only if it lasts longer than 1.5 s and only on a terminal."""

    def __init__(self, quiet: bool):
        self.quiet, self.bar = quiet, None

    def __call__(self, total: int):
        if self.quiet:
            return None
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="step", unit_scale=True, delay=1.5, disable=None,
                        file=sys.stderr, leave=False, dynamic_ncols=True)
        return self.bar.update

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# --------------------------------------------------------------------- info
def cmd_info(args) -> int:
    from aicosim.loading import load_system

    p = Path(args.path)
    if p.suffix == ".fmu":
        return _info_fmu(p)
    path, fmu_dirs = resolve_loop(args.path)
    with load_system(path, fmu_dirs=fmu_dirs) as system:
        _info_system(system)
    from aicosim.building import ssp_dir
    from aicosim.jacobi import info_lines, load

    loops = ssp_dir(_root())
    here = Path(path).resolve()
    if here.parent in (loops.resolve(), *(d.resolve() for d in fmu_dirs)) and (loops / here.stem).is_dir():
        print("\n".join(info_lines(load(loops), here.stem)))    # one of ours: what a Jacobi importer gets
    return 0


def _info_fmu(p: Path) -> int:
    from aicosim.loading import read_fmu_description

    md = read_fmu_description(p)
    print(f"{md.modelName}  (FMI {md.fmiVersion} co-simulation, {md.generationTool})")
    if md.description:
        print(f"  {md.description}")
    from aicosim.requirements import read_needs
    print(f"  host needs: {read_needs(p) or 'not stated (not built by this aicosim)'}")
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
        print(f"  Gauss-Seidel order: {' -> '.join(order)} (state outputs latched at the start of each step)")
    except UserError as e:
        print(f"  Gauss-Seidel order: none ({e})")


# ----------------------------------------------------------------- validate
def cmd_validate(args) -> int:
    from fmpy.validation import validate_fmu

    from aicosim.loading import load_system, read_fmu_description
    from aicosim.ordering import gauss_seidel_order

    root = _root()
    paths = [Path(p) for p in args.paths]
    if not paths:
        from aicosim.building import build, build_dir, loop_dirs, ssp_dir

        build(root)
        paths = sorted(build_dir(root).glob("*.fmu")) + loop_dirs(ssp_dir(root))
    problems = 0
    for p in paths:
        if p.suffix == ".fmu":
            if not p.is_file():
                print(f"FAIL {p}: no such file")
                problems += 1
                continue
            try:
                read_fmu_description(p)
            except UserError as e:
                print(f"FAIL {e}")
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

    from aicosim.building import loop_dirs, ssp_dir
    from aicosim.loading import NS

    folder = ssp_dir(_root())
    loops = loop_dirs(folder)
    if not loops:
        raise UserError(f"no loops found: {folder} holds no <loop>/SystemStructure.ssd "
                        f"({'it does not exist' if not folder.is_dir() else 'no folder in it has one'}); "
                        "a broken installation?")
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

    from aicosim.exporting import export_container, export_loop
    from aicosim.loading import load_system
    from aicosim.observing import check_writable

    path, fmu_dirs = resolve_loop(args.loop)
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem}.fmu")
    check_writable(out)
    with load_system(path, fmu_dirs=fmu_dirs, variant=args.variant, overrides=args.set) as system:
        check_outputs(system, [("--output", str(out))])
        if args.container:
            if args.algorithm not in (None, "jacobi"):
                raise UserError("--container steps the loop Jacobi only; it cannot take --algorithm "
                                f"{args.algorithm}")
            export_container(system, out, step_size=args.step_size, stop_time=args.stop_time)
            how = "fmpy container, Jacobi"
        else:
            algorithm = args.algorithm or "gauss-seidel"
            export_loop(system, out, step_size=args.step_size, stop_time=args.stop_time, algorithm=algorithm)
            how = f"our master inside, {algorithm}"
    problems = validate_fmu(str(out))
    if problems:
        raise AicoError(f"{out}: the exported FMU does not validate: " + "; ".join(problems))
    print(f"{out}: loop {system.name} as one co-simulation FMU ({len(system.components)} components; {how})")
    return 0


# --------------------------------------------------------------------- docs
def cmd_docs(args) -> int:
    from aicosim.building import build
    from aicosim.fmudocs import update

    root = _root()
    doc = root / "docs" / "using-the-fmus.md"
    if not doc.is_file():
        raise UserError(f"{doc}: no such file; 'aicosim docs' updates the document of a checkout")
    report = build(root)
    ok = update(doc, list(report.fmus.values()), check=args.check)
    if args.check:
        if not ok:
            print(f"{doc} is out of date with the FMUs; run: aicosim docs", file=sys.stderr)
            return 1
        print(f"{doc} is up to date ({len(report.fmus)} FMUs)")
    else:
        print(f"{doc}: {'unchanged' if ok else 'updated'} ({len(report.fmus)} FMUs)")
    return 0


# ------------------------------------------------------------------- jacobi
def cmd_jacobi(args) -> int:
    """Every loop under Gauss-Seidel and Jacobi: ssp/jacobi.json, docs/jacobi.md, README (or --check them)."""
    from aicosim.jacobi import regenerate

    problems = regenerate(_root(), check=args.check, workers=args.workers, quiet=args.quiet)
    for p in problems:
        print(f"aicosim: {p}", file=sys.stderr)
    if problems:
        return 1
    print("check passed" if args.check else "ssp/jacobi.json, docs/jacobi.md and README.md regenerated")
    return 0


# --------------------------------------------------------------- crosscheck
def cmd_crosscheck(args) -> int:
    from aicosim.building import build
    from aicosim.crosscheck import IMPORTERS, NOT_CROSSCHECKED, crosscheck

    report = build(_root())
    names = args.names or sorted(n for n in report.fmus if n not in NOT_CROSSCHECKED)
    unknown = [n for n in names if n not in report.fmus]
    if unknown:
        raise UserError(f"no FMU named {', '.join(unknown)}; the FMUs are: {', '.join(sorted(report.fmus))}")
    importers = args.importers.split(",") if args.importers else list(IMPORTERS)
    verdicts = crosscheck(Path(args.output), {n: report.fmus[n] for n in names}, report.fmus["SineSource"],
                          importers=importers)
    failed = sorted(f"{m} ({i})" for (i, m), ok in verdicts.items() if not ok)
    print(f"{len(verdicts) - len(failed)} of {len(verdicts)} importer results passed; tree in {args.output}"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


# -------------------------------------------------------------------- sweep
def cmd_sweep(args) -> int:
    from aicosim.loading import load_system
    from aicosim.observing import check_writable
    from aicosim.sweeping import format_summary, plot_sweep, prepare_sweep, summarise, sweep

    path, fmu_dirs = resolve_loop(args.loop, quiet=args.quiet)
    if not str(path).endswith(".ssp"):
        raise UserError(f"{args.loop}: a sweep runs a built .ssp archive (a loop name in ssp/ or an .ssp file)")
    for opt, v in (("--seeds", args.seeds), ("--workers", args.workers)):
        if v is not None and v < 1:
            raise UserError(f"{opt} {v}: must be at least 1")
    out = Path(args.output) if args.output else Path(f"{Path(args.loop).stem}_sweep.csv")
    check_writable(out)
    if args.plot:
        from aicosim.plotting import check_plot_path

        check_writable(Path(args.plot))
    with load_system(path, variant=args.variant, overrides=args.set) as system:
        check_outputs(system, [("--output", str(out)), ("--plot", args.plot)])
        if args.plot:
            check_plot_path(Path(args.plot))
        options = {k: v for k, v in (("stop_time", args.stop_time), ("step_size", args.step_size),
                                     ("algorithm", args.algorithm), ("variant", args.variant),
                                     ("record_every", args.record_every)) if v is not None}
        spec, runs = prepare_sweep(system, Path(path), name=args.loop, vary=args.vary, metrics=args.metric,
                                   reference=args.reference, output_signal=args.output_signal,
                                   n_seeds=args.seeds, seed_params=args.seed_param, seed_base=args.seed_base,
                                   fixed=args.set, options=options,
                                   workers=None if args.scheduler else (args.workers or os.cpu_count() or 1))
    say = (lambda *a, **k: None) if args.quiet else print     # -q: nothing on stdout
    say(f"sweep of {system.name}: {len(runs)} runs ({len(runs) // max(1, args.seeds or 1)} grid points"
        f"{f' x {args.seeds} seeds' if args.seeds else ''}) -> {out}")
    t0 = __import__("time").perf_counter()
    try:
        runs, rows, raw = sweep(spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", 2)
        print(f"aicosim: sweep interrupted ({_signal_name(signum)}); the finished rows are in {out}",
              file=sys.stderr)
        return 128 + signum
    wall = __import__("time").perf_counter() - t0
    table = summarise(spec, runs, raw)
    say(format_summary(spec, table))
    failed = sum(1 for o in raw.values() if o["status"] != "ok")
    say(f"{len(raw)} runs, {failed} failed, {wall:.1f} s wall; rows in {out}")
    if args.plot:
        plot_sweep(spec, table, Path(args.plot), title=f"{system.name}: sweep", raw=raw)
        say(f"plot {args.plot}")
    return 0


# ---------------------------------------------------------------- reproduce
def cmd_reproduce(args) -> int:
    """Regenerate (or with --check compare) the marked numbers of docs/reproduction.md."""
    from aicosim.reproducing import reproduce

    root = _root()
    doc = Path(args.doc) if args.doc else root / "docs" / "reproduction.md"
    if not doc.is_file():
        raise UserError(f"reproduce: {doc} does not exist")
    # figures go beside the document (docs/figures for the project's; COPY's folder/figures for --doc COPY)
    figures = Path(args.figures) if args.figures else doc.parent / "figures"
    out = reproduce(doc, args.names, check=args.check, fast=args.fast, workers=args.workers,
                    figures=figures, progress=not args.quiet)
    for p in out.problems:
        print(f"aicosim: {p}", file=sys.stderr)
    for f in out.failures:
        print(f"aicosim: {f}", file=sys.stderr)
    for p in out.varies:
        print(f"varies with the CPU (not a failure): {p}")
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
LOOP_HELP = "a loop name (see 'aicosim list'), a loop folder with SystemStructure.ssd, or an .ssp file"


def _version() -> str:
    from aicosim import __version__

    return f"aicosim {__version__} (Python {sys.version.split()[0]})"


def _steps(text: str) -> int:
    """A whole number of steps >= 1 (argparse type)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of steps >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of steps >= 1, got {text!r}")
    return n


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aicosim", description="Adaptive inverse tracking controllers as FMUs: "
                                "build FMUs and SSP loops, run and inspect them.")
    p.add_argument("-v", "--verbose", action="store_true", help="show FMU info messages too")
    p.add_argument("--version", action="version", version=_version())
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("build", help="build FMUs (controllers/, plants/) and SSPs (ssp/) incrementally")
    b.add_argument("names", nargs="*", help="only these FMUs or loops (default: all)")
    b.add_argument("--out", help="output folder (default: fmus/ in a checkout; installed, $AICOSIM_CACHE "
                                 "or the user cache folder)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_build)

    r = sub.add_parser("run", help="run a loop (name in ssp/, loop folder or .ssp file)")
    r.add_argument("loop", help=LOOP_HELP)
    r.add_argument("--start-time", type=float, help="default: the SSD's DefaultExperiment")
    r.add_argument("--stop-time", type=float, help="default: the SSD's DefaultExperiment")
    r.add_argument("--step-size", type=float, help="base communication step (default: the SSD's)")
    r.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel",
                   help="default: gauss-seidel (see the README for both)")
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
    r.add_argument("--record-every", type=_steps, default=1, metavar="N",
                   help="record every N-th step (rows at t0, t0 + N h, ...; default 1: every step)")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="no build progress, progress bar or summary (warnings and errors still show)")
    r.set_defaults(func=cmd_run)

    i = sub.add_parser("info", help="describe an FMU or a loop")
    i.add_argument("path", help="an .fmu file, or a loop: " + LOOP_HELP)
    i.set_defaults(func=cmd_info)

    v = sub.add_parser("validate", help="validate FMUs (fmpy) and loops (SSP schemas + semantic checks)")
    v.add_argument("paths", nargs="*", help="FMU files or loops (default: everything built and in ssp/)")
    v.set_defaults(func=cmd_validate)

    sw = sub.add_parser("sweep", help="run a family of runs of a loop (grid x seeds) on Dask, with metrics")
    sw.add_argument("loop", help=LOOP_HELP + " (a folder is not enough: a sweep runs the .ssp)")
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
    sw.add_argument("--variant", help="apply the loop's variants/<VARIANT>.ssv parameter set to every run")
    sw.add_argument("--stop-time", type=float, help="default: the SSD's DefaultExperiment")
    sw.add_argument("--step-size", type=float, help="base communication step (default: the SSD's)")
    sw.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], help="default: gauss-seidel")
    sw.add_argument("--record-every", type=_steps, metavar="N",
                    help="record every N-th step for the metrics (default 1: every step)")
    sw.add_argument("-o", "--output", help="result CSV (default: <loop>_sweep.csv)")
    sw.add_argument("--plot", help="PNG: metric against the first varied parameter, spread over seeds")
    sw.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler instead")
    sw.add_argument("-q", "--quiet", action="store_true",
                    help="print nothing on stdout (no table, no summary) and no progress; warnings still show")
    sw.set_defaults(func=cmd_sweep)

    ex = sub.add_parser("export", help="pack a loop into one co-simulation FMU that runs it as 'aicosim run' does "
                                       "(--container: fmpy's container FMU, Jacobi)")
    ex.add_argument("loop", help=LOOP_HELP)
    ex.add_argument("-o", "--output", help="FMU file (default: <loop>.fmu)")
    ex.add_argument("--set", action="append", default=[], metavar="COMP.VAR=VALUE",
                    help="override a parameter before export (repeatable)")
    ex.add_argument("--variant", help="apply the loop's variants/<VARIANT>.ssv parameter set")
    ex.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"],
                    help="how the FMU steps the loop inside (default: gauss-seidel, as 'aicosim run')")
    ex.add_argument("--container", action="store_true",
                    help="make fmpy's container FMU instead (a Rust binary that steps the loop Jacobi, "
                         "like libcosim and ecos; no Python master inside)")
    ex.add_argument("--step-size", type=float, help="the base step inside (default: the SSD's base step)")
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
    rp.add_argument("--figures", metavar="DIR", help="where the figures are drawn (default: the folder "
                    "'figures' beside the document, i.e. docs/figures for the project's)")
    rp.add_argument("-q", "--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)

    jc = sub.add_parser("jacobi", help="run every loop under Gauss-Seidel and Jacobi (what libcosim and ecos run); "
                                       "write ssp/jacobi.json, the table of docs/jacobi.md and the README list")
    jc.add_argument("--check", action="store_true", help="rewrite nothing; fail naming each row that differs")
    jc.add_argument("--workers", type=int, help="parallel worker processes (default: one per core; 1: in-process)")
    jc.add_argument("-q", "--quiet", action="store_true")
    jc.set_defaults(func=cmd_jacobi)

    xc = sub.add_parser("crosscheck", help="write an FMI cross-check vendor tree: every FMU, its reference, "
                                           "and fmpy's, libcosim's and ecos's results")
    xc.add_argument("-o", "--output", required=True, help="folder of the vendor tree")
    xc.add_argument("names", nargs="*", help="FMU names (default: every FMU)")
    xc.add_argument("--importers", help="comma-separated subset of fmpy,libcosim,ecos (default: all)")
    xc.set_defaults(func=cmd_crosscheck)

    lst = sub.add_parser("list", help="the loops that come with aicosim (ssp/), one line each")
    lst.set_defaults(func=cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    from aicosim.console import configure_logging, stdout_closed

    configure_logging(args.verbose)
    signals = _Signals()
    args.signals = signals
    try:
        with signals:
            return args.func(args)
    except BrokenPipeError:          # the reader went away (aicosim list | head -1): not an error
        stdout_closed()
        return 0
    except AicoError as e:
        print(f"aicosim: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", 2)
        print(f"aicosim: interrupted ({_signal_name(signum)})", file=sys.stderr)
        return 128 + signum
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
    from aicosim.console import stdout_closed
    from aicosim.fmi import exit_process

    code = main()
    try:
        sys.stdout.flush()           # what is still buffered goes now, while a closed pipe can be handled
    except BrokenPipeError:
        stdout_closed()
    exit_process(code)


if __name__ == "__main__":
    console_main()
