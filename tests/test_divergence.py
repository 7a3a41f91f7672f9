"""An internal model or identifier that leaves its divergence bound says so, once.

docs/models.md#divergence-bounds-of-internal-models: each core checks one state per sample against a
declared bound and warns through the FMI logger (instance, variable, time), once per run.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from aicosim.controllers.honn_backstepping import AdaptiveBackstepping
from aicosim.controllers.honn_umodel import HONNUModelIMC
from aicosim.controllers.imc import AdaptiveIMC
from aicosim.controllers.lffc_umodel import UModelLFFC
from aicosim.controllers.lnt import LNT, LinearAdaptiveFilter
from aicosim.controllers.lnt_gdnn import GDNN
from aicosim.core import MODEL_DIVERGED

TINY = 1e-300       # below every state the first samples give (none of them is exactly 0)

#: (name, core(**bound), one sample, the bound's name, the variable it names)
CORES = [
    ("HONNUModelIMC", lambda **b: HONNUModelIMC(**b), lambda c: c.step(0.5, 0.1), "y_M_max", "y_M"),
    ("HONNUModelIMC weights", lambda **b: HONNUModelIMC(**b), lambda c: c.step(0.5, 0.1), "w_max", "w"),
    ("AdaptiveBackstepping", lambda **b: AdaptiveBackstepping(**b), lambda c: c.step(0.0, 0.0, 1.0, 1e-3),
     "theta_max", "theta_hat"),
    ("LNT", lambda **b: LNT(**b), lambda c: c.sample(0.3), "u_E_max", "u_E"),
    ("LinearAdaptiveFilter", lambda **b: LinearAdaptiveFilter(u_C0=0.2, **b), lambda c: c.sample(0.3),
     "u_E_max", "u_E"),
    ("GDNN", lambda **b: GDNN(**b), lambda c: c.sample(0.5, 0.1), "output_max", "u"),
    ("AdaptiveIMC", lambda **b: AdaptiveIMC(n=2, m=1, d=1, p=4, L=2, alpha0=[0.1, 0.1, 0.5, 0.2],
                                       w0=[0.5, 0.1, 0.0, 0.0, 0.0], **b),
     lambda c: c.step(1.0, 0.1), "yhat_max", "yhat"),
    ("AdaptiveIMC inverse", lambda **b: AdaptiveIMC(n=2, m=1, d=1, p=4, L=2, w0=[0.5, 0.1, 0.0, 0.0, 0.0], **b),
     lambda c: c.step(1.0, 0.1), "q_max", "q"),
    ("UModelLFFC", lambda **b: UModelLFFC(p=2, **b),
     lambda c: c.step(np.array([0.5, 0.5]), np.array([0.1, 0.2]), np.zeros(2)), "y_m_max", "y_m"),
]
IDS = [c[0] for c in CORES]


@pytest.mark.parametrize("name, make, sample, bound, variable", CORES, ids=IDS)
def test_a_state_beyond_its_bound_is_reported_once_and_counted(name, make, sample, bound, variable):
    core = make(**{bound: TINY})
    for _ in range(3):
        sample(core)
    said = [w for w in core.warnings if MODEL_DIVERGED in w]
    assert len(said) == 1, core.warnings
    assert said[0].startswith(f"{MODEL_DIVERGED}: {variable} ") and f"<= {bound} = " in said[0], said[0]
    n = core.counts[f"diverged {variable}"]
    assert n >= 2                                   # counted at every later sample, not said again
    # the "already warned" flag is core state: a copy (FMU state save/restore) does not warn again
    twin = copy.deepcopy(core)
    twin.warnings.clear()
    sample(twin)
    assert not [w for w in twin.warnings if MODEL_DIVERGED in w]
    assert twin.counts[f"diverged {variable}"] == n + 1


@pytest.mark.parametrize("name, make, sample, bound, variable", CORES, ids=IDS)
def test_the_check_changes_no_output_and_the_default_bound_stays_quiet(name, make, sample, bound, variable):
    tripped, plain = make(**{bound: TINY}), make()
    for _ in range(3):
        assert np.array_equal(np.asarray(sample(tripped)), np.asarray(sample(plain)))
    assert not [w for w in plain.warnings if MODEL_DIVERGED in w]


@pytest.mark.parametrize("make", [lambda: HONNUModelIMC(y_M_max=0.0), lambda: AdaptiveBackstepping(theta_max=-1.0),
                                  lambda: LNT(u_E_max=0.0), lambda: GDNN(output_max=float("nan"))])
def test_a_bound_that_is_not_positive_is_refused(make):
    with pytest.raises(ValueError, match="_max"):
        make()


def test_the_run_shows_the_fmu_warning_with_instance_variable_and_time(tmp_path, capsys, project_build):
    """honn_hammerstein under Jacobi: the HONN model output passes 1e6 (and reaches 1e30-1e41 later).

    When it does depends on rounding (the loop is chaotic once its model diverges): at 1.39 s on
    the committed numbers' machine, at 5.03 s on an AMD EPYC, whose numpy kernels round differently.  So the warning is
    checked against the run's own CSV: one warning, naming the instance, the variable and the time
    at which the recorded y_M first leaves the bound."""
    import re

    from aicosim.cli import main

    out = tmp_path / "h.csv"
    code = main(["run", "honn_hammerstein", "--algorithm", "jacobi", "--stop-time", "8", "-q",
                 "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if MODEL_DIVERGED in ln and ": y_M " in ln]
    assert len(lines) == 1, err
    m = re.match(r"aicosim: warning: honn: t=([0-9.]+) s: internal model diverging: y_M \(HONN model output\) = "
                 r"(\S+) left the bound", lines[0])
    assert m, lines[0]
    run = np.genfromtxt(out, delimiter=",", names=True)
    y_m, t = run["honny_M"], run["time"]
    first = int(np.argmax(np.abs(y_m) > 1e6))
    assert abs(y_m[first]) > 1e6 and np.all(np.abs(y_m[:first]) <= 1e6)
    assert abs(float(m[1]) - t[first]) <= 0.01 + 1e-9          # the sample that left the bound (h = 10 ms)
    assert float(m[2]) == pytest.approx(y_m[first], rel=1e-5)  # and its value, as printed (6 digits)
