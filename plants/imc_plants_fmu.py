"""FMU facades of the Shafiq 2005 plants and set-points (see :mod:`aicosim.plants.imc_plants`).

Every plant output is a function of the state (``depends=()``): after
``do_step(t, h)`` it is the value at ``t + h``.  The lab plants take the
voltage of the DAQ card's D/A (heater) or of the servo amplifier (motor, pump)
and give the voltage the DAQ card's A/D reads.
"""
import numpy as np

from aicosim.facade import AicoSlave
from aicosim.plants.imc_plants import ARMAPlant as ARMACore
from aicosim.plants.imc_plants import CrouzetDCMotor as MotorCore
from aicosim.plants.imc_plants import HeatingProcess as HeatingCore
from aicosim.plants.imc_plants import PumpFlow as PumpCore
from aicosim.plants.imc_plants import Setpoints

N_MAX = 4
M_MAX = 4
N_LEVELS = 8


class ARMAPlant(AicoSlave):
    """A(q) y(k) = B(q) u(k-d) with optional seeded output noise ([S05] eq. 1; eqs. 8-9 by default)."""

    description = ("Discrete ARMA plant A(q)y(k) = B(q)u(k-d) + output noise/disturbance; default Shafiq 2005 "
                   "eqs. (8)-(9): A = 1 + 0.5q^-1 + 0.1q^-2, B = 1 + 1.2q^-1 (zero -1.2, non-minimum phase), d = 1")
    default_step_size = 1.0
    default_stop_time = 2000.0

    def define(self):
        self.parameter_vector("a", [0.5, 0.1, 0.0, 0.0], "1", "a_i of A(q) = 1 + a_1 q^-1 + ... (eq. 8)")
        self.parameter_vector("b", [1.0, 1.2, 0.0, 0.0, 0.0], "1", "b_(i-1) of B(q) = b_0 + b_1 q^-1 + ... (eq. 9)")
        self.parameter("d", 1, "1", "input delay d in samples (plant_models.md 7.1: d = 1)", low=1, high=200)
        self.parameter("noise_std", 0.0, "1", "standard deviation of the output noise", low=0.0)
        self.parameter("noise_ma", 0.0, "1", "MA(1) colouring c of the noise: (e(k) + c e(k-1))/sqrt(1+c^2)",
                       low=-1.0, high=1.0)
        self.parameter("seed", 1, "1", "noise seed", low=0)
        self.parameter("dist_amplitude", 0.0, "1", "amplitude of a sinusoidal output disturbance")
        self.parameter("dist_frequency", 0.45, "Hz", "frequency of the output disturbance", low=0.0)
        self.parameter("dist_phase", 0.3, "rad", "phase of the output disturbance")
        self.input("u", 0.0, "1", "plant input u(k)")
        self.output("y", "1", "measured output y(k) (with noise and disturbance)", depends=())
        self.output("y_true", "1", "noise-free output", depends=())

    def validate(self):
        return [] if np.any(self.b != 0.0) else ["invalid parameter b: B(q) is zero"]

    def setup(self):
        self.model = ARMACore(self.a, self.b, self.d, self.noise_std, self.noise_ma, self.seed,
                              self.dist_amplitude, self.dist_frequency, self.dist_phase)
        self.y_true = self.model.y
        self.y = self.model.measured(self._time)

    def step(self, t, h):
        self.y_true = self.model.step(self.u)
        self.y = self.model.measured(t + h)


class HeatingProcess(AicoSlave):
    """Feedback PT326 process trainer: K e^(-theta s)/((tau1 s + 1)(tau2 s + 1)), unipolar heater, optional drift."""

    description = ("Heating process (Feedback PT326, Shafiq 2005 Sec. 6; plant_models.md 7.2): "
                   "K e^(-theta s)/((tau1 s+1)(tau2 s+1)), heater input clipped to [u_min, u_max] V, "
                   "optional operating-point-dependent K and tau1")
    default_step_size = 0.1
    default_stop_time = 300.0

    def define(self):
        self.parameter("K", 0.85, "V/V", "static gain (assumption, 0.8-1.0)", low=0.0, low_open=True)
        self.parameter("theta", 0.2, "s", "transport delay (sensor position)", low=0.0)
        self.parameter("tau1", 0.4, "s", "heater grid / air lag", low=0.0, low_open=True)
        self.parameter("tau2", 0.15, "s", "thermistor lag", low=0.0, low_open=True)
        self.parameter("u_min", 0.0, "V", "lowest heater command (unipolar)")
        self.parameter("u_max", 10.0, "V", "highest heater command")
        self.parameter("drift", False, None, "operating-point-dependent K and tau1 (nonlinear, RK4)")
        self.parameter("drift_K", -0.05, "1", "relative change of K per volt of x1 - x_ref (unit: 1/V)",
                       low=-0.5, high=0.5)
        self.parameter("drift_tau", 0.05, "1", "relative change of tau1 per volt of x1 - x_ref (unit: 1/V)",
                       low=-0.5, high=0.5)
        self.parameter("x_ref", 5.0, "V", "operating point where K and tau1 take their nominal values")
        self.parameter("substeps", 20, "1", "RK4 substeps per step (drift on)", low=1, high=10000)
        self.parameter("noise_std", 0.0, "V", "measurement noise standard deviation", low=0.0)
        self.parameter("seed", 1, "1", "noise seed", low=0)
        self.input("u", 0.0, "V", "heater command voltage")
        self.output("y", "V", "temperature signal (bridge output, 0 V = ambient)", depends=())
        self.output("x1", "V", "air temperature at the heater grid (output volts)", depends=())

    def validate(self):
        p = []
        if not self.u_max > self.u_min:
            p.append(f"invalid parameters: u_max = {self.u_max} must be > u_min = {self.u_min}")
        return p

    def setup(self):
        self.model = HeatingCore(self.K, self.theta, self.tau1, self.tau2, self.u_min, self.u_max, self.drift,
                                 self.drift_K, self.drift_tau, self.x_ref, self.substeps, self.noise_std, self.seed)
        self.y = float(self.model.x[1])
        self.x1 = float(self.model.x[0])

    def step(self, t, h):
        self.y = self.model.step(self.u, h)
        self.x1 = float(self.model.x[0])


class CrouzetDCMotor(AicoSlave):
    """Crouzet 82 850 0 brush DC motor (24 V) with tachometer: speed from armature voltage."""

    description = ("Crouzet 82 850 0 brush DC motor with tachometer (Shafiq 2005 Sec. 6; plant_models.md 7.3): "
                   "i = (v - Ke w)/R, J w' = Ke i - B w - Tc tanh(w/w_c) - T_load, tacho 10 V at 3200 rpm, 5 ms filter")
    default_step_size = 0.01
    default_stop_time = 30.0

    def define(self):
        self.parameter("Ke", 0.052, "V.s/rad", "back-emf and torque constant (derived)", low=0.0, low_open=True)
        self.parameter("R", 3.4, "Ohm", "armature resistance (derived)", low=0.0, low_open=True)
        self.parameter("J", 1.7e-5, "kg.m2", "rotor + tacho + coupling inertia (assumption)", low=0.0,
                       low_open=True)
        self.parameter("B", 6e-6, "N.m.s/rad", "viscous friction (assumption)", low=0.0)
        self.parameter("Tc", 3e-3, "N.m", "Coulomb friction (assumption)", low=0.0)
        self.parameter("w_c", 1.0, "rad/s", "speed scale of the smoothed Coulomb friction", low=0.0,
                       low_open=True)
        self.parameter("T_load", 0.0, "N.m", "constant load torque")
        self.parameter("volts_per_rpm", 10.0 / 3200.0, "V", "tachometer scaling (unit: V/rpm)",
                       low=0.0, low_open=True)
        self.parameter("tau_t", 0.005, "s", "tachometer filter time constant (0: none)", low=0.0)
        self.parameter("substeps", 20, "1", "RK4 substeps per step", low=1, high=10000)
        self.parameter("noise_std", 0.0, "V", "tachometer noise standard deviation", low=0.0)
        self.parameter("seed", 1, "1", "noise seed", low=0)
        self.input("v_a", 0.0, "V", "armature voltage (from the servo amplifier)")
        self.output("v_tacho", "V", "tachometer voltage", depends=())
        self.output("speed", "rpm", "shaft speed", depends=())
        self.output("current", "A", "armature current at the end of the step (held voltage)", depends=())

    def setup(self):
        self.model = MotorCore(self.Ke, self.R, self.J, self.B, self.Tc, self.w_c, self.T_load,
                               self.volts_per_rpm, self.tau_t, self.substeps, self.noise_std, self.seed)
        self.v_tacho, self.speed, self.current = self.model.outputs()

    def step(self, t, h):
        self.model.step(self.v_a, h)
        self.v_tacho, self.speed, self.current = self.model.outputs()


class PumpFlow(AicoSlave):
    """Diaphragm pump with turbine flow sensor and F/V converter: dead zone, saturation, lag, delay, ripple."""

    description = ("Pump flow loop plant (Shurflo 8000 pump, RS 256-225 turbine, F/V converter; Shafiq 2005 Sec. 6, "
                   "plant_models.md 7.4): dead zone, saturation, lag, transport delay, pulsation, sensor stall")
    default_step_size = 0.01
    default_stop_time = 40.0

    def define(self):
        self.parameter("Q_max", 5.0, "L/min", "open-circuit flow at v_max (assumption)", low=0.0, low_open=True)
        self.parameter("v_dz", 3.0, "V", "start-up dead zone (assumption)", low=0.0)
        self.parameter("v_max", 24.0, "V", "voltage of full flow (supply)", low=0.0, low_open=True)
        self.parameter("tau_p", 0.15, "s", "motor + hydraulics lag (assumption)", low=0.0, low_open=True)
        self.parameter("theta", 0.02, "s", "transport delay (assumption)", low=0.0)
        self.parameter("Q_min", 0.25, "L/min", "lowest flow the turbine sensor sees", low=0.0)
        self.parameter("Q_fs", 6.5, "L/min", "flow giving 10 V at the F/V converter", low=0.0, low_open=True)
        self.parameter("tau_fv", 0.1, "s", "F/V converter filter time constant", low=0.0, low_open=True)
        self.parameter("ripple", 0.03, "1", "relative flow pulsation amplitude", low=0.0, high=1.0)
        self.parameter("f_r", 125.0, "Hz", "pulsation frequency at Q_max (3 per motor revolution)", low=0.0)
        self.parameter("substeps", 20, "1", "RK4 substeps per step (16 per pulsation period at Q_max)",
                       low=1, high=10000)
        self.parameter("noise_std", 0.0, "V", "F/V output noise standard deviation", low=0.0)
        self.parameter("seed", 1, "1", "noise seed", low=0)
        self.input("v", 0.0, "V", "pump motor voltage (from the servo amplifier)")
        self.output("y", "V", "F/V converter output", depends=())
        self.output("flow", "L/min", "pump flow Q", depends=())

    def validate(self):
        return [] if self.v_max > self.v_dz else [
            f"invalid parameters: v_max = {self.v_max} must be > v_dz = {self.v_dz}"]

    def setup(self):
        self.model = PumpCore(self.Q_max, self.v_dz, self.v_max, self.tau_p, self.theta, self.Q_min, self.Q_fs,
                              self.tau_fv, self.ripple, self.f_r, self.substeps, self.noise_std, self.seed)
        self.y, self.flow = self.model.outputs()

    def step(self, t, h):
        self.model.step(self.v, h)
        self.y, self.flow = self.model.outputs()


class IMCSetpoints(AicoSlave):
    """Cyclic piecewise-constant set-points (levels[1..n_levels], each held `hold` s)."""

    description = ("Set-point generator: levels[1], ..., levels[n_levels] each held `hold` s, cyclic "
                   "(square waves and staircases of the Shafiq 2005 figures; plant_models.md 7.4)")
    default_step_size = 1.0
    default_stop_time = 2000.0

    def define(self):
        self.parameter_vector("levels", [1.0, -1.0] + [0.0] * (N_LEVELS - 2), "1", "set-point level")
        self.parameter("n_levels", 2, "1", "number of levels in use", low=1, high=N_LEVELS)
        self.parameter("hold", 20.0, "s", "hold time of each level", low=0.0, low_open=True)
        self.parameter("repeat", True, None, "cycle through the levels (false: stay at the last)")
        self.output("y", "1", "set-point r(t)", depends=())

    def setup(self):
        self.model = Setpoints(self.levels[:self.n_levels], self.hold, self._time, self.repeat)
        self.y = self.model.level(self._time)

    def step(self, t, h):
        self.y = self.model.level(t + h)
