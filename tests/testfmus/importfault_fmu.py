"""A facade whose module raises at import when ``AICOSIM_TEST_IMPORT_FAULT`` is set.

The build imports this module without the variable; a run in a fresh process with it
set makes the FMU's own import fail, as a facade whose dependencies are missing would.
"""
import os

from aicosim.facade import AicoSlave

if os.environ.get("AICOSIM_TEST_IMPORT_FAULT"):
    raise LookupError(f"injected import-time fault {os.environ['AICOSIM_TEST_IMPORT_FAULT']!r}")


class TestImportFault(AicoSlave):
    """y = u, from a module that can be made to fail at import."""

    description = "Test block: y = u; its module raises at import when AICOSIM_TEST_IMPORT_FAULT is set"

    def define(self):
        self.input("u", 0.0, "1", "input")
        self.output("y", "1", "u", depends=("u",))

    def setup(self):
        self.y = self.u

    def step(self, t, h):
        self.y = self.u
