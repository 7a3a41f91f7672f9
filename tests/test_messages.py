"""Issue 12, class 9: a failing FMU's message keeps the cause, once, without pythonfmu's noise or temp paths."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from aicosim.cli import main
from aicosim.ssdwrite import Comp

NOISE = ("PyObject_Call", "unknown error", "Fatal py exception", "Failed to instantiate model", "Traceback")


def pack(folder: Path) -> Path:
    ssp = folder.with_suffix(".ssp")
    with zipfile.ZipFile(ssp, "w") as zf:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                zf.write(f, str(f.relative_to(folder)))
    return ssp


def _env(tmp: Path, **extra) -> dict:
    return dict(os.environ, TMPDIR=str(tmp), PYTHONUNBUFFERED="1", **extra)


@pytest.fixture
def import_fault(loop_dir, tmp_path):
    folder = loop_dir("impfault", [Comp("f", "TestImportFault", ["u"], ["y"])], [])
    tmp = tmp_path / "subtmp"
    tmp.mkdir()
    return folder, tmp


def test_fmu_raising_at_import_reports_the_exception_and_where(import_fault, tmp_path):
    folder, tmp = import_fault
    out = tmp_path / "out.csv"
    proc = subprocess.run([sys.executable, "-m", "aicosim.cli", "-v", "run", str(folder), "-o", str(out), "-q"],
                          capture_output=True, text=True, timeout=120,
                          env=_env(tmp, AICOSIM_TEST_IMPORT_FAULT="x1"))
    err = proc.stderr
    assert proc.returncode == 2, err
    assert "component 'f': cannot instantiate FMU resources/TestImportFault.fmu" in err
    assert "LookupError: injected import-time fault 'x1'" in err and "importfault_fmu.py line 11" in err
    assert err.count("injected import-time fault") == 1, err
    assert not any(n in err for n in NOISE), err
    assert not out.exists() and list(tmp.iterdir()) == []


def test_import_fault_in_a_sweep_row_has_the_text_and_no_temp_path(import_fault, tmp_path):
    folder, tmp = import_fault
    ssp = pack(folder)
    code = ("import json, sys; from aicosim.sweeping import run_one; "
            f"blob = open({str(ssp)!r}, 'rb').read(); "
            "o = run_one(blob, 'd' * 64, [], {}, ['rms'], [('f.u', 'f.y')], 'loop.ssp'); "
            "print(json.dumps(o)); sys.stdout.flush(); import os; os._exit(0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=_env(tmp, AICOSIM_TEST_IMPORT_FAULT="x2"))
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    assert row["status"] == "failed"
    assert "LookupError: injected import-time fault 'x2'" in row["error"], row
    assert row["error"].startswith("loop.ssp!SystemStructure.ssd line "), row
    assert str(tmp) not in row["error"] and not any(n in row["error"] for n in NOISE), row


def test_out_of_range_parameter_is_one_clean_message(capsys, loop_dir, private_tmp):
    folder = loop_dir("range", [Comp("r", "TestRanged", ["u"], ["y"], {"a": 0.0})], [])
    code = main(["-v", "run", str(folder), "-o", str(folder / "r.csv")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("invalid parameter a = 0.0: must be in (0, 10]") == 1, err
    assert not any(n in err for n in NOISE), err
    assert list(private_tmp.iterdir()) == []


def test_out_of_range_parameter_in_a_sweep_row(loop_dir, private_tmp):
    from aicosim.sweeping import Run, SweepSpec, row_of, run_one

    folder = loop_dir("range", [Comp("r", "TestRanged", ["u"], ["y"], {"a": 0.0})], [])
    blob = pack(folder).read_bytes()
    out = run_one(blob, "e" * 64, ["r.n=2"], {}, ["rms"], [("r.u", "r.y")], "range.ssp")
    spec = SweepSpec(Path("range.ssp"), [], ["rms"], [("r.u", "r.y")], [], None)
    row = row_of(spec, Run(0, (), None), out)
    error = row[3]
    assert row[1] == "failed"
    assert error.startswith("range.ssp!SystemStructure.ssd: initialisation failed (exitInitializationMode)"), error
    assert error.count("invalid parameter a = 0.0: must be in (0, 10]") == 1, error
    assert not any(n in error for n in NOISE) and str(private_tmp) not in error, error
    # the worker's copy of the archive is the only file left (issue 12 class 7 is about that one)
    assert all(p.suffix == ".ssp" for p in private_tmp.iterdir())


def test_exception_in_do_step_names_the_fmu_file_not_the_temp_folder(loop_dir, tmp_path):
    # a fresh process: the FMU runs its own copy of the facade module, unpacked in the temp folder
    folder = loop_dir("raise", [Comp("ramp", "TestRamp", [], ["y"], {"fault": 2, "fault_time": 0.3})], [])
    tmp = tmp_path / "subtmp"
    tmp.mkdir()
    proc = subprocess.run([sys.executable, "-m", "aicosim.cli", "run", str(folder), "-o", str(tmp_path / "r.csv"),
                           "-q"], capture_output=True, text=True, timeout=120, env=_env(tmp))
    err = proc.stderr
    assert proc.returncode == 1, err
    assert "ZeroDivisionError: injected test exception" in err
    assert 'File "<TestRamp.fmu>/resources/testfmus/faults_fmu.py", line 31, in step' in err, err
    assert str(tmp) not in err and "aicosim_run_" not in err
    assert list(tmp.iterdir()) == []


def test_clean_messages_keeps_a_text_only_once():
    from aicosim.fmi import clean_messages

    generic = "Fatal py exception encountered: [doStep] PyObject_CallMethod\nunknown error"
    assert clean_messages(["[x] bad value", generic]) == ["[x] bad value"]
    assert clean_messages([generic]) == ["the FMU's Python code raised an exception in doStep "
                                         "(pythonfmu did not pass on its text)"]
    with_text = "Fatal py exception encountered: [ctor] findClass\nKeyError('no such key')"
    assert clean_messages([with_text]) == ["Python exception in fmi2Instantiate (loading the FMU's Python "
                                           "code): KeyError: no such key"]
    assert clean_messages(["said: no such key", with_text]) == ["said: no such key"]
