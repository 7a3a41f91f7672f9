"""Tracking metrics over recorded signals: one vocabulary for the CLI, sweeps and tests.

A metric is named ``NAME[:WINDOW]``:

=============  =============================================================
``rms``        root mean square of the tracking error ``e = r - y``
``mse``        mean square of ``e``
``max``        largest ``|e|``
``mean``       mean of ``|e|``
``sigma``      ``max|e| / max|r|`` over the window (LNT Fig. 11's sigma)
``settling``   first time after which ``|y - y_final|`` stays within 2 % of
               the size of the last reference change (``inf`` if never)
=============  =============================================================

``WINDOW`` is ``all`` (default), ``last-half``, ``last-<S>`` (the last S
seconds), ``from-<T>`` (from time T on), or ``<T0>-<T1>``.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.errors import UserError

METRICS = ("rms", "mse", "max", "mean", "sigma", "settling")


def window_mask(t: np.ndarray, window: str = "all") -> np.ndarray:
    """Boolean mask of the samples of ``t`` inside ``window``."""
    w = (window or "all").strip()
    t0, t1 = float(t[0]), float(t[-1])
    try:
        if w == "all":
            lo, hi = t0, t1
        elif w == "last-half":
            lo, hi = t0 + 0.5 * (t1 - t0), t1
        elif w.startswith("last-"):
            lo, hi = t1 - float(w[5:]), t1
        elif w.startswith("from-"):
            lo, hi = float(w[5:]), t1
        else:
            a, _, b = w.partition("-")
            lo, hi = float(a), float(b)
    except ValueError:
        raise UserError(f"unknown window {window!r} (all, last-half, last-S, from-T, T0-T1)") from None
    mask = (t >= lo - 1e-12) & (t <= hi + 1e-12)
    if not mask.any():
        raise UserError(f"window {window!r} holds no samples (run spans {t0:g}..{t1:g} s)")
    return mask


def rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def mse(e: np.ndarray) -> float:
    return float(np.mean(np.square(e)))


def max_abs(e: np.ndarray) -> float:
    return float(np.max(np.abs(e)))


def mean_abs(e: np.ndarray) -> float:
    return float(np.mean(np.abs(e)))


def sigma(e: np.ndarray, r: np.ndarray) -> float:
    """LNT Fig. 11: sigma = max|e| / max|r|."""
    den = float(np.max(np.abs(r)))
    return float(np.max(np.abs(e))) / den if den > 0 else math.inf


def settling_time(t: np.ndarray, r: np.ndarray, y: np.ndarray, band: float = 0.02) -> float:
    """Time from the last change of ``r`` until ``y`` stays within ``band`` of its final value.

    The band is relative to the size of the last reference change (or to the
    final value if the reference never changes).
    """
    changes = np.nonzero(np.diff(r) != 0)[0]
    i0 = int(changes[-1]) + 1 if changes.size else 0
    size = abs(r[i0] - r[i0 - 1]) if i0 > 0 else abs(y[-1])
    tol = band * (size if size > 0 else 1.0)
    outside = np.nonzero(np.abs(y[i0:] - y[-1]) > tol)[0]
    if outside.size == 0:
        return 0.0
    k = i0 + int(outside[-1]) + 1
    return math.inf if k >= len(t) else float(t[k] - t[i0])


def parse(spec: str) -> tuple[str, str]:
    name, _, window = spec.partition(":")
    name = name.strip().lower()
    if name not in METRICS:
        raise UserError(f"unknown metric {name!r} (choose from {', '.join(METRICS)})")
    return name, window or "all"


def compute(result: np.ndarray, spec: str, reference: str, output: str) -> float:
    """Evaluate metric ``spec`` (``NAME[:WINDOW]``) of ``reference - output`` in a result array."""
    name, window = parse(spec)
    for col in (reference, output):
        if col not in result.dtype.names:
            raise UserError(f"metric {spec}: no recorded column {col!r}")
    t = result["time"]
    m = window_mask(t, window)
    r, y = result[reference][m], result[output][m]
    e = r - y
    if name == "rms":
        return rms(e)
    if name == "mse":
        return mse(e)
    if name == "max":
        return max_abs(e)
    if name == "mean":
        return mean_abs(e)
    if name == "sigma":
        return sigma(e, r)
    return settling_time(t[m], r, y)
