"""FMU facades of the lab hardware: DAQ card, servo amplifier, potentiometer (see :mod:`aicosim.plants.hardware`).

The DAQ card has both directions, D/A (``ao_in`` -> ``ao_out``) and A/D
(``ai_in`` -> ``ai_out``), each converted within the card's sample
(direct feedthrough).  In a loop controller -> D/A -> ... -> A/D -> controller,
one instance cannot serve both directions in Gauss-Seidel order (it would have
to step both before and after the controller), so a loop uses two instances of
the card, one for its D/A channels and one for its A/D channels, both at the
controller's sample time.  This is the same card model; the split only fixes
when each direction is evaluated within a sample.
"""
from aicosim.facade import AicoSlave
from aicosim.plants.hardware import DAQ, MAX_CHANNELS, potentiometer
from aicosim.plants.hardware import ServoAmplifier as AmplifierCore


class DAQCard(AicoSlave):
    """D/A and A/D converters with resolution, range saturation and sample-and-hold."""

    description = ("DAQ card: 8 D/A and 8 A/D channels, saturation at the range, quantisation to `bits`, "
                   "sample-and-hold at its step (defaults: Humusoft MF624, 14 bit, +-10 V; PCI-1711: 12 bit)")
    default_step_size = 1e-2
    default_stop_time = 10.0

    def define(self):
        self.parameters_of(DAQ)          # ao_/ai_ channels, bits, min, max
        # plain vectors: the channels are plain attributes ao_in[1], ..., read and written in one call each
        self.input_vector("ao_in", MAX_CHANNELS, "V", "D/A command from the controller", plain=True)
        self.input_vector("ai_in", MAX_CHANNELS, "V", "analog voltage at the A/D input", plain=True)
        for name, source, text in (("ao_out", "ao_in", "D/A output voltage"), ("ai_out", "ai_in", "A/D reading")):
            for i in range(MAX_CHANNELS):      # (their descriptions are not output_vector's "(element i)")
                self.output(f"{name}[{i + 1}]", "V", f"{text}, channel {i + 1} (held)",
                            depends=(f"{source}[{i + 1}]",))
            self.group(name, [f"{name}[{i + 1}]" for i in range(MAX_CHANNELS)])

    def validate(self):
        p = []
        if not self.ao_max > self.ao_min:
            p.append(f"invalid parameters: ao_max = {self.ao_max} must be > ao_min = {self.ao_min}")
        if not self.ai_max > self.ai_min:
            p.append(f"invalid parameters: ai_max = {self.ai_max} must be > ai_min = {self.ai_min}")
        return p

    def _convert(self):
        ao_v, ai_v = self.model.convert(self.get_vector("ao_in"), self.get_vector("ai_in"))
        self.set_vector("ao_out", ao_v)
        self.set_vector("ai_out", ai_v)

    def setup(self):
        self.model = self.make_core(DAQ)
        self._convert()

    def step(self, t, h):
        self._convert()


class ServoAmplifier(AicoSlave):
    """Voltage-mode servo amplifier: gain, supply saturation, optional bandwidth and current limit."""

    description = ("Servo amplifier (voltage mode): v_a = clip(gain*v_cmd, +-v_supply), optional first-order "
                   "bandwidth and current limit (defaults: AMC 30A8C at 24 V; SA150D: gain 1.2, 12 V, 2 A)")
    default_step_size = 1e-3
    default_stop_time = 10.0

    def define(self):
        self.parameters_of(AmplifierCore)    # gain, v_supply, bandwidth, i_max, r_fold
        self.input("v_cmd", 0.0, "V", "command voltage")
        self.input("current", 0.0, "A", "measured motor current (for the current limit)")
        self.output("v_a", "V", "armature voltage", depends=("v_cmd", "current"))

    def setup(self):
        self.model = self.make_core(AmplifierCore)
        self.v_a = self.model.static(self.v_cmd) if self.bandwidth == 0 else self.model.v

    def step(self, t, h):
        self.v_a = self.model.step(self.v_cmd, self.current, h)


class Potentiometer(AicoSlave):
    """Joint angle to volts: (angle in degrees - offset) / calibration, clipped to the supply."""

    description = ("Linear potentiometer: v = (theta_deg - offset)/deg_per_volt, clipped to [v_min, v_max] "
                   "(MA3000 calibration: waist 40, shoulder 20, elbow 30 deg/V; LNT Sec. 6)")
    default_step_size = 1e-3
    default_stop_time = 10.0

    def define(self):
        self.parameter("deg_per_volt", 40.0, "deg", "calibration in degrees per volt (unit: deg/V)",
                       low=0.0, low_open=True)
        self.parameter("offset", 0.0, "deg", "angle that reads 0 V")
        self.parameter("v_min", -10.0, "V", "lowest output (supply)")
        self.parameter("v_max", 10.0, "V", "highest output (supply)")
        self.input("angle", 0.0, "rad", "shaft angle")
        self.output("v", "V", "potentiometer voltage", depends=("angle",))

    def validate(self):
        return [] if self.v_max > self.v_min else [
            f"invalid parameters: v_max = {self.v_max} must be > v_min = {self.v_min}"]

    def _v(self):
        return potentiometer(self.angle, self.deg_per_volt, self.offset, self.v_min, self.v_max)

    def setup(self):
        self.v = self._v()

    def step(self, t, h):
        self.v = self._v()
