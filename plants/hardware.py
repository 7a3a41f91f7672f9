"""Lab hardware between a controller and a plant (cores): DAQ converters, servo amplifier, potentiometer.

Parameter sets for the cards and amplifiers of the papers are in
``docs/models.md`` (``#daq-card``, ``#servo-amplifier``, ``#potentiometer``) and in
:data:`DAQ_CARDS` / :data:`AMPLIFIERS`.

* :class:`Converter` - one direction of a DAQ card: saturation at the range,
  uniform quantisation to ``bits`` over ``[vmin, vmax]`` (mid-tread: code
  ``round((v - vmin) / lsb)``, the top code is ``vmax - lsb``), and
  sample-and-hold (the converter is sampled when its FMU steps, and the master
  holds the value until the next step).
* :class:`ServoAmplifier` - voltage-mode power amplifier: gain, supply
  saturation, optional first-order bandwidth, optional current limit.
* :func:`potentiometer` - angle to volts by the paper's calibration.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, Param

#: Channels of each direction of the DAQ card.
MAX_CHANNELS = 8

#: (bits, vmin, vmax) of the converters of the papers' DAQ cards
DAQ_CARDS = {
    # Humusoft MF624 (LNT Sec. 6): 14-bit A/D and D/A, +-10 V (docs/models.md#daq-card)
    "MF624": {"ai": (14, -10.0, 10.0), "ao": (14, -10.0, 10.0)},
    # Advantech PCI-1711 (A10, S05): 12-bit; A/D +-10 V; D/A 0-10 V with the internal reference,
    # +-10 V through the external reference / interface module (docs/models.md#daq-card)
    "PCI-1711": {"ai": (12, -10.0, 10.0), "ao": (12, -10.0, 10.0)},
}

#: gain, supply, bandwidth (Hz, 0 = static), current limit (A, 0 = none)
AMPLIFIERS = {
    "AMC 30A8C": {"gain": 2.4, "v_supply": 24.0, "bandwidth": 0.0, "i_max": 15.0},   # docs/models.md#servo-amplifier
    "SA150D": {"gain": 1.2, "v_supply": 12.0, "bandwidth": 0.0, "i_max": 2.0},       # docs/models.md#servo-amplifier
}


def quantise(v: np.ndarray, bits: int, vmin: float, vmax: float) -> np.ndarray:
    """Saturate to [vmin, vmax] and quantise to ``bits`` (codes 0 .. 2**bits - 1)."""
    levels = 1 << bits
    lsb = (vmax - vmin) / levels
    code = np.clip(np.rint((np.asarray(v, dtype=float) - vmin) / lsb), 0, levels - 1)
    return vmin + code * lsb


class Converter(Core):
    """A bank of identical A/D or D/A channels.

    Saturation is reported (once, then counted) by ``owner`` (default: the converter itself) under
    ``"<kind> saturation"``, its text prefixed with ``"<kind>: "``: the DAQ card says which bank.
    """

    def __init__(self, bits: int, vmin: float, vmax: float, channels: int, owner: Core | None = None,
                 kind: str = ""):
        super().__init__()
        self.bits, self.vmin, self.vmax, self.channels = int(bits), float(vmin), float(vmax), int(channels)
        self.owner = self if owner is None else owner
        self._key, self._prefix = (f"{kind} saturation", f"{kind}: ") if kind else ("saturation", "")
        self.lsb = (self.vmax - self.vmin) / (1 << self.bits)
        self.top = float((1 << self.bits) - 1)          # the highest code

    def convert(self, v) -> list:
        """The first ``channels`` of ``v`` (a sequence) through :func:`quantise`; the other channels read 0.

        Computed on plain floats, channel by channel, with the operations of :func:`quantise`
        (``round`` is round-half-even, as ``numpy.rint``; a NaN stays NaN and an infinite
        value saturates), so the values are the same; numpy calls on eight channels cost
        several times the arithmetic.  Returns a list as long as ``v``.
        """
        vmin, vmax, lsb, top, isfinite = self.vmin, self.vmax, self.lsb, self.top, math.isfinite
        out = [0.0] * len(v)
        clipped = False
        for i in range(min(self.channels, len(out))):
            a = v[i]
            if a < vmin or a > vmax:
                clipped = True
            q = (a - vmin) / lsb
            code = float(round(q)) if isfinite(q) else q
            if code < 0.0:                                      # clip to the codes 0 .. top (a NaN stays)
                code = 0.0
            elif code > top:
                code = top
            out[i] = vmin + code * lsb
        if clipped:
            self.owner.warn_once(self._key, f"{self._prefix}a channel left the range [{vmin:g}, {vmax:g}] V "
                                            "and was clipped")
        return out


class DAQ(Core):
    """A DAQ card: a bank of D/A and a bank of A/D converters (warnings say which)."""

    ao_channels = Param(MAX_CHANNELS, "1", "D/A channels in use", low=0, high=MAX_CHANNELS)
    ao_bits = Param(14, "1", "D/A resolution (bits)", low=1, high=24)
    ao_min = Param(-10.0, "V", "D/A range, lower end")
    ao_max = Param(10.0, "V", "D/A range, upper end")
    ai_channels = Param(MAX_CHANNELS, "1", "A/D channels in use", low=0, high=MAX_CHANNELS)
    ai_bits = Param(14, "1", "A/D resolution (bits)", low=1, high=24)
    ai_min = Param(-10.0, "V", "A/D range, lower end")
    ai_max = Param(10.0, "V", "A/D range, upper end")

    def __init__(self, **values):
        super().__init__(**values)
        for side in ("ao", "ai"):
            lo, hi = getattr(self, side + "_min"), getattr(self, side + "_max")
            if not hi > lo:
                raise ValueError(f"DAQ: {side}_max = {hi} must be > {side}_min = {lo}")
        # the converters report saturation on the card ("D/A saturation", "A/D saturation"): every
        # occurrence is counted in its counts, which the facade reports at termination
        self.ao = Converter(bits=self.ao_bits, vmin=self.ao_min, vmax=self.ao_max, channels=self.ao_channels,
                            owner=self, kind="D/A")
        self.ai = Converter(bits=self.ai_bits, vmin=self.ai_min, vmax=self.ai_max, channels=self.ai_channels,
                            owner=self, kind="A/D")

    def convert(self, ao_in, ai_in) -> tuple[list, list]:
        """Both directions (:meth:`Converter.convert`): the D/A outputs and the A/D readings, as lists."""
        return self.ao.convert(ao_in), self.ai.convert(ai_in)


class ServoAmplifier(Core):
    """Voltage-mode servo amplifier.

    ``v_a = clip(gain * v_cmd, -v_supply, v_supply)`` through an optional
    first-order lag with cut-off ``bandwidth`` (Hz, exact discretisation over
    the step), and an optional current limit: when the measured motor
    current exceeds ``i_max`` the output is reduced by ``r_fold * (|i| - i_max)``
    (a foldback that acts from the next sample, as the amplifier's current
    loop would).
    """

    gain = Param(2.4, "V/V", "voltage gain", low=0.0, low_open=True)
    v_supply = Param(24.0, "V", "supply voltage (output saturation)", low=0.0, low_open=True)
    bandwidth = Param(0.0, "Hz", "first-order bandwidth (0: static)", low=0.0)
    i_max = Param(0.0, "A", "current limit (0: none)", low=0.0)
    r_fold = Param(1.0, "Ohm", "voltage reduction per ampere above the limit", low=0.0)

    def __init__(self, **values):
        super().__init__(**values)
        self.v = 0.0

    def step(self, v_cmd: float, current: float, h: float) -> float:
        target = self.gain * v_cmd
        if self.i_max > 0 and abs(current) > self.i_max:
            target -= math.copysign(self.r_fold * (abs(current) - self.i_max), current)
            self.warn_once("current", f"current limit {self.i_max:g} A reached")
        target = min(self.v_supply, max(-self.v_supply, target))
        if self.bandwidth > 0:
            a = math.exp(-2.0 * math.pi * self.bandwidth * h)
            self.v = a * self.v + (1.0 - a) * target
        else:
            self.v = target
        return self.v

    def static(self, v_cmd: float) -> float:
        return min(self.v_supply, max(-self.v_supply, self.gain * v_cmd))


def potentiometer(angle_rad: float, deg_per_volt: float, offset_deg: float, vmin: float, vmax: float) -> float:
    """Volts of a linear potentiometer: (angle in degrees - offset) / calibration, within the supply."""
    v = (math.degrees(angle_rad) - offset_deg) / deg_per_volt
    return min(vmax, max(vmin, v))
