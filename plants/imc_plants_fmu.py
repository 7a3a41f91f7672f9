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


class ARMAPlant(AicoSlave):
    """A(q) y(k) = B(q) u(k-d) with optional seeded output noise ([S05] eq. 1; eqs. 8-9 by default)."""

    description = ("Discrete ARMA plant A(q)y(k) = B(q)u(k-d) + output noise/disturbance; default Shafiq 2005 "
                   "eqs. (8)-(9): A = 1 + 0.5q^-1 + 0.1q^-2, B = 1 + 1.2q^-1 (zero -1.2, non-minimum phase), d = 1")
    default_step_size = 1.0
    default_stop_time = 2000.0

    def define(self):
        self.parameters_of(ARMACore)     # a[1..4], b[1..5], d, noise, disturbance
        self.input("u", 0.0, "1", "plant input u(k)")
        self.output("y", "1", "measured output y(k) (with noise and disturbance)", depends=())
        self.output("y_true", "1", "noise-free output", depends=())

    def validate(self):
        return [] if np.any(self.b != 0.0) else ["invalid parameter b: B(q) is zero"]

    def setup(self):
        self.model = self.make_core(ARMACore)
        self.y_true = self.model.y
        self.y = self.model.measured(self._time)

    def step(self, t, h):
        self.y_true = self.model.step(self.u)
        self.y = self.model.measured(t + h)


class HeatingProcess(AicoSlave):
    """Feedback PT326 process trainer: K e^(-theta s)/((tau1 s + 1)(tau2 s + 1)), unipolar heater, optional drift."""

    description = ("Heating process (Feedback PT326, Shafiq 2005 Sec. 6; docs/models.md#pt326-heating-process): "
                   "K e^(-theta s)/((tau1 s+1)(tau2 s+1)), heater input clipped to [u_min, u_max] V, "
                   "optional operating-point-dependent K and tau1")
    default_step_size = 0.1
    default_stop_time = 300.0

    def define(self):
        self.parameters_of(HeatingCore)
        self.input("u", 0.0, "V", "heater command voltage")
        self.output("y", "V", "temperature signal (bridge output, 0 V = ambient)", depends=())
        self.output("x1", "V", "air temperature at the heater grid (output volts)", depends=())

    def validate(self):
        p = []
        if not self.u_max > self.u_min:
            p.append(f"invalid parameters: u_max = {self.u_max} must be > u_min = {self.u_min}")
        return p

    def setup(self):
        self.model = self.make_core(HeatingCore)
        self.y = float(self.model.x[1])
        self.x1 = float(self.model.x[0])

    def step(self, t, h):
        self.y = self.model.step(self.u, h)
        self.x1 = float(self.model.x[0])


class CrouzetDCMotor(AicoSlave):
    """Crouzet 82 850 0 brush DC motor (24 V) with tachometer: speed from armature voltage."""

    description = ("Crouzet 82 850 0 brush DC motor with tachometer (Shafiq 2005 Sec. 6; docs/models.md#crouzet-dc-motor): "
                   "i = (v - Ke w)/R, J w' = Ke i - B w - Tc tanh(w/w_c) - T_load, tacho 10 V at 3200 rpm, 5 ms filter")
    default_step_size = 0.01
    default_stop_time = 30.0

    def define(self):
        self.parameters_of(MotorCore)
        self.input("v_a", 0.0, "V", "armature voltage (from the servo amplifier)")
        self.output("v_tacho", "V", "tachometer voltage", depends=())
        self.output("speed", "rpm", "shaft speed", depends=())
        self.output("current", "A", "armature current at the end of the step (held voltage)", depends=())

    def setup(self):
        self.model = self.make_core(MotorCore)
        self.v_tacho, self.speed, self.current = self.model.outputs()

    def step(self, t, h):
        self.model.step(self.v_a, h)
        self.v_tacho, self.speed, self.current = self.model.outputs()


class PumpFlow(AicoSlave):
    """Diaphragm pump with turbine flow sensor and F/V converter: dead zone, saturation, lag, delay, ripple."""

    description = ("Pump flow loop plant (Shurflo 8000 pump, RS 256-225 turbine, F/V converter; Shafiq 2005 Sec. 6, "
                   "docs/models.md#pump-flow-loop): dead zone, saturation, lag, transport delay, pulsation, sensor stall")
    default_step_size = 0.01
    default_stop_time = 40.0

    def define(self):
        self.parameters_of(PumpCore)
        self.input("v", 0.0, "V", "pump motor voltage (from the servo amplifier)")
        self.output("y", "V", "F/V converter output", depends=())
        self.output("flow", "L/min", "pump flow Q", depends=())

    def validate(self):
        return [] if self.v_max > self.v_dz else [
            f"invalid parameters: v_max = {self.v_max} must be > v_dz = {self.v_dz}"]

    def setup(self):
        self.model = self.make_core(PumpCore)
        self.y, self.flow = self.model.outputs()

    def step(self, t, h):
        self.model.step(self.v, h)
        self.y, self.flow = self.model.outputs()


class IMCSetpoints(AicoSlave):
    """Cyclic piecewise-constant set-points (levels[1..n_levels], each held `hold` s)."""

    description = ("Set-point generator: levels[1], ..., levels[n_levels] each held `hold` s, cyclic "
                   "(square waves and staircases of the Shafiq 2005 figures; docs/models.md#imc-set-points)")
    default_step_size = 1.0
    default_stop_time = 2000.0

    def define(self):
        self.parameters_of(Setpoints, "levels", "n_levels", "hold", "repeat")     # the first n_levels levels are used
        self.output("y", "1", "set-point r(t)", depends=())

    def setup(self):
        self.model = self.make_core(Setpoints, start_time=self._time)
        self.y = self.model.level(self._time)

    def step(self, t, h):
        self.y = self.model.level(t + h)
