"""Units as SSP 1.0 defines them: conversions on connections and parameter values, refusals.

Expected values are computed here independently of ``aicosim/units.py``
(``math.radians``, 273.15 K per degC, 1 ms = 1e-3 s, 1 min = 60 s).  The
source FMU outputs angle in deg, temp in degC, period in s; the sink's inputs
are in rad, K, s and 1/s, its parameter tau in s, and it echoes them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from aicosim.errors import UserError
from aicosim.loading import load_system
from aicosim.stepping import Execution

HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="units">
  <ssd:System name="units">
    <ssd:Elements>
      <ssd:Component name="src" source="resources/TestUnitSource.fmu">
        <ssd:Connectors>
          <ssd:Connector name="angle" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="temp" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="period" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>
            <ssv:Parameter name="angle0"><ssv:Real value="90.0"/></ssv:Parameter>
            <ssv:Parameter name="temp0"><ssv:Real value="25.0"/></ssv:Parameter>
            <ssv:Parameter name="period0"><ssv:Real value="0.02"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="sink" source="resources/TestUnitSink.fmu">
        <ssd:Connectors>
          <ssd:Connector name="angle" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="temp" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="period" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="rate" kind="input">RATE_TYPE</ssd:Connector>
          <ssd:Connector name="angle_seen" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="temp_seen" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="period_seen" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="rate_seen" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_seen" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        BINDING
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
CONNECTIONS
    </ssd:Connections>
  </ssd:System>
UNITS
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.05">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
SSD_UNITS = """  <ssd:Units>
    <ssc:Unit name="ms"><ssc:BaseUnit s="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="min"><ssc:BaseUnit s="1" factor="60"/></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
  </ssd:Units>"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="NAME">
  <ssv:Parameters>
    <ssv:Parameter name="PARAM"><ssv:Real value="VALUE" unit="UNIT"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units>
    <ssc:Unit name="ms"><ssc:BaseUnit s="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="min"><ssc:BaseUnit s="1" factor="60"/></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
  </ssv:Units>
</ssv:ParameterSet>
"""
PLAIN = """      <ssd:Connection startElement="src" startConnector="angle" endElement="sink" endConnector="angle"/>
      <ssd:Connection startElement="src" startConnector="temp" endElement="sink" endConnector="temp"/>
      <ssd:Connection startElement="src" startConnector="period" endElement="sink" endConnector="period"/>"""


def ssd(connections=PLAIN, units=SSD_UNITS, binding="", rate_type="<ssc:Real/>"):
    return (HEAD.replace("CONNECTIONS", connections).replace("UNITS", units).replace("BINDING", binding)
            .replace("RATE_TYPE", rate_type))


def ssv(param, value, unit, name="default"):
    return SSV.replace("PARAM", param).replace("VALUE", value).replace("UNIT", unit).replace("NAME", name)


@pytest.fixture
def loop(loop_dir):
    def make(text, files=None):
        folder = loop_dir("units", [], [], text=text, fmus=["TestUnitSource", "TestUnitSink"])
        for name, content in (files or {}).items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text(content)
        return folder
    return make


def run(folder, **kw):
    with load_system(folder, **kw) as system, Execution(system, algorithm="jacobi") as ex:
        ex.advance()
        return ex.result()


def last(res, name):
    return float(res[name][-1])


# ------------------------------------------------------------------ conversions
def test_connections_convert_deg_to_rad_and_degC_to_K(loop):
    res = run(loop(ssd()))
    assert last(res, "sink.angle_seen") == pytest.approx(math.radians(90.0), rel=1e-15, abs=0)
    assert last(res, "sink.temp_seen") == pytest.approx(25.0 + 273.15, rel=1e-15, abs=0)
    assert last(res, "sink.period_seen") == 0.02          # s to s: untouched, bit for bit
    # the recorded inputs are the converted values the sink received (its unit, not the source's)
    assert np.all(res["sink.angle"][1:] == res["sink.angle_seen"][1:])


def test_transformation_applies_after_the_conversion_in_the_target_unit(loop):
    """SSP 1.0: target = factor * source + offset with source already converted to the target unit."""
    conn = """      <ssd:Connection startElement="src" startConnector="angle" endElement="sink" endConnector="angle">
        <ssc:LinearTransformation factor="2.0" offset="0.1"/>
      </ssd:Connection>"""
    res = run(loop(ssd(conn)))
    assert last(res, "sink.angle_seen") == pytest.approx(2.0 * math.pi / 2 + 0.1, rel=1e-15)


def test_suppress_unit_conversion_applies_the_transformation_alone(loop):
    conn = """      <ssd:Connection startElement="src" startConnector="angle" endElement="sink" endConnector="angle"
          suppressUnitConversion="true"><ssc:LinearTransformation factor="2.0" offset="0.1"/></ssd:Connection>"""
    res = run(loop(ssd(conn)))
    assert last(res, "sink.angle_seen") == pytest.approx(2.0 * 90.0 + 0.1, rel=1e-15)


def test_declared_connector_units_convert_at_both_ends(loop):
    """Source period (s) declared in ms, sink period (s) declared in min: 0.02 s = 20 ms = 1/3000 min -> 0.02 s;
    and a start connector in ms feeding an end in s through a factor 2: 2 * 0.02 s."""
    text = ssd(PLAIN.replace('startConnector="period" endElement="sink" endConnector="period"/>',
                             'startConnector="period" endElement="sink" endConnector="period">'
                             '<ssc:LinearTransformation factor="2.0" offset="0.0"/></ssd:Connection>'))
    text = text.replace('<ssd:Connector name="period" kind="output"><ssc:Real/>',
                        '<ssd:Connector name="period" kind="output"><ssc:Real unit="ms"/>')
    res = run(loop(text))
    assert last(res, "sink.period_seen") == pytest.approx(2 * 0.02, rel=1e-15)


def test_ssv_value_in_ms_for_a_parameter_in_s(loop):
    binding = '<ssd:ParameterBindings><ssd:ParameterBinding source="sink.ssv"/></ssd:ParameterBindings>'
    res = run(loop(ssd(binding=binding), {"sink.ssv": ssv("tau", "20", "ms")}))
    assert last(res, "sink.tau_seen") == pytest.approx(20e-3, rel=1e-15)


def test_inline_value_uses_the_ssd_units_and_a_variant_its_own(loop):
    binding = """<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>
            <ssv:Parameter name="tau"><ssv:Real value="2" unit="min"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"""
    folder = loop(ssd(binding=binding), {"variants/half.ssv": ssv("sink.tau", "0.5", "min", name="half")})
    assert last(run(folder), "sink.tau_seen") == pytest.approx(120.0, rel=1e-15)
    assert last(run(folder, variant="half"), "sink.tau_seen") == pytest.approx(30.0, rel=1e-15)


@pytest.mark.parametrize("kind", ["container", "loop"])
def test_export_carries_the_conversions(loop, tmp_path, kind):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from aicosim.exporting import export_container, export_loop

    conn = PLAIN.replace('endConnector="angle"/>', 'endConnector="angle"><ssc:LinearTransformation factor="2.0" '
                                                     'offset="0.1"/></ssd:Connection>')
    folder = loop(ssd(conn))
    with load_system(folder) as system:
        out = (export_container if kind == "container" else export_loop)(system, tmp_path / "units.fmu")
    assert validate_fmu(str(out)) == []
    res = simulate_fmu(str(out), stop_time=0.05, output_interval=0.01)
    assert res["sink.angle_seen"][-1] == pytest.approx(2.0 * math.pi / 2 + 0.1, rel=1e-15)
    assert res["sink.temp_seen"][-1] == pytest.approx(298.15, rel=1e-15)


# --------------------------------------------------------------------- refusals
def _refused(folder, capsys, *words):
    from aicosim.cli import main

    with pytest.raises(UserError) as e:
        load_system(folder).close()
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    assert main(["info", str(folder)]) == 2              # the CLI: exit 2, the message, no traceback
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_connection_between_incommensurable_units_is_refused(loop, capsys):
    conn = '      <ssd:Connection startElement="src" startConnector="angle" endElement="sink" endConnector="rate"/>'
    _refused(loop(ssd(conn)), capsys, "src.angle", "sink.rate", "deg", "1/s", "not commensurable")


def test_connector_declared_in_rad_on_an_input_in_1_per_s_is_refused(loop, capsys):
    _refused(loop(ssd(rate_type='<ssc:Real unit="rad"/>',
                      units=SSD_UNITS.replace("</ssd:Units>", '<ssc:Unit name="rad"><ssc:BaseUnit rad="1"/>'
                                                              '</ssc:Unit></ssd:Units>'))),
             capsys, "sink.rate", "rad", "1/s", "not commensurable")


def test_value_in_m_for_a_parameter_in_s_is_refused(loop, capsys):
    binding = '<ssd:ParameterBindings><ssd:ParameterBinding source="sink.ssv"/></ssd:ParameterBindings>'
    _refused(loop(ssd(binding=binding), {"sink.ssv": ssv("tau", "3", "m")}), capsys,
             "sink.ssv", "sink.tau", "m [m]", "s [s]", "not commensurable")


def test_undefined_unit_is_refused(loop, capsys):
    binding = '<ssd:ParameterBindings><ssd:ParameterBinding source="sink.ssv"/></ssd:ParameterBindings>'
    _refused(loop(ssd(binding=binding), {"sink.ssv": ssv("tau", "3", "fortnight")}), capsys,
             "sink.ssv", "'fortnight'", "not defined")
