"""Are the results of every loop the same as before a change?  Whole default runs, CSV against CSV.

Usage::

    python benchmarks/compare_results.py --save DIR      [--loops a,b] [--jobs 2]
    python benchmarks/compare_results.py --against DIR   [--loops a,b] [--jobs 2] [--stop-time T]

``--save`` runs every loop in ``ssp/`` and every variant (``ssp/<loop>/variants/*.ssv``) for its whole
default run with ``aicosim run`` (Gauss-Seidel) and keeps each CSV and exit status in DIR; do this on
the commit before a change (``--tree`` runs another checkout, e.g. ``git worktree add ../before REV``).  ``--against`` runs the same on the current tree and prints, per case,
``identical`` (byte-equal CSV, same exit status) or the largest absolute and relative difference,
the column and time where the difference is largest, the first time any value differs, and both row
counts.  ``--stop-time`` runs shorter and compares with the saved run's first rows (a quick check
while working).  The exit status is 1 when any case differs.

Every case's CSV is kept: all of them take about 2 GB and 3-4 minutes on two cores.

A change meant to be a pure speed-up should print ``identical`` for every case; a change that moves
results at rounding level shows it here, and a loop that diverges or is chaotic shows how far it
amplifies that.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def tag(case) -> str:
    return case.loop if case.variant is None else f"{case.loop}@{case.variant}"


def run(tree: Path, case, out: Path, stop_time: float | None) -> int:
    """``aicosim run`` of one case, with the aicosim of the checkout ``tree``, into ``out`` (its own TMPDIR,
    removed after); the exit status."""
    cmd = [sys.executable, "-m", "aicosim", "run", case.loop, "-q", "-o", str(out)]
    if case.variant:
        cmd += ["--variant", case.variant]
    if stop_time is not None:
        cmd += ["--stop-time", repr(stop_time)]
    tmp = tempfile.mkdtemp(prefix="aicosim_compare_")
    try:
        env = dict(os.environ, TMPDIR=tmp, PYTHONPATH=os.pathsep.join(
            [str(tree), *filter(None, [os.environ.get("PYTHONPATH")])]))
        p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return p.returncode


def read(path: Path, rows: int | None = None) -> tuple[list[str], np.ndarray]:
    with open(path) as f:
        header = f.readline().strip().split(",")
        lines = f.readlines() if rows is None else [f.readline() for _ in range(rows)]
    data = np.loadtxt([ln for ln in lines if ln], delimiter=",", ndmin=2) if lines else np.zeros((0, len(header)))
    return header, data


def difference(before: Path, after: Path, prefix: bool) -> str:
    if not prefix and before.read_bytes() == after.read_bytes():
        return "identical"
    ha, b = read(after)
    hb, a = read(before, len(b) if prefix else None)
    if ha != hb:
        return f"columns differ: {hb} before, {ha} after"
    n = min(len(a), len(b))
    if n == len(a) == len(b) and np.array_equal(a, b, equal_nan=True):
        return "identical"
    x, y = a[:n], b[:n]
    d = np.abs(x - y)
    d[np.isnan(x) & np.isnan(y)] = 0.0
    big = np.maximum(np.abs(x), np.abs(y))
    rel = np.where(big > 1e-9, d / np.where(big > 0, big, 1.0), 0.0)
    if not d.any():
        return f"equal over the common {n} rows; rows {len(a)} before, {len(b)} after"
    i, j = np.unravel_index(np.nanargmax(d), d.shape)
    first = int(np.argmax(d.any(axis=1)))
    return (f"rows {len(a)} before, {len(b)} after; max abs {d[i, j]:.3g} ({ha[j]} at t = {x[i, 0]:.6g}); "
            f"max rel {np.nanmax(rel):.3g}; first difference at t = {x[first, 0]:.6g}")


def main() -> None:
    from aicosim.jacobi import cases

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--save", type=Path, help="run everything and keep the CSVs in this folder")
    what.add_argument("--against", type=Path, help="run everything and compare with the CSVs in this folder")
    ap.add_argument("--loops", default="", help="comma-separated loop names (default: every loop)")
    ap.add_argument("--tree", type=Path, default=ROOT, help="the checkout whose aicosim runs (default: this one; "
                    "e.g. a 'git worktree add' of the commit before a change, with --save)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="runs at once (default: the cores)")
    ap.add_argument("--stop-time", type=float, default=None, help="with --against: shorter runs, compared "
                    "with the saved runs' first rows")
    args = ap.parse_args()
    tree = args.tree.resolve()
    if not (tree / "aicosim" / "__init__.py").is_file():
        raise SystemExit(f"compare_results: {tree} is not an aicosim checkout")
    if args.save and args.stop_time is not None:
        ap.error("--stop-time goes with --against (a saved run is always the whole default run)")
    everything = cases(tree / "ssp")
    wanted = [n for n in args.loops.split(",") if n]
    unknown = sorted(set(wanted) - {c.loop for c in everything})
    if unknown:
        ap.error(f"unknown loop(s) {', '.join(unknown)} in {tree / 'ssp'}")
    todo = [c for c in everything if not wanted or c.loop in wanted]
    if args.save:
        args.save.mkdir(parents=True, exist_ok=True)

        def one(case):
            rc = run(tree, case, args.save / f"{tag(case)}.csv", None)
            (args.save / f"{tag(case)}.status").write_text(f"{rc}\n")
            return f"{tag(case):40s} saved (exit status {rc})"
    else:
        if not args.against.is_dir():
            raise SystemExit(f"compare_results: {args.against} is not a folder saved by --save")
        work = Path(tempfile.mkdtemp(prefix="aicosim_compare_"))

        def one(case):
            saved = args.against / f"{tag(case)}.csv"
            if not saved.exists():
                return f"{tag(case):40s} not saved in {args.against}"
            rc = run(tree, case, work / f"{tag(case)}.csv", args.stop_time)
            was = int((args.against / f"{tag(case)}.status").read_text())
            status = "" if rc == was else f" (exit status {was} before, {rc} after)"
            out = work / f"{tag(case)}.csv"
            text = difference(saved, out, args.stop_time is not None) if out.exists() else "no CSV written"
            out.unlink(missing_ok=True)
            return f"{tag(case):40s} {text}{status}"

    # a terminated run still removes its temporary folders (the finally clauses run)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    differs = False
    try:
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            for line in pool.map(one, todo):
                differs |= not line.split(None, 1)[1].startswith(("identical", "saved"))
                print(line, flush=True)
    finally:
        if args.against:
            shutil.rmtree(work, ignore_errors=True)
    sys.exit(1 if differs and args.against else 0)


if __name__ == "__main__":
    main()
