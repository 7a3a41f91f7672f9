"""``aicosim crosscheck``: an FMI cross-check vendor tree that fmpy's validator accepts, every importer passing.

The whole tree, every FMU and the three importers (about 90 s of wall time on the shared
2-core machine, 21 s of CPU).  Measured worst differences from the reference over the 33
FMUs: fmpy 1.8e-13 (AdaptiveIMCController), libcosim 1.8e-16, ecos 5.0e-7 (its CSV's six
decimals), all relative to max(1, |signal|).
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from aicosim.cli import main


@pytest.fixture(scope="module")
def tree(tmp_path_factory, project_build):
    import tempfile
    from pathlib import Path

    out = tmp_path_factory.mktemp("xc") / "vendor"
    tmp = Path(tempfile.gettempdir())
    before = set(tmp.glob("ecos_ssp_*"))
    code = main(["crosscheck", "-o", str(out)])
    from aicosim.crosscheck import NOT_CROSSCHECKED

    # ecos never removes the SSP it unpacks into TMPDIR; the crosscheck gives it a private one
    TREE_LEFT_BEHIND[:] = sorted(str(p) for p in set(tmp.glob("ecos_ssp_*")) - before)
    return out, code, sorted(n for n in project_build.fmus if n not in NOT_CROSSCHECKED)


TREE_LEFT_BEHIND: list[str] = []


def test_every_importer_passes_and_the_tree_validates(tree):
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    out, code, FMUS = tree
    assert code == 0
    assert TREE_LEFT_BEHIND == []               # nothing of ecos's left in the temp folder
    fmu_count, result_count, problems = validate_repo(str(out))
    assert problems == []
    assert (fmu_count, result_count) == (len(FMUS), 3 * len(FMUS))
    # the validator's command line says the same (its exit status is the number of problems)
    r = subprocess.run([sys.executable, "-m", "fmpy.cross_check.validate_vendor_repo", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "0 problems found" in r.stdout, r.stdout[-2000:]


def test_layout_and_rules(tree):
    from fmpy import read_model_description
    from fmpy.util import read_ref_opt_file

    from aicosim import __version__

    out, _, FMUS = tree
    base = out / "fmus" / "2.0" / "cs" / "linux64" / "aicosim" / __version__
    assert len(FMUS) >= 33                      # every FMU the build makes but LinearTransform (33 today)
    assert sorted(p.name for p in base.iterdir()) == sorted(FMUS)
    for m in FMUS:
        d = base / m
        files = {p.name for p in d.iterdir()}
        want = {f"{m}.fmu", f"{m}_ref.csv", f"{m}_ref.opt", "ReadMe.txt"}
        assert want <= files and files - want <= {f"{m}_in.csv"}
        md = read_model_description(str(d / f"{m}.fmu"))
        has_inputs = any(v.causality == "input" for v in md.modelVariables)   # 29 of the 33
        assert (f"{m}_in.csv" in files) == has_inputs, m
        ref = np.genfromtxt(d / f"{m}_ref.csv", delimiter=",", names=True, deletechars="")
        assert 1 <= len(ref.dtype.names) - 1 <= 10                     # the rules: at most 10 variables
        assert all(p.stat().st_size < (10e6 if p.suffix == ".fmu" else 1e6) for p in d.iterdir())
        opt = read_ref_opt_file(str(d / f"{m}_ref.opt"))
        assert opt["StopTime"] == pytest.approx(200 * opt["StepSize"])
        assert "host needs: CPython 3.11 with numpy".lower() in (d / "ReadMe.txt").read_text().lower()
    importers = sorted(p.name for p in (out / "results" / "2.0" / "cs" / "linux64").iterdir())
    assert importers == ["ecos", "fmpy", "libcosim"]
    for imp in importers:
        (ver,) = list((out / "results" / "2.0" / "cs" / "linux64" / imp).iterdir())
        for m in FMUS:
            rd = ver / "aicosim" / __version__ / m
            assert (rd / "passed").is_file() and not (rd / "failed").exists()
            assert (rd / f"{m}_out.csv").stat().st_size < 1e6


def test_importers_agree_with_the_reference_closely(tree):
    """Much tighter than the validator's band: fmpy and libcosim to 1e-9, ecos to its CSV's six decimals."""
    from aicosim import __version__

    out, _, FMUS = tree
    base = out / "fmus" / "2.0" / "cs" / "linux64" / "aicosim" / __version__
    results = out / "results" / "2.0" / "cs" / "linux64"
    for m in FMUS:
        ref = np.genfromtxt(base / m / f"{m}_ref.csv", delimiter=",", names=True, deletechars="")
        for imp, tol in (("fmpy", 1e-9), ("libcosim", 1e-9), ("ecos", 5.1e-7)):
            (ver,) = list((results / imp).iterdir())
            res = np.genfromtxt(ver / "aicosim" / __version__ / m / f"{m}_out.csv", delimiter=",", names=True,
                                deletechars="")
            assert len(res) == len(ref), (m, imp)
            for n in ref.dtype.names:
                scale = max(1.0, float(np.max(np.abs(ref[n]))))
                assert np.max(np.abs(res[n] - ref[n])) <= tol * scale, (m, imp, n)


def test_unknown_fmu_is_a_user_error(capsys, tmp_path):
    assert main(["crosscheck", "-o", str(tmp_path / "x"), "NoSuchFMU"]) == 2
    assert "no FMU named NoSuchFMU" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert os.listdir(tmp_path) == []
