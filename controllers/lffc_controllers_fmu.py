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

from aicosim.facade import AicoSlave
from aicosim.controllers.lffc_pid import P_MAX, PID, AdaptivePD, NonlinearPID
from aicosim.controllers.lffc_umodel import UModelLFFC as LFFCCore
from aicosim.controllers.lffc_umodel import initial_numbers


_NOMINAL: dict[float, float] = {}        # h -> round(h, 12), for the few step sizes a run passes


def nominal(h: float) -> float:
    """The sample time, rounded to 1e-12 s.

    Importers that count time in integer nanoseconds (libcosim) pass ``h`` as the difference of
    two double time points, which varies in its last bits from step to step; a discrete
    controller's sample time is nominal, and the U-model loops amplify a one-ulp difference
    (the Newton-Raphson root choice is discontinuous), so the same SSP would not give the same
    results in every importer without this.  The rounded values are remembered (``round`` with
    digits costs more than the rest of a PID step's bookkeeping); only positive ``h`` are, so
    that a zero step's sign is its own.
    """
    try:
        return _NOMINAL[h]
    except KeyError:
        pass
    v = round(h, 12)
    if h > 0.0:
        if len(_NOMINAL) >= 64:           # an importer passing ever new step sizes
            _NOMINAL.clear()
        _NOMINAL[h] = v
    return v


def _channel(core, name: str, i: int) -> float:
    """Element ``i`` of the core's per-channel list ``name``: 0 beyond its ``p`` channels and before a core
    exists (an output's start value)."""
    values = () if core is None else getattr(core, name)
    return float(values[i]) if i < len(values) else 0.0


def _channels(slave, n=P_MAX, unit="1"):
    slave.input_vector("r", n, unit, "set-point r_i(t)", plain=True)
    slave.input_vector("y", n, unit, "measured output y_i(t)", plain=True)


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
    eq. 37), ``loop_gain`` (``|1 - mu |y'||``, whose maximum over a run is (N) of eq. 35; these three
    are evaluated when read, for the sample just made), ``eta``
    (eq. 27), ``nr_iterations``, ``nr_residual``, ``nr_converged``, ``singular_count``.
    """

    description = ("U-model LFFC (Ali et al. 2010, Fig. 2): MIMO U-model eqs 4-6 with RBF A0, nLMS eqs 7-8 "
                   "at constant or eq.-38 adaptive rate, feedforward by Newton-Raphson on F(U)=R eqs 10-16, "
                   "u = u_ff + u_fb")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameters_of(LFFCCore)        # p, M, ..., u_min[1..4], u_max[1..4], ..., A_init, ..., grid
        _channels(self)
        self.input_vector("u_fb", P_MAX, "1", "feedback controller output U_fb(t)", plain=True)
        deps_all = tuple(f"{n}[{i + 1}]" for n in ("r", "y", "u_fb") for i in range(P_MAX))
        deps_ry = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        for name, text, deps in (("u", "applied input u = clip(u_ff + u_fb)", deps_all),
                                 ("u_ff", "feedforward U_ff from the U-model inverse", deps_ry),
                                 ("y_m", "U-model prediction of the next output, F(u)", deps_all),
                                 ("err", "a-priori model error Err(t) = Y(t) - Y_m(t)", deps_ry)):
            self.output_vector(name, P_MAX, "1", text, depends=deps, plain=True)
        self.output("mu_t", "1", "normalised learning rate mu(t) in use", depends=())
        # |y'| and what follows from it: formed when read (with the constant rate an SVD that nothing else needs)
        self.output("mu_bound", "1", "eq. 38 bound 2/|y'| on the normalised rate (evaluated when read)", depends=(),
                    compute=lambda: min(self._diagnostic("mu_bound"), 1e300))
        self.output("dy", "1", "|y'(tau)| of eq. 37 (spectral norm of the U-model Jacobian; evaluated when read)",
                    depends=(), compute=lambda: self._diagnostic("dy"))
        self.output("loop_gain", "1", "|1 - mu |y'||: loop gain of Fig. 3 (its maximum is (N), eq. 35; evaluated "
                    "when read)", depends=(), compute=lambda: self._diagnostic("loop_gain"))
        self.output("eta", "1", "eta(t) = 1/(eps + |Psi|^2), eq. 27", depends=())
        self.output("nr_iterations", "1", "Newton-Raphson iterations this sample", depends=deps_ry)
        self.output("nr_residual", "1", "max|R - F(U_ff)| after Newton-Raphson", depends=deps_ry)
        self.output("nr_converged", "1", "1 if Newton-Raphson met nr_tol this sample, else 0", depends=deps_ry)
        self.output("singular_count", "1", "singular Jacobians met so far", depends=deps_ry)

    def validate(self):
        problems = _check_limits(self)
        try:
            initial_numbers(self.A_init, self.W_init, self.L_init, self.p, self.M, self.n_rbf, self.ny)
        except ValueError as e:
            problems.append(f"invalid parameter {e}")
        return problems

    def _diagnostic(self, name: str) -> float:
        """The core's diagnostic ``name`` (0, the start value, before a core exists: invalid parameters)."""
        return 0.0 if self.model is None else getattr(self.model, name)

    def _publish(self):
        m = self.model                  # the first p elements (the others stay 0)
        self.set_vector("u", m.u)
        self.set_vector("u_ff", m.u_ff)
        self.set_vector("y_m", m.y_next)
        self.set_vector("err", m.err)
        self.mu_t, self.eta = m.mubar, m.eta
        self.nr_iterations, self.nr_residual = float(m.nr_iterations), m.nr_residual
        self.nr_converged = 1.0 if m.converged else 0.0
        self.singular_count = float(m.inverse.singular_events)

    def setup(self):
        self.model = self.make_core(LFFCCore)
        self._publish()

    def step(self, t, h):
        self.model.step(self.get_vector("r"), self.get_vector("y"), self.get_vector("u_fb"))   # it reads the first p
        self._publish()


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
        self.parameters_of(PID)     # p, kp, ki, kd, tf, u_min, u_max, u0, tt (each [1..4]), G[1..16], anti_windup, ...
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps, plain=True)
        # a diagnostic no loop reads every step: evaluated when read, from the core
        self.output_vector("e", P_MAX, "1", "(decoupled) error G (r - y)", depends=deps,
                           compute=lambda i: _channel(self.model, "e", i))

    def validate(self):
        return _check_limits(self)

    def setup(self):
        self.model = self.make_core(PID)
        self.set_vector("u", self.model.u)      # the first p elements (the others stay 0)

    def step(self, t, h):
        self.set_vector("u", self.model.step(self.get_vector("r"), self.get_vector("y"), nominal(h)))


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
        self.parameters_of(NonlinearPID)    # p, kp, ki, kd, a_p, a_i, a_d, delta, tf, u_min, u_max (each [1..4])
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps, plain=True)

    def validate(self):
        return _check_limits(self)

    def setup(self):
        self.model = self.make_core(NonlinearPID)
        self.set_vector("u", self.model.u)      # the first p elements (the others stay 0)

    def step(self, t, h):
        self.set_vector("u", self.model.step(self.get_vector("r"), self.get_vector("y"), nominal(h)))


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
        self.parameters_of(AdaptivePD)      # p, kD, lam, gamma_J, gamma_b, gamma_k, gamma_d, tf, u_min, u_max
        _channels(self)
        deps = tuple(f"{n}[{i + 1}]" for n in ("r", "y") for i in range(P_MAX))
        self.output_vector("u", P_MAX, "1", "control output", depends=deps, plain=True)
        self.output_vector("s", P_MAX, "1", "sliding variable s = q' + lambda (q - q_d)", depends=deps, plain=True)
        for name, what in (("a_J", "inertia"), ("a_b", "damping"), ("a_k", "stiffness"), ("a_d", "bias")):
            self.output_vector(name, P_MAX, "1", f"adaptive {what} estimate", depends=deps, plain=True)
        # the estimates joint by joint, as the core holds them (a[i] = [J, b, k, d] of joint i): one write per step
        self.group("a", [f"{name}[{i + 1}]" for i in range(P_MAX) for name in ("a_J", "a_b", "a_k", "a_d")])

    def validate(self):
        return _check_limits(self)

    def setup(self):
        self.model = self.make_core(AdaptivePD)
        self._publish()

    def _publish(self):
        m = self.model                  # the first p elements (the others stay 0)
        self.set_vector("u", m.u)
        self.set_vector("s", m.s)
        self.set_vector("a", [ak for ai in m.a for ak in ai])

    def step(self, t, h):
        self.model.step(self.get_vector("r"), self.get_vector("y"), nominal(h))   # the core reads the first p
        self._publish()
