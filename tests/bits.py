"""Bit-for-bit comparisons of the plain-float cores with their vectorised numpy equations.

The cores keep numpy exactly where its numbers are not plain float arithmetic (OpenBLAS dot
products with fused multiply-adds, AVX-512 ``exp``/``power``/``tanh``/``einsum`` kernels) and follow
numpy's operation order elsewhere (issue 18, ``docs/performance.md``).  That order is the one of
the kernels numpy dispatches to on the machine the cores were written against: AVX-512 (SKX)
SIMD loops and OpenBLAS.  There :func:`same` asserts equality to the bit; on a machine whose numpy
dispatches elsewhere, both sides are still the same equations but may round differently, and
:func:`same` asserts agreement to ``rtol`` instead of failing on a last bit.
"""
from __future__ import annotations

import numpy as np


def _kernels_the_cores_follow() -> bool:
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:                     # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as features
    try:
        blas = np.__config__.CONFIG["Build Dependencies"]["blas"]["name"]
    except (AttributeError, KeyError, TypeError):
        blas = ""
    return bool(features.get("AVX512_SKX")) and "openblas" in str(blas).lower()


#: True where numpy's kernels are those the plain-float cores follow: comparisons are to the bit
EXACT = _kernels_the_cores_follow()


def same(a, b, rtol: float = 1e-12) -> bool:
    """``a`` and ``b`` (numbers, lists or arrays of one shape) equal to the bit where :data:`EXACT`,
    else to ``rtol`` relative (and exactly where one is 0)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        return False
    if EXACT:
        return bool(np.array_equal(x, y))
    return bool(np.allclose(x, y, rtol=rtol, atol=0.0))
