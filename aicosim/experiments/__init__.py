"""The experiments behind docs/reproduction.md, one module per paper (see :mod:`aicosim.reproducing`).

Importing this package registers every experiment.
"""
from aicosim.experiments import lnt  # noqa: F401
from aicosim.experiments import honn  # noqa: F401,E402
from aicosim.experiments import lffc  # noqa: F401,E402
