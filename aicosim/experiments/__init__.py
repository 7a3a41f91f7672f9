"""The experiments behind docs/reproduction.md, one module per paper (see :mod:`aicosim.reproducing`).

Importing this package registers every experiment.
"""
from aicosim.experiments import lnt  # noqa: F401
