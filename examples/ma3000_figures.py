"""Aftab & Shafiq 2015, Sec. 6: the MA3000 experiment in full (Fig. 19) and the side studies.

Usage::

    python examples/ma3000_figures.py      # = aicosim reproduce lnt.ma3000 lnt.ma3000_readings lnt.ma3000_stab

The experiments live in ``aicosim/experiments/ma3000.py``: the loop ``ma3000_lnt`` (Fig. 18) over 500 s (one
period of the elbow and waist references of eq. 23), coupled and decoupled, a stress case, the two readings
the loop does not use, and the stabilised robot ``ma3000_stab``.  This runs them, redraws
``docs/figures/ma3000_fig19.png``, ``ma3000_ec_ee.png``, ``ma3000_coupling.png`` and ``ma3000_readings.png``,
and fills the numbers of the section "LNT MA3000" of docs/reproduction.md.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

if __name__ == "__main__":
    from aicosim.cli import main
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process(main(["reproduce", "lnt.ma3000", "lnt.ma3000_readings", "lnt.ma3000_stab"] + sys.argv[1:]))
