"""Write SSDs programmatically, in the subset external importers accept.

Loops in ``ssp/`` are written by hand; this writer is for generated loops
(benchmarks, tests, sweeps).  It produces exactly the subset documented in
:mod:`aicosim.loading`: literal ``ssd:``/``ssc:``/``ssv:``/``osp:`` prefixes
declared on the root, one flat system, typed connectors, component-level
inline parameter sets, OSP base-step and step-size-hint annotations.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr


@dataclass
class Comp:
    name: str
    fmu: str                                   # model identifier: source is resources/<fmu>.fmu
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    params: dict = field(default_factory=dict)  # name -> value (bool, int, float or str)
    step: float | None = None                   # OSP StepSizeHint (s)


def _param(name, value) -> str:
    if isinstance(value, bool):
        el = f'<ssv:Boolean value="{str(value).lower()}"/>'
    elif isinstance(value, int):
        el = f'<ssv:Integer value="{value}"/>'
    elif isinstance(value, float):
        el = f'<ssv:Real value="{value!r}"/>'
    else:
        el = f"<ssv:String value={quoteattr(str(value))}/>"
    return f"<ssv:Parameter name={quoteattr(name)}>{el}</ssv:Parameter>"


def ssd_text(name: str, comps: list[Comp], connections: list[tuple[str, str]], *, stop: float,
             step: float, description: str = "") -> str:
    """SSD text; ``connections`` are ("comp.out", "comp.in") pairs."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
           'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
           'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
           'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" '
           f'version="1.0" name={quoteattr(name)}>',
           f'  <ssd:System name={quoteattr(name)} description={quoteattr(description)}>',
           "    <ssd:Elements>"]
    for c in comps:
        out.append(f'      <ssd:Component name={quoteattr(c.name)} source="resources/{c.fmu}.fmu">')
        if c.inputs or c.outputs:
            out.append("        <ssd:Connectors>")
            out += [f'          <ssd:Connector name={quoteattr(n)} kind="input"><ssc:Real/></ssd:Connector>'
                    for n in c.inputs]
            out += [f'          <ssd:Connector name={quoteattr(n)} kind="output"><ssc:Real/></ssd:Connector>'
                    for n in c.outputs]
            out.append("        </ssd:Connectors>")
        if c.params:
            out.append("        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
                       '<ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>')
            out += ["          " + _param(k, v) for k, v in c.params.items()]
            out.append("        </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>"
                       "</ssd:ParameterBinding></ssd:ParameterBindings>")
        if c.step is not None:
            out.append('        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                       f'<osp:StepSizeHint value="{c.step!r}"/></ssc:Annotation></ssd:Annotations>')
        out.append("      </ssd:Component>")
    out.append("    </ssd:Elements>")
    if connections:
        out.append("    <ssd:Connections>")
        for a, b in connections:
            se, _, sc = a.partition(".")
            ee, _, ec = b.partition(".")
            out.append(f"      <ssd:Connection startElement={quoteattr(se)} startConnector={quoteattr(sc)} "
                       f"endElement={quoteattr(ee)} endConnector={quoteattr(ec)}/>")
        out.append("    </ssd:Connections>")
    out += ["  </ssd:System>",
            f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}">',
            '    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>'
            "</ssc:Annotation></ssd:Annotations>",
            "  </ssd:DefaultExperiment>",
            "</ssd:SystemStructureDescription>", ""]
    return "\n".join(out)


def write_loop(folder: Path, name: str, comps: list[Comp], connections: list[tuple[str, str]], *,
               stop: float, step: float, description: str = "") -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(
        ssd_text(name, comps, connections, stop=stop, step=step, description=description))
    return folder
