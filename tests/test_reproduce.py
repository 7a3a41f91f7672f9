"""``aicosim reproduce``: the marker machinery of docs/reproduction.md, and ``--check`` on the fast subset.

The fast subset (experiments declared ``fast=True``) runs once, in-process, in about 35 s on this
machine; the whole check is ``aicosim reproduce --check`` (benchmarks/reproduce_all.py).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from aicosim import reproducing as R
from aicosim.cli import main

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "reproduction.md"

HEAD = "## Paper\n\n| # | claim | paper | ours | reproduced |\n|---|---|---|---|---|\n"


def _declared():
    return {"lnt.r1.y_sys": ".4f", "lnt.r9.core1": ".1e", "lnt.r12.rows": "d"}


def test_fill_rewrites_only_the_marked_values_and_keeps_the_prose():
    text = HEAD + "| 1 | step | 0.25 | <!--n:lnt.r1.y_sys-->0.2500<!--/n--> rad, <!--g-->T = 1 ms<!--/g--> | yes |\n"
    new, changes = R.fill(text, {"lnt.r1.y_sys": 0.250644}, _declared())
    assert new == text.replace("0.2500<", "0.2506<")
    assert changes == ["line 5: lnt.r1.y_sys: 0.2500 -> 0.2506"]
    assert R.compare(new, {"lnt.r1.y_sys": 0.250644}, _declared()) == []


def test_a_tampered_number_fails_naming_section_row_and_number():
    text = HEAD + ("| 1 | Fig. 6(b) step | 0.25 | <!--n:lnt.r1.y_sys-->0.2507<!--/n--> | yes |\n"
                   "| 9 | finding 2 | -- | <!--n:lnt.r9.core1-->1.2e-13<!--/n--> | yes |\n")
    probs = R.compare(text, {"lnt.r1.y_sys": 0.250644, "lnt.r9.core1": 1.2458e-13}, _declared())
    assert [str(p) for p in probs] == [
        "docs/reproduction.md:5: Paper, row 1 (Fig. 6(b) step): lnt.r1.y_sys: committed 0.2507, regenerated 0.2506"]


@pytest.mark.parametrize("committed,value,spec,ok", [
    ("0.2506", 0.250644, ".4f", True),
    ("0.2506", 0.25064999, ".4f", True),        # half a unit of the last digit: inside
    ("0.2506", 0.25066, ".4f", False),          # prints 0.2507
    ("0.2507", 0.250644, ".4f", False),
    ("1.2e-13", 1.2458e-13, ".1e", True),
    ("1.2e-13", 1.26e-13, ".1e", False),        # prints 1.3e-13
    ("20549", 20549, "d", True),
    ("20549", 20550, "d", False),
    ("0.000167", 0.00016666, ".3g", True),
    ("45", 44.5183, ".0f", True),
    ("45", 45.6, ".0f", False),
])
def test_precision_rule_is_half_a_unit_of_the_last_printed_digit(committed, value, spec, ok):
    assert R.within_precision(committed, value, spec) is ok


def test_a_cpu_dependent_number_that_changed_is_listed_apart_and_does_not_fail():
    """``~`` numbers (rounding residuals, draws of chaotic runs) vary with the CPU's kernels: --check lists
    them apart; an exact number beside it still fails, and both are filled alike."""
    text = (HEAD + "| 1 | step | 0.25 | <!--n:lnt.r1.y_sys-->0.2500<!--/n--> rad, residual "
            "<!--n:lnt.r9.core1-->2.6e-13<!--/n--> | yes |\n")
    declared = {"lnt.r1.y_sys": ".4f", "lnt.r9.core1": "~.1e"}
    values = {"lnt.r1.y_sys": 0.2506, "lnt.r9.core1": 3.14e-13}
    assert [p.message for p in R.compare(text, values, declared)] == [
        "lnt.r1.y_sys: committed 0.2500, regenerated 0.2506"]
    assert [p.message for p in R.compare(text, values, declared, varying=True)] == [
        "lnt.r9.core1: committed 2.6e-13, regenerated 3.1e-13"]
    assert R.compare(text, {"lnt.r1.y_sys": 0.25, "lnt.r9.core1": 2.6e-13}, declared, varying=True) == []
    new, changes = R.fill(text, values, declared)
    assert "<!--n:lnt.r9.core1-->3.1e-13<!--/n-->" in new and len(changes) == 2


def test_every_number_below_1e_9_is_declared_cpu_dependent():
    """A rounding residual depends on the CPU's kernels: each committed value below 1e-9 is a ``~`` number."""
    declared = R.declared_numbers()
    exact = [m.name for m in R.parse_document(DOC.read_text())[0]
             if re.fullmatch(r"-?[0-9.]+(e-?[0-9]+)?", m.text) and 0 < abs(float(m.text)) < 1e-9
             and not declared[m.name].startswith(R.VARIES)]
    assert exact == []


def test_an_unknown_marker_name_is_an_error():
    text = HEAD + "| 1 | step | 0.25 | <!--n:lnt.r1.y_sis-->0.2506<!--/n--> | yes |\n"
    probs = R.lint(text, _declared())
    assert len(probs) == 1 and "'lnt.r1.y_sis': no experiment produces this number" in str(probs[0])
    assert "row 1 (step)" in str(probs[0])


def test_a_converted_row_may_not_keep_bare_numbers_in_ours():
    ok = ("<!--n:lnt.r1.y_sys-->0.2506<!--/n--> (eq. (17), Ex. 1, Fig. 6(b), ordering 1, rows 8-10; w1, e_C(k-1), "
          "x^2; `test_x` asserts `< 1e-10`; <!--g-->T = 1 ms<!--/g-->)")
    assert R.bare_numbers(ok) == []
    bad = HEAD + "| 1 | step | 0.25 | <!--n:lnt.r1.y_sys-->0.2506<!--/n--> rad, rise 0.74 s | yes |\n"
    probs = R.lint(bad, _declared())
    assert len(probs) == 1 and "numbers in 'ours' without a marker: 0.74" in str(probs[0])
    # a row without any marker is not converted: listed, not an error
    plain = HEAD + "| 2 | other | 1 | 0.5 rad | yes |\n"
    assert R.lint(plain, _declared()) == []
    assert [r.label for r in R.unconverted_rows(plain)] == ["row 2 (other)"]


def test_unescaped_pipe_in_a_converted_row_is_reported():
    text = HEAD + "| 1 | step | 0.25 | max |u| <!--n:lnt.r1.y_sys-->0.2506<!--/n--> | yes |\n"
    probs = R.lint(text, _declared())
    assert len(probs) == 1 and "7 cells under a header of 5" in str(probs[0])


def test_the_committed_document_has_no_marker_problem():
    """Every marker of docs/reproduction.md names a declared number; converted rows carry no bare numbers."""
    assert [str(p) for p in R.lint(DOC.read_text(), R.declared_numbers())] == []


def test_every_declared_number_is_shown_in_the_document():
    assert R.missing_markers(DOC.read_text(), list(R.load_registry().values())) == []


@pytest.fixture(scope="module")
def fast_values(project_build):
    """Every fast experiment, run once in this process (about 35 s on this machine)."""
    chosen = R.select([], fast=True)
    results = R.run_all(chosen, figures=None, workers=1, progress=False)
    errors = [r["error"] for r in results.values() if "error" in r]
    assert errors == []
    values = {}
    for r in results.values():
        values.update(r["values"])
    return chosen, values


def test_the_fast_subset_reproduces_every_committed_number(fast_values):
    """CI's ``aicosim reproduce --check --fast``: each number of the fast experiments as committed."""
    chosen, values = fast_values
    assert {e.paper for e in chosen} >= {"lnt", "honn", "lffc", "imc"}
    assert len(values) >= 60
    assert [str(p) for p in R.compare(DOC.read_text(), values, R.declared_numbers())] == []


def test_a_tampered_number_in_the_document_is_named_with_its_row(fast_values):
    _, values = fast_values
    text = DOC.read_text()
    marked = "<!--n:lnt.r1.rise0595-->0.740<!--/n-->"
    assert marked in text
    bad = text.replace(marked, "<!--n:lnt.r1.rise0595-->0.744<!--/n-->")
    line = text[:text.index(marked)].count("\n") + 1
    probs = [str(p) for p in R.compare(bad, values, R.declared_numbers())]
    assert probs == [f"docs/reproduction.md:{line}: Aftab & Shafiq 2015 (LNT): simulation examples, row 1 "
                     "(Fig. 6(b), eq. (17): stabilised arm, unit step:...): lnt.r1.rise0595: committed 0.744, "
                     "regenerated 0.740"]


def test_cli_check_fails_on_a_tampered_copy_and_writes_nothing(tmp_path, capsys, project_build, monkeypatch):
    """``aicosim reproduce --check lnt.open_loop --doc COPY``: exit 1 naming the row; no file written or left."""
    import tempfile

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    doc = tmp_path / "reproduction.md"
    text = DOC.read_text()
    doc.write_text(text.replace("<!--n:lnt.r3.dc-->3.6426<!--/n-->", "<!--n:lnt.r3.dc-->3.6427<!--/n-->"))
    before = doc.read_text()
    rc = main(["reproduce", "--check", "lnt.open_loop", "--workers", "1", "-q", "--doc", str(doc)])
    err = capsys.readouterr().err
    assert rc == 1
    assert "row 3 (Fig. 12, eq. (17), Ex. 2: DC gain" in err and "lnt.r3.dc: committed 3.6427, regenerated 3.6426" in err
    assert err.count("committed") == 1
    assert doc.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reproduction.md"]     # no temporary files left


def test_reproduce_fills_a_copy_and_keeps_the_prose(tmp_path, capsys, project_build, monkeypatch):
    """``aicosim reproduce lnt.closed_form --doc COPY`` rewrites the tampered value, nothing else."""
    doc = tmp_path / "reproduction.md"
    text = DOC.read_text()
    marked = "<!--n:lnt.r9.samples-->3000<!--/n-->"
    assert marked in text
    doc.write_text(text.replace(marked, "<!--n:lnt.r9.samples-->3001<!--/n-->"))
    monkeypatch.setattr(R, "run_all", lambda chosen, **kw: {"lnt.closed_form": {
        "values": {n: 3000 if n == "lnt.r9.samples" else float(t) for n, t in
                   ((m.name, m.text) for m in R.parse_document(text)[0]) if n.startswith("lnt.r9.")}, "wall": 1.0}})
    assert main(["reproduce", "lnt.closed_form", "-q", "--doc", str(doc)]) == 0
    assert doc.read_text() == text
    assert "lnt.r9.samples: 3001 -> 3000" in capsys.readouterr().out


def test_unknown_paper_is_a_user_error(capsys):
    assert main(["reproduce", "--check", "nosuchpaper"]) == 2
    assert "no paper or experiment 'nosuchpaper'" in capsys.readouterr().err


def test_doc_copy_draws_its_figures_beside_the_copy_or_into_figures_dir(tmp_path, monkeypatch):
    """``--doc COPY`` must not redraw docs/figures: figures go to COPY's folder/figures, or ``--figures DIR``."""
    doc = tmp_path / "reproduction.md"
    doc.write_text(DOC.read_text())
    seen = []
    monkeypatch.setattr(R, "run_all", lambda chosen, figures, **kw: seen.append(figures) or {
        e.name: {"error": "not run"} for e in chosen})
    assert main(["reproduce", "lnt.closed_form", "-q", "--doc", str(doc)]) == 1
    assert main(["reproduce", "lnt.closed_form", "-q", "--doc", str(doc), "--figures", str(tmp_path / "f")]) == 1
    assert seen == [tmp_path / "figures", tmp_path / "f"]
    assert (tmp_path / "figures").is_dir() and (tmp_path / "f").is_dir()


def test_an_experiment_works_in_a_private_folder_that_the_next_run_cleans_when_killed(tmp_path, monkeypatch):
    """Experiments get ``aicosim_reproduce.<pid>.*`` (aicosim.safety); a SIGKILLed worker's folder goes next time."""
    import os
    import re
    import signal
    import subprocess
    import sys
    import tempfile

    from aicosim.safety import clean_stale

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    seen = {}

    def probe(ctx):
        seen["tmp"] = ctx.tmp
        return {"lnt.probe.x": 1.0 if ctx.tmp.is_dir() else 0.0}

    monkeypatch.setitem(R.REGISTRY, "lnt.probe", R.Experiment("lnt.probe", "lnt", probe, {"lnt.probe.x": ".1f"}))
    assert R.run_experiment("lnt.probe", {}, {}, None)["values"] == {"lnt.probe.x": 1.0}
    assert re.fullmatch(rf"aicosim_reproduce\.{os.getpid()}\.\w+", seen["tmp"].name)
    assert seen["tmp"].parent == tmp_path and not seen["tmp"].exists()
    # a worker killed inside an experiment leaves its folder; the next aicosim process removes it
    code = ("import os, sys, tempfile; tempfile.tempdir = sys.argv[1]; from aicosim.safety import private_dir; "
            "d = private_dir('reproduce'); print(d.path, flush=True); os.kill(os.getpid(), 9)")
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == -signal.SIGKILL
    left = Path(p.stdout.strip())
    assert left.is_dir() and left.parent == tmp_path
    assert clean_stale(tmp_path, force=True) == [left] and not left.exists()
