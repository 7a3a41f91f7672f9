"""Plants of Shafiq 2005 [S05] (cores, no FMI): ARMA simulation plant and the three lab processes.

[S05] M. Shafiq, "Internal model control structure using adaptive inverse control
strategy", ISA Trans. 44 (2005) 353-362.  The paper gives the simulation plant
(eqs. 8-9) and only names the lab processes; ``docs/models.md`` (from
``#arma-simulation-plant`` on) pins the models used here (labels: paper / derived / datasheet / assumption).

* :class:`ARMAPlant` - ``A(q) y(k) = B(q) u(k-d)`` plus optional seeded output
  noise and an optional sinusoidal output disturbance; default eqs. (8)-(9).
* :class:`HeatingProcess` - Feedback PT326 process trainer (7.2): second order
  plus transport delay, unipolar heater input, optional operating-point drift.
* :class:`CrouzetDCMotor` - Crouzet 82 850 0 brush DC motor with tachometer (7.3).
* :class:`PumpFlow` - Shurflo 8000 diaphragm pump, turbine flow sensor and F/V
  converter (7.4): dead zone, saturation, lag, transport delay, ripple.
* :class:`Setpoints` - cyclic piecewise-constant set-points (the step/square
  references of the paper's figures; ``docs/models.md#imc-set-points``).

Continuous plants integrate over the communication step with the input held
(zero-order hold): exactly (matrix exponential via ``scipy.signal.cont2discrete``)
where the plant is linear, with fixed-substep RK4 otherwise.  A transport delay
``theta`` on a held input is handled exactly: within a step the delayed input
is piecewise constant with at most one switch (at ``t + theta mod h``), and each
piece is integrated on its own.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param, per_channel

__all__ = ["ARMAPlant", "DelayedHold", "HeatingProcess", "CrouzetDCMotor", "PumpFlow", "Setpoints",
           "pt326_discrete", "N_LEVELS"]

N_LEVELS = 8    # largest number of set-point levels


class ARMAPlant(Core):
    """``A(q) y(k) = B(q) u(k-d)`` ([S05] eq. 1; eqs. 8-9 by default), one sample per step.

    ``A = [1, a_1..a_n]``, ``B = [b_0..b_m]``, ``d >= 1`` (so the output after a step is a
    function of the state: ``y(k+1)`` from ``u(k)`` and older).  Measured output
    ``y_m(k) = y(k) + v(k) + c_d sin(2 pi f_d t_k + phi_d)`` where ``v`` is seeded Gaussian noise
    of standard deviation ``noise_std``, optionally coloured by ``noise_ma``:
    ``v(k) = noise_std (e(k) + c e(k-1)) / sqrt(1 + c^2)`` (``c = -1``: high-pass).
    """

    a = Param((0.5, 0.1, 0.0, 0.0), "1", "a_i of A(q) = 1 + a_1 q^-1 + ... (eq. 8)")
    b = Param((1.0, 1.2, 0.0, 0.0, 0.0), "1", "b_(i-1) of B(q) = b_0 + b_1 q^-1 + ... (eq. 9)")
    d = Param(1, "1", "input delay d in samples (docs/models.md#arma-simulation-plant: d = 1)", low=1, high=200)
    noise_std = Param(0.0, "1", "standard deviation of the output noise", low=0.0)
    noise_ma = Param(0.0, "1", "MA(1) colouring c of the noise: (e(k) + c e(k-1))/sqrt(1+c^2)", low=-1.0, high=1.0)
    seed = Param(1, "1", "noise seed", low=0)
    dist_amplitude = Param(0.0, "1", "amplitude of a sinusoidal output disturbance")
    dist_frequency = Param(0.45, "Hz", "frequency of the output disturbance", low=0.0)
    dist_phase = Param(0.3, "rad", "phase of the output disturbance")

    def __init__(self, **values):
        super().__init__(**values)
        self.a = np.trim_zeros(self.a, "b")                        # trailing zeros: lower order
        self.b = np.trim_zeros(self.b, "b")
        if self.b.size == 0:
            raise ModelError("B(q) is zero: the plant has no input")
        roots = np.roots(np.concatenate(([1.0], self.a))) if self.a.size else np.zeros(0)
        self.pole_modulus = float(np.max(np.abs(roots))) if roots.size else 0.0
        if self.pole_modulus >= 1.0:
            self.warn(f"A(q) has a pole of modulus {self.pole_modulus:.4g} >= 1: the plant is unstable "
                      "([S05] assumes a stable plant)")
        self.y_hist = np.zeros(max(self.a.size, 1))                 # y(k), y(k-1), ...
        self.u_hist = np.zeros(self.d + self.b.size - 1)            # u(k-1), u(k-2), ...
        self.rng = np.random.default_rng(self.seed)
        self.e_prev = 0.0
        self.dist = (self.dist_amplitude, self.dist_frequency, self.dist_phase)
        self.y = 0.0

    def measured(self, t: float) -> float:
        v = 0.0
        if self.noise_std > 0.0:
            e = float(self.rng.standard_normal())
            c = self.noise_ma
            v = self.noise_std * (e + c * self.e_prev) / math.sqrt(1.0 + c * c)
            self.e_prev = e
        amp, f, ph = self.dist
        if amp != 0.0:
            v += amp * math.sin(2.0 * math.pi * f * t + ph)
        return self.y + v

    def step(self, u: float) -> float:
        """Apply ``u(k)``; return ``y(k+1)`` (noise-free)."""
        if not math.isfinite(u):
            raise ModelError(f"non-finite input u = {u}")
        uh = self.u_hist
        if uh.size > 1:
            uh[1:] = uh[:-1]
        uh[0] = u                                                # now u(k), u(k-1), ...  (as of k+1: u(k+1-1)..)
        # y(k+1) = -sum a_i y(k+1-i) + sum b_j u(k+1-d-j)
        # ndarray.dot: the BLAS dot of ``@`` with less dispatch overhead (the same result)
        d = self.d
        y_new = -float(self.a.dot(self.y_hist[:self.a.size])) + float(self.b.dot(uh[d - 1:d - 1 + self.b.size]))
        if not math.isfinite(y_new) or abs(y_new) > 1e15:
            raise ModelError(f"plant output diverged (y = {y_new:g})")
        yh = self.y_hist
        if yh.size > 1:
            yh[1:] = yh[:-1]
        yh[0] = y_new
        self.y = y_new
        return y_new


class DelayedHold:
    """Zero-order-held input seen through a transport delay ``theta`` at a fixed step ``h``.

    ``segments(u_k)`` records the input held over the new step and returns the
    pieces ``[(duration, value), ...]`` of ``u(t - theta)`` over ``[t_k, t_k + h)``:
    one piece when ``theta`` is a multiple of ``h``, two otherwise.  Before the
    first input the delayed input is ``u0``.
    """

    def __init__(self, theta: float, u0: float = 0.0):
        self.theta = float(theta)
        self.u0 = float(u0)
        self.h = None
        self.buf: list[float] = []

    def _configure(self, h: float) -> None:
        ratio = self.theta / h
        n = round(ratio)
        if abs(ratio - n) <= 1e-9 * max(1.0, ratio):
            self.n, self.frac = int(n), 0.0
        else:
            self.n, self.frac = int(math.floor(ratio)), ratio - math.floor(ratio)
        self.h = h
        self.buf = [self.u0] * (self.n + 2)       # newest first: u_k, u_{k-1}, ...

    def segments(self, u: float, h: float) -> list[tuple[float, float]]:
        if self.h is None:
            self._configure(h)
        elif abs(h - self.h) > 1e-9 * self.h:
            raise ModelError(f"the transport delay needs a constant step (got {h:g} s after {self.h:g} s)")
        self.buf.insert(0, float(u))
        self.buf.pop()
        if self.frac == 0.0:
            return [(h, self.buf[self.n])]
        # over [t_k, t_k + frac h): u_{k-n-1}; then u_{k-n}
        return [(self.frac * h, self.buf[self.n + 1]), ((1.0 - self.frac) * h, self.buf[self.n])]


def pt326_discrete(K: float, tau1: float, tau2: float, theta: float, h: float):
    """ZOH discretisation of ``K e^{-theta s} / ((tau1 s + 1)(tau2 s + 1))`` for ``theta`` a multiple of ``h``.

    Returns ``(a, b, d)`` with ``y(k) = -a_1 y(k-1) - a_2 y(k-2) + b_0 u(k-d) + b_1 u(k-d-1)``
    (``docs/models.md#pt326-heating-process`` "derived": at h = 0.1 s, theta = 0.2 s: 1.29222, -0.39985,
    0.05267, 0.03881 and d = 3).  Computed from the closed-form ZOH of two real poles.
    """
    p1, p2 = math.exp(-h / tau1), math.exp(-h / tau2)
    a = (-(p1 + p2), p1 * p2)
    # step response y(t) = K (1 - c1 e^{-t/tau1} - c2 e^{-t/tau2}); G(z) = (1 - z^-1) Z{y(kh)}
    # = K [num1 z^-1 + num2 z^-2] / ((1 - p1 z^-1)(1 - p2 z^-1))   (the z^0 term 1 - c1 - c2 is 0)
    c1 = tau1 / (tau1 - tau2)
    c2 = -tau2 / (tau1 - tau2)
    num1 = -(p1 + p2) + c1 * (1.0 + p2) + c2 * (1.0 + p1)
    num2 = p1 * p2 - c1 * p2 - c2 * p1
    b0, b1 = K * num1, K * num2
    n = round(theta / h)
    if abs(theta / h - n) > 1e-9 * max(1.0, theta / h):
        raise ModelError("pt326_discrete needs theta to be a multiple of h")
    return a, (b0, b1), n + 1


class HeatingProcess(Core):
    """Feedback PT326 process trainer ([S05] Sec. 6, Fig. 8; ``docs/models.md#pt326-heating-process``).

    ``G(s) = K e^{-theta s} / ((tau1 s + 1)(tau2 s + 1))`` as two lags in series::

        tau1 x1' = -x1 + K u_h(t - theta)      (heater grid and air: "temperature" in output volts)
        tau2 x2' = -x2 + x1                    (bead thermistor and bridge)
        y = x2 (+ seeded measurement noise)

    with the heater command clipped to ``[u_min, u_max]`` (unipolar: 0-10 V; the
    PT326's own power circuit drives the grid, so no servo amplifier is in this
    loop).  ``y`` is the temperature rise above ambient in volts of the bridge
    output (ambient reads 0 V: an assumption that keeps the ARMA model of [S05]
    eq. 1, which has no constant term, exact at every operating point when the
    drift is off).

    Operating-point drift (optional, ``drift = True``; assumption, ``docs/models.md#pt326-heating-process``:
    the paper reports parameters that change with the temperature level):
    ``K(x1) = K (1 + drift_K (x1 - x_ref))`` and
    ``tau1(x1) = tau1 (1 + drift_tau (x1 - x_ref))``, each factor kept >= 0.1.
    The plant is then nonlinear and is integrated with RK4; otherwise exactly.
    """

    K = Param(0.85, "V/V", "static gain (assumption, 0.8-1.0)", low=0.0, low_open=True)
    theta = Param(0.2, "s", "transport delay (sensor position)", low=0.0)
    tau1 = Param(0.4, "s", "heater grid / air lag", low=0.0, low_open=True)
    tau2 = Param(0.15, "s", "thermistor lag", low=0.0, low_open=True)
    u_min = Param(0.0, "V", "lowest heater command (unipolar)")
    u_max = Param(10.0, "V", "highest heater command")
    drift = Param(False, None, "operating-point-dependent K and tau1 (nonlinear, RK4)")
    drift_K = Param(-0.05, "1", "relative change of K per volt of x1 - x_ref (unit: 1/V)", low=-0.5, high=0.5)
    drift_tau = Param(0.05, "1", "relative change of tau1 per volt of x1 - x_ref (unit: 1/V)", low=-0.5, high=0.5)
    x_ref = Param(5.0, "V", "operating point where K and tau1 take their nominal values")
    substeps = Param(20, "1", "RK4 substeps per step (drift on)", low=1, high=10000)
    noise_std = Param(0.0, "V", "measurement noise standard deviation", low=0.0)
    seed = Param(1, "1", "noise seed", low=0)

    def __init__(self, **values):
        super().__init__(**values)
        self.delay = DelayedHold(self.theta, 0.0)
        self.x = np.zeros(2)
        self.rng = np.random.default_rng(self.seed)
        self._zoh: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def gain_tau(self, x1: float) -> tuple[float, float]:
        if not self.drift:
            return self.K, self.tau1
        fk = max(0.1, 1.0 + self.drift_K * (x1 - self.x_ref))
        ft = max(0.1, 1.0 + self.drift_tau * (x1 - self.x_ref))
        return self.K * fk, self.tau1 * ft

    def rhs(self, x: np.ndarray, u: float) -> np.ndarray:
        K, tau1 = self.gain_tau(x[0])
        return np.array([(-x[0] + K * u) / tau1, (-x[1] + x[0]) / self.tau2])

    def _rk4_drift(self, x: np.ndarray, u: float, span: float, n: int) -> np.ndarray:
        """``rk4_substeps(self.rhs, x, u, span, n)`` in plain floats (issue 18: the state has two
        elements): :meth:`rhs` and :meth:`gain_tau` written out, the same operations in the same order."""
        x1, x2 = x.tolist()
        K, tau1, tau2, x_ref, dK, dtau = self.K, self.tau1, self.tau2, self.x_ref, self.drift_K, self.drift_tau
        dt = span / n
        half, sixth = 0.5 * dt, dt / 6.0
        for _ in range(n):
            # tau1(x1) x1' = -x1 + K(x1) u,  tau2 x2' = -x2 + x1,  K(x1) = K max(0.1, 1 + drift_K (x1 - x_ref)), ...
            a1 = (-x1 + K * max(0.1, 1.0 + dK * (x1 - x_ref)) * u) / (tau1 * max(0.1, 1.0 + dtau * (x1 - x_ref)))
            b1 = (-x2 + x1) / tau2
            y1, y2 = x1 + half * a1, x2 + half * b1
            a2 = (-y1 + K * max(0.1, 1.0 + dK * (y1 - x_ref)) * u) / (tau1 * max(0.1, 1.0 + dtau * (y1 - x_ref)))
            b2 = (-y2 + y1) / tau2
            y1, y2 = x1 + half * a2, x2 + half * b2
            a3 = (-y1 + K * max(0.1, 1.0 + dK * (y1 - x_ref)) * u) / (tau1 * max(0.1, 1.0 + dtau * (y1 - x_ref)))
            b3 = (-y2 + y1) / tau2
            y1, y2 = x1 + dt * a3, x2 + dt * b3
            a4 = (-y1 + K * max(0.1, 1.0 + dK * (y1 - x_ref)) * u) / (tau1 * max(0.1, 1.0 + dtau * (y1 - x_ref)))
            b4 = (-y2 + y1) / tau2
            x1 += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            x2 += sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        return np.array([x1, x2])

    def _exact(self, dt: float):
        key = round(dt, 15)
        got = self._zoh.get(key)
        if got is None:
            from scipy.signal import cont2discrete

            A = np.array([[-1.0 / self.tau1, 0.0], [1.0 / self.tau2, -1.0 / self.tau2]])
            B = np.array([[self.K / self.tau1], [0.0]])
            Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
            got = (Ad, Bd[:, 0])
            self._zoh[key] = got
        return got

    def clip(self, u: float) -> float:
        if u < self.u_min or u > self.u_max:
            self.warn_once("heater clip", f"heater command outside [{self.u_min:g}, {self.u_max:g}] V was clipped")
        return min(self.u_max, max(self.u_min, u))

    def step(self, u: float, h: float) -> float:
        if not math.isfinite(u):
            raise ModelError(f"non-finite heater command u = {u}")
        x = self.x
        for dt, ud in self.delay.segments(self.clip(u), h):
            if self.drift:
                n = max(1, int(math.ceil(self.substeps * dt / h)))
                x = self._rk4_drift(x, ud, dt, n)
            else:
                Ad, Bd = self._exact(dt)
                x = Ad @ x + Bd * ud
        self.x = x
        return self.output()

    def output(self) -> float:
        y = float(self.x[1])
        if self.noise_std > 0.0:
            y += self.noise_std * float(self.rng.standard_normal())
        return y


class CrouzetDCMotor(Core):
    """Crouzet 82 850 0 brush DC motor with tachometer ([S05] Sec. 6, Fig. 13; ``docs/models.md#crouzet-dc-motor``).

    Armature inductance neglected (``tau_e ~ 0.4 ms`` against ``Ts = 10 ms``)::

        i = (v - K_e w) / R
        J w' = K_t i - B w - T_c tanh(w / w_c) - T_load        (K_t = K_e)
        tau_t v_t' = -v_t + k_t w                              (tachometer + 5 ms filter)

    ``k_t`` gives 10 V at 3200 rpm.  The Coulomb friction is smoothed with
    ``tanh(w / w_c)`` (``w_c`` small) so RK4 sees a Lipschitz right-hand side.
    Outputs: tachometer volts, speed in rpm, armature current (for the servo
    amplifier's current limit; computed with the voltage held over the step).
    """

    Ke = Param(0.052, "V.s/rad", "back-emf and torque constant (derived)", low=0.0, low_open=True)
    R = Param(3.4, "Ohm", "armature resistance (derived)", low=0.0, low_open=True)
    J = Param(1.7e-5, "kg.m2", "rotor + tacho + coupling inertia (assumption)", low=0.0, low_open=True)
    B = Param(6e-6, "N.m.s/rad", "viscous friction (assumption)", low=0.0)
    Tc = Param(3e-3, "N.m", "Coulomb friction (assumption)", low=0.0)
    w_c = Param(1.0, "rad/s", "speed scale of the smoothed Coulomb friction", low=0.0, low_open=True)
    T_load = Param(0.0, "N.m", "constant load torque")
    volts_per_rpm = Param(10.0 / 3200.0, "V", "tachometer scaling (unit: V/rpm)", low=0.0, low_open=True)
    tau_t = Param(0.005, "s", "tachometer filter time constant (0: none)", low=0.0)
    substeps = Param(20, "1", "RK4 substeps per step", low=1, high=10000)
    noise_std = Param(0.0, "V", "tachometer noise standard deviation", low=0.0)
    seed = Param(1, "1", "noise seed", low=0)

    def __init__(self, **values):
        super().__init__(**values)
        self.kt = self.volts_per_rpm * 60.0 / (2.0 * math.pi)      # V per rad/s
        self.x = np.zeros(2)            # w (rad/s), v_t (V)
        self.v = 0.0
        self.rng = np.random.default_rng(self.seed)

    def rhs(self, x: np.ndarray, v: float) -> np.ndarray:
        """Right-hand side as an array (for checks against ``solve_ivp``)."""
        return np.array(self._f(float(x[0]), float(x[1]), v))

    def _f(self, w: float, vt: float, v: float) -> tuple[float, float]:
        i = (v - self.Ke * w) / self.R
        dw = (self.Ke * i - self.B * w - self.Tc * math.tanh(w / self.w_c) - self.T_load) / self.J
        dv = (-vt + self.kt * w) / self.tau_t if self.tau_t > 0 else 0.0
        return dw, dv

    def step(self, v: float, h: float) -> None:
        """Classical RK4, ``substeps`` per step, voltage held (scalar arithmetic: the state is tiny).

        The right-hand side (:meth:`_f`, the equations of the class docstring) is written out in
        the loop with the parameters in locals: the same operations in the same order as
        :meth:`_f`, without a Python call per evaluation (issue 18: four per substep).
        """
        if not math.isfinite(v):
            raise ModelError(f"non-finite armature voltage v = {v}")
        self.v = v = float(v)
        w, vt = float(self.x[0]), float(self.x[1])
        n = self.substeps
        dt = h / n
        half, sixth = 0.5 * dt, dt / 6.0
        Ke, R, B, Tc, w_c, T_load, J = self.Ke, self.R, self.B, self.Tc, self.w_c, self.T_load, self.J
        kt, tau_t = self.kt, self.tau_t
        lag = tau_t > 0
        tanh = math.tanh
        for _ in range(n):
            # i = (v - Ke w)/R;  dw = (Ke i - B w - Tc tanh(w/w_c) - T_load)/J;  dv = (-v_t + k_t w)/tau_t
            k1w = (Ke * ((v - Ke * w) / R) - B * w - Tc * tanh(w / w_c) - T_load) / J
            k1v = (-vt + kt * w) / tau_t if lag else 0.0
            w2, v2 = w + half * k1w, vt + half * k1v
            k2w = (Ke * ((v - Ke * w2) / R) - B * w2 - Tc * tanh(w2 / w_c) - T_load) / J
            k2v = (-v2 + kt * w2) / tau_t if lag else 0.0
            w3, v3 = w + half * k2w, vt + half * k2v
            k3w = (Ke * ((v - Ke * w3) / R) - B * w3 - Tc * tanh(w3 / w_c) - T_load) / J
            k3v = (-v3 + kt * w3) / tau_t if lag else 0.0
            w4, v4 = w + dt * k3w, vt + dt * k3v
            k4w = (Ke * ((v - Ke * w4) / R) - B * w4 - Tc * tanh(w4 / w_c) - T_load) / J
            k4v = (-v4 + kt * w4) / tau_t if lag else 0.0
            w += sixth * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
            vt += sixth * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if not lag:
            vt = kt * w
        if not (math.isfinite(w) and math.isfinite(vt)):
            raise ModelError("motor state became non-finite")
        self.x = np.array([w, vt])

    def outputs(self) -> tuple[float, float, float]:
        w, vt = float(self.x[0]), float(self.x[1])
        if self.tau_t <= 0:
            vt = self.kt * w
        if self.noise_std > 0:
            vt += self.noise_std * float(self.rng.standard_normal())
        return vt, w * 60.0 / (2.0 * math.pi), (self.v - self.Ke * w) / self.R


class PumpFlow(Core):
    """Diaphragm pump, turbine flow sensor and F/V converter ([S05] Sec. 6; ``docs/models.md#pump-flow-loop``).

    ::

        Q_ss(v) = Q_max clip((v - v_dz) / (v_max - v_dz), 0, 1)      dead zone and saturation
        tau_p Q' = -Q + Q_ss(v(t - theta))                            motor + hydraulics, transport delay
        Q_i = Q (1 + ripple sin(phi)),  phi' = 2 pi f_r Q / Q_max     diaphragm pulsation
        f ~ Q_i if Q_i >= Q_min else 0                                turbine (stalls below Q_min)
        tau_fv y' = -y + (10 V / Q_fs) Q_i [Q_i >= Q_min]             F/V converter

    ``f_r`` is the pulsation frequency at ``Q_max`` (three pulses per motor
    revolution).  Nonlinear: RK4 with ``substeps`` per step (the pulsation needs
    a fine substep), pieces split at the delayed-input switch.  The phase is kept
    unwrapped (reducing it modulo 2 pi would change the rounding of ``sin`` and
    the trajectory by a few ulp, nothing else).
    """

    Q_max = Param(5.0, "L/min", "open-circuit flow at v_max (assumption)", low=0.0, low_open=True)
    v_dz = Param(3.0, "V", "start-up dead zone (assumption)", low=0.0)
    v_max = Param(24.0, "V", "voltage of full flow (supply)", low=0.0, low_open=True)
    tau_p = Param(0.15, "s", "motor + hydraulics lag (assumption)", low=0.0, low_open=True)
    theta = Param(0.02, "s", "transport delay (assumption)", low=0.0)
    Q_min = Param(0.25, "L/min", "lowest flow the turbine sensor sees", low=0.0)
    Q_fs = Param(6.5, "L/min", "flow giving 10 V at the F/V converter", low=0.0, low_open=True)
    tau_fv = Param(0.1, "s", "F/V converter filter time constant", low=0.0, low_open=True)
    ripple = Param(0.03, "1", "relative flow pulsation amplitude", low=0.0, high=1.0)
    f_r = Param(125.0, "Hz", "pulsation frequency at Q_max (3 per motor revolution)", low=0.0)
    substeps = Param(20, "1", "RK4 substeps per step (16 per pulsation period at Q_max)", low=1, high=10000)
    noise_std = Param(0.0, "V", "F/V output noise standard deviation", low=0.0)
    seed = Param(1, "1", "noise seed", low=0)

    def __init__(self, **values):
        super().__init__(**values)
        self.k_fv = 10.0 / self.Q_fs                              # V per L/min
        self.w_r = 2.0 * math.pi * self.f_r / self.Q_max          # phase rate per L/min
        self.delay = DelayedHold(self.theta, 0.0)
        self.x = np.zeros(3)            # Q (L/min), y (V), phase (rad, unwrapped)
        self.rng = np.random.default_rng(self.seed)

    def q_static(self, v: float) -> float:
        return self.Q_max * min(1.0, max(0.0, (v - self.v_dz) / (self.v_max - self.v_dz)))

    def rhs(self, x: np.ndarray, qss: float) -> np.ndarray:
        """Right-hand side as an array (for checks against ``solve_ivp``)."""
        return np.array(self._f(float(x[0]), float(x[1]), float(x[2]), qss))

    def _f(self, Q: float, y: float, ph: float, qss: float) -> tuple[float, float, float]:
        Qi = Q * (1.0 + self.ripple * math.sin(ph))
        sensed = self.k_fv * Qi if Qi >= self.Q_min else 0.0
        return (qss - Q) / self.tau_p, (sensed - y) / self.tau_fv, self.w_r * Q

    def step(self, v: float, h: float) -> None:
        """Classical RK4 (scalar arithmetic), pieces split where the delayed input switches.

        The right-hand side (:meth:`_f`, the equations of the class docstring) is written out in
        the loop with the parameters in locals: the same operations in the same order as
        :meth:`_f`, without a Python call per evaluation (issue 18: four per substep).
        """
        if not math.isfinite(v):
            raise ModelError(f"non-finite pump voltage v = {v}")
        Q, y, ph = self.x.tolist()
        ripple, k_fv, Q_min, w_r = self.ripple, self.k_fv, self.Q_min, self.w_r
        tau_p, tau_fv = self.tau_p, self.tau_fv
        sin = math.sin
        for span, vd in self.delay.segments(v, h):
            qss = self.q_static(vd)
            n = max(1, int(math.ceil(self.substeps * span / h - 1e-9)))
            dt = span / n
            half, sixth = 0.5 * dt, dt / 6.0
            for _ in range(n):
                # Q_i = Q (1 + ripple sin phi); F/V input k_fv Q_i if Q_i >= Q_min else 0
                Qi = Q * (1.0 + ripple * sin(ph))
                a1, b1, c1 = (qss - Q) / tau_p, ((k_fv * Qi if Qi >= Q_min else 0.0) - y) / tau_fv, w_r * Q
                Q2, y2, p2 = Q + half * a1, y + half * b1, ph + half * c1
                Qi = Q2 * (1.0 + ripple * sin(p2))
                a2, b2, c2 = (qss - Q2) / tau_p, ((k_fv * Qi if Qi >= Q_min else 0.0) - y2) / tau_fv, w_r * Q2
                Q3, y3, p3 = Q + half * a2, y + half * b2, ph + half * c2
                Qi = Q3 * (1.0 + ripple * sin(p3))
                a3, b3, c3 = (qss - Q3) / tau_p, ((k_fv * Qi if Qi >= Q_min else 0.0) - y3) / tau_fv, w_r * Q3
                Q4, y4, p4 = Q + dt * a3, y + dt * b3, ph + dt * c3
                Qi = Q4 * (1.0 + ripple * sin(p4))
                a4, b4, c4 = (qss - Q4) / tau_p, ((k_fv * Qi if Qi >= Q_min else 0.0) - y4) / tau_fv, w_r * Q4
                Q += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                y += sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                ph += sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        if not (math.isfinite(Q) and math.isfinite(y) and math.isfinite(ph)):
            raise ModelError("pump state became non-finite")
        self.x = np.array([Q, y, ph])

    def outputs(self) -> tuple[float, float]:
        y = float(self.x[1])
        if self.noise_std > 0:
            y += self.noise_std * float(self.rng.standard_normal())
        return y, float(self.x[0])


class Setpoints(Core):
    """Cyclic piecewise-constant set-points: ``levels[0]`` for ``hold`` s, then ``levels[1]``, ..., ``levels[n_levels-1]``.

    Intervals are counted from the start time with a relative tolerance, so a
    time grid in integer nanoseconds and one in float multiples of the step give
    the same level at every boundary (as :class:`aicosim.plants.signals.RandomLevels`).
    """

    levels = Param((1.0, -1.0) + (0.0,) * (N_LEVELS - 2), "1", "set-point level")
    n_levels = Param(2, "1", "number of levels in use", low=1, high=N_LEVELS)
    hold = Param(20.0, "s", "hold time of each level", low=0.0, low_open=True)
    start_time = Param(0.0, "s", "time at which the first level starts")
    repeat = Param(True, None, "cycle through the levels (false: stay at the last)")

    def __init__(self, **values):
        super().__init__(**values)
        self.levels = [float(v) for v in per_channel(self.levels, self.n_levels)]     # the first n_levels

    def level(self, t: float) -> float:
        x = (t - self.start_time) / self.hold
        j = max(0, int(math.floor(x + 1e-9 * max(1.0, abs(x)))))
        n = len(self.levels)
        return self.levels[j % n] if self.repeat else self.levels[min(j, n - 1)]
