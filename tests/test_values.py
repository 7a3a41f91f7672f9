"""Issue 12, class 4: every value from an SSD, a .ssv or the command line is parsed and checked
against its FMI type and declared range; a bad one is exit 2 naming file, line and variable."""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from aicosim.cli import main
from aicosim.errors import UserError
from aicosim.loading import parse_value
from aicosim.ssdwrite import Comp, ssd_text

RANGED = Comp("r", "TestRanged", ["u"], ["y"], {"a": 2.0})
RAMP = Comp("ramp", "TestRamp", [], ["y"])
GAIN = Comp("gain", "TestGain", ["u"], ["y"], {"k": 2.0})


def run(capsys, folder, *args):
    out = folder / "out.csv"
    code = main(["run", str(folder), "-o", str(out), "-q", *map(str, args)])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err, out


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def check_refused(code, err, out, tmp, *parts):
    assert code == 2, err
    for p in parts:
        assert p in err, (p, err)
    assert not out.exists()
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("setting, message", [
    ("r.n=4294967297", "value '4294967297' for n does not fit an FMI Integer (32-bit, -2147483648 .. 2147483647)"),
    ("r.n=-2147483649", "value '-2147483649' for n does not fit an FMI Integer"),
    ("r.n=1e400", "value '1e400' for n is not an integer"),
    ("r.n=2.5", "value '2.5' for n is not an integer"),
    ("r.n=abc", "value 'abc' for n is not an integer"),
    ("r.flag=maybe", "value 'maybe' for flag is not true or false"),
    ("r.a=1e400", "value '1e400' for a is not a finite number"),
    ("r.a=-inf", "value '-inf' for a is not a finite number"),
])
def test_bad_command_line_values(capsys, loop_dir, private_tmp, setting, message):
    folder = loop_dir("v", [RANGED], [])
    code, err, out = run(capsys, folder, "--set", setting)
    check_refused(code, err, out, private_tmp, f"--set {setting}: {message}")


def test_integer_in_range_of_int32_is_accepted_exactly(capsys, loop_dir, private_tmp):
    # 2**31-1 passes the type check (the FMU's own range 1..5 then refuses it, naming the value)
    folder = loop_dir("v", [RANGED], [])
    code, err, out = run(capsys, folder, "--set", "r.n=2147483647")
    assert code == 2 and "invalid parameter n = 2147483647: must be in [1, 5]" in err, err
    code, err, out = run(capsys, folder, "--set", "r.n=4.0")
    assert code == 0, err


EXPERIMENT = '<osp:FixedStepAlgorithm baseStepSize="0.01"/>'


@pytest.mark.parametrize("old, new, needle, message", [
    (EXPERIMENT, '<osp:FixedStepAlgorithm baseStepSize="abc"/>', "FixedStepAlgorithm",
     "osp:FixedStepAlgorithm baseStepSize='abc' is not a number"),
    (EXPERIMENT, "<osp:FixedStepAlgorithm/>", "FixedStepAlgorithm",
     "osp:FixedStepAlgorithm has no baseStepSize attribute"),
    (EXPERIMENT, '<osp:FixedStepAlgorithm baseStepSize="1e400"/>', "FixedStepAlgorithm",
     "osp:FixedStepAlgorithm baseStepSize='1e400' is not a finite number"),
    (EXPERIMENT, '<osp:FixedStepAlgorithm baseStepSize="-0.01"/>', "FixedStepAlgorithm",
     "osp:FixedStepAlgorithm baseStepSize='-0.01' must be > 0"),
    ('stopTime="1.0"', 'stopTime="NaN"', "DefaultExperiment",
     "ssd:DefaultExperiment stopTime='NaN' is not a finite number"),
    ('startTime="0.0"', 'startTime="-INF"', "DefaultExperiment",
     "ssd:DefaultExperiment startTime='-INF' is not a finite number"),
    ('<ssv:Real value="2.0"/>', '<ssv:Real value="INF"/>', "INF", "value 'INF' for a is not a finite number"),
    ('<ssv:Real value="2.0"/>', '<ssv:Integer value="2"/>', 'name="a"',
     "r.a is given as ssv:Integer but the variable is Real"),
])
def test_bad_values_in_the_ssd_name_file_and_line(capsys, loop_dir, private_tmp, old, new, needle, message):
    text = ssd_text("v", [RANGED], [], stop=1.0, step=0.01)
    assert old in text
    text = text.replace(old, new)
    folder = loop_dir("v", [RANGED], [], text=text)
    code, err, out = run(capsys, folder)
    ssd = folder / "SystemStructure.ssd"
    check_refused(code, err, out, private_tmp, f"{ssd}", f"line {line_of(text, needle)}", message)


@pytest.mark.parametrize("hint, message", [
    ("abc", "osp:StepSizeHint value='abc' is not a number"),
    ("1e400", "osp:StepSizeHint value='1e400' is not a finite number"),
    ("0", "osp:StepSizeHint value='0' must be > 0"),
])
def test_bad_step_size_hints(capsys, loop_dir, private_tmp, hint, message):
    text = ssd_text("v", [Comp("ramp", "TestRamp", [], ["y"], step=0.02)], [], stop=1.0, step=0.01)
    text = text.replace('<osp:StepSizeHint value="0.02"/>', f'<osp:StepSizeHint value="{hint}"/>')
    folder = loop_dir("v", [RAMP], [], text=text)
    code, err, out = run(capsys, folder)
    check_refused(code, err, out, private_tmp, "component 'ramp'", f"line {line_of(text, 'StepSizeHint')}",
                  message)


def test_bad_linear_transformation(capsys, loop_dir, private_tmp):
    text = ssd_text("v", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=1.0, step=0.01)
    text = text.replace('endConnector="u"/>', 'endConnector="u"><ssc:LinearTransformation factor="NaN"/>'
                                              '</ssd:Connection>')
    folder = loop_dir("v", [RAMP, GAIN], [], text=text)
    code, err, out = run(capsys, folder)
    check_refused(code, err, out, private_tmp, f"line {line_of(text, 'LinearTransformation')}",
                  "ssc:LinearTransformation factor='NaN' is not a finite number")


SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="default">
  <ssv:Parameters>
    <ssv:Parameter name="{name}">{value}</ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


@pytest.mark.parametrize("value, message", [
    ('<ssv:Real value="3"/>', "r.n is given as ssv:Real but the variable is Integer (use ssv:Integer)"),
    ('<ssv:Boolean value="true"/>', "r.n is given as ssv:Boolean but the variable is Integer"),
    ('<ssv:String value="3"/>', "r.n is given as ssv:String but the variable is Integer"),
])
def test_ssv_entry_of_another_type_is_refused(capsys, loop_dir, private_tmp, value, message):
    text = ssd_text("v", [Comp("r", "TestRanged", ["u"], ["y"])], [], stop=1.0, step=0.01)
    text = text.replace('      </ssd:Component>',
                        '        <ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>\n'
                        '      </ssd:Component>')
    folder = loop_dir("v", [RANGED], [], text=text)
    (folder / "p.ssv").write_text(SSV.format(name="n", value=value))
    code, err, out = run(capsys, folder)
    check_refused(code, err, out, private_tmp, "p.ssv line 4", message)


def test_variant_entry_of_another_type_is_refused(capsys, loop_dir, private_tmp):
    folder = loop_dir("v", [RANGED], [])
    (folder / "variants").mkdir()
    (folder / "variants" / "odd.ssv").write_text(SSV.format(name="r.a", value='<ssv:Integer value="3"/>'))
    code, err, out = run(capsys, folder, "--variant", "odd")
    check_refused(code, err, out, private_tmp, "variants/odd.ssv line 4",
                  "r.a is given as ssv:Integer but the variable is Real")


def test_declared_min_max_of_the_model_description_are_checked(capsys, loop_dir, private_tmp, test_build):
    folder = loop_dir("v", [RANGED], [])
    fmu = folder / "resources" / "TestRanged.fmu"
    src = fmu.with_suffix(".orig")
    shutil.move(fmu, src)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(fmu, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                i = text.index('name="n"')
                j = text.index("<Integer", i)
                text = text[:j] + '<Integer min="1" max="5"' + text[j + len("<Integer"):]
                data = text.encode()
            zout.writestr(info, data)
    src.unlink()
    code, err, out = run(capsys, folder, "--set", "r.n=7")
    check_refused(code, err, out, private_tmp, "--set r.n=7: value '7' for n is outside its declared range [1, 5]")
    code, err, out = run(capsys, folder, "--set", "r.n=5")
    assert code == 0, err


def test_enumeration_values_are_item_names_or_declared_values():
    items = [SimpleNamespace(name="low", value="1"), SimpleNamespace(name="high", value="7")]
    var = SimpleNamespace(name="mode", type="Enumeration", min=None, max=None,
                          declaredType=SimpleNamespace(items=items, min=None, max=None))
    assert parse_value("high", var, "here") == 7 and parse_value("1", var, "here") == 1
    with pytest.raises(UserError, match=r"here: value '3' for mode is not an item of its enumeration "
                                        r"\(low = 1, high = 7\)"):
        parse_value("3", var, "here")
    with pytest.raises(UserError, match="value 'medium' for mode is not an integer or item name"):
        parse_value("medium", var, "here")


def test_string_values_must_be_text_fmi_can_carry():
    var = SimpleNamespace(name="label", type="String", min=None, max=None, declaredType=None)
    assert parse_value("a b", var, "here") == "a b"
    with pytest.raises(UserError, match="contains a NUL character"):
        parse_value("a\0b", var, "here")
    with pytest.raises(UserError, match="is not valid UTF-8 text"):
        parse_value("a\udcff", var, "here")     # an undecodable byte of a command-line argument


@pytest.mark.parametrize("args, message", [
    (["--plot", "x.csv"], "--plot x.csv: cannot draw a .csv file"),
    (["--stop-time", "1e400"], "stop time inf is not a finite number"),
    (["--step-size", "nan"], "step size nan is not a finite number"),
])
def test_bad_command_line_options(capsys, loop_dir, private_tmp, args, message):
    folder = loop_dir("v", [RAMP, GAIN], [("ramp.y", "gain.u")])
    code, err, out = run(capsys, folder, *args)
    check_refused(code, err, out, private_tmp, message)
    assert not Path("x.csv").exists()


@pytest.mark.parametrize("args, message", [
    (["--vary", "walk.sigma=0.1,abc,0.3"], "--set walk.sigma=abc: value 'abc' for sigma is not a finite number"),
    (["--vary", "walk.seed=1,4294967297"], "does not fit an FMI Integer"),
    (["--seeds", "0"], "--seeds 0: must be at least 1"),
    (["--workers", "-1"], "--workers -1: must be at least 1"),
    (["--plot", "s.txt"], "--plot s.txt: cannot draw a .txt file"),
])
def test_bad_sweep_values_are_refused_before_any_run(test_build, capsys, tmp_path, private_tmp, args, message):
    out = tmp_path / "s.csv"
    code = main(["sweep", str(test_build.ssps["walk"]), "--reference", "ramp.y", "--output-signal", "walk.x[1]",
                 "-o", str(out), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not out.exists() and list(private_tmp.iterdir()) == []


def test_times_beyond_int64_nanoseconds_are_not_wrapped(loop_dir, private_tmp):
    # 1e6 s steps up to 2e10 s: 2e19 ns does not fit int64; the times must still be k * h
    from aicosim.stepping import simulate

    folder = loop_dir("v", [RAMP], [])
    r = simulate(folder, step_size=1e6, stop_time=2e10)
    assert len(r) == 20_001
    np.testing.assert_array_equal(r["time"], np.arange(20_001) * 1e6)
    np.testing.assert_allclose(r["ramp.y"], r["time"], rtol=1e-15)
