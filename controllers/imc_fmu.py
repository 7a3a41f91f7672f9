"""FMU facade of the adaptive IMC controller of Shafiq 2005 (see :mod:`aicosim.controllers.imc`).

Interface (for reuse in other loops): inputs ``r`` (reference) and ``y``
(measured plant output, same unit); output ``u`` (control, held over the
sample).  Everything else is diagnosis.  The controller is discrete: one
sample per communication step (``do_step(t, h)`` reads ``r(k), y(k)`` and
computes ``u(k)``), so its step size is the sampling interval; in
Gauss-Seidel order before the plant this is the digital loop of [S05] Fig. 2.
"""
import numpy as np

from aicosim.facade import AicoSlave
from aicosim.controllers.imc import M_MAX, N_MAX, P_MAX, AdaptiveIMC, max_root_modulus


class AdaptiveIMCController(AicoSlave):
    """Adaptive IMC: RLS ARMA internal model + NLMS FIR approximate inverse ([S05] Fig. 2).

    Parameters (see :mod:`aicosim.controllers.imc` for the equations and readings):

    * model orders ``n``, ``m``, delay ``d`` ([S05] eq. 1);
    * RLS ([S05] App. A): ``lam`` (forgetting factor), ``mu_rls`` (gain in (0, 2)),
      ``delta`` (``Gamma(0) = delta I``), ``cov_max`` (trace bound), ``reset_every``
      (covariance reset period in samples, 0 = never), disturbance filter
      ``D(q) = filter_D[1] + filter_D[2] q^-1 + filter_D[3] q^-2`` over
      ``F(q) = 1 + filter_F[1] q^-1 + filter_F[2] q^-2`` (identity by default);
    * NLMS inverse ([S05] App. B): order ``p``, delay ``L``, rate ``mu``, ``epsilon``,
      ``inverse_input`` (0: trained on the plant output y as printed, 1: on yhat);
    * ``u_min``, ``u_max``: actuator range (the clipped control enters the model);
    * ``seed``, ``init_scale``: random initial estimates and taps, uniform in
      ``[-init_scale, init_scale]`` ([S05] Sec. 5/6: "initial parameters are chosen randomly");
      ``init_gain`` is added to ``q_0`` (a prior static inverse gain: a plant with a dead zone,
      the pump, never leaves it when the random taps happen to give a small or negative gain);
    * diagnosis: ``plant_known`` with ``plant_a``, ``plant_b``, ``plant_d`` (the true plant,
      used only for the closed-loop polynomial ``D(z)`` of [S05] Sec. 4 and eq. 7;
      never for control), ``diag_every`` (samples between evaluations, 0 = never; the diagnosis is
      computed only when an importer reads ``rho``, ``rho_model`` or ``margin7``).

    Diagnostic outputs: ``a[i]`` = a_i, ``b[j+1]`` = b_j, ``q[i+1]`` = q_i (unused
    entries 0), ``rho`` = largest |root| of ``D(z)`` (with ``plant_known`` false,
    ``A, B`` are replaced by their estimates and ``D = Ahat^2``), ``rho_model`` =
    largest |pole| of the internal model, ``margin7`` = ``min |A Ahat| - |Q (Ahat B - A Bhat)|``
    on the unit circle (eq. 7 holds when positive), ``e_model`` (RLS a-priori
    error), ``e_inv`` (NLMS error ``u(k-L) - y_1(k)``), ``r_delayed`` = ``r(k-L)``
    aligned with the plant output (the target of [S05] Sec. 3).
    """

    description = ("Adaptive IMC (Shafiq 2005, Fig. 2): RLS ARMA internal model A(q)yhat = B(q)u(k-d) (App. A), "
                   "NLMS FIR inverse Q(q) (App. B), u(k) = Q(q)[r(k) - y(k) + yhat(k)]")
    default_step_size = 1.0
    default_stop_time = 2000.0

    def define(self):
        self.parameters_of(AdaptiveIMC)     # n, m, d, p, L, RLS, filter_D/F, NLMS, limits, seed, ..., diag_every
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control u(k) = Q(q)[r - y + yhat], held over the sample", depends=("r", "y"))
        self.output("yhat", "1", "internal model output yhat(k)", depends=("y",))
        self.output("r_delayed", "1", "r(k-L): the target of y(k), aligned with the plant output", depends=())
        self.output_vector("a", N_MAX, "1", "estimate a_i of A(q) (0 beyond n)", depends=("y",))
        self.output_vector("b", M_MAX + 1, "1", "estimate b_(j-1) of B(q) (0 beyond m)", depends=("y",))
        self.output_vector("q", P_MAX + 1, "1", "inverse tap q_(i-1) of Q(q) (0 beyond p)", depends=("y",))
        # the diagnosis is computed only when an importer reads it (AdaptiveIMC.diagnose)
        self.output("rho", "1", "largest |root| of the closed-loop polynomial D(z) (Sec. 4)", depends=("y",),
                    compute=lambda: self.model.diagnose()[0] if self.model is not None else 0.0)
        self.output("rho_model", "1", "largest |pole| of the internal model Ahat(z)", depends=("y",),
                    compute=lambda: self.model.diagnose()[1] if self.model is not None else 0.0)
        self.output("margin7", "1", "min over the unit circle of |A Ahat| - |Q (Ahat B - A Bhat)| (eq. 7)",
                    depends=("y",), compute=lambda: self.model.diagnose()[2] if self.model is not None else 0.0)
        self.output("e_model", "1", "RLS a-priori error E_f(k) (App. A)", depends=("y",))
        self.output("e_inv", "1", "NLMS error u(k-L) - y_1(k) (App. B)", depends=("y",))

    def validate(self):
        p = []
        if self.L < self.d:
            p.append(f"invalid parameters: L = {self.L} must be >= d = {self.d} "
                     "(y(k) holds no information on u(k-L) for L < d)")
        if not self.u_max > self.u_min:
            p.append(f"invalid parameters: u_max = {self.u_max} must be > u_min = {self.u_min}")
        F = np.concatenate(([1.0], self.filter_F))
        rF = max_root_modulus(F)
        if rF >= 1.0:
            p.append(f"invalid parameter filter_F = {list(self.filter_F)}: F(q) has a root of modulus "
                     f"{rF:.4g} >= 1 (must be stable)")
        if not np.any(self.filter_D != 0.0):
            p.append("invalid parameter filter_D: D(q) is zero")
        npar = self.n + self.m + 1
        if self.cov_max < self.delta * npar:
            p.append(f"invalid parameters: cov_max = {self.cov_max:g} must be >= delta*(n+m+1) = "
                     f"{self.delta * npar:g} (trace of Gamma(0))")
        if self.plant_known and not np.any(self.plant_b != 0.0):
            p.append("invalid parameter plant_b: plant_known is true but B(q) is zero")
        return p

    def setup(self):
        self.model = self.make_core(AdaptiveIMC)
        self.a[:] = 0.0                     # unused entries stay 0: step() copies the used ones only
        self.b[:] = 0.0
        self.q[:] = 0.0
        self._publish()

    def _publish(self):
        c = self.model
        self.u, self.yhat, self.r_delayed = c.u, c.yhat, c.r_delayed
        self.e_model, self.e_inv = c.rls.error, c.inv.error
        alpha, n = c.rls.alpha, c.n
        self.a[:n] = alpha[:n]
        self.b[:c.m + 1] = alpha[n:]
        self.q[:c.p + 1] = c.inv.W

    def step(self, t, h):
        self.model.step(self.r, self.y)
        self._publish()
