"""The CLI: every bad input is a clear error with the right exit code, and nothing is lost."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from aicosim.cli import main
from aicosim.ssdwrite import Comp, ssd_text

ROOT = Path(__file__).resolve().parent.parent


def run_cli(capsys, *args, fmu_traceback=False):
    """Run the CLI in-process; a user mistake never shows a Python traceback.

    ``fmu_traceback``: the case where an FMU's own code raised, whose traceback
    text the FMU logs on purpose; the master's code must still not appear.
    """
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    if fmu_traceback:
        assert "aicosim/cli.py" not in err and "aicosim/stepping.py" not in err, err
    else:
        assert "Traceback" not in err, err
    return code, out, err


GAIN = Comp("gain", "TestGain", ["u"], ["y"], {"k": 2.0})
RAMP = Comp("ramp", "TestRamp", [], ["y"])


@pytest.fixture
def good(loop_dir):
    return loop_dir("good", [RAMP, GAIN], [("ramp.y", "gain.u")])


def test_run_writes_csv_that_fmpy_reads_back_and_a_plot(capsys, good, tmp_path):
    csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    code, out, err = run_cli(capsys, "run", good, "-o", csv, "--plot", png)
    assert code == 0, err
    r = read_csv(str(csv))
    assert r.dtype.names == ("time", "ramp.y", "gain.u", "gain.y")
    assert len(r) == 101
    np.testing.assert_allclose(r["gain.y"][1:], 2.0 * r["ramp.y"][:-1], rtol=1e-15)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*.part"))


def test_malformed_xml(capsys, loop_dir):
    folder = loop_dir("bad", [GAIN], [], text="<ssd:SystemStructureDescription><ssd:Sys")
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "malformed XML" in err and "SystemStructure.ssd" in err


def test_ssd_failing_the_schema_names_the_line(capsys, loop_dir):
    text = ssd_text("x", [GAIN], [], stop=1.0, step=0.01).replace(' version="1.0" name="x"', ' name="x"')
    folder = loop_dir("noversion", [GAIN], [], text=text)
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2
    assert "does not validate against the SSP 1.0 schema" in err and "'version' is required" in err
    root_tag_end = text[:text.index('name="x">')].count("\n") + 1   # libxml2 names the line a tag ends on
    assert f"line {root_tag_end}:" in err


def test_missing_fmu_file(capsys, loop_dir):
    folder = loop_dir("nofmu", [Comp("gain", "Nope", ["u"], ["y"])], [], fmus=[])
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "component 'gain'" in err and "FMU resources/Nope.fmu not found" in err


def _rewrite_md(fmu: Path, edit) -> None:
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    tmp.replace(fmu)


def test_fmu_with_broken_model_description(capsys, loop_dir):
    folder = loop_dir("brokenmd", [GAIN], [])
    _rewrite_md(folder / "resources" / "TestGain.fmu", lambda s: s.replace("</ModelVariables>", ""))
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "component 'gain'" in err and "modelDescription.xml" in err


def test_connector_to_variable_that_does_not_exist(capsys, loop_dir):
    folder = loop_dir("novar", [RAMP, Comp("gain", "TestGain", ["uu"], ["y"])], [("ramp.y", "gain.uu")])
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "connector gain.uu" in err and "FMU TestGain has no variable 'uu'" in err
    assert "did you mean u" in err


def test_connection_to_undeclared_connector(capsys, loop_dir):
    text = ssd_text("undecl", [RAMP, Comp("gain", "TestGain", [], ["y"])], [("ramp.y", "gain.u")],
                    stop=1.0, step=0.01)
    folder = loop_dir("undecl", [RAMP, GAIN], [], text=text)
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "gain.u is not declared as a connector" in err


def test_output_to_output_connection(capsys, loop_dir):
    folder = loop_dir("outout", [RAMP, Comp("gain", "TestGain", [], ["y"])], [("ramp.y", "gain.y")])
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "connection ramp.y -> gain.y" in err and "must end at an input" in err


def test_type_mismatched_connector(capsys, loop_dir):
    text = ssd_text("types", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=1.0, step=0.01)
    text = text.replace('name="u" kind="input"><ssc:Real/>', 'name="u" kind="input"><ssc:Integer/>')
    folder = loop_dir("types", [RAMP, GAIN], [], text=text)
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "connector gain.u" in err and "connector type Integer does not match" in err


def test_unconnected_input_without_start_value(capsys, loop_dir):
    folder = loop_dir("nostart", [GAIN], [])
    _rewrite_md(folder / "resources" / "TestGain.fmu",
                lambda s: s.replace('<Real start="0" unit="1"/>', '<Real unit="1"/>'))
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "input gain.u is not connected and has no start value" in err
    code, _, err = run_cli(capsys, "run", folder, "--set", "gain.u=1.5", "-o", folder / "o.csv")
    assert code == 0, err


def test_algebraic_loop_names_the_cycle(capsys, loop_dir):
    folder = loop_dir("alg", [Comp("g1", "TestGain", ["u"], ["y"]), Comp("g2", "TestGain", ["u"], ["y"])],
                      [("g1.y", "g2.u"), ("g2.y", "g1.u")])
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2 and "algebraic loop" in err
    assert "g1.y -> g2.u -> g2.y -> g1.u -> g1.y" in err or "g2.y -> g1.u -> g1.y -> g2.u -> g2.y" in err
    assert "--algorithm jacobi" in err
    code, _, err = run_cli(capsys, "run", folder, "--algorithm", "jacobi", "-o", folder / "j.csv")
    assert code == 0, err


@pytest.mark.parametrize("setting, message", [
    ("nothere.k=1", "no component named 'nothere'"),
    ("gain.kk=1", "component 'gain' (TestGain) has no variable 'kk'"),
    ("gain.k=abc", "value 'abc' for k is not a finite number"),
    ("gain.k=nan", "is not a finite number"),
    ("gain.y=1", "only parameters and inputs can be set"),
    ("gain.k", "expected component.variable=value"),
])
def test_bad_set(capsys, good, setting, message):
    code, _, err = run_cli(capsys, "run", good, "--set", setting)
    assert code == 2 and message in err


@pytest.mark.parametrize("args, message", [
    (["--stop-time", "0"], "stop time 0 must be after start time 0"),
    (["--start-time", "2"], "stop time 1 must be after start time 2"),
    (["--step-size", "0"], "step size must be > 0"),
    (["--step-size", "-0.1"], "step size must be > 0"),
    (["--step-size", "0.03"], "step size 0.03 does not divide the interval [0, 1]"),
])
def test_bad_timing(capsys, good, args, message):
    code, _, err = run_cli(capsys, "run", good, *args)
    assert code == 2 and message in err


def test_parameter_out_of_range_surfaces_the_fmu_message(capsys, loop_dir):
    folder = loop_dir("range", [Comp("r", "TestRanged", ["u"], ["y"], {"a": 0.0})], [])
    code, _, err = run_cli(capsys, "run", folder)
    assert code == 2
    assert "initialisation failed" in err and "component 'r' (TestRanged)" in err
    assert "invalid parameter a = 0.0: must be in (0, 10]" in err


def test_exception_in_do_step_stops_with_component_time_and_text(capsys, loop_dir, tmp_path):
    folder = loop_dir("raise", [Comp("ramp", "TestRamp", [], ["y"], {"fault": 2, "fault_time": 0.3}), GAIN],
                      [("ramp.y", "gain.u")])
    csv = tmp_path / "raise.csv"
    code, _, err = run_cli(capsys, "run", folder, "-o", csv, fmu_traceback=True)
    assert code == 1
    assert "component 'ramp' (TestRamp) at t = 0.29 s: fmi2DoStep returned discard" in err
    assert "ZeroDivisionError: injected test exception" in err
    r = read_csv(str(csv))
    assert len(r) == 30 and r["time"][-1] == pytest.approx(0.29)


def test_nan_output_stops_names_variable_and_keeps_results(capsys, loop_dir, tmp_path):
    folder = loop_dir("nan", [Comp("ramp", "TestRamp", [], ["y"], {"fault": 1, "fault_time": 0.5}), GAIN],
                      [("ramp.y", "gain.u")])
    csv = tmp_path / "nan.csv"
    code, _, err = run_cli(capsys, "run", folder, "-o", csv)
    assert code == 1
    assert "ramp.y became nan at t = 0.5 s" in err
    r = read_csv(str(csv))
    assert len(r) == 50 and np.isfinite(r["ramp.y"]).all() and r["time"][-1] == pytest.approx(0.49)


def test_inf_output_is_caught_too(capsys, loop_dir, tmp_path):
    folder = loop_dir("inf", [Comp("ramp", "TestRamp", [], ["y"], {"fault": 4, "fault_time": 0.2})], [])
    code, _, err = run_cli(capsys, "run", folder, "-o", tmp_path / "inf.csv")
    assert code == 1 and "ramp.y became inf at t = 0.2 s" in err


def test_unwritable_output_fails_before_running(capsys, good, tmp_path):
    code, _, err = run_cli(capsys, "run", good, "-o", tmp_path / "no" / "such" / "dir.csv")
    assert code == 2 and "cannot write" in err and "does not exist" in err
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):       # root can write anywhere
            code, _, err = run_cli(capsys, "run", good, "-o", locked / "x.csv")
            assert code == 2 and "not writable" in err
    finally:
        locked.chmod(0o700)


def test_interrupt_keeps_results_and_leaves_no_partial_file(loop_dir, tmp_path):
    folder = loop_dir("long", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=2000.0, step=0.001)
    csv = tmp_path / "long.csv"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "aicosim.cli", "run", str(folder), "-o", str(csv), "-q"],
                            cwd=tmp_path, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(4.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    r = read_csv(str(csv))
    assert 10 < len(r) < 2_000_001
    np.testing.assert_allclose(np.diff(r["time"]), 0.001, rtol=1e-6)
    assert not list(tmp_path.glob(".*.part"))


def test_write_csv_is_atomic(tmp_path, monkeypatch):
    from aicosim import observing

    target = tmp_path / "r.csv"
    target.write_text("old\n")
    result = np.zeros(3, dtype=[("time", float), ("a.b", float)])

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(observing.np, "savetxt", boom)
    with pytest.raises(KeyboardInterrupt):
        observing.write_csv(target, result)
    assert target.read_text() == "old\n"
    assert list(tmp_path.iterdir()) == [target]


def test_info_validate_list(capsys, test_build, good):
    code, out, _ = run_cli(capsys, "info", test_build.fmus["TestGain"])
    assert code == 0 and "y" in out and "[u]" in out
    code, out, _ = run_cli(capsys, "info", test_build.ssps["chain"])
    assert code == 0 and "Gauss-Seidel order:" in out and "g1.y -> g2.u  (x2 +1)" in out
    code, out, _ = run_cli(capsys, "validate", test_build.fmus["TestWalk"], good)
    assert code == 0 and out.count("ok") == 2
    bad = good.parent / "bad"
    shutil.copytree(good, bad)
    (bad / "SystemStructure.ssd").write_text((good / "SystemStructure.ssd").read_text()
                                             .replace('endConnector="u"', 'endConnector="q"'))
    code, out, _ = run_cli(capsys, "validate", bad)
    assert code == 2 and "FAIL" in out
    code, out, _ = run_cli(capsys, "list")
    assert code == 0


def test_unknown_loop_name(capsys):
    code, _, err = run_cli(capsys, "run", "no_such_loop_anywhere")
    assert code == 2 and "no such .ssp file, loop folder or loop name" in err
