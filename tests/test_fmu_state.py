"""FMU state of every FMU in every loop: save mid-run, continue, restore, continue again.

For each loop in ``ssp/`` the whole loop runs ``BEFORE`` macro steps, every FMU's state is saved
(``fmi2GetFMUstate`` on all of them, with the master's bus and time), the loop runs ``AFTER``
steps, all states are restored and the same ``AFTER`` steps run again; then the saved states
go through ``fmi2SerializeFMUstate``/``fmi2DeSerializeFMUstate`` (every aicosim FMU declares
``canSerializeFMUstate``), are restored, and run once more.  All three continuations must be
bit-identical in every recorded column (every connector of the SSD).  A facade or core that
keeps state outside what the FMU state saves makes the continuations differ (the adaptive IMC
facade's reference history did: ``imc_nmp_sim.imc.r_delayed`` differed by up to 2.0).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import ROOT

from aicosim.building import loop_dirs
from aicosim.loading import load_system
from aicosim.stepping import Execution

LOOPS = [d.name for d in loop_dirs(ROOT / "ssp")]
BEFORE, AFTER = 100, 60         # macro steps; multiples of every step-size hint in ssp/ (10 at most)


def _continue(ex: Execution) -> np.ndarray:
    ex.advance(AFTER)
    return ex.result()[BEFORE + 1:].copy()


@pytest.mark.parametrize("loop", LOOPS)
def test_saved_state_of_every_fmu_reproduces_the_continuation(project_build, loop):
    with load_system(project_build.ssps[loop]) as system:
        with Execution(system, stop_time=(BEFORE + AFTER) * system.step_size) as ex:
            ex.advance(BEFORE)
            snap = ex.save()
            first = _continue(ex)
            ex.restore(snap)
            again = _continue(ex)
            blobs = {n: inst.call("serializeFMUstate", snap.states[n]) for n, inst in ex.instances.items()}
            thawed = dataclasses.replace(snap, states={n: inst.call("deSerializeFMUstate", blobs[n])
                                                       for n, inst in ex.instances.items()})
            ex.restore(thawed)
            third = _continue(ex)
            ex.free(snap)
            ex.free(thawed)
    assert len(first) == AFTER
    for name in first.dtype.names:
        assert first[name].tobytes() == again[name].tobytes(), f"{loop}: {name} differs after restore"
        assert first[name].tobytes() == third[name].tobytes(), f"{loop}: {name} differs after deserialise"
    # the continuation is not trivial: some recorded output moves in it (else nothing is tested)
    assert any(np.ptp(first[n]) > 0 for n in first.dtype.names if n != "time"), loop
