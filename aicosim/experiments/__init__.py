"""The experiments behind docs/reproduction.md, one module per paper (see :mod:`aicosim.reproducing`).

Importing this package registers every experiment.  Converted so far: the LNT simulation examples
(every row), the HONN U-model IMC section (every row and the eq. (38) discussion) and the LFFC
side studies with its robot rows (Figs. 9-13), Newton-Raphson and 'feedback alone' rows; the MA3000 experiment, the LNT sweep table, the other LFFC rows and the adaptive
IMC section still quote the tests and scripts they name (``aicosim reproduce --check`` lists them).
"""
from aicosim.experiments import honn, imc, lffc, lnt  # noqa: F401
