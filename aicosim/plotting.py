"""Plots of a run: reference and output, control effort, tracking error (and more).

A loop says what to plot in an annotation of its SSD, which external SSP
importers ignore (``type="org.aicosim"``)::

    <ssd:Annotations>
      <ssc:Annotation type="org.aicosim">
        <aico:Plot xmlns:aico="urn:aicosim:plot" title="LNT Ex. 1: single-link arm">
          <aico:Tracking reference="ref.y" output="arm.y" control="lnt.u" label="arm angle" unit="rad"
                         control_unit="N.m" zoom="180 200"/>
          <aico:Panel label="NNC and NNE outputs" unit="N.m">
            <aico:Signal name="lnt.u_C" label="u_C (NNC)"/><aico:Signal name="lnt.u_E" label="u_E (NNE)"/>
          </aico:Panel>
          <aico:XY x="lnt.e_E" y="lnt.e_C" label="e_C against e_E" xlabel="e_E" ylabel="e_C"/>
        </aico:Plot>
      </ssc:Annotation>
    </ssd:Annotations>

A ``Signal`` with ``reference="true"`` (and any tracking reference shown in a ``Panel``) is drawn
as a reference.  ``Tracking`` gives three panels (reference with output, control, error
``reference - output``); several ``Tracking`` elements (one per channel or
joint) give a column each; ``zoom="t0 t1"`` adds a panel with reference and
output over that window at full resolution.  ``Panel`` plots signals against
time, ``XY`` one signal against another.  Without an annotation every recorded
column is plotted, grouped by component.

Units: an annotation's ``unit`` / ``control_unit`` (on ``Tracking``, ``Panel``,
``Signal``) wins; without one, the unit the FMU declares for the variable is
used (:func:`read_plot_spec` reads the modelDescriptions of the FMUs beside the
SSD, as in an extracted ``.ssp``).  A dimensionless quantity (unit ``1`` or
empty) gets no unit in its label.  Axis and legend labels never show raw
``component.variable`` names: the annotation's label, else the variable's
description when it is short, else its symbol (the name without the component).

What every figure does, so that it reads like a figure in a paper: the reference
is dashed black and drawn on top of the output; every time axis is labelled
``time (s)``; legends sit above their axes, outside the data; the lines of one
panel have distinct colours; a signal denser than the figure can show (more
than :data:`ENVELOPE_ABOVE` samples) is drawn as its min-max envelope per pixel
column with its local mean, so a band stays readable and the reference stays visible;
and where a few samples (a start-up spike) exceed the bulk of the data by far,
the axis limits follow robust percentiles of the data (never cutting the
reference) and the axis says which range it clips.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from aicosim.loading import NS

PLOT_NS = "urn:aicosim:plot"
_NS = {**NS, "aico": PLOT_NS}

#: a series with more samples than this is drawn as a min-max envelope of ENVELOPE_BINS columns
ENVELOPE_ABOVE = 20000
ENVELOPE_BINS = 1000
ENVELOPE_SMOOTH = 3
#: robust limits cut a side where the samples beyond the central range reach farther than this
#: fraction of it (XY panels: when the full range exceeds the central one by CLIP_FACTOR)
CLIP_BEYOND = 0.3
CLIP_FACTOR = 3.0
#: the central range: these quantiles of the data
CLIP_QUANTILES = (0.002, 0.998)
REFERENCE_STYLE = dict(color="black", linestyle="--", lw=1.1, zorder=4)
OUTPUT_ZORDER = 2


@dataclass
class Tracking:
    reference: str
    output: str
    control: str | None = None
    label: str = ""
    unit: str | None = None
    control_unit: str | None = None
    zoom: list[tuple[float, float]] = field(default_factory=list)
    control_label: str = ""


@dataclass
class PlotSpec:
    title: str = ""
    tracking: list[Tracking] = field(default_factory=list)
    #: (label, [(name, legend label, unit or None)], panel unit or None)
    panels: list[tuple[str, list[tuple[str, str, str | None]], str | None]] = field(default_factory=list)
    #: (x, y, title, x label, y label)
    xy: list[tuple[str, str, str, str, str]] = field(default_factory=list)
    #: panel signals drawn as references (``<aico:Signal ... reference="true"/>``)
    references: set[str] = field(default_factory=set)
    #: column name -> (unit, description), from the FMUs' modelDescriptions
    info: dict[str, tuple[str, str]] = field(default_factory=dict)


def check_plot_path(path: Path) -> None:
    """UserError (before a run) unless matplotlib can write a file of ``path``'s kind (suffix; none: PNG)."""
    from matplotlib.backend_bases import FigureCanvasBase

    from aicosim.errors import UserError

    kinds = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lstrip(".").lower()
    if suffix and suffix not in kinds:
        raise UserError(f"--plot {path}: cannot draw a .{suffix} file (the suffix chooses the format: "
                        f"{', '.join(sorted(kinds))})")


def _zoom(text: str | None) -> list[tuple[float, float]]:
    """``"t0 t1; t2 t3"`` -> ``[(t0, t1), (t2, t3)]`` (windows that do not parse are left out)."""
    out = []
    for part in (text or "").split(";"):
        try:
            t0, t1 = (float(v) for v in part.replace(":", " ").split())
        except ValueError:
            continue
        if t1 > t0:
            out.append((t0, t1))
    return out


def variable_info(ssd_root, base: Path) -> dict[str, tuple[str, str]]:
    """``component.variable`` -> (unit, description) from the FMUs the SSD names, where they are on disk."""
    from fmpy import read_model_description

    info: dict[str, tuple[str, str]] = {}
    cache: dict[Path, object] = {}
    for c in ssd_root.iterfind(".//ssd:Component", _NS):
        src = c.get("source") or ""
        fmu = (base / src).resolve()
        if not fmu.is_file() or fmu.suffix != ".fmu":
            continue
        try:
            md = cache.get(fmu) or read_model_description(str(fmu), validate=False)
        except Exception:  # noqa: BLE001 - labels only: a broken FMU is reported by the run itself
            continue
        cache[fmu] = md
        for v in md.modelVariables:
            unit = getattr(v, "unit", None) or (v.declaredType.unit if getattr(v, "declaredType", None) else None)
            info[f"{c.get('name')}.{v.name}"] = (unit or "", v.description or "")
    return info


def read_plot_spec(ssd_file: Path, system=None) -> PlotSpec | None:
    """The plot annotation of an SSD, with the units and descriptions of its variables.

    Units come from ``system`` (a loaded :class:`aicosim.loading.SystemSpec`) when given, else
    from the FMUs at the components' ``source`` paths beside the SSD (an extracted ``.ssp``).
    """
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
                                      t.get("label", ""), t.get("unit"), t.get("control_unit"),
                                      _zoom(t.get("zoom")), t.get("control_label", "")))
    for p in el.iterfind("aico:Panel", _NS):
        spec.panels.append((p.get("label", ""), [(s.get("name"), s.get("label", ""), s.get("unit"))
                                                 for s in p.iterfind("aico:Signal", _NS)], p.get("unit")))
        spec.references.update(s.get("name") for s in p.iterfind("aico:Signal[@reference='true']", _NS))
    for x in el.iterfind("aico:XY", _NS):
        spec.xy.append((x.get("x"), x.get("y"), x.get("label", ""), x.get("xlabel", ""), x.get("ylabel", "")))
    if system is not None:
        for c in system.components:
            for v in c.md.modelVariables:
                unit = getattr(v, "unit", None) or ""
                spec.info[f"{c.name}.{v.name}"] = (unit, v.description or "")
    else:
        spec.info = variable_info(root, Path(ssd_file).parent)
    return spec


# ------------------------------------------------------------------ labels
_SUPERSCRIPT = {"2": "\u00b2", "3": "\u00b3"}


def pretty_unit(unit: str | None) -> str:
    """``N.m`` -> ``N m``, ``rad/s2`` -> ``rad/s²``; dimensionless (``1``, empty) -> ``""``."""
    if not unit or unit.strip() in ("1", "-"):
        return ""
    u = re.sub(r"(?<=[A-Za-z])\.(?=[A-Za-z])", " ", unit.strip())
    return re.sub(r"(?<=[A-Za-z])([23])\b", lambda m: _SUPERSCRIPT[m.group(1)], u)


def with_unit(label: str, unit: str | None) -> str:
    u = pretty_unit(unit)
    if not u or re.search(r"\([^)]*\)\s*$", label):
        return label
    return f"{label} ({u})" if label else f"({u})"


def _symbol(name: str) -> str:
    return name.split(".", 1)[1] if "." in name else name


def _describe(name: str, info: dict, limit: int = 34) -> str:
    """A readable label for a column: its short description, else its symbol."""
    desc = info.get(name, ("", ""))[1].split(" (element")[0].strip()
    sym = _symbol(name)
    if desc and len(desc) <= limit:
        return desc
    return sym


def _unit_of(name: str, info: dict, given: str | None = None) -> str | None:
    if given is not None:
        return given
    return info.get(name, ("", ""))[0] or None


# ------------------------------------------------------------------ drawing helpers
def _colours(n: int):
    import matplotlib

    if n <= 10:
        cmap = matplotlib.colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    if n <= 20:
        cmap = matplotlib.colormaps["tab20"]
        order = list(range(0, 20, 2)) + list(range(1, 20, 2))   # strong colours first
        return [cmap(order[i]) for i in range(n)]
    cmap = matplotlib.colormaps["viridis"]
    return [cmap(i / max(n - 1, 1)) for i in range(n)]


def _envelope(t: np.ndarray, y: np.ndarray, bins: int = ENVELOPE_BINS):
    """Per-bin centre time, min, max and mean of a dense series (bins of equal sample count)."""
    n = len(t)
    edges = np.linspace(0, n, bins + 1).astype(int)
    edges = np.unique(edges)
    idx = edges[:-1]
    tc = 0.5 * (t[idx] + t[np.minimum(edges[1:] - 1, n - 1)])
    lo = np.minimum.reduceat(y, idx)
    hi = np.maximum.reduceat(y, idx)
    count = np.diff(edges).astype(float)
    total = np.add.reduceat(y, idx)
    # the centre line: the mean over ENVELOPE_SMOOTH neighbouring bins, so an oscillation a few bins
    # long (which the band shows) does not alias into a jagged line
    k = np.ones(ENVELOPE_SMOOTH)
    mean = np.convolve(total, k, mode="same") / np.convolve(count, k, mode="same")
    return tc, lo, hi, mean


def draw_series(ax, t, y, *, label=None, color=None, zorder=OUTPUT_ZORDER, lw=1.0, **style):
    """Plot ``y(t)``; a series denser than the figure as a min-max envelope with its mean."""
    y = np.asarray(y, dtype=float)
    if len(t) > ENVELOPE_ABOVE and np.isfinite(y).all():
        tc, lo, hi, mean = _envelope(t, y)
        if np.max(hi - lo) > 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            (line,) = ax.plot(tc, mean, label=label, color=color, zorder=zorder, lw=lw, **style)
            ax.fill_between(tc, lo, hi, color=line.get_color(), alpha=0.3, lw=0, zorder=zorder - 0.5)
            return line
        y, t = mean, tc
    (line,) = ax.plot(t, y, label=label, color=color, zorder=zorder, lw=lw, **style)
    return line


def robust_limits(ax, series, keep=()):
    """Limit the y axis to the bulk of ``series`` when a few samples lie far outside it.

    ``keep`` are series always shown whole (the reference).  Returns the clipped full range
    ``(lo, hi)``, or None when the default limits were kept.
    """
    data = [np.asarray(s, dtype=float) for s in series if len(s)]
    data = [d[np.isfinite(d)] for d in data]
    data = [d for d in data if d.size]
    if not data:
        return None
    allv = np.concatenate(data)
    full_lo, full_hi = float(allv.min()), float(allv.max())
    q_lo, q_hi = (float(v) for v in np.quantile(allv, CLIP_QUANTILES))
    for k in keep:
        k = np.asarray(k, dtype=float)
        k = k[np.isfinite(k)]
        if k.size:
            q_lo, q_hi = min(q_lo, float(k.min())), max(q_hi, float(k.max()))
    central = q_hi - q_lo
    if central <= 0:
        return None
    # clip a side only where the few samples beyond the central range reach far beyond it
    lo = q_lo if (q_lo - full_lo) > CLIP_BEYOND * central else full_lo
    hi = q_hi if (full_hi - q_hi) > CLIP_BEYOND * central else full_hi
    if (lo, hi) == (full_lo, full_hi):
        return None
    pad = 0.06 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)
    ax.text(0.995, 0.02, f"clipped; range [{full_lo:.3g}, {full_hi:.3g}]", transform=ax.transAxes,
            ha="right", va="bottom", fontsize=6, color="0.35", zorder=10)
    return full_lo, full_hi


def legend_outside(ax, ncol=None):
    """A legend above the axes (right-aligned), outside the data."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    n = len(handles)
    # above the right end: the top left is where matplotlib puts the y axis' scale factor (1e-3)
    return ax.legend(handles, labels, loc="lower right", bbox_to_anchor=(1.0, 1.0), borderaxespad=0.2,
                     ncol=ncol or min(n, 6), fontsize=7, frameon=False, handlelength=1.8,
                     columnspacing=1.0)


def _time_axis(ax, t):
    from matplotlib.ticker import MaxNLocator

    ax.set_xlabel("time (s)")
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, min_n_ticks=3))
    if len(t) > 1 and t[-1] > t[0]:
        ax.set_xlim(float(t[0]), float(t[-1]))


def _compact_ticks(ax):
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
    ax.ticklabel_format(axis="both", style="sci", scilimits=(-3, 4), useOffset=False)


# ------------------------------------------------------------------ figure
def make_figure(result: np.ndarray, spec: PlotSpec | None = None, title: str = "", note: str | None = None):
    """The matplotlib Figure of a run (Agg; the caller saves and closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = set(result.dtype.names)
    t = np.asarray(result["time"], dtype=float)
    info = spec.info if spec is not None else {}
    if spec is not None:
        tracks = [tr for tr in spec.tracking if tr.reference in names and tr.output in names]
        extra = [(lab, [s for s in sigs if s[0] in names], unit) for lab, sigs, unit in spec.panels]
        extra = [p for p in extra if p[1]]
        xy = [x for x in spec.xy if x[0] in names and x[1] in names]
        title = spec.title or title
    else:
        tracks, xy = [], []
        groups: dict[str, list[tuple[str, str, str | None]]] = {}
        for n in result.dtype.names[1:]:
            groups.setdefault(n.split(".")[0], []).append((n, _symbol(n), None))
        extra = [(comp, sigs, None) for comp, sigs in list(groups.items())[:8]]
    ncols = max(1, len(tracks))
    zooms = [tr for tr in tracks if tr.zoom]
    rows = (3 + (1 if zooms else 0)) if tracks else 0
    fig_rows = rows + len(extra) + (1 if xy else 0)
    width = max(5.6 * ncols, 9.0) if tracks else 9.0
    fig = plt.figure(figsize=(width, 2.45 * max(fig_rows, 1) + 0.8), layout="constrained")
    grid = fig.add_gridspec(max(fig_rows, 1), max(ncols, len(xy), 1))
    for j, tr in enumerate(tracks):
        r, y = result[tr.reference], result[tr.output]
        unit = _unit_of(tr.output, info, tr.unit)
        what = tr.label or _describe(tr.output, info)
        ax = fig.add_subplot(grid[0, j])
        draw_series(ax, t, y, label="output y", color="tab:blue")
        draw_series(ax, t, r, label="reference r", **REFERENCE_STYLE)
        ax.set_ylabel(with_unit(what, unit))
        robust_limits(ax, [y], keep=[r])
        legend_outside(ax)
        _time_axis(ax, t)
        _compact_ticks(ax)
        ax = fig.add_subplot(grid[1, j])
        if tr.control and tr.control in names:
            u = result[tr.control]
            cunit = _unit_of(tr.control, info, tr.control_unit)
            draw_series(ax, t, u, color="tab:green")
            ax.set_ylabel(with_unit(tr.control_label or "control u", cunit))
            robust_limits(ax, [u])
        else:
            ax.set_ylabel("control u")
            ax.text(0.5, 0.5, "not recorded", transform=ax.transAxes, ha="center", color="0.5")
        _time_axis(ax, t)
        _compact_ticks(ax)
        ax = fig.add_subplot(grid[2, j])
        e = np.asarray(r, dtype=float) - np.asarray(y, dtype=float)
        draw_series(ax, t, e, color="tab:red")
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=1)
        ax.set_ylabel(with_unit("error e = r - y", unit))
        robust_limits(ax, [e])
        _time_axis(ax, t)
        _compact_ticks(ax)
        if tr.zoom:
            sub = grid[3, j].subgridspec(1, len(tr.zoom))
            for k, (z0, z1) in enumerate(tr.zoom):
                ax = fig.add_subplot(sub[0, k])
                m = (t >= z0) & (t <= z1)
                ax.plot(t[m], np.asarray(y)[m], color="tab:blue", lw=1.0, zorder=OUTPUT_ZORDER, label="output y")
                ax.plot(t[m], np.asarray(r)[m], label="reference r", **REFERENCE_STYLE)
                ax.set_ylabel(with_unit(what, unit))
                ax.set_title(f"zoom: {z0:g}-{z1:g} s", fontsize=8)      # same lines as above: no legend
                _time_axis(ax, t[m])
                _compact_ticks(ax)
    for i, (label, sigs, punit) in enumerate(extra):
        ax = fig.add_subplot(grid[rows + i, :])
        units = {_unit_of(n, info, su if su is not None else punit) or "" for n, _, su in sigs}
        refs = {tr.reference for tr in tracks} | (spec.references if spec is not None else set())
        plain = [k for k, (n, _, _) in enumerate(sigs) if n not in refs]
        colour_of = dict(zip(plain, _colours(len(plain))))
        several = sum(n in refs for n, _, _ in sigs) > 1
        for k, (n, sl, _) in enumerate(sigs):
            if n in refs:          # a reference is drawn as one: dashed, on top; black, or with its output's
                style = dict(REFERENCE_STYLE)      # colour (the signal after it) when a panel has several
                if several:
                    after = [j for j in plain if j > k] or plain[-1:]
                    style["color"] = colour_of[after[0]] if after else "black"
                draw_series(ax, t, result[n], label=sl or "reference r", **style)
            else:
                draw_series(ax, t, result[n], label=sl or _describe(n, info), color=colour_of[k], lw=0.9)
        unit = punit if punit is not None else (units.pop() if len(units) == 1 else None)
        ax.set_ylabel(with_unit(label or "value", unit))
        robust_limits(ax, [result[n] for n, _, _ in sigs])
        legend_outside(ax, ncol=min(len(sigs), 6 if len(sigs) <= 6 else math.ceil(len(sigs) / 2)))
        _time_axis(ax, t)
        _compact_ticks(ax)
    for j, (x, yv, lab, xl, yl) in enumerate(xy):
        ax = fig.add_subplot(grid[fig_rows - 1, j])
        xd, yd = np.asarray(result[x], dtype=float), np.asarray(result[yv], dtype=float)
        ax.plot(xd, yd, ".", ms=1.0, color="tab:purple", rasterized=len(xd) > 20000)
        ax.set_xlabel(with_unit(xl or _describe(x, info, 24), _unit_of(x, info)))
        ax.set_ylabel(with_unit(yl or _describe(yv, info, 24), _unit_of(yv, info)))
        ax.set_title(lab, fontsize=9)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(nbins=5, min_n_ticks=4))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.ticklabel_format(axis="both", style="sci", scilimits=(-3, 4), useOffset=False)
        # robust limits on both axes (the start-up transient is a few points far off)
        for data, setter in ((xd, ax.set_xlim), (yd, ax.set_ylim)):
            d = data[np.isfinite(data)]
            if d.size > 10:
                lo, hi = np.quantile(d, CLIP_QUANTILES)
                if (d.max() - d.min()) > CLIP_FACTOR * (hi - lo) > 0:
                    pad = 0.08 * (hi - lo)
                    setter(lo - pad, hi + pad)
    if title:
        fig.suptitle(title, fontsize=11)
    if note:
        fig.supxlabel(note, fontsize=7, color="gray")
    return fig


def plot_result(result: np.ndarray, path: Path, spec: PlotSpec | None = None, title: str = "",
                note: str | None = None) -> Path:
    """Draw the result and write it (atomically) to ``path`` (PNG, or by suffix)."""
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    fig = make_figure(result, spec, title, note)
    try:
        return atomic_savefig(fig, path)
    finally:
        plt.close(fig)
