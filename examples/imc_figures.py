"""Figures of Shafiq 2005 (adaptive IMC) from our FMU loops, and the numbers behind them.

Usage::

    python examples/imc_figures.py            # = aicosim reproduce imc

The experiments live in ``aicosim/experiments/imc.py``; this runs them, redraws
``docs/figures/imc_*.png`` (``imc_nmp.png``: Sec. 5, Figs. 3-7; ``imc_heating.png``: Figs. 9-12, drift
off and on; ``imc_dcmotor.png``: Figs. 14-15; ``imc_pump.png``: Figs. 16-17; ``imc_disturbance.png``:
App. A; ``imc_sweep.png``: the delay L and the order p) and fills the numbers of the section "Adaptive
IMC" of docs/reproduction.md.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

if __name__ == "__main__":
    from aicosim.cli import main
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process(main(["reproduce", "imc"] + sys.argv[1:]))
