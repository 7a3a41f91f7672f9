"""The one SSD writer: loops as text in the subset external importers accept.

Used for the generated loops in ``ssp/`` (``ssp/generate.py`` describes them; their SSDs are
committed, and a test checks that they are what the generator writes) and for loops that
tests, benchmarks and examples build on the fly.  It produces exactly the subset documented
in :mod:`aicosim.loading`: literal ``ssd:``/``ssc:``/``ssv:``/``osp:`` prefixes declared on
the root, one flat system, typed connectors, component-level parameter bindings (inline, or a
``.ssv`` file beside the SSD), linear transformations on connections, the OSP base-step and
step-size-hint annotations, and the aicosim plot annotation (:mod:`aicosim.plotting`).
Comments (a header, one before a component, notes between components or connections, one
inside a transformed connection) are written as given, continuation lines aligned.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from aicosim.loading import NS

__all__ = ["Comp", "Conn", "Note", "vector", "ssd_text", "write_loop"]


@dataclass
class Comp:
    name: str
    fmu: str                                   # model identifier: source is resources/<fmu>.fmu
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    params: dict = field(default_factory=dict)  # name -> value (bool, int, float or str)
    step: float | None = None                   # OSP StepSizeHint (s)
    comment: str = ""                           # written just before the component
    param_source: str | None = None             # a .ssv beside the SSD, instead of inline params


@dataclass
class Conn:
    src: str                                    # "component.connector"
    dst: str
    factor: float | None = None                 # with offset: an ssc:LinearTransformation
    offset: float = 0.0
    comment: str = ""                           # inside the connection (with a transformation) or before it


@dataclass
class Note:
    """A comment between components (after a blank line) or between connections."""

    text: str


def vector(name: str, values) -> dict:
    """Parameters ``name[1]..name[n]`` (floats) of a parameter vector."""
    return {f"{name}[{i + 1}]": float(v) for i, v in enumerate(values)}


def _comment(text: str, indent: str) -> str:
    # a comment holds text as it is (no entities); only "--" is not allowed in it
    lines = (text.strip().replace("--", "-") + ("" if not text.strip().endswith("-") else " ")).split("\n")
    cont = indent + "     "
    return indent + "<!-- " + "\n".join([lines[0]] + [cont + s if s else "" for s in lines[1:]]) + " -->"


def _value(v) -> str:
    if isinstance(v, bool):
        return f'<ssv:Boolean value="{str(v).lower()}"/>'
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    if isinstance(v, float):
        return f'<ssv:Real value="{v!r}"/>'
    return f"<ssv:String value={quoteattr(str(v))}/>"


def _conn(c) -> Conn:
    if isinstance(c, Conn):
        return c
    if len(c) > 2:                              # ("a.out", "b.in", (factor, offset))
        return Conn(c[0], c[1], *c[2])
    return Conn(c[0], c[1])


def _component(c: Comp) -> list[str]:
    out = [_comment(c.comment, "      ")] if c.comment else []
    out.append(f'      <ssd:Component name={quoteattr(c.name)} source="resources/{c.fmu}.fmu">')
    if c.inputs or c.outputs:
        out.append("        <ssd:Connectors>")
        out += [f'          <ssd:Connector name={quoteattr(n)} kind="input"><ssc:Real/></ssd:Connector>'
                for n in c.inputs]
        out += [f'          <ssd:Connector name={quoteattr(n)} kind="output"><ssc:Real/></ssd:Connector>'
                for n in c.outputs]
        out.append("        </ssd:Connectors>")
    if c.param_source is not None:
        out.append("        <ssd:ParameterBindings><ssd:ParameterBinding "
                   f"source={quoteattr(c.param_source)}/></ssd:ParameterBindings>")
    elif c.params:
        out += ["        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>",
                '          <ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>']
        out += [f"            <ssv:Parameter name={quoteattr(k)}>{_value(v)}</ssv:Parameter>"
                for k, v in c.params.items()]
        out += ["          </ssv:Parameters></ssv:ParameterSet>",
                "        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"]
    if c.step is not None:
        out.append('        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                   f'<osp:StepSizeHint value="{c.step!r}"/></ssc:Annotation></ssd:Annotations>')
    out.append("      </ssd:Component>")
    return out


def _connection(c: Conn) -> list[str]:
    se, _, sc = c.src.partition(".")
    ee, _, ec = c.dst.partition(".")
    head = (f"      <ssd:Connection startElement={quoteattr(se)} startConnector={quoteattr(sc)} "
            f"endElement={quoteattr(ee)} endConnector={quoteattr(ec)}")
    if c.factor is None:
        return ([_comment(c.comment, "      ")] if c.comment else []) + [head + "/>"]
    return ([head + ">"] + ([_comment(c.comment, "        ")] if c.comment else [])
            + [f'        <ssc:LinearTransformation factor="{c.factor!r}" offset="{c.offset!r}"/>',
               "      </ssd:Connection>"])


def ssd_text(name: str, comps: list, connections: list, *, stop: float, step: float,
             description: str = "", header: str = "", plot: list[str] | None = None) -> str:
    """SSD text.

    ``comps``: :class:`Comp` (and :class:`Note`) in SSD order; ``connections``: ``("comp.out",
    "comp.in")`` or ``("comp.out", "comp.in", (factor, offset))`` tuples, :class:`Conn` and
    :class:`Note`; ``plot``: the lines of an ``aico:Plot`` element (see :mod:`aicosim.plotting`).
    """
    out = ['<?xml version="1.0" encoding="UTF-8"?>']
    if header:
        out.append(_comment(header, ""))
    out += [f'<ssd:SystemStructureDescription xmlns:ssd="{NS["ssd"]}"',
            f'    xmlns:ssc="{NS["ssc"]}"',
            f'    xmlns:ssv="{NS["ssv"]}"',
            f'    xmlns:osp="{NS["osp"]}"',
            f"    version=\"1.0\" name={quoteattr(name)}>",
            f"  <ssd:System name={quoteattr(name)} description={quoteattr(description)}>",
            "    <ssd:Elements>"]
    for i, c in enumerate(comps):
        if isinstance(c, Note):
            out += ([""] if i else []) + [_comment(c.text, "      ")]
        else:
            out += _component(c)
    out.append("    </ssd:Elements>")
    if connections:
        out.append("    <ssd:Connections>")
        for c in connections:
            out += [_comment(c.text, "      ")] if isinstance(c, Note) else _connection(_conn(c))
        out.append("    </ssd:Connections>")
    out += ["  </ssd:System>",
            f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}">',
            '    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>'
            "</ssc:Annotation></ssd:Annotations>",
            "  </ssd:DefaultExperiment>"]
    if plot:
        out += ["  <ssd:Annotations>", '    <ssc:Annotation type="org.aicosim">']
        out += ["      " + line for line in plot]
        out += ["    </ssc:Annotation>", "  </ssd:Annotations>"]
    out.append("</ssd:SystemStructureDescription>")
    return "\n".join(out) + "\n"


def write_loop(folder: Path, name: str, comps: list, connections: list, *, stop: float, step: float,
               description: str = "", header: str = "", plot: list[str] | None = None) -> Path:
    """Write ``folder/SystemStructure.ssd`` (see :func:`ssd_text`); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(
        ssd_text(name, comps, connections, stop=stop, step=step, description=description, header=header,
                 plot=plot))
    return folder
