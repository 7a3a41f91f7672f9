"""FMU facades of Ali et al. 2010 ([A10]): U-model LFFC, PID and the Fig. 13 comparison controllers.

Every controller here is a discrete-time, multi-channel (``p`` <= 4) block: ``do_step(t_k, h)``
reads ``r[i](t_k)`` and ``y[i](t_k)`` and outputs ``u[i]`` held over ``[t_k, t_k+1)`` (direct
feedthrough, declared).  Channels above ``p`` are ignored and output 0.

* :class:`UModelLFFC` -- [A10] Fig. 2 (see :mod:`aicosim.controllers.lffc_umodel`).  It adds the
  feedback controller's output ``u_fb`` (from a :class:`PIDController`) to its feedforward:
  ``u = clip(u_ff + u_fb)``, and learns from the ``u`` it applies, so the loop is
  ``PID -> LFFC -> plant`` with no algebraic loop.
* :class:`PIDController` -- the feedback part ``P_C`` and the PID baseline (Figs. 9, 11).
* :class:`NonlinearPIDController`, :class:`AdaptivePDController` -- two of the Fig. 13
  comparison schemes (literature forms in :mod:`aicosim.controllers.lffc_pid`).
"""
from __future__ import annotations

import numpy as np

from aicosim.facade import AicoSlave
from aicosim.controllers.lffc_pid import ANTI_WINDUP, PID, AdaptivePD, NonlinearPID
from aicosim.controllers.lffc_umodel import REMEDIES, parse_numbers
from aicosim.controllers.lffc_umodel import UModelLFFC as LFFCCore

P_MAX = 4
M_MAX = 5
N_RBF_MAX = 8
NY_MAX = 3


def nominal(h: float) -> float:
    """The sample time, rounded to 1e-12 s.

    Importers that count time in integer nanoseconds (libcosim) pass ``h`` as the difference of
    two double time points, which varies in its last bits from step to step; a discrete
    controller's sample time is nominal, and the U-model loops amplify a one-ulp difference
    (the Newton-Raphson root choice is discontinuous), so the same SSP would not give the same
    results in every importer without this.
    """
    return round(h, 12)


def _channels(slave, n=P_MAX, unit="1"):
    slave.input_vector("r", n, unit, "set-point r_i(t)")
    slave.input_vector("y", n, unit, "measured output y_i(t)")


class UModelLFFC(AicoSlave):
    """U-model learning feedforward controller of [A10] Fig. 2, eqs 4-16 and 38, for p <= 4 channels.

    Per sample ``t_k`` (the order of [A10] Sec. 3.3): model output and error
    ``Err = Y(t) - Y_m(t)`` with ``Y_m(t) = A0 + sum_j A_j U^j(t-1)`` (eq. 4); normalised-LMS
    update of the RBF weights and the ``A_j`` (eqs 7-8) at a constant rate or at ``fraction`` of
    the bound of eq. (38); feedforward ``U_ff`` from multivariable Newton-Raphson on
    ``F(U) = R(t)`` (eqs 10-16) with the selected singular-Jacobian remedy; applied input
    ``u = clip(U_ff + u_fb, u_min, u_max)``.  Readings and safeguards are stated in
    :mod:`aicosim.controllers.lffc_umodel`; the most important:

    * ``ff_from_reference`` (default true): in the inverse, ``A0`` is evaluated on the desired
      output history ``R(t-1), ...`` so that ``U_ff`` is a function of the reference (and the
      learned parameters) only -- a feedforward in the sense of [A10] Sec. 3.4 ("the overall
      closed loop remains stable if the feedforward signal is bounded").  False: on the
      measured outputs (a one-step-ahead inverse, i.e. feedback).
    * ``u_scale``: the U-model works on ``U / u_scale`` (conditioning of ``U^3`` in volts).
    * ``A_init``, ``W_init``, ``L_init`` (strings of numbers, row-major; empty = random in
      ``+-init_scale`` from ``seed``, [A10]: "randomly initialized"): a given model, e.g. the
      true heat exchanger for the "well-identified model" comparison.
    * ``a0_linear``: ``A0 = W Phi + L x`` (our extension, not in the paper).

    Outputs: ``u`` (applied), ``u_ff`` (U_ff), ``y_m`` (the model's prediction of the next
    output, ``F(u)`` with the updated model, so that it lines up with the plant output recorded
    in the same row), ``err`` (a-priori model error of this sample), ``mu_t`` (normalised learning
    rate in use), ``mu_bound`` (``2/|y'|``, eq. 38 in normalised form), ``dy`` (``|y'(tau)|``,
    eq. 37), ``loop_gain`` (``|1 - mu |y'||``, whose maximum over a run is (N) of eq. 35), ``eta``
    (eq. 27), ``nr_iterations``, ``nr_residual``, ``nr_converged``, ``singular_count``.
    """

    description = ("U-model LFFC (Ali et al. 2010, Fig. 2): MIMO U-model eqs 4-6 with RBF A0, nLMS eqs 7-8 "
                   "at constant or eq.-38 adaptive rate, feedforward by Newton-Raphson on F(U)=R eqs 10-16, "
                   "u = u_ff + u_fb")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameter("p", 2, "1", "number of inputs = outputs in use", low=1, high=P_MAX)
        self.parameter("M", 3, "1", "degree of the U-model in U(t-1) (eq. 4)", low=1, high=M_MAX)
        self.parameter("n_rbf", 2, "1", "number of RBF neurons for A0 (eq. 6)", low=1, high=N_RBF_MAX)
        self.parameter("width", 1.0, "1", "Gaussian width of the RBF neurons", low=0.0, low_open=True)
        self.parameter_vector("centre_low", [0.0] * P_MAX, "1",
                              "first RBF centre, per output channel (centres evenly from low to high)")
        self.parameter_vector("centre_high", [1.0] * P_MAX, "1", "last RBF centre, per output channel")
        self.parameter("ny", 1, "1", "number of past outputs in the RBF input x = [Y(t-1); ...]",
                       low=1, high=NY_MAX)
        self.parameter("a0_linear", False, None, "add L x to A0 (extension, not in the paper)")
        self.parameter("rate", 0, "1", "learning-rate rule", choices={0: "constant mu", 1: "adaptive, eq. 38"})
        self.parameter("mu", 0.05, "1", "constant normalised learning rate (paper: 0.05)", low=0.0)
        self.parameter("fraction", 0.95, "1", "adaptive rate as a fraction of the eq. 38 bound (paper: 0.95)",
                       low=0.0, high=1.0, low_open=True, high_open=True)
        self.parameter("mu_max", 1.0, "1", "cap of the adaptive normalised rate (guard for y' -> 0)",
                       low=0.0, high=2.0, low_open=True, high_open=True)
        self.parameter("eps", 1e-6, "1", "nLMS regularisation of eta = 1/(eps + |Psi|^2)", low=0.0, low_open=True)
        self.parameter_vector("u_min", [-10.0] * P_MAX, "1", "lower limit of the applied input")
        self.parameter_vector("u_max", [10.0] * P_MAX, "1", "upper limit of the applied input")
        self.parameter("u_scale", 1.0, "1", "the U-model works on U / u_scale", low=0.0, low_open=True)
        self.parameter("seed", 1, "1", "seed of the random initial weights", low=0)
        self.parameter("init_scale", 0.1, "1", "initial weights uniform in +-init_scale", low=0.0)
        self.parameter("A_init", "", None, "initial A_1..A_M (M*p*p numbers, row-major; empty: random)")
        self.parameter("W_init", "", None, "initial RBF weights W (p*n_rbf numbers, row-major; empty: random)")
        self.parameter("L_init", "", None, "initial L of a0_linear (p*ny*p numbers, row-major; empty: zero)")
        self.parameter("ff_from_reference", True, None,
                       "evaluate A0 on the desired output history in the inverse (true) or on the measured one")
        self.parameter("nr_tol", 1e-10, "1", "Newton-Raphson tolerance on max|R - F(U)|", low=0.0, low_open=True)
        self.parameter("nr_max_iter", 30, "1", "Newton-Raphson iterations per sample (all starts)", low=1,
                       high=100000)
        self.parameter("remedy", 0, "1", "singular-Jacobian remedy (Remark after eq. 16)",
                       choices={k: v for k, v in REMEDIES.items()})
        self.parameter("sing_tol", 1e-10, "1", "Jacobian singular when s_min/s_max <= sing_tol", low=0.0)
        self.parameter("reg", 1e-3, "1", "regularisation delta added to the Jacobian's diagonal", low=0.0,
                       low_open=True)
        self.parameter("line_search", True, None, "halve Newton steps that do not reduce |R - F|^2")
        self.parameter("restarts", True, None, "restart from the centre and a lattice of the range if needed")
        self.parameter("grid", 5, "1", "restart lattice points per input axis", low=1, high=9)
        self.parameter("y_m_max", 1e6, "1", "divergence bound of the U-model: a prediction |y_m[i]| beyond it is "
                       "reported once as the model diverging", low=0.0, low_open=True)
        _channels(self)
        self.input_vector("u_fb", P_MAX, "1", "feedback controller output U_fb(t)")
        deps_all = tuple(f"{n}[{i + 1}]" for n in ("r", "y", "u_fb") for i in range(P_MAX))
        deps_ry = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "applied input u = clip(u_ff + u_fb)", depends=deps_all)
        self.output_vector("u_ff", P_MAX, "1", "feedforward U_ff from the U-model inverse", depends=deps_ry)
        self.output_vector("y_m", P_MAX, "1", "U-model prediction of the next output, F(u)", depends=deps_all)
        self.output_vector("err", P_MAX, "1", "a-priori model error Err(t) = Y(t) - Y_m(t)", depends=deps_ry)
        self.output("mu_t", "1", "normalised learning rate mu(t) in use", depends=())
        self.output("mu_bound", "1", "eq. 38 bound 2/|y'| on the normalised rate", depends=())
        self.output("dy", "1", "|y'(tau)| of eq. 37 (spectral norm of the U-model Jacobian)", depends=())
        self.output("loop_gain", "1", "|1 - mu |y'||: loop gain of Fig. 3 (its maximum is (N), eq. 35)",
                    depends=())
        self.output("eta", "1", "eta(t) = 1/(eps + |Psi|^2), eq. 27", depends=())
        self.output("nr_iterations", "1", "Newton-Raphson iterations this sample", depends=deps_ry)
        self.output("nr_residual", "1", "max|R - F(U_ff)| after Newton-Raphson", depends=deps_ry)
        self.output("nr_converged", "1", "1 if Newton-Raphson met nr_tol this sample, else 0", depends=deps_ry)
        self.output("singular_count", "1", "singular Jacobians met so far", depends=deps_ry)

    def _numbers(self):
        p, M = self.p, self.M
        A = parse_numbers(self.A_init, M * p * p, "A_init")
        W = parse_numbers(self.W_init, p * self.n_rbf, "W_init")
        L = parse_numbers(self.L_init, p * self.ny * p, "L_init")
        return A, W, L

    def validate(self):
        problems = []
        p = self.p
        for i in range(p):
            if not self.u_max[i] > self.u_min[i]:
                problems.append(f"invalid parameters: u_max[{i + 1}] = {self.u_max[i]} must be > "
                                f"u_min[{i + 1}] = {self.u_min[i]}")
        try:
            self._numbers()
        except ValueError as e:
            problems.append(f"invalid parameter {e}")
        return problems

    def _core(self):
        p = self.p
        A, W, L = self._numbers()
        return LFFCCore(
            p, M=self.M, n_rbf=self.n_rbf, width=self.width, centre_low=self.centre_low[:p],
            centre_high=self.centre_high[:p], ny=self.ny, a0_linear=self.a0_linear,
            rate="constant" if self.rate == 0 else "adaptive", mu=self.mu, fraction=self.fraction,
            mu_max=self.mu_max, eps=self.eps, u_min=self.u_min[:p], u_max=self.u_max[:p], seed=self.seed,
            init_scale=self.init_scale, A_init=A, W_init=W, L_init=L, nr_tol=self.nr_tol,
            nr_max_iter=self.nr_max_iter, remedy=REMEDIES[self.remedy], sing_tol=self.sing_tol, reg=self.reg,
            line_search=self.line_search, restarts=self.restarts, grid=self.grid, u_scale=self.u_scale,
            ff_from_reference=self.ff_from_reference, y_m_max=self.y_m_max)

    def _publish(self):
        m, p = self.model, self.p
        self.u[:p], self.u_ff[:p] = m.u, m.u_ff
        self.y_m[:p] = m.y_next
        self.err[:p] = m.err
        self.mu_t, self.mu_bound, self.dy = m.mubar, min(m.mu_bound, 1e300), m.dy
        self.loop_gain, self.eta = m.loop_gain, m.eta
        self.nr_iterations, self.nr_residual = float(m.nr_iterations), m.nr_residual
        self.nr_converged = 1.0 if m.converged else 0.0
        self.singular_count = float(m.inverse.singular_events)

    def setup(self):
        self.model = self._core()
        self._publish()

    def step(self, t, h):
        p = self.p
        self.model.step(self.r[:p], self.y[:p], self.u_fb[:p])
        self._publish()


def _vec(slave, name, value, unit, description, **limits):
    slave.parameter_vector(name, [value] * P_MAX, unit, description, **limits)


def _check_limits(slave):
    return [f"invalid parameters: u_max[{i + 1}] = {slave.u_max[i]} must be > u_min[{i + 1}] = {slave.u_min[i]}"
            for i in range(slave.p) if not slave.u_max[i] > slave.u_min[i]]


class PIDController(AicoSlave):
    """Discrete PID on p <= 4 channels: decoupling matrix, filtered derivative, anti-windup ([A10] P_C).

    ``e = G (r - y)``, per channel ``u = u0 + kp e + I + D`` with ``D = kd s/(1 + tf s) e``
    (backward Euler; on ``-G y`` if ``d_on_measurement``), clipped to ``[u_min, u_max]``; the
    integrator ``I`` has the selected anti-windup (:mod:`aicosim.controllers.lffc_pid`).  ``G`` is the
    4x4 row-major matrix ``G[1..16]`` (identity: independent channels); only its upper-left
    ``p x p`` block is used.
    """

    description = ("PID controller (Ali et al. 2010 P_C and PID baseline): p channels, e = G (r - y), "
                   "filtered derivative, anti-windup (none, clamping, back-calculation), output limits")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameter("p", 2, "1", "channels in use", low=1, high=P_MAX)
        _vec(self, "kp", 1.0, "1", "proportional gain")
        _vec(self, "ki", 0.0, "1/s", "integral gain")
        _vec(self, "kd", 0.0, "s", "derivative gain")
        _vec(self, "tf", 0.01, "s", "derivative filter time constant", low=0.0, low_open=True)
        _vec(self, "u_min", -10.0, "1", "lower output limit")
        _vec(self, "u_max", 10.0, "1", "upper output limit")
        _vec(self, "u0", 0.0, "1", "output bias (operating point)")
        _vec(self, "tt", 0.1, "s", "tracking time constant of back-calculation anti-windup", low=0.0,
             low_open=True)
        self.parameter_vector("G", np.eye(P_MAX).ravel(), "1", "decoupling matrix, 4x4 row-major")
        self.parameter("anti_windup", 2, "1", "anti-windup", choices=dict(ANTI_WINDUP))
        self.parameter("d_on_measurement", False, None, "derivative of -G y instead of the error")
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps)
        self.output_vector("e", P_MAX, "1", "(decoupled) error G (r - y)", depends=deps)

    def validate(self):
        return _check_limits(self)

    def setup(self):
        p = self.p
        G = self.G.reshape(P_MAX, P_MAX)[:p, :p]
        self.model = PID(p, kp=self.kp[:p], ki=self.ki[:p], kd=self.kd[:p], tf=self.tf[:p],
                         u_min=self.u_min[:p] - self.u0[:p], u_max=self.u_max[:p] - self.u0[:p], G=G, anti_windup=ANTI_WINDUP[self.anti_windup],
                         tt=self.tt[:p], d_on_measurement=self.d_on_measurement)
        self.u[:p] = self.u0[:p] + self.model.u
        self.e[:p] = self.model.e

    def step(self, t, h):
        p = self.p
        self.u[:p] = self.u0[:p] + self.model.step(self.r[:p], self.y[:p], nominal(h))
        self.e[:p] = self.model.e


class NonlinearPIDController(AicoSlave):
    """Han's nonlinear PID (fal combination of e, its integral and derivative) on p <= 4 channels.

    ``u = kp fal(e, a_p, delta) + ki fal(int e, a_i, delta) + kd fal(de/dt, a_d, delta)``
    (Han 1994; Han, IEEE TIE 56(3) 2009); clamping anti-windup, filtered derivative; see
    :mod:`aicosim.controllers.lffc_pid`.  One of the Fig. 13 comparison schemes of [A10].
    """

    description = ("Nonlinear PID (Han's fal form) for the Fig. 13 comparison of Ali et al. 2010: "
                   "u = kp fal(e) + ki fal(int e) + kd fal(de/dt), per channel")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameter("p", 2, "1", "channels in use", low=1, high=P_MAX)
        _vec(self, "kp", 1.0, "1", "proportional gain")
        _vec(self, "ki", 0.0, "1/s", "integral gain")
        _vec(self, "kd", 0.0, "s", "derivative gain")
        _vec(self, "a_p", 0.5, "1", "fal exponent of the error", low=0.0, low_open=True)
        _vec(self, "a_i", 0.5, "1", "fal exponent of the error integral", low=0.0, low_open=True)
        _vec(self, "a_d", 1.5, "1", "fal exponent of the error derivative", low=0.0, low_open=True)
        _vec(self, "delta", 0.05, "1", "linear zone half-width of fal", low=0.0, low_open=True)
        _vec(self, "tf", 0.02, "s", "derivative filter time constant", low=0.0, low_open=True)
        _vec(self, "u_min", -10.0, "1", "lower output limit")
        _vec(self, "u_max", 10.0, "1", "upper output limit")
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps)

    def validate(self):
        return _check_limits(self)

    def setup(self):
        p = self.p
        self.model = NonlinearPID(p, kp=self.kp[:p], ki=self.ki[:p], kd=self.kd[:p], a_p=self.a_p[:p],
                                  a_i=self.a_i[:p], a_d=self.a_d[:p], delta=self.delta[:p], tf=self.tf[:p],
                                  u_min=self.u_min[:p], u_max=self.u_max[:p])
        self.u[:p] = self.model.u

    def step(self, t, h):
        p = self.p
        self.u[:p] = self.model.step(self.r[:p], self.y[:p], nominal(h))


class AdaptivePDController(AicoSlave):
    """Decentralised Slotine-Li adaptive PD on p <= 4 joints (Fig. 13 comparison of [A10]).

    ``u = Y a^ - kD s``, ``s = q' + lam (q - q_d)``, ``Y = [q_r'', q_r', q, 1]``,
    ``a^' = -Gamma Y^T s`` (see :mod:`aicosim.controllers.lffc_pid`); the velocity from the filtered
    difference of the measured angle; adaptation frozen while the output saturates.
    """

    description = ("Adaptive PD (Slotine-Li, decentralised per joint) for the Fig. 13 comparison of Ali et al. "
                   "2010: u = Y a - kD s with adaptive inertia, damping, stiffness and bias")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameter("p", 2, "1", "joints in use", low=1, high=P_MAX)
        _vec(self, "kD", 1.0, "1", "gain on the sliding variable s (V per rad/s)", low=0.0)
        _vec(self, "lam", 10.0, "1/s", "lambda: s = q' + lambda (q - q_d)", low=0.0, low_open=True)
        _vec(self, "gamma_J", 0.0, "1", "adaptation gain of the inertia term", low=0.0)
        _vec(self, "gamma_b", 0.0, "1", "adaptation gain of the damping term", low=0.0)
        _vec(self, "gamma_k", 0.0, "1", "adaptation gain of the stiffness term", low=0.0)
        _vec(self, "gamma_d", 0.0, "1", "adaptation gain of the bias term", low=0.0)
        _vec(self, "tf", 0.02, "s", "velocity filter time constant", low=0.0, low_open=True)
        _vec(self, "u_min", -10.0, "1", "lower output limit")
        _vec(self, "u_max", 10.0, "1", "upper output limit")
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps)
        self.output_vector("s", P_MAX, "1", "sliding variable s = q' + lambda (q - q_d)", depends=deps)
        for name, what in (("a_J", "inertia"), ("a_b", "damping"), ("a_k", "stiffness"), ("a_d", "bias")):
            self.output_vector(name, P_MAX, "1", f"adaptive {what} estimate", depends=deps)

    def validate(self):
        return _check_limits(self)

    def setup(self):
        p = self.p
        gamma = np.stack([self.gamma_J[:p], self.gamma_b[:p], self.gamma_k[:p], self.gamma_d[:p]], axis=1)
        self.model = AdaptivePD(p, kD=self.kD[:p], lam=self.lam[:p], gamma=gamma, tf=self.tf[:p],
                                u_min=self.u_min[:p], u_max=self.u_max[:p])
        self._publish()

    def _publish(self):
        p, m = self.p, self.model
        self.u[:p], self.s[:p] = m.u, m.s
        self.a_J[:p], self.a_b[:p], self.a_k[:p], self.a_d[:p] = m.a[:, 0], m.a[:, 1], m.a[:, 2], m.a[:, 3]

    def step(self, t, h):
        self.model.step(self.r[:self.p], self.y[:self.p], nominal(h))
        self._publish()
