"""Plots of a run: reference and output, control effort, tracking error (and more).

A loop says what to plot in an annotation of its SSD, which external SSP
importers ignore (``type="org.aicosim"``)::

    <ssd:Annotations>
      <ssc:Annotation type="org.aicosim">
        <aico:Plot xmlns:aico="urn:aicosim:plot" title="LNT Ex. 1: single-link arm">
          <aico:Tracking reference="ref.y" output="arm.y" control="lnt.u" unit="rad" control_unit="N.m"/>
          <aico:Panel label="NNC and NNE outputs"><aico:Signal name="lnt.u_C"/><aico:Signal name="lnt.u_E"/></aico:Panel>
          <aico:XY x="lnt.e_E" y="lnt.e_C" label="e_C against e_E"/>
        </aico:Plot>
      </ssc:Annotation>
    </ssd:Annotations>

``Tracking`` gives three panels (reference with output, control, error
``reference - output``); several ``Tracking`` elements (one per channel or
joint) give a column each.  ``Panel`` plots signals against time, ``XY`` one
signal against another.  Without an annotation every recorded column is
plotted, grouped by component.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

PLOT_NS = "urn:aicosim:plot"
_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "aico": PLOT_NS}


@dataclass
class Tracking:
    reference: str
    output: str
    control: str | None = None
    label: str = ""
    unit: str = ""
    control_unit: str = ""


@dataclass
class PlotSpec:
    title: str = ""
    tracking: list[Tracking] = field(default_factory=list)
    panels: list[tuple[str, list[tuple[str, str]]]] = field(default_factory=list)
    xy: list[tuple[str, str, str]] = field(default_factory=list)


def check_plot_path(path: Path) -> None:
    """UserError (before a run) unless matplotlib can write a file of ``path``'s kind (suffix; none: PNG)."""
    from matplotlib.backend_bases import FigureCanvasBase

    from aicosim.errors import UserError

    kinds = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix and suffix not in kinds:
        raise UserError(f"--plot {path}: cannot draw a .{suffix} file (the suffix chooses the format: "
                        f"{', '.join(sorted(kinds))})")


def read_plot_spec(ssd_file: Path) -> PlotSpec | None:
    try:
        root = etree.parse(str(ssd_file)).getroot()
    except (OSError, etree.XMLSyntaxError):
        return None
    el = root.find("ssd:Annotations/ssc:Annotation[@type='org.aicosim']/aico:Plot", _NS)
    if el is None:
        return None
    spec = PlotSpec(title=el.get("title", ""))
    for t in el.iterfind("aico:Tracking", _NS):
        spec.tracking.append(Tracking(t.get("reference"), t.get("output"), t.get("control"),
                                      t.get("label", ""), t.get("unit", ""), t.get("control_unit", "")))
    for p in el.iterfind("aico:Panel", _NS):
        spec.panels.append((p.get("label", ""), [(s.get("name"), s.get("label", s.get("name")))
                                                 for s in p.iterfind("aico:Signal", _NS)]))
    for x in el.iterfind("aico:XY", _NS):
        spec.xy.append((x.get("x"), x.get("y"), x.get("label", "")))
    return spec


def plot_result(result: np.ndarray, path: Path, spec: PlotSpec | None = None, title: str = "",
                note: str | None = None) -> Path:
    """Draw the result and write it (atomically) to ``path`` (PNG, or by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    names = set(result.dtype.names)
    t = result["time"]
    if spec is not None:
        tracks = [tr for tr in spec.tracking if tr.reference in names and tr.output in names]
        extra = [(lab, [(n, sl) for n, sl in sigs if n in names]) for lab, sigs in spec.panels]
        extra = [p for p in extra if p[1]]
        xy = [(x, y, lab) for x, y, lab in spec.xy if x in names and y in names]
        title = spec.title or title
    else:
        tracks, xy = [], []
        groups: dict[str, list[tuple[str, str]]] = {}
        for n in result.dtype.names[1:]:
            groups.setdefault(n.split(".")[0], []).append((n, n))
        extra = list(groups.items())[:8]
    ncols = max(1, len(tracks))
    rows = (3 if tracks else 0)
    fig_rows = rows + len(extra) + (1 if xy else 0)
    fig = plt.figure(figsize=(5.2 * ncols if tracks else 9, 2.3 * max(fig_rows, 1) + 0.6))
    grid = fig.add_gridspec(max(fig_rows, 1), max(ncols, len(xy), 1))
    for j, tr in enumerate(tracks):
        r, y = result[tr.reference], result[tr.output]
        ax = fig.add_subplot(grid[0, j])
        ax.plot(t, r, "k--", lw=1.0, label="reference")
        ax.plot(t, y, lw=1.0, label="output")
        ax.set_ylabel(f"{tr.label} {('(' + tr.unit + ')') if tr.unit else ''}".strip())
        ax.legend(loc="upper right", fontsize=7)
        ax = fig.add_subplot(grid[1, j])
        if tr.control and tr.control in names:
            ax.plot(t, result[tr.control], lw=0.9, color="tab:green")
            ax.set_ylabel(f"control {('(' + tr.control_unit + ')') if tr.control_unit else ''}")
        ax = fig.add_subplot(grid[2, j])
        ax.plot(t, r - y, lw=0.9, color="tab:red")
        ax.set_ylabel("error r - y")
        ax.set_xlabel("time (s)")
    for i, (label, sigs) in enumerate(extra):
        ax = fig.add_subplot(grid[rows + i, :])
        for n, sl in sigs:
            ax.plot(t, result[n], lw=0.9, label=sl)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=7)
        ax.set_xlabel("time (s)")
    for j, (x, y, lab) in enumerate(xy):
        ax = fig.add_subplot(grid[fig_rows - 1, j])
        ax.plot(result[x], result[y], ".", ms=1.0)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(lab, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    if note:
        fig.text(0.01, 0.005, note, fontsize=7, color="gray")
    top = 1.0 - 0.45 / fig.get_figheight() if title else 1.0
    fig.tight_layout(rect=(0.0, 0.012 if note else 0.0, 1.0, top))
    try:
        return atomic_savefig(fig, path)
    finally:
        plt.close(fig)
