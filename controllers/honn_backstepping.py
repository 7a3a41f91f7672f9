"""Adaptive backstepping baseline of [SB11] Sec. 5 (eqs. 35-37), for the scalar plant of eq. (38).

[SB11] M. Shafiq, N.R. Butt, IJCAS 9(3) (2011) 489-496; the design is Krstic,
Kanellakopoulos & Kokotovic (1995), the scalar example.

Plant (eq. 35): ``y' = u + phi(y)^T theta`` with the nonlinearity ``phi`` known and
the parameters ``theta`` unknown.  Controller and estimator (tracking ``y_d``)::

    e = y - y_d
    u = -c e + y_d' - phi(y)^T theta_hat                       (eq. 36)
    theta_hat' = Gamma phi(y) e                                (eq. 37)

Reading (``docs/models.md#plant-models-inside-controllers``): the dump prints eq. (36) as
``u = c(y_d - y) + phi(y_d - y)^T theta_hat`` and (37) without its dot and with
``phi(y_d - y)``.  That cannot be the design: with ``V = e^2/2 + theta~^T Gamma^-1 theta~/2``
(``theta~ = theta - theta_hat``) the law above gives ``V' = -c e^2``, and it needs the
regressor at the plant output, ``phi(y)``, plus the feed-forward ``y_d'``.  The
standard form is used.  As the paper says, the controller is *given* phi: here
``phi(y) = [log(|y| + 0.1), y^2]`` of eq. (38) (``theta = [-0.1, -0.1]`` unknown to it).

Discrete implementation (the paper ran Simulink at 1 ms): at sample k the
controller reads ``y_d(t_k)``, ``y_d'(t_k)`` and ``y(t_k)``, applies
``u_k = -c e_k + y_d'(t_k) - phi(y_k)^T theta_hat_k`` over ``[t_k, t_{k+1})``
(zero-order hold) and integrates (37) by forward Euler,
``theta_hat_{k+1} = theta_hat_k + h Gamma phi(y_k) e_k``.
"""
from __future__ import annotations

import math
from math import isfinite

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["AdaptiveBackstepping", "phi_eq38"]


def phi_eq38(y: float) -> np.ndarray:
    """The known nonlinearity of eq. (38): ``phi(y) = [log(|y| + 0.1), y^2]``."""
    return np.array([math.log(abs(y) + 0.1), y * y])


class AdaptiveBackstepping(Core):
    """Eqs. (35)-(37) of [SB11] (standard form, see the module docstring).

    Parameters (declared below): the feedback gain c > 0, the adaptation gain Gamma (symmetric
    positive definite 2x2, by its elements), the initial estimate ``theta_hat(0)``; ``phi`` is
    the known regressor, a function of y that returns a 2-element numpy array (default
    :func:`phi_eq38`); theta_max bounds the estimates (a warning, once, when one leaves it;
    ``docs/models.md#divergence-bounds-of-internal-models``).
    """

    c = Param(1.0, "1/s", "feedback gain c", low=0.0, low_open=True)
    Gamma11 = Param(1.0, "1", "adaptation gain Gamma, element (1,1)")
    Gamma12 = Param(0.0, "1", "adaptation gain Gamma, elements (1,2) = (2,1)")
    Gamma22 = Param(1.0, "1", "adaptation gain Gamma, element (2,2)")
    theta1_0 = Param(0.0, "1", "initial estimate of theta_1 (log term)")
    theta2_0 = Param(0.0, "1", "initial estimate of theta_2 (y^2 term)")
    theta_max = Param(1e6, "1", "divergence bound of the estimates: |theta_hat_i| beyond it is reported once as "
                      "the estimator diverging", low=0.0, low_open=True)

    def __init__(self, *, phi=phi_eq38, **values):
        super().__init__(**values)
        g11, g12, g22 = self.Gamma11, self.Gamma12, self.Gamma22
        if not (g11 > 0 and g11 * g22 - g12 * g12 > 0):
            raise ValueError(f"AdaptiveBackstepping: Gamma = [[{g11}, {g12}], [{g12}, {g22}]] must be positive definite")
        self.Gamma = np.array(((g11, g12), (g12, g22)), dtype=float)
        self.theta = np.array((self.theta1_0, self.theta2_0), dtype=float)
        self.theta_hat = (float(self.theta1_0), float(self.theta2_0))     # the same, as floats
        self.phi = phi
        self.e = 0.0
        self.u = 0.0

    def step(self, yd: float, dyd: float, y: float, h: float) -> float:
        """One sample: ``u_k`` by eq. (36), ``theta_hat_{k+1}`` by forward Euler on eq. (37).

        Two-element state in plain floats, except ``phi(y)^T theta_hat``, which stays numpy's
        dot (it rounds as a fused multiply-add, which Python 3.11 floats cannot);
        ``Gamma phi`` is written out, ``[G11 p1 + G12 p2, G12 p1 + G22 p2]`` (the same numbers as
        numpy's matrix product for a diagonal Gamma, within rounding otherwise).
        """
        y = float(y)
        e = y - float(yd)
        ph = self.phi(y)
        u = -self.c * e + float(dyd) - float(ph.dot(self.theta))     # ndarray.dot: the BLAS ddot of @
        p1, p2 = ph.tolist()
        t1, t2 = self.theta_hat
        t1 = t1 + (h * (self.Gamma11 * p1 + self.Gamma12 * p2)) * e
        t2 = t2 + (h * (self.Gamma12 * p1 + self.Gamma22 * p2)) * e
        if not (isfinite(u) and isfinite(t1) and isfinite(t2)):
            raise ModelError(f"backstepping: control or estimate became non-finite (y = {y!r})")
        if not (abs(t1) <= self.theta_max and abs(t2) <= self.theta_max):
            self.model_diverged("theta_hat", max(abs(t1), abs(t2)), "theta_max",
                                self.theta_max, "largest |estimate| of theta")
        self.e, self.u = e, u
        self.theta_hat = (t1, t2)
        self.theta = np.array(self.theta_hat)
        return u
