"""Sweep throughput on Dask: runs per second with 1 and 2 workers, and the Dask per-run overhead.

Usage::

    python benchmarks/sweep_scaling.py [--loop PATH.ssp] [--runs 16] [--stop-time 300]

Default loop: the ``walk`` test loop (a ramp and a seeded random walk, about
10 us per macro step), run long enough that one run takes a fraction of a
second.  Prints, from figures measured in the same process:

* serial: the runs one after the other in this process (``run_one``, no Dask);
* Dask LocalCluster with 1 and with 2 worker processes (one thread each),
  cluster start-up excluded, all runs submitted at once;
* speed-up of 2 workers over 1 (target >= 1.7 on 2 cores) and the Dask
  overhead per run, ``(t_dask_1 - t_serial) / runs``.
"""
from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop", help="an .ssp archive (default: the walk test loop, built now)")
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--stop-time", type=float, default=300.0)
    args = ap.parse_args()

    from dask.distributed import Client, LocalCluster, wait

    from aicosim.building import build
    from aicosim.sweeping import run_one

    if args.loop:
        ssp = Path(args.loop)
        pairs = [("ramp.y", "walk.x[1]")]
    else:
        rep = build(ROOT, ROOT / "tests" / "_build", extra_packages={"testfmus": ROOT / "tests" / "testfmus"},
                    ssp_roots=[ROOT / "tests" / "ssp"])
        ssp = rep.ssps["walk"]
        pairs = [("ramp.y", "walk.x[1]")]
    blob = ssp.read_bytes()
    digest = hashlib.sha256(blob).hexdigest()
    options = {"stop_time": args.stop_time}
    overrides = [[f"walk.seed={i}", "ramp.slope=0.0"] for i in range(args.runs)]

    t = time.perf_counter()
    serial = [run_one(blob, digest, o, options, ["rms"], pairs) for o in overrides]
    t_serial = time.perf_counter() - t
    assert all(r["status"] == "ok" for r in serial)

    results = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                          silence_logs=40) as cluster, Client(cluster) as client:
            b = client.scatter(blob, broadcast=True)
            client.submit(run_one, b, digest, overrides[0], {"stop_time": 1.0}, ["rms"], pairs,
                          pure=False).result()   # warm-up: imports and FMU load on a worker
            if n == 2:
                client.run(lambda: None)
            t = time.perf_counter()
            futs = [client.submit(run_one, b, digest, o, options, ["rms"], pairs, pure=False) for o in overrides]
            wait(futs)
            results[n] = time.perf_counter() - t
            got = [f.result() for f in futs]
            assert [g["metrics"] for g in got] == [s["metrics"] for s in serial]   # same rows either way

    per_run = t_serial / args.runs
    print(f"sweep scaling: {args.runs} runs of {ssp.name} to t = {args.stop_time:g} s "
          f"({per_run * 1e3:.0f} ms per run serially)")
    print(f"{'mode':<22} {'wall (s)':>9} {'runs/s':>8}")
    print(f"{'serial, in process':<22} {t_serial:9.2f} {args.runs / t_serial:8.2f}")
    for n in (1, 2):
        print(f"{'dask, ' + str(n) + ' worker(s)':<22} {results[n]:9.2f} {args.runs / results[n]:8.2f}")
    print(f"speed-up 2 workers / 1 worker: {results[1] / results[2]:.2f}x (target >= 1.7)")
    print(f"dask overhead per run (1 worker vs serial): {(results[1] - t_serial) / args.runs * 1e3:+.1f} ms")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
