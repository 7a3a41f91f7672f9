"""Aftab & Shafiq 2015 (LNT): the studies of docs/reproduction.md's table "The same studies as Dask sweeps".

Ex. 2 (``lnt_ex2_map``) with the paper's parameters, 200 s per run, through the sweep machinery of
``aicosim sweep`` (:func:`aicosim.sweeping.prepare_sweep`, :func:`~aicosim.sweeping.run_one`): each experiment
is the sweep the table quotes, and its runs go to the Dask cluster of ``aicosim reproduce`` (submitted from
the experiment's worker, as ``aicosim sweep`` submits them), or run one after the other in-process with
``--workers 1``.  87 runs of 200 s in all: not fast.
"""
from __future__ import annotations

import time

import numpy as np

from aicosim.reproducing import experiment

LOOP = "lnt_ex2_map"
STOP = 200.0
METRICS = ["sigma:last-half", "rms:last-half"]


def run_sweep(ctx, vary, n_seeds, seed_params, figure=None, title=""):
    """The sweep ``aicosim sweep LOOP --vary ... --seeds N [--seed-param ...] --stop-time 200``: (spec, runs, raw)."""
    from aicosim.loading import load_system
    from aicosim.sweeping import STATUS_OK, plot_sweep, prepare_sweep, run_one, summarise

    ssp = ctx.ssps[LOOP]
    with load_system(ssp) as system:
        spec, runs = prepare_sweep(system, ssp, name=LOOP, vary=vary, metrics=METRICS, n_seeds=n_seeds,
                                   seed_params=seed_params, options={"stop_time": STOP})

    def args(r):
        return (str(ssp), "", spec.fixed + r.overrides, spec.options, spec.metrics, spec.pairs, str(ssp))

    try:
        from distributed import worker_client

        with worker_client() as client:          # on a reproduce worker: the runs spread over the cluster
            futs = [client.submit(run_one, *args(r), pure=False, key=f"aicosim-reproduce-run-{r.index}-{time.time_ns()}")
                    for r in runs]
            outs = client.gather(futs)
    except ValueError:                           # not on a Dask worker (--workers 1): in this process
        outs = [run_one(*args(r)) for r in runs]
    raw = {r.index: o for r, o in zip(runs, outs)}
    bad = [f"run {i}: {o['error']}" for i, o in raw.items() if o["status"] != STATUS_OK]
    if bad:
        raise RuntimeError(f"sweep of {LOOP}: {len(bad)} runs failed: {bad[0]}")
    if ctx.figures is not None and figure:
        plot_sweep(spec, summarise(spec, runs, raw), ctx.figures / figure, title=title, raw=raw)
    return raw


def _values(raw, metric):
    return np.array([o["metrics"][metric] for o in raw.values()])


@experiment("lnt", "sweep_fig11", figures=("lnt_fig11_sigma_vs_x.png",), numbers={
    "lnt.sw.fig11_sigma": ".5g", "lnt.sw.fig11_spread": "~.0e", "lnt.sw.fig11_runs": "d"})
def sweep_fig11(ctx):
    """Fig. 11 as a sweep: ``--vary lnt.x=0.01:10:13:log --seeds 3 --seed-param lnt.seed``: sigma over the last
    half, its mean and its spread (max - min) over every x and every weight seed."""
    raw = run_sweep(ctx, ["lnt.x=0.01:10:13:log"], 3, ["lnt.seed"], "lnt_fig11_sigma_vs_x.png",
                    f"{LOOP}: sigma against x (3 weight seeds per point)")
    s = _values(raw, "sigma:last-half")
    return {"lnt.sw.fig11_sigma": float(s.mean()), "lnt.sw.fig11_spread": float(np.ptp(s)),
            "lnt.sw.fig11_runs": len(raw)}


@experiment("lnt", "sweep_weights", figures=("lnt_montecarlo_weights.png",), numbers={
    "lnt.sw.w_rms": ".5g", "lnt.sw.w_sigma": ".5g", "lnt.sw.w_spread": "~.0e", "lnt.sw.w_runs": "d"})
def sweep_weights(ctx):
    """Monte Carlo over the initial weights: ``--seeds 24 --seed-param lnt.seed``: RMS error and sigma over the
    last half (means) and the larger of their spreads (max - min) over the seeds."""
    raw = run_sweep(ctx, [], 24, ["lnt.seed"], "lnt_montecarlo_weights.png", f"{LOOP}: 24 weight seeds")
    rms, sig = _values(raw, "rms:last-half"), _values(raw, "sigma:last-half")
    return {"lnt.sw.w_rms": float(rms.mean()), "lnt.sw.w_sigma": float(sig.mean()),
            "lnt.sw.w_spread": float(max(np.ptp(rms), np.ptp(sig))), "lnt.sw.w_runs": len(raw)}


@experiment("lnt", "sweep_noise", figures=("lnt_montecarlo_weights_and_noise.png",), numbers={
    "lnt.sw.n_rms": ".4g", "lnt.sw.n_rms_std": ".1g", "lnt.sw.n_rms_lo": ".4g", "lnt.sw.n_rms_hi": ".4g",
    "lnt.sw.n_sigma": ".3g", "lnt.sw.n_sigma_std": ".2g", "lnt.sw.n_sigma_lo": ".3g", "lnt.sw.n_sigma_hi": ".3g",
    "lnt.sw.n_runs": "d"})
def sweep_noise(ctx):
    """Monte Carlo over weights and measurement noise: ``--seeds 24`` over every seed parameter of the loop
    (``lnt.seed``, ``plant.seed``): mean, standard deviation, min and max of RMS error and sigma (last half)."""
    raw = run_sweep(ctx, [], 24, None, "lnt_montecarlo_weights_and_noise.png",
                    f"{LOOP}: 24 seeds of every seed parameter")
    v = {"lnt.sw.n_runs": len(raw)}
    for key, metric in (("rms", "rms:last-half"), ("sigma", "sigma:last-half")):
        x = _values(raw, metric)
        v[f"lnt.sw.n_{key}"], v[f"lnt.sw.n_{key}_std"] = float(x.mean()), float(x.std())
        v[f"lnt.sw.n_{key}_lo"], v[f"lnt.sw.n_{key}_hi"] = float(x.min()), float(x.max())
    return v
