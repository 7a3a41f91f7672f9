"""FMU facades of Shafiq & Butt 2011 [SB11]: the HONN U-model IMC and the backstepping baseline.

Cores: :mod:`aicosim.controllers.honn_umodel` (HONN, U-model regrouping, Newton-Raphson, IMC)
and :mod:`aicosim.controllers.honn_backstepping`.
"""
from math import comb

from aicosim.facade import AicoSlave
from aicosim.controllers.honn_backstepping import AdaptiveBackstepping
from aicosim.controllers.honn_umodel import MAX_ORDER, HONNUModelIMC

#: most HONN weights a parameter set may give (:meth:`HONNUModelController.validate`); the largest
#: order, MAX_ORDER of the core, fixes the number of alpha outputs at build time
MAX_TERMS = 5000


class HONNUModelController(AicoSlave):
    """Adaptive IMC with a HONN plant model and its U-model inverse, [SB11] Figs. 1 and 3.

    Interface (for use in any loop)
    -------------------------------
    inputs ``r`` (reference) and ``y`` (measured plant output); output ``u`` (the plant
    input), plus diagnostics: ``y_M`` (HONN model output), ``eps`` (plant-model
    mismatch), ``U = r - eps`` (eq. 28), ``alpha0..alpha7`` (U-model coefficients,
    eqs. 13-16/19-20; those above the order are 0), ``nr_iterations``,
    ``nr_residual``, ``limited``, ``converged`` (Newton-Raphson outcome, eqs. 17, 21-24).

    Timing (the U-model's assumption; make the loop match it)
    ---------------------------------------------------------
    A discrete controller: ``do_step(t_k, h)`` reads ``r_k = r(t_k)`` and ``y_k = y(t_k)``
    and holds ``u_k`` over ``[t_k, t_k + h)`` (``u``, ``U``, ``eps``, ``alpha*`` and the
    Newton outputs have direct feedthrough).  The HONN input vector is
    ``x(t) = [u(t-d), ..., u(t-d-n_u+1), y(t-d), ..., y(t-d-n_y+1)]``; with ``delay`` d = 1
    (the paper's ``x = [u(t-1), u(t-2), u(t-3)]``) the controller assumes that the plant
    output first responds to ``u_k`` at ``t_{k+1}``: a discrete plant
    ``y(t+1) = f(..., u(t))`` stepped after the controller in the same sample
    (Gauss-Seidel order, controller first, no delay on the u connection).  Each
    extra sample on the path (a Jacobi master delays every connection by one)
    must be added to ``delay``; a one-sample slip is not a small error, the scheme
    collapses (``tests/test_honn_loops.py``).  ``y_M`` is a state output
    (``dependencies=""``): after the step at ``t_k`` it is the model output for
    ``t_{k+1}``, so ``y - y_M`` in one recorded row is the model error at that time;
    ``eps`` is the mismatch at the sample read, ``y_k - y_M(t_k)``.

    Input limit: ``u`` stays in ``[u_min, u_max]``; a root outside gives the limit
    (saturation, ``limited = 1``, reported once and counted).  See
    :mod:`aicosim.controllers.honn_umodel` for the scaling (``u_scale``, ``y_scale``) and for
    what happens when no root exists.
    """

    description = ("HONN U-model adaptive IMC (Shafiq & Butt 2011, Figs. 1, 3): HONN eqs. 1-8 learnt by "
                   "eqs. 4-5, regrouped into U-model coefficients (eqs. 13-16), inverse by safeguarded "
                   "Newton-Raphson (eqs. 17, 21-24), U = r - eps (eq. 28)")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameters_of(HONNUModelIMC)     # order, n_u, n_y, delay, eta, ..., tol, max_iter
        self.input("r", 0.0, "1", "reference r(t)")
        self.input("y", 0.0, "1", "measured plant output y(t)")
        self.output("u", "1", "control u(t), held over the sample", depends=("r", "y"))
        self.output("y_M", "1", "HONN model output for the next sample, eq. (16)", depends=())
        self.output("eps", "1", "mismatch eps = y - y_M at the sample read (Fig. 1)", depends=("y",))
        self.output("U", "1", "U = r - eps, eq. (28)", depends=("r", "y"))
        for j in range(MAX_ORDER + 1):
            self.output(f"alpha{j}", "1", f"U-model coefficient alpha_{j}(t) of u(t-d)^{j}, eqs. 13-16 "
                                          "(scaled units)", depends=("y",))
        self.group("alpha", [f"alpha{j}" for j in range(MAX_ORDER + 1)])
        self.output("nr_iterations", "1", "Newton-Raphson iterations this sample", depends=("r", "y"))
        self.output("nr_residual", "1", "U-model residual sum alpha_j u^j - U at the applied u (scaled)",
                    depends=("r", "y"))
        self.output("limited", "1", "1 if the root was outside [u_min, u_max] and the limit applied",
                    depends=("r", "y"))
        self.output("converged", "1", "1 if Newton-Raphson met the tolerance", depends=("r", "y"))

    def validate(self):
        p = []
        if not self.u_max > self.u_min:
            p.append(f"invalid parameters: u_max = {self.u_max} must be > u_min = {self.u_min}")
        if not self.w_high >= self.w_low:
            p.append(f"invalid parameters: w_high = {self.w_high} must be >= w_low = {self.w_low}")
        terms = comb(self.n_u + self.n_y + self.order, self.order)
        if terms > MAX_TERMS:
            p.append(f"invalid parameters: order = {self.order} with n_u + n_y = {self.n_u + self.n_y} "
                     f"inputs gives {terms} HONN weights (at most {MAX_TERMS})")
        return p

    def _publish(self):
        m = self.model
        self.u, self.y_M, self.eps, self.U = m.u, m.y_M, m.eps, m.U
        self.set_vector("alpha", m.alpha)            # alpha0..alpha_N (those above the order stay 0)
        res = m.result
        if res is None:
            self.nr_iterations = self.nr_residual = self.limited = self.converged = 0.0
        else:
            self.nr_iterations = float(res.iterations)
            self.nr_residual = float(res.residual)
            self.limited = 1.0 if res.limited else 0.0
            self.converged = 1.0 if res.converged else 0.0

    def setup(self):
        self.model = self.make_core(HONNUModelIMC)
        self.set_vector("alpha", [0.0] * (MAX_ORDER + 1))
        self._publish()

    def step(self, t, h):
        self.model.step(self.r, self.y)
        self._publish()


class AdaptiveBacksteppingController(AicoSlave):
    """Adaptive backstepping for ``y' = u + phi(y)^T theta``, [SB11] eqs. (35)-(37), standard form.

    ``u = -c (y - y_d) + y_d' - phi(y)^T theta_hat``, ``theta_hat' = Gamma phi(y) (y - y_d)``,
    with the nonlinearity of eq. (38) given: ``phi(y) = [log(|y| + 0.1), y^2]``
    (backstepping needs it, the paper's point).  The printed (36)-(37) are garbled;
    the reading is in :mod:`aicosim.controllers.honn_backstepping`.

    Timing: reads ``r = y_d(t_k)``, ``dr = y_d'(t_k)`` and ``y(t_k)``, holds ``u_k`` over
    ``[t_k, t_k + h)``; ``theta_hat`` is integrated by forward Euler, and after the
    step it is the estimate at ``t_{k+1}`` (a state output).
    """

    description = ("Adaptive backstepping (Shafiq & Butt 2011 Sec. 5, eqs. 35-37, standard form): "
                   "u = -c e + yd' - phi(y)'theta_hat, theta_hat' = Gamma phi(y) e, phi = [log(|y|+0.1), y^2]")
    default_step_size = 1e-3
    default_stop_time = 100.0

    def define(self):
        self.parameters_of(AdaptiveBackstepping)      # c, Gamma11, Gamma12, Gamma22, theta1_0, theta2_0
        self.input("r", 0.0, "1", "desired output y_d(t)")
        self.input("dr", 0.0, "1/s", "derivative of the desired output y_d'(t)")
        self.input("y", 0.0, "1", "plant output y(t)")
        self.output("u", "1/s", "control u(t), held over the sample", depends=("r", "dr", "y"))
        self.output("e", "1", "tracking error e = y - y_d at the sample read", depends=("r", "y"))
        self.output("theta_hat1", "1", "estimate of theta_1 (true -0.1) at the next sample", depends=())
        self.output("theta_hat2", "1", "estimate of theta_2 (true -0.1) at the next sample", depends=())

    def validate(self):
        g11, g12, g22 = self.Gamma11, self.Gamma12, self.Gamma22
        if not (g11 > 0 and g11 * g22 - g12 * g12 > 0):
            return [f"invalid parameters: Gamma = [[{g11}, {g12}], [{g12}, {g22}]] must be positive definite"]
        return []

    def setup(self):
        self.model = self.make_core(AdaptiveBackstepping)
        e = self.y - self.r
        self.e = e
        self.u = -self.c * e + self.dr - float(self.model.phi(self.y) @ self.model.theta)
        self.theta_hat1, self.theta_hat2 = self.model.theta_hat

    def step(self, t, h):
        m = self.model
        self.u = m.step(self.r, self.dr, self.y, h)
        self.e = m.e
        self.theta_hat1, self.theta_hat2 = m.theta_hat
