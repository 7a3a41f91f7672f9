"""Plot properties that can fail, checked on the matplotlib objects (not on pixels).

A synthetic run (no FMU needed): a reference, a noisy output with a start-up spike, a control, eleven
inverse taps and an XY pair, with the units an SSP's FMUs would declare.
"""
from __future__ import annotations

import re

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from aicosim.plotting import (ENVELOPE_ABOVE, PlotSpec, Tracking, make_figure, pretty_unit,  # noqa: E402
                              read_plot_spec, with_unit)

N_TAPS = 11


def _run(n: int = 4001, spike: float = 50.0, seed: int = 3):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 200.0, n)
    r = 1.5 * np.sin(2 * np.pi * t / 100) + 0.5 * np.sin(2 * np.pi * t / 20)
    y = r + 0.1 * rng.uniform(-1, 1, n)
    y[:3] = [0.0, -spike, spike / 2]                      # the t = 0 spike of lnt_ex2_map
    u = 0.2 * np.gradient(r, t) + 0.01 * rng.standard_normal(n)
    names = ["time", "ref.y", "plant.y", "ctl.u", "ctl.e_C", "ctl.e_E"] + [f"ctl.q[{i}]" for i in range(1, N_TAPS + 1)]
    res = np.zeros(n, dtype=[(c, float) for c in names])
    res["time"], res["ref.y"], res["plant.y"], res["ctl.u"] = t, r, y, u
    res["ctl.e_C"], res["ctl.e_E"] = r - y, -0.6 * (r - y)
    for i in range(1, N_TAPS + 1):
        res[f"ctl.q[{i}]"] = np.tanh(t / (10 * i)) / i
    return res


def _spec():
    info = {"ref.y": ("1", "reference value r(t)"), "plant.y": ("rad", "arm angle"),
            "ctl.u": ("N.m", "control input u(k) = u_C(k), held over the sample"),
            "ctl.e_C": ("rad", "NNC error e_C = r - y of the step just taken"),
            "ctl.e_E": ("N.m", "NNE error e_E")}
    info.update({f"ctl.q[{i}]": ("1", f"inverse tap q_(i-1) of Q(q) (element {i})") for i in range(1, N_TAPS + 1)})
    return PlotSpec(title="synthetic", tracking=[Tracking("ref.y", "plant.y", "ctl.u", label="arm angle",
                                                          zoom=[(0.0, 20.0), (180.0, 200.0)])],
                    panels=[("inverse taps", [(f"ctl.q[{i}]", f"q{i - 1}", None) for i in range(1, N_TAPS + 1)],
                             None)],
                    xy=[("ctl.e_E", "ctl.e_C", "e_C against e_E", "", "")], info=info)


@pytest.fixture(scope="module")
def fig():
    import matplotlib.pyplot as plt

    f = make_figure(_run(), _spec())
    f.canvas.draw()
    yield f
    plt.close(f)


def _tracking_axes(fig):
    return [ax for ax in fig.axes if any(line.get_label() == "reference r" for line in ax.get_lines())]


def test_reference_is_dashed_black_and_drawn_over_the_output(fig):
    axes = [ax for ax in fig.axes if any(line.get_linestyle() == "--" for line in ax.get_lines())]
    assert len(axes) == 3                         # the tracking panel and the two zoom windows
    for ax in axes:
        ref = next(line for line in ax.get_lines() if line.get_linestyle() == "--")
        out = next(line for line in ax.get_lines() if line.get_label() == "output y")
        assert ref.get_linestyle() == "--"
        assert matplotlib.colors.to_hex(ref.get_color()) == "#000000"
        assert ref.get_zorder() > out.get_zorder()
        # nothing else of the output (its envelope) is drawn above the reference
        assert all(c.get_zorder() < ref.get_zorder() for c in ax.collections)


def test_every_axis_is_labelled_with_units_and_no_dimensionless_one(fig):
    labels = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
    assert all(x and y for x, y in labels), labels
    text = " | ".join(x + " " + y for x, y in labels)
    assert "(1)" not in text
    time_axes = [ax for ax in fig.axes if ax.get_xlabel() == "time (s)"]
    assert len(time_axes) == len(fig.axes) - 1            # all but the XY panel (measured: 6 of 7)
    by_y = [ax.get_ylabel() for ax in fig.axes]
    assert "arm angle (rad)" in by_y                      # the output's unit from its FMU
    assert "control u (N m)" in by_y                      # 'N.m' written as a unit is written
    assert "error e = r - y (rad)" in by_y
    assert "inverse taps" in by_y                         # dimensionless: no unit at all
    xy = fig.axes[-1]
    assert xy.get_xlabel() == "NNE error e_E (N m)" and xy.get_ylabel().endswith("(rad)")


def test_no_raw_component_variable_names_in_labels_or_legends(fig):
    texts = [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]
    texts += [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    raw = [s for s in texts if re.search(r"\b(ref|plant|ctl)\.\w", s)]
    assert not raw, raw


def test_legends_are_outside_the_data(fig):
    renderer = fig.canvas.get_renderer()
    legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 2          # the tracking panel and the taps (zoom windows share the first's)
    for ax, leg in legends:
        lb, ab = leg.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert lb.y0 >= ab.y1 - 1.0, (ax.get_ylabel(), lb, ab)        # above the axes box


def test_lines_of_a_panel_have_distinct_colours(fig):
    taps = next(ax for ax in fig.axes if ax.get_ylabel() == "inverse taps")
    colours = [matplotlib.colors.to_hex(line.get_color()) for line in taps.get_lines()]
    assert len(colours) == N_TAPS and len(set(colours)) == N_TAPS, colours     # q0 and q10 differ


def test_a_start_up_spike_does_not_set_the_scale_and_the_reference_is_never_cut(fig):
    ax = _tracking_axes(fig)[0]
    lo, hi = ax.get_ylim()
    # the data span [-50, 25] (spike); the bulk spans [-2.1, 2.1]: the axis shows the bulk
    assert hi < 5.0 and lo > -5.0, (lo, hi)
    run = _run()
    assert lo <= run["ref.y"].min() and hi >= run["ref.y"].max()
    assert any("clipped" in t.get_text() for t in ax.texts)        # and says it clips


def test_without_a_spike_the_limits_are_not_clipped():
    import matplotlib.pyplot as plt

    f = make_figure(_run(spike=0.5), _spec())
    try:
        ax = _tracking_axes(f)[0]
        run = _run(spike=0.5)
        lo, hi = ax.get_ylim()
        assert lo <= run["plant.y"].min() and hi >= run["plant.y"].max()
        assert not any("clipped" in t.get_text() for t in ax.texts)
    finally:
        plt.close(f)


def test_a_dense_series_is_drawn_as_an_envelope_with_few_points():
    import matplotlib.pyplot as plt

    n = 4 * ENVELOPE_ABOVE
    f = make_figure(_run(n=n), _spec())
    try:
        ax = _tracking_axes(f)[0]
        out = next(line for line in ax.get_lines() if line.get_label() == "output y")
        assert len(out.get_xdata()) <= 2000 < n                 # measured: 1200 bins for 80 000 samples
        band = ax.collections[0].get_paths()[0].vertices[:, 1]
        run = _run(n=n)
        assert band.max() == pytest.approx(run["plant.y"].max())   # the envelope keeps the extremes
    finally:
        plt.close(f)


def test_units_are_written_as_units():
    assert pretty_unit("N.m") == "N m" and pretty_unit("rad/s2") == "rad/s\u00b2" and pretty_unit("1") == ""
    assert with_unit("speed", "rad/s") == "speed (rad/s)"
    assert with_unit("D/A command (V)", "V") == "D/A command (V)"         # no second unit


def test_every_loop_annotation_names_recorded_signals_and_has_units_from_the_fmus(project_build, tmp_path):
    """Each loop's plot annotation (read from its built .ssp, as `aicosim run --plot` does) refers only to
    connectors of the SSD, and its tracking outputs get a unit or are dimensionless on purpose."""
    import zipfile

    from lxml import etree

    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    checked = 0
    for name, ssp in sorted(project_build.ssps.items()):
        d = tmp_path / name
        with zipfile.ZipFile(ssp) as z:
            z.extractall(d)
        spec = read_plot_spec(d / "SystemStructure.ssd")
        assert spec is not None, name
        root = etree.parse(str(d / "SystemStructure.ssd")).getroot()
        connectors = {f"{c.get('name')}.{k.get('name')}" for c in root.iterfind(".//ssd:Component", ns)
                      for k in c.iterfind("ssd:Connectors/ssd:Connector", ns)}
        used = [n for tr in spec.tracking for n in (tr.reference, tr.output, tr.control) if n]
        used += [s[0] for _, sigs, _ in spec.panels for s in sigs] + [n for x in spec.xy for n in x[:2]]
        assert set(used) <= connectors, (name, sorted(set(used) - connectors))
        assert len(spec.info) >= len(connectors), name         # every FMU beside the SSD was read
        checked += 1
    assert checked == len(project_build.ssps) >= 28
