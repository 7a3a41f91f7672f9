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
from aicosim.controllers.lnt import LNT, ORDERINGS, LinearAdaptiveFilter
from aicosim.controllers.lnt_gdnn import GDNN

_ORDER_CHOICES = {0: "estimator_first", 1: "controller_first", 2: "parallel"}
assert set(_ORDER_CHOICES) == set(ORDERINGS)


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
    assumption (plant_models.md 1.4).
    """

    description = ("LNT controller (Aftab & Shafiq 2015, Fig. 3): NNC and NNE single-hidden-layer tanh "
                   "networks with Lyapunov weight updates eqs. (5)-(6), coupled by eqs. (9)-(13)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameter("m", 4, "1", "input neurons of each network (taps of the excitation x_N)",
                       low=1, high=64)
        self.parameter("n", 4, "1", "hidden neurons of each network", low=1, high=64)
        self.parameter("alpha", 1.0, "1", "activation slope alpha in tanh(alpha .), eq. (3)",
                       low=0.0, low_open=True)
        self.parameter("x", 0.5, "1", "constant excitation input x_N(k) of both networks (Sec. 5)",
                       low=0.0, low_open=True)
        self.parameter("beta_C", 2.8, "1", "NNC learning parameter beta_C > 0 (eq. 17, Theorem 2)",
                       low=0.0, low_open=True)
        self.parameter("beta_E", 0.985, "1", "NNE learning parameter, 0 < beta_E < 1 (Theorem 2)",
                       low=0.0, high=1.0, low_open=True, high_open=True)
        self.parameter("w_init", 1.0, "1", "initial weights uniform in [-w_init, w_init]",
                       low=0.0, low_open=True)
        self.parameter("seed", 1, "1", "random seed of the initial weights", low=0)
        self.parameter("ordering", 0, "1", "how the NNC-NNE algebraic loop is broken in one sample",
                       choices=_ORDER_CHOICES)
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k) = u_C(k)", depends=())
        self.output("u_C", "1", "NNC output u_C(k)", depends=())
        self.output("u_E", "1", "NNE output u_E(k) (desired response of the NNC)", depends=())
        self.output("e_C", "1", "NNC error e_C = r - y of the step just taken", depends=("r", "y"))
        self.output("e_E", "1", "NNE error e_E(k) = u_E(k) - u_C(k)", depends=())
        # w_max and s_drift are computed only when an importer reads them
        self.output("w_max", "1", "largest absolute weight of the two networks", depends=(),
                    compute=lambda: self.model.max_abs_weight() if self.model is not None else 0.0)
        self.output("s_drift", "1", "max_j |S_j(k) - S_j(-1)| over both hidden layers", depends=(),
                    compute=lambda: self.model.hidden_drift() if self.model is not None else 0.0)

    def setup(self):
        self.model = LNT(self.m, self.n, self.alpha, self.x, self.beta_C, self.beta_E, self.w_init,
                         self.seed, self.ordering)
        self.e_C = self.r - self.y
        self._publish(self.model.sample(0.0))          # sample 0, e_C(-1) = 0

    def _publish(self, u):
        model = self.model
        self.u = u
        self.u_C = u
        self.u_E = model.u_E
        self.e_E = model.e_E

    def step(self, t, h):
        e = self.r - self.y
        self.e_C = e
        self._publish(self.model.sample(e))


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
        self.parameter("beta_C", 0.65, "1", "NNC learning parameter beta_C > 0", low=0.0, low_open=True)
        self.parameter("beta_E", 0.985, "1", "NNE learning parameter, 0 < beta_E < 1",
                       low=0.0, high=1.0, low_open=True, high_open=True)
        self.parameter("ordering", 0, "1", "how the eq. (9)-(11) algebraic loop is broken in one sample",
                       choices=_ORDER_CHOICES)
        self.parameter("u_C0", 0.0, "1", "u_C at k = -1")
        self.parameter("u_E0", 0.0, "1", "u_E at k = -1")
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k) = u_C(k)", depends=())
        self.output("u_C", "1", "eq. (11) output u_C(k)", depends=())
        self.output("u_E", "1", "eq. (9) output u_E(k)", depends=())
        self.output("e_C", "1", "error e_C = r - y of the step just taken", depends=("r", "y"))
        self.output("e_E", "1", "error e_E(k) = u_E(k) - u_C(k)", depends=())

    def setup(self):
        self.model = LinearAdaptiveFilter(self.beta_C, self.beta_E, self.ordering, self.u_C0, self.u_E0)
        self.e_C = self.r - self.y
        self._publish(self.model.sample(0.0))

    def _publish(self, u):
        self.u = u
        self.u_C = u
        self.u_E = self.model.u_E
        self.e_E = self.model.e_E

    def step(self, t, h):
        e = self.r - self.y
        self.e_C = e
        self._publish(self.model.sample(e))


class GDNNController(AicoSlave):
    """Conventional gradient-descent NN controller, [LNT] Sec. 5 baseline (specialised learning, sgn(J_p)).

    Online direct inverse control: ``w(k+1) = w(k) + eta e(k) sgn(J_p)
    du(k-d)/dw`` with ``e = r - y`` (``plant_models.md`` section 8; the paper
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
        self.parameter("m", 4, "1", "input neurons", low=1, high=64)
        self.parameter("n", 4, "1", "hidden neurons", low=1, high=64)
        self.parameter("alpha", 1.0, "1", "activation slope alpha in tanh(alpha .)", low=0.0, low_open=True)
        self.parameter("eta", 1e-3, "1", "learning rate eta (LNT: 0.001 Ex. 1, 0.0001 Ex. 2)", low=0.0)
        self.parameter("w_init", 1.0, "1", "initial weights uniform in [-w_init, w_init]",
                       low=0.0, low_open=True)
        self.parameter("seed", 1, "1", "random seed of the initial weights", low=0)
        self.parameter("inputs", 0, "1", "network input set", choices={0: "taps", 1: "constant"})
        self.parameter("x", 0.5, "1", "constant excitation (inputs = 1)")
        self.parameter("scale", 1.0, "1", "input taps are divided by scale (inputs = 0)",
                       low=0.0, low_open=True)
        self.parameter("jacobian_sign", 1, "1", "sign of the plant Jacobian dy/du",
                       choices={1: "positive", -1: "negative"})
        self.parameter("delay", 1, "1", "credit delay d: e(k) trains the gradient of u(k-d)",
                       low=1, high=100000)
        self.parameter("bias", True, None, "bias on the hidden neurons and the output")
        self.input("r", 0.0, "1", "reference r(k)")
        self.input("y", 0.0, "1", "measured plant output y(k)")
        self.output("u", "1", "control input u(k)", depends=("r", "y"))
        self.output("e", "1", "tracking error e(k) = r(k) - y(k)", depends=("r", "y"))
        self.output("w_max", "1", "largest absolute weight", depends=(),
                    compute=lambda: self.model.max_abs_weight() if self.model is not None else 0.0)

    def validate(self):
        if self.inputs == 0 and self.m < 2:
            return [f"invalid parameter m = {self.m}: inputs = 0 (taps) needs m >= 2"]
        return []

    def setup(self):
        self.model = GDNN(self.m, self.n, self.alpha, self.eta, self.w_init, self.seed, self.inputs,
                          self.x, self.scale, self.jacobian_sign, self.delay, self.bias)
        # initial output: the network at its initial weights, without learning
        self.e = self.r - self.y
        self.u = self.model.output_at(self.r, self.y)

    def step(self, t, h):
        self.e = self.r - self.y
        self.u = self.model.sample(self.r, self.y)
