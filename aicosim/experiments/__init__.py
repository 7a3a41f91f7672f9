"""The experiments behind docs/reproduction.md, one module per paper or study (see :mod:`aicosim.reproducing`).

Importing this package registers every experiment: ``lnt`` (the LNT simulation examples), ``lnt_sweeps``
(the LNT studies as Dask sweeps) and ``ma3000`` (the MA3000 experiment; all three numbers of the paper
``lnt``), ``honn``, ``lffc`` and ``imc``.  Every table row of the document with a number in its "ours"
column is converted (``aicosim reproduce --check`` lists any that is not).
"""
from aicosim.experiments import honn, imc, lffc, lnt, lnt_sweeps, ma3000  # noqa: F401
