"""The whole check of docs/reproduction.md: ``aicosim reproduce --check`` for every paper, timed.

Usage::

    python benchmarks/reproduce_all.py [PAPER ...] [--workers 2]

Runs every experiment of the chosen papers (default: all) on a local Dask cluster (one worker per
core) and compares each marked number of docs/reproduction.md with the regenerated one; exits 1
naming the row and the number on a difference, as ``aicosim reproduce --check`` does, and lists the
numbers declared CPU-dependent (``~``) that differ, without failing.  Prints the
elapsed wall time of the whole check and, per paper, the experiments' wall time summed (the figure
``aicosim reproduce`` writes into the document).  CI runs only the fast subset
(``tests/test_reproduce.py``: ``aicosim reproduce --check --fast``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aicosim.reproducing import reproduce  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("papers", nargs="*")
    ap.add_argument("--workers", type=int)
    args = ap.parse_args()
    t0 = time.perf_counter()
    out = reproduce(ROOT / "docs" / "reproduction.md", args.papers, check=True, workers=args.workers)
    wall = time.perf_counter() - t0
    for p in out.problems:
        print(p)
    for f in out.failures:
        print(f)
    for p in out.varies:
        print(f"varies with the CPU (not a failure): {p}")
    for paper, w in sorted(out.walls.items()):
        print(f"{paper}: experiments {w:.1f} s (summed over its experiments)")
    print(f"whole check: {wall:.1f} s elapsed; {len(out.problems) + len(out.failures)} problems; "
          f"{len(out.varies)} CPU-dependent numbers differ; "
          f"{len(out.unconverted)} table rows not converted yet")
    return 1 if out.problems or out.failures else 0


if __name__ == "__main__":
    from aicosim.fmi import exit_process

    exit_process(main())
