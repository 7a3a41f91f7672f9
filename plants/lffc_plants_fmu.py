"""FMU facades of the plants of Ali et al. 2010 ([A10]): heat exchanger, two-link robot, kinematics.

* :class:`HeatExchangerHammerstein` -- eqs 39-41 with the one-sample input delay the U-model
  assumes, ``x(.) = x(t-1) = f(u(t-1))`` (``docs/models.md#heat-exchanger``): a discrete plant whose
  outputs are state outputs (after ``do_step(t_k)`` they are ``y(t_k+1)``).
* :class:`HeatExchangerHammersteinDirect` -- the same equations read as printed,
  ``x(t) = f(u(t))`` enters ``y(t)``: direct feedthrough from ``u`` to ``y``.  The timing is a
  choice of FMU and not a parameter because an FMI 2 model structure (which outputs depend on
  which inputs) cannot change with a parameter value.  In a loop whose controller computes
  ``u(t)`` from ``y(t)`` this reading is an algebraic loop, which the master reports.
* :class:`HeatExchangerSetpoints` -- the reference of the heat-exchanger loops: random
  piecewise-constant set-point pairs that are reachable steady states.
* :class:`TwoLinkArm` -- eqs 42-43 with geared DC motors, elastic strings and the joint stop.
* :class:`Kinematics` -- eqs 44-48.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import ModelError
from aicosim.facade import AicoSlave
from aicosim.plants.lffc_arm import ArmParameters, forward_kinematics, inverse_kinematics
from aicosim.plants.lffc_arm import TwoLinkArm as ArmCore
from aicosim.plants.lffc_heatex import HeatExchanger, ReachableSetpoints


class _HeatExchangerBase(AicoSlave):
    abstract = True
    default_step_size = 1e-2
    default_stop_time = 60.0
    feedthrough = False

    def define(self):
        self.parameters_of(HeatExchanger)    # cubic_sign, y0[1..2], noise, snr_db, signal_rms[1..2], seed
        self.input_vector("u", 2, "1", "input u_j (valve or heater command; x_j = f(u_j), eq. 39)", plain=True)
        deps = ("u[1]", "u[2]") if self.feedthrough else ()
        self.output_vector("y", 2, "1", "measured output y_i + noise", depends=deps, plain=True)
        self.output_vector("y_true", 2, "1", "noise-free output y_i", depends=deps, plain=True)
        self.output_vector("x", 2, "1", "static nonlinearity output x_j = f(u_j) (eq. 39)", depends=deps, plain=True)
        self.group("outputs", ("y[1]", "y[2]", "y_true[1]", "y_true[2]", "x[1]", "x[2]"))   # written in one call

    def setup(self):
        self.model = self.make_core(HeatExchanger)
        if self.feedthrough:
            self.model.step(self.get_vector("u"))
        self._publish()

    def _publish(self):
        m = self.model                               # x: eq. 39 of the input the model stepped with last
        self.set_vector("outputs", (*m.measured(), *m.y1, *m.x))


class HeatExchangerHammerstein(_HeatExchangerBase):
    """2x2 Hammerstein heat exchanger, [A10] eqs 39-41, with x(t-1) = f(u(t-1)) (docs/models.md#heat-exchanger).

    ``do_step(t_k)`` applies ``u(t_k)`` and advances to ``y(t_k+1) = -a1 y(t_k) - a2 y(t_k-1)
    + B x(u(t_k))``; the outputs are state outputs.  Measurement noise at ``snr_db`` (see
    :mod:`aicosim.plants.lffc_heatex`).
    """

    description = ("Heat exchanger, 2x2 Hammerstein (Ali et al. 2010 eqs 39-41, Eskinat et al. 1991): "
                   "x = f(u) eq. 39, y(t) from x(t-1); output noise at a given SNR")
    def step(self, t, h):
        self.model.step(self.get_vector("u"))
        self._publish()


class HeatExchangerHammersteinDirect(_HeatExchangerBase):
    """[A10] eqs 39-41 read as printed: x(t) = f(u(t)) enters y(t) (direct feedthrough u -> y).

    ``do_step(t_k)`` computes ``y(t_k) = -a1 y(t_k-1) - a2 y(t_k-2) + B x(u(t_k))`` and holds it
    over ``[t_k, t_k+1)``.  Usable open loop or behind a controller without feedthrough; with a
    controller that reads ``y`` it forms an algebraic loop (the U-model's one-step delay is
    missing).  The initial output is evaluated with the initial input.
    """

    description = ("Heat exchanger of Ali et al. 2010 eqs 39-41 read as printed, x(t) enters y(t): "
                   "direct feedthrough from u to y (open-loop use)")
    feedthrough = True

    def step(self, t, h):
        if self.model.k == 1:
            # the first step re-evaluates y(t_0) with the input now set (the initial output,
            # the core's first step in setup, used the input of the initialisation)
            self.model.y1 = [float(v) for v in self.y0]
            self.model.y2 = [float(v) for v in self.y0]
        self.model.step(self.get_vector("u"))
        self._publish()


class HeatExchangerSetpoints(AicoSlave):
    """Random reachable set-points for the heat exchanger: ``r = G_dc f(u_level)``.

    Two seeded random piecewise-constant input levels ``u_level_j`` uniform in
    ``[u_low, u_high]`` (a new pair every ``hold`` s, [A10] Sec. 4: "random piece-wise
    continuous signal with a step time of 3 s") are mapped to the steady state they produce,
    ``r = G_dc x(u_level)`` with ``G_dc = diag(1/(1 + a1 + a2)) B`` of eqs 40-41.  The reason:
    the steady-state gain admits only ``y2/y1`` in about [0.5, 0.9], so independent random
    levels per output would mostly be unreachable (the largest box of independent levels
    inside the reachable set is about 5 x 3 units).  The reference generator knows the plant;
    the controllers do not.
    """

    description = ("Set-point generator for the Ali et al. 2010 heat exchanger: random input levels "
                   "(3 s hold, seeded) mapped to their steady state r = G_dc f(u)")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameters_of(ReachableSetpoints, "u_low", "u_high", "hold", "seed", "cubic_sign")
        self.output_vector("r", 2, "1", "set-point r_i", depends=(), plain=True)
        self.output_vector("u_level", 2, "1", "input level whose steady state is r", depends=(), plain=True)

    def validate(self):
        return [] if self.u_high >= self.u_low else [
            f"invalid parameters: u_high = {self.u_high} must be >= u_low = {self.u_low}"]

    def _value(self, t):
        u_level, r = self.model.at(t)
        self.set_vector("u_level", u_level)
        self.set_vector("r", r)

    def setup(self):
        self.model = self.make_core(ReachableSetpoints, start_time=self._time)
        self._value(self._time)

    def step(self, t, h):
        self._value(t + h)


class TwoLinkArm(AicoSlave):
    """Two-link horizontal robot of [A10] Sec. 5.1 (eqs 42-43) with geared DC motors and elastic strings.

    Inputs: armature voltages ``v[1], v[2]`` (from the servo amplifiers) and ``load`` (a scale
    of the string torque; 1 = as parametrised).  The strings act while
    ``load_on_time <= t < load_off_time`` (negative ``load_on_time``: never; negative
    ``load_off_time``: until the end), evaluated at the start of each step: the varying-load
    experiment of [A10] Sec. 5.3.  Outputs are state outputs.  Model and parameter sources in
    :mod:`aicosim.plants.lffc_arm` and ``docs/models.md#two-link-arm``; RK4 with ``substeps`` per step.
    """

    description = ("Two-link horizontal robot (Ali et al. 2010 eqs 42-43) with geared DC motors, elastic-string "
                   "load switchable in time, +-60 deg stop on the primary link; RK4 with held voltages")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameters_of(ArmParameters)    # link and motor data, theta_max[1..2] (deg)
        self.parameter_vector("theta0", [0.0, 0.0], "deg", "initial joint angle")
        self.parameter("load_on_time", 0.0, "s", "strings attached from this time (negative: never)")
        self.parameter("load_off_time", -1.0, "s", "strings detached from this time (negative: never)")
        self.parameters_of(ArmCore, "substeps")
        # plain vectors (attributes v[1], v[2], ...); every step writes the outputs as one group
        self.input_vector("v", 2, "V", "armature voltage of motor i", plain=True)
        self.input("load", 1.0, "1", "scale of the string torque (1: as parametrised)")
        self.output_vector("theta", 2, "rad", "joint angle theta_i", depends=(), plain=True)
        self.output_vector("omega", 2, "rad/s", "joint velocity", depends=(), plain=True)
        self.output_vector("current", 2, "A", "armature current at the end of the step", depends=(), plain=True)
        self.output_vector("tau_s", 2, "N.m", "string torque on joint i", depends=(), plain=True)
        self.group("signals", [f"{name}[{i}]" for name in ("theta", "omega", "current", "tau_s") for i in (1, 2)])
        self.output("load_active", "1", "1 while the strings are attached", depends=())

    def validate(self):
        p = []
        for i in range(2):
            if abs(self.theta0[i]) > self.theta_max[i]:
                p.append(f"invalid parameters: theta0[{i + 1}] = {self.theta0[i]} deg is beyond the stop "
                         f"theta_max[{i + 1}] = {self.theta_max[i]} deg")
        return p

    def _load_factor(self, t):
        on = self.load_on_time >= 0 and t >= self.load_on_time - 1e-9 and not (
            self.load_off_time >= 0 and t >= self.load_off_time - 1e-9)
        return (1.0 if on else 0.0)

    def _publish(self, lam):
        model = self.model
        x = model.x
        k, k3 = model.p.k, model.p.k3
        scale = lam * self.load
        tau_s = (scale * (k[0] * x[0] + k3[0] * x[0] ** 3), scale * (k[1] * x[1] + k3[1] * x[1] ** 3))
        self.set_vector("signals", (*x, *model.current, *tau_s))      # theta, omega, current, tau_s
        self.load_active = lam

    def setup(self):
        th = np.radians(self.theta0)
        self.model = self.make_core(ArmCore, par=self.make_core(ArmParameters), x0=(th[0], th[1], 0.0, 0.0))
        self._publish(self._load_factor(self._time))

    def step(self, t, h):
        lam = self._load_factor(t)
        # h rounded to 1e-12 s: importers counting time in ns pass it as a difference of double
        # time points, which varies in its last bits (see controllers.lffc_controllers_fmu.nominal)
        self.model.step(self.get_vector("v"), round(h, 12), lam * self.load)
        self._publish(self._load_factor(t + h))


class Kinematics(AicoSlave):
    """Inverse and forward kinematics of the two-link robot ([A10] eqs 44-48).

    ``theta_d`` from the end-effector target ``(x_d, y_d)`` (eqs 44-46, with our reading of
    eq. 46: ``theta2 = gamma - pi``, see :func:`aicosim.plants.lffc_arm.inverse_kinematics`); a target
    outside the workspace (out of reach, or ``|theta1| > theta1_max``) stops the run with an
    error naming it.  ``x_eff, y_eff`` from the joint angles ``theta`` (eqs 47-48).
    """

    description = ("Two-link kinematics (Ali et al. 2010 eqs 44-48): end-effector target -> joint set-points, "
                   "joint angles -> end-effector position; error outside the workspace")
    default_step_size = 1e-2
    default_stop_time = 60.0

    def define(self):
        self.parameter("L1", 0.30, "m", "length of the primary link", low=0.0, low_open=True)
        self.parameter("L2", 0.19, "m", "length of the secondary link", low=0.0, low_open=True)
        self.parameter("theta1_max", 60.0, "deg", "limit of the primary link", low=0.0, low_open=True, high=180.0)
        self.parameter("theta2_max", 180.0, "deg", "limit of the secondary link", low=0.0, low_open=True,
                       high=180.0)
        self.input("x_d", 0.35, "m", "end-effector target x")
        self.input("y_d", -0.1, "m", "end-effector target y")
        self.input_vector("theta", 2, "rad", "joint angle", plain=True)
        self.output_vector("theta_d", 2, "rad", "joint set-point for the target", depends=("x_d", "y_d"), plain=True)
        self.output("x_eff", "m", "end-effector x of the joint angles", depends=("theta[1]", "theta[2]"))
        self.output("y_eff", "m", "end-effector y of the joint angles", depends=("theta[1]", "theta[2]"))

    def _compute(self):
        th = inverse_kinematics(self.x_d, self.y_d, self.L1, self.L2, math.radians(self.theta1_max),
                                math.radians(self.theta2_max))
        self.set_vector("theta_d", th)
        self.x_eff, self.y_eff = forward_kinematics(*self.get_vector("theta"), self.L1, self.L2)

    def setup(self):
        self.model = None
        self._compute()

    def step(self, t, h):
        self._compute()


__all__ = ["HeatExchangerHammerstein", "HeatExchangerHammersteinDirect", "HeatExchangerSetpoints", "TwoLinkArm",
           "Kinematics", "ModelError"]
