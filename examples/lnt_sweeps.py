"""LNT studies as Dask sweeps: Fig. 11 (sigma against the excitation x) and a Monte Carlo over initial weights.

Usage::

    python examples/lnt_sweeps.py [--loop lnt_ex2_map] [--stop-time 200] [--workers 2]

Both studies run through ``aicosim sweep`` (a LocalCluster of worker
processes); the result tables go to ``build/sweeps/`` and the figures to
``docs/figures/``:

* ``lnt_fig11_sigma_vs_x.png`` - sigma = max|e|/max|r| over the last half of
  the run against x from 0.01 to 10 (13 log-spaced values), three weight seeds
  per value (the spread over seeds is drawn);
* ``lnt_montecarlo_weights.png`` - the distribution of the steady-state RMS
  error and sigma over 24 initial-weight seeds (``lnt.seed``), all else equal;
* ``lnt_montecarlo_weights_and_noise.png`` - the same over 24 seeds of every
  seed parameter of the loop (weights and measurement noise).

What they show is written in docs/reproduction.md (LNT section).
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def summary(path: Path, col: str) -> str:
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    v = np.array([float(r[col]) for r in rows])
    return f"{col}: {len(v)} runs, mean {v.mean():.5g}, std {v.std():.3g}, min {v.min():.5g}, max {v.max():.5g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop", default="lnt_ex2_map")
    ap.add_argument("--stop-time", type=float, default=200.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from aicosim.cli import main as cli

    out = ROOT / "build" / "sweeps"
    out.mkdir(parents=True, exist_ok=True)
    figs = ROOT / "docs" / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    common = ["--stop-time", str(args.stop_time), "--workers", str(args.workers), "-q"]

    fig11 = out / f"{args.loop}_fig11.csv"
    assert cli(["sweep", args.loop, "--vary", "lnt.x=0.01:10:13:log", "--seeds", "3", "--seed-param", "lnt.seed",
                "--metric", "sigma:last-half", "--metric", "rms:last-half", "-o", str(fig11),
                "--plot", str(figs / "lnt_fig11_sigma_vs_x.png")] + common) == 0
    mc = out / f"{args.loop}_montecarlo.csv"
    assert cli(["sweep", args.loop, "--seeds", "24", "--seed-param", "lnt.seed", "--metric", "rms:last-half",
                "--metric", "sigma:last-half", "-o", str(mc),
                "--plot", str(figs / "lnt_montecarlo_weights.png")] + common) == 0
    # the same with the measurement-noise seed varied too (Ex. 2's noise is seeded by plant.seed)
    mc2 = out / f"{args.loop}_montecarlo_noise.csv"
    assert cli(["sweep", args.loop, "--seeds", "24", "--metric", "rms:last-half", "--metric", "sigma:last-half",
                "-o", str(mc2), "--plot", str(figs / "lnt_montecarlo_weights_and_noise.png")] + common) == 0
    print("Fig. 11:", summary(fig11, "sigma:last-half"))
    print("Monte Carlo, weights:", summary(mc, "rms:last-half"))
    print("Monte Carlo, weights:", summary(mc, "sigma:last-half"))
    print("Monte Carlo, weights and noise:", summary(mc2, "rms:last-half"))
    print("Monte Carlo, weights and noise:", summary(mc2, "sigma:last-half"))


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
