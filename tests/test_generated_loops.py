"""The generated loops in ``ssp/`` are exactly what ``ssp/generate.py`` writes.

The committed SSDs are what other importers read; the generator is where they are edited.  An SSD
edited by hand, or a description changed without regenerating, fails here
(fix: ``python ssp/generate.py`` and commit both).
"""
from __future__ import annotations

import importlib.util

from conftest import ROOT

from aicosim.loading import validate_ssd_schema


def _generator():
    spec = importlib.util.spec_from_file_location("ssp_generate", ROOT / "ssp" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_ssds_equal_what_the_generator_writes(tmp_path):
    loops = _generator().loops()
    # the repetitive loops: the twelve Ali et al. 2010 loops and the two MA3000 loops
    assert len(loops) == 14 and {"ma3000_lnt", "ma3000_stab", "robot_uimc_load", "lffc_heatex_pi"} <= set(loops)
    stale = [name for name, text in loops.items()
             if (ROOT / "ssp" / name / "SystemStructure.ssd").read_text() != text]
    assert not stale, f"run python ssp/generate.py: {stale} differ from what it writes"
    for name, text in loops.items():            # and what it writes is valid SSP 1.0
        path = tmp_path / f"{name}.ssd"
        path.write_text(text)
        validate_ssd_schema(path)
