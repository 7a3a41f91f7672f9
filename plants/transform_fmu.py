"""Connection transformations as an FMU, for masters that cannot apply them (``aicosim export``).

SSP 1.0 ``ssc:LinearTransformation`` (``SystemStructureCommon.xsd``): the value an input
receives over a connection is ``factor * source + offset``.  fmpy's container
FMU copies connection values unchanged, so ``aicosim export`` routes every
transformed connection through one channel of this FMU:
``source -> u[i]``, ``y[i] -> destination``, with ``factor[i]`` and
``offset[i]`` the connection's transformation (composed with its unit
conversion, see :mod:`aicosim.units`).

``y[i]`` is computed when it is read, from the ``u[i]`` set last: the
container transfers its connections one after the other after every step
(``get`` from the source, ``set`` into the destination), and it transfers the
connections into this FMU before those out of it, so the destination
receives the transformed value of the same transfer, with no sample of delay,
as a direct connection would.  The FMU has no state; ``doStep`` does nothing.
"""
from aicosim.facade import AicoSlave

#: channels per instance (a loop with more transformed connections gets more instances)
CHANNELS = 8


class LinearTransform(AicoSlave):
    """y[i] = factor[i] * u[i] + offset[i], evaluated when read (SSP 1.0 LinearTransformation)."""

    description = ("SSP 1.0 connection transformation (ssc:LinearTransformation): "
                   "y[i] = factor[i]*u[i] + offset[i], computed when y[i] is read, no state, no delay")

    def define(self):
        self.parameter_vector("factor", [1.0] * CHANNELS, "1", "factor of the transformation")
        self.parameter_vector("offset", [0.0] * CHANNELS, "1", "offset of the transformation")
        self.input_vector("u", CHANNELS, "1", "value at the start of the connection")
        for i in range(CHANNELS):
            self.output(f"y[{i + 1}]", "1", f"factor[{i + 1}]*u[{i + 1}] + offset[{i + 1}] (channel {i + 1})",
                        depends=(f"u[{i + 1}]",), compute=lambda i=i: self._value(i))

    def _value(self, i: int) -> float:
        # the same double operations as a master applying the transformation itself
        return float(self.factor[i]) * float(self.u[i]) + float(self.offset[i])

    def step(self, t, h):
        pass
