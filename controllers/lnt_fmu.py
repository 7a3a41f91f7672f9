"""FMU facades of the LNT family (Aftab & Shafiq 2015): LNT controller and its baselines.

Cores and the equations are in :mod:`aicosim.controllers.lnt` (LNT, linear adaptive
filter).  Timing of :class:`LNTController` (read the core's docstring for why):
in ``doStep(t_k, h)`` the FMU reads ``r(k)``, ``y(k)``, forms ``e_C(k) = r(k) -
y(k)`` and computes sample k+1 of both networks from it (``delta_C(k+1) =
sqrt(beta_C) e_C(k) + ...``, [LNT] eq. 5 with ``e(k-1)`` read literally).  So
``u``, ``u_C``, ``u_E``, ``e_E``, ``w_max`` and ``s_drift`` are state outputs
(after the step: their values at ``t_k+1``; at initialisation: sample 0), and
``e_C`` is the only output with direct feedthrough (``r - y`` of the step just
taken).  In a recorded result, row j therefore holds ``u_C(j)``, ``u_E(j)``,
``e_E(j)`` and ``e_C(j-1)`` (row 0: ``e_C(0)``), so eq. (11) with ordering 0 reads
``u_C[j] = sqrt(beta_C) e_C[j] + u_E[j]`` row by row.
"""
from aicosim.facade import AicoSlave
from aicosim.controllers.lnt import LNT, LinearAdaptiveFilter
from aicosim.controllers.lnt_gdnn import GDNN


class LNTController(AicoSlave):
    """LNT controller of [LNT] Sec. 4, Fig. 3: NNC + NNE Lyapunov networks, eqs. (2)-(6), (9)-(13).

    Two single-hidden-layer tanh networks (m inputs fed with the constant
    excitation ``x``, n hidden neurons, slope ``alpha``) with the weight
    updates of [LNT] Theorem 1, eqs. (5)-(6), ``delta(k) = sqrt(beta) e(k-1) +
    d(k)``.  The NNE's desired response is the NNC's output, the NNC's is the
    NNE's output; the NNC learns from ``e_C = r - y``, the NNE from
    ``e_E = u_E - u_C``.

    ``ordering`` breaks the NNC-NNE algebraic loop inside one sample:
    0 (default) estimator first -- Fig. 3 and its text have the NNE "generate
    the desired trajectory d_N(k) = u_E(k) for the controller (NNC) to compute
    the control input u_C(k) = u(k)", so the NNE is evaluated first and sees
    the NNC's output of the previous sample; this ordering also gives eq. (12)
    exactly.  1 controller first (NNC with u_E(k-1); gives eq. 10 exactly),
    2 parallel (both with the other's previous output).  Details, the guards
    (atanh, vanishing S_j or w2) and the state at k = -1: :mod:`aicosim.controllers.lnt`.

    Parameters are those of [LNT] Ex. 1 by default (m = n = 4, x = 0.5,
    beta_C = 2.8, beta_E = 0.985, weights U[-1, 1]); alpha = 1 is an
    assumption (docs/models.md#lnt-controller-settings).
    """

    description = ("LNT controller (Aftab & Shafiq 2015, Fig. 3): NNC and NNE single-hidden-layer tanh "
                   "networks with Lyapunov weight updates eqs. (5)-(6), coupled by eqs. (9)-(13)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(LNT)                 # m, n, alpha, x, beta_C, beta_E, w_init, seed, ordering
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k) = u_C(k)", depends=())
        self.output("u_C", "1", "NNC output u_C(k)", depends=())
        self.output("u_E", "1", "NNE output u_E(k) (desired response of the NNC)", depends=())
        self.output("e_C", "1", "NNC error e_C = r - y of the step just taken", depends=("r", "y"))
        self.output("e_E", "1", "NNE error e_E(k) = u_E(k) - u_C(k)", depends=())
        # w_max and s_drift are computed only when an importer reads them
        self.output("w_max", "1", "largest absolute weight of the two networks (evaluated when read)", depends=(),
                    compute=lambda: self.model.max_abs_weight() if self.model is not None else 0.0)
        self.output("s_drift", "1", "max_j |S_j(k) - S_j(-1)| over both hidden layers (evaluated when read)",
                    depends=(),
                    compute=lambda: self.model.hidden_drift() if self.model is not None else 0.0)

    def setup(self):
        self.model = self.make_core(LNT)
        self.e_C = self.r - self.y
        self._publish(self.model.sample(0.0))          # sample 0, e_C(-1) = 0

    def _publish(self, u):
        model = self.model
        self.u = u
        self.u_C = u
        self.u_E = model.u_E
        self.e_E = model.e_E

    def step(self, t, h):
        model = self.model
        self.e_C = e = self.r - self.y
        self.u = self.u_C = model.sample(e)             # what _publish does, without its call
        self.u_E = model.u_E
        self.e_E = model.e_E


class LinearAdaptiveFilterController(AicoSlave):
    """The controller "built with eqs. (9) and (11)" of [LNT] Remark 4.2 / Fig. 4(b).

    ``u_E(k) = sqrt(beta_E) e_E(k-1) + u_C``, ``u_C(k) = sqrt(beta_C) e_C(k-1) +
    u_E``: the LNT coupling with each network replaced by its closed form
    (Lemma 1: network output = delta).  Same ordering choices and the same
    timing as :class:`LNTController` (state outputs u, u_C, u_E, e_E;
    feedthrough e_C).  ``u_C0``, ``u_E0`` are the outputs at k = -1 (the
    LNT's are those of its random initial weights).  Defaults: Remark 4.2,
    beta_C = 0.65, beta_E = 0.985.
    """

    description = ("Linear adaptive filter of LNT Remark 4.2 / Fig. 4(b): the controller built with eqs. (9) "
                   "and (11) alone (closed form of the LNT networks)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(LinearAdaptiveFilter)   # beta_C, beta_E, ordering, u_C0, u_E0
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k) = u_C(k)", depends=())
        self.output("u_C", "1", "eq. (11) output u_C(k)", depends=())
        self.output("u_E", "1", "eq. (9) output u_E(k)", depends=())
        self.output("e_C", "1", "error e_C = r - y of the step just taken", depends=("r", "y"))
        self.output("e_E", "1", "error e_E(k) = u_E(k) - u_C(k)", depends=())

    def setup(self):
        self.model = self.make_core(LinearAdaptiveFilter)
        self.e_C = self.r - self.y
        self._publish(self.model.sample(0.0))

    def _publish(self, u):
        self.u = u
        self.u_C = u
        self.u_E = self.model.u_E
        self.e_E = self.model.e_E

    def step(self, t, h):
        model = self.model
        self.e_C = e = self.r - self.y
        self.u = self.u_C = model.sample(e)             # what _publish does, without its call
        self.u_E = model.u_E
        self.e_E = model.e_E


class GDNNController(AicoSlave):
    """Conventional gradient-descent NN controller, [LNT] Sec. 5 baseline (specialised learning, sgn(J_p)).

    Online direct inverse control: ``w(k+1) = w(k) + eta e(k) sgn(J_p)
    du(k-d)/dw`` with ``e = r - y`` (``docs/models.md#gdnn-baseline``; the paper
    gives only "conventional gradient descent", eta and random initial
    weights).  The input set is a parameter (``inputs``: 0 taps of r and y
    scaled by 1/scale, 1 the constant excitation x), as is the credit delay d.
    u has direct feedthrough from r and y.  Details: :mod:`aicosim.controllers.lnt_gdnn`.
    """

    description = ("GDNN baseline of LNT Sec. 5: single-hidden-layer tanh network trained online by gradient "
                   "descent through sgn(J_p) (specialised learning), learning rate eta")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(GDNN)        # m, n, alpha, eta, w_init, seed, inputs, x, scale, jacobian_sign, delay, bias
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k)", depends=("r", "y"))
        self.output("e", "1", "tracking error e(k) = r(k) - y(k)", depends=("r", "y"))
        self.output("w_max", "1", "largest absolute weight (evaluated when read)", depends=(),
                    compute=lambda: self.model.max_abs_weight() if self.model is not None else 0.0)

    def validate(self):
        if self.inputs == 0 and self.m < 2:
            return [f"invalid parameter m = {self.m}: inputs = 0 (taps) needs m >= 2"]
        return []

    def setup(self):
        self.model = self.make_core(GDNN)
        # initial output: the network at its initial weights, without learning
        self.e = self.r - self.y
        self.u = self.model.output_at(self.r, self.y)

    def step(self, t, h):
        r, y = self.r, self.y
        self.e = r - y
        self.u = self.model.sample(r, y)
