"""Figures and numbers of Ali et al. 2010 (U-model LFFC) from our FMUs: docs/figures/lffc_*.png.

Usage::

    python examples/lffc_figures.py            # = aicosim reproduce lffc

The experiments live in ``aicosim/experiments/lffc.py``: every loop of the paper at its default stop time
(heat exchanger 300 s, robot 60 s) and the side studies.  This runs them, redraws ``lffc_<loop>.png`` (each
loop's own plot), ``lffc_heatex_learning.png``, ``lffc_heatex_tracking.png``, ``lffc_robot_load.png`` and
``lffc_fig13.png``, and fills the numbers of the section "U-model LFFC" of docs/reproduction.md.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

if __name__ == "__main__":
    from aicosim.cli import main
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process(main(["reproduce", "lffc"] + sys.argv[1:]))
