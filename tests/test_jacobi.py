"""What a Jacobi-only importer (libcosim, ecos) gets: the verdict of every loop and variant (aicosim/jacobi.py).

``aicosim jacobi`` runs every loop of ``ssp/`` and every variant for its whole default run under
Gauss-Seidel and Jacobi and commits the metrics and a verdict (``ssp/jacobi.json``, the table of
``docs/jacobi.md``, the README's list).  Whole runs of all of them take minutes (the full check is
``aicosim jacobi --check``), so the test of each case runs it only for ``test_steps`` base steps:
the shortest of ``aicosim.jacobi.TEST_STEPS`` at which the generator found the whole run's
verdict (None: the whole run, tested when it is at most ``TEST_MAX_STEPS`` long, else skipped and
left to ``--check``).  That length suffices because the generator measured both and they agree;
``--check`` recomputes both and fails when the committed data (and so that length) is stale.
"""
from __future__ import annotations

import math
import re

import pytest
from conftest import ROOT

from aicosim import jacobi
from aicosim.building import ssp_dir

LOOPS = ssp_dir(ROOT)
DATA = jacobi.load(LOOPS)
CASES = jacobi.cases(LOOPS)
ROWS = {(r["loop"], r["variant"]): r for r in (DATA or {}).get("cases", [])}
#: chaotic loops, whose verdict is a draw (docs/jacobi.md): the bound on their rms tracking error under
#: either algorithm.  honn_scalar's HONN-IMC is bang-bang between its input limits +-0.5 on a reference of
#: amplitude 0.5 (rms 0.35 at most); measured, whole run: 0.265 and 0.105 on the machine the committed numbers come from; first steps:
#: 0.0072 and 0.0104 on an AMD EPYC (there 'degraded by 1.46x', on that machine 'better')
DRAWS = {("honn_scalar", None): 0.7}


def test_every_loop_and_variant_has_a_committed_verdict():
    assert DATA is not None, "ssp/jacobi.json is missing: run aicosim jacobi"
    have = set(ROWS)
    want = {(c.loop, c.variant) for c in CASES}
    assert have == want, (f"not in ssp/jacobi.json (run aicosim jacobi): {sorted(want - have, key=str)}; "
                          f"no such loop or variant: {sorted(have - want, key=str)}")
    assert DATA["metric"] == jacobi.METRIC and DATA["same_ratio"] == jacobi.SAME_RATIO
    for r in ROWS.values():
        assert (r["verdict"], r["factor"]) == jacobi.verdict(r), r["loop"]      # the rule, applied to the numbers


def test_the_documents_show_the_committed_data():
    """docs/jacobi.md's table and the README's list are what ssp/jacobi.json renders to."""
    assert jacobi.stale_documents(ROOT, DATA) == []
    doc = (ROOT / "docs" / "jacobi.md").read_text()          # the thresholds the text states are the code's
    assert f"`SAME_RATIO` = {jacobi.SAME_RATIO:g}" in doc and f"`SAME_DIFF` = {100 * jacobi.SAME_DIFF:g} %" in doc
    readme = (ROOT / "README.md").read_text()
    block = readme[readme.index(jacobi.README_BEGIN):readme.index(jacobi.README_END)]
    listed, items = {}, 0
    for line in block.splitlines()[1:]:
        kind = re.match(r"\* \*\*(\w+)\*\*", line).group(1)
        for item in line.split(": ", 1)[1].rstrip(".").split(", "):
            m = re.match(r"`([^`]+)`(?: \(variant `([^`]+)`\))?", item)
            listed[(m.group(1), m.group(2))] = kind
            items += 1
    assert listed == {k: r["verdict"] for k, r in ROWS.items()} and items == len(ROWS)   # each once, as judged


def test_the_verdict_rule():
    def row(pairs, status="ok", diverged=(), gs="ok"):
        return {"jacobi": {"status": status, "diverged": list(diverged)}, "gauss-seidel": {"status": gs},
                "outputs": [{"gauss-seidel": g, "jacobi": j} for g, j in pairs], "signals": []}

    r = jacobi.SAME_RATIO
    assert jacobi.verdict(row([(1.0, r)])) == ("same", None)
    assert jacobi.verdict(row([(1.0, 1.0 / r)])) == ("same", None)
    assert jacobi.verdict(row([(1.0, 2.0), (1.0, 0.1)])) == ("degraded", 2.0)       # the worst output decides
    assert jacobi.verdict(row([(1.0, 1.0), (2.0, 1.0)])) == ("better", 2.0)
    assert jacobi.verdict(row([(1.0, math.nan)]))[0] == "diverges"
    assert jacobi.verdict(row([(1.0, 1.0)], status="failed"))[0] == "diverges"
    assert jacobi.verdict(row([(1.0, 1.0)], diverged=["internal model diverging: ..."]))[0] == "diverges"
    assert jacobi.verdict(row([(None, math.nan)], status="failed", gs="failed")) == ("diverges", None)
    assert jacobi.verdict(row([(None, 1.0)], gs="failed")) == ("better", None)


def _too_long(row: dict) -> bool:
    """No shorter run decides the verdict and the whole run exceeds the CI budget of ``TEST_MAX_STEPS``."""
    return row["test_steps"] is None and row["stop_time"] / row["step_size"] > jacobi.TEST_MAX_STEPS + 0.5


@pytest.fixture(scope="module")
def short_runs(request, project_build):
    """The selected cases, each to its ``test_steps``, both algorithms: on Dask, two workers, as aicosim sweep."""
    selected = [item.callspec.params["case"] for item in request.session.items
                if getattr(item, "originalname", "") == "test_verdict" and item.module.__name__ == __name__]
    by_length: dict = {}
    for c in selected:
        row = ROWS.get((c.loop, c.variant))
        if row is not None and not _too_long(row):
            by_length.setdefault(row["test_steps"], []).append(c)
    out = {}
    for steps, chosen in by_length.items():
        got = jacobi.evaluate(LOOPS, project_build.ssps, chosen, lengths=(steps,), workers=2)[steps]
        out.update({(c.loop, c.variant): r for c, r in zip(chosen, got)})
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.label.replace(" --variant ", "-") for c in CASES])
def test_verdict(case, short_runs):
    """The case's verdict, on a run of its committed test_steps (None: the whole run)."""
    row = ROWS.get((case.loop, case.variant))
    if row is None:
        pytest.fail(f"{case.label}: no verdict in ssp/jacobi.json; run aicosim jacobi")
    if _too_long(row):
        pytest.skip(f"{case.label}: only the whole run ({row['stop_time'] / row['step_size']:.0f} steps) decides "
                    f"its verdict; aicosim jacobi --check checks it")
    got = short_runs[(case.loop, case.variant)]
    if (case.loop, case.variant) in DRAWS:
        # a chaotic loop: its tracking error under either algorithm is a draw that rounding changes
        # (docs/jacobi.md), so only what holds for every draw is asserted: both runs finish, neither
        # diverges, and both errors stay below what the loop's input limits allow
        for algorithm in ("gauss-seidel", "jacobi"):
            assert got[algorithm]["status"] == "ok" and not got[algorithm]["diverged"], got[algorithm]
        assert all(0.0 < o[a] < DRAWS[(case.loop, case.variant)] for o in got["outputs"]
                   for a in ("gauss-seidel", "jacobi")), got["outputs"]
        return
    # the divergence bounds trip under Gauss-Seidel exactly where the whole run says (robot_uimc_load, whose
    # HONN models diverge in the paper's loop too); a Gauss-Seidel run stops only where the paper's case diverges
    assert bool(got["gauss-seidel"]["diverged"]) == bool(row["gauss-seidel"]["diverged"]), got["gauss-seidel"]
    assert got["gauss-seidel"]["status"] == row["gauss-seidel"]["status"], got["gauss-seidel"]
    assert got["verdict"] == row["verdict"], (got["text"], got["outputs"], got["signals"], got["jacobi"])


def test_info_prints_the_loops_rows(capsys, project_build):
    from aicosim.cli import main

    assert main(["info", "honn_hammerstein"]) == 0
    out = capsys.readouterr().out.splitlines()
    for r in jacobi.rows_of(DATA, "honn_hammerstein"):
        head = "    default" if r["variant"] is None else f"    variant {r['variant']}"
        assert f"{head}: {r['text']}" in out, out
        o = r["outputs"][0]
        assert f"      {o['output']}: Gauss-Seidel {jacobi._num(o['gauss-seidel'])}, Jacobi {jacobi._num(o['jacobi'])}" in out
    assert sum("Jacobi run: honn: t=" in line and "internal model diverging: y_M" in line for line in out) == 2
