"""The command line says what it does: version, pipes, suggestions, help, quiet, warnings, recording interval."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aicosim.cli import main

ROOT = Path(__file__).resolve().parent.parent


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return code, out, err


def test_list_that_finds_no_loops_is_an_error_naming_the_folder(capsys, monkeypatch, tmp_path):
    import aicosim.building

    monkeypatch.setattr(aicosim.building, "ssp_dir", lambda root: tmp_path / "ssp")
    code, out, err = run_cli(capsys, "list")
    assert (code, out) == (2, "")
    assert f"no loops found: {tmp_path / 'ssp'}" in err and "does not exist" in err
    (tmp_path / "ssp").mkdir()
    code, out, err = run_cli(capsys, "list")
    assert code == 2 and "no folder in it has one" in err


def test_build_folders_of_a_checkout_and_of_an_installed_layout(tmp_path, monkeypatch):
    from aicosim.building import build_dir, cache_dir, default_packages, is_installed, project_root, ssp_dir

    root = project_root()
    assert root == ROOT and not is_installed(root)
    assert (build_dir(root), ssp_dir(root)) == (ROOT / "fmus", ROOT / "ssp")
    assert default_packages(root) == {"aicosim": ROOT / "aicosim", "aicosim.controllers": ROOT / "controllers",
                                      "aicosim.plants": ROOT / "plants"}
    site = tmp_path / "site"
    for sub in ("controllers", "plants", "ssp"):
        (site / "aicosim" / sub).mkdir(parents=True)
    monkeypatch.setenv("AICOSIM_CACHE", str(tmp_path / "cache"))
    assert is_installed(site)
    assert (build_dir(site), ssp_dir(site)) == (tmp_path / "cache", site / "aicosim" / "ssp")
    assert default_packages(site)["aicosim.plants"] == site / "aicosim" / "plants"
    monkeypatch.delenv("AICOSIM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "aicosim" / "build"


# ------------------------------------------------------------------ part 4: the command line
def test_version(capsys):
    import aicosim

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith(f"aicosim {aicosim.__version__} (Python ")


def test_a_closed_stdout_is_not_an_error(tmp_path):
    """``aicosim list | head -1``: the reader is gone before we write (read end closed first)."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-c", "from aicosim.cli import console_main; console_main()", "list"],
                           stdout=w, stderr=subprocess.PIPE, text=True, timeout=120, cwd=tmp_path)
    finally:
        os.close(w)
    assert (p.returncode, p.stderr) == (0, "")


def test_unknown_loop_names_close_matches_and_the_list_command(capsys):
    code, _, err = run_cli(capsys, "run", "lnt_ex2_mpa")
    assert code == 2
    assert "did you mean lnt_ex2_map" in err and "'aicosim list' shows the loops" in err
    code, _, err = run_cli(capsys, "info", "qqqq")
    assert code == 2 and "did you mean" not in err and "'aicosim list'" in err


def test_loop_arguments_and_quiet_flags_have_help():
    from aicosim.cli import _parser

    sub = next(a for a in _parser()._actions if a.dest == "command")
    helps = {(name, a.dest): a.help for name, p in sub.choices.items() for a in p._actions}
    for name in ("run", "sweep", "export"):
        assert "aicosim list" in helps[(name, "loop")], name
    assert "aicosim list" in helps[("info", "path")]
    for name in ("run", "sweep"):
        assert helps[(name, "quiet")] and helps[(name, "record_every")], name


def test_warnings_name_the_instance_once(capsys, test_build, tmp_path):
    # the walk warns once when |x[1]| > 50; a steep ramp drives it there at t = 0.61 s (measured)
    code, out, err = run_cli(capsys, "run", test_build.ssps["walk"], "--set", "ramp.slope=10",
                             "-o", tmp_path / "w.csv", "-q")
    assert code == 0 and out == ""
    lines = [line for line in err.splitlines() if "walk is large" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith("aicosim: warning: walk: t=") and "[walk]" not in lines[0], lines[0]


def test_sweep_quiet_prints_nothing_and_warnings_say_which_run(capsys, test_build, tmp_path):
    out_csv = tmp_path / "s.csv"
    code, out, err = run_cli(capsys, "sweep", test_build.ssps["walk"], "--vary", "ramp.slope=0.1,10",
                             "--reference", "ramp.y", "--output-signal", "walk.x[1]", "--workers", "1",
                             "-o", out_csv, "-q")
    assert code == 0
    assert out == ""                                   # no table, no summary
    assert out_csv.read_text().count("\n") == 3        # header + 2 rows
    lines = [line for line in err.splitlines() if "walk is large" in line]
    # only the steep run warns, and the line says which run it is
    assert len(lines) == 1 and lines[0].startswith("aicosim: run 1 (ramp.slope=10): warning: walk: t="), err


def _lines(path):
    return Path(path).read_text().splitlines()


def test_record_every_keeps_every_nth_row_bit_identical(capsys, test_build, tmp_path):
    from aicosim.stepping import simulate

    ssp = test_build.ssps["walk"]          # 200 steps of 0.01 s: rows 0..200
    full = simulate(ssp)
    for n in (1, 7, 200, 500):
        part = simulate(ssp, record_every=n)
        assert part.dtype == full.dtype
        assert part.tobytes() == full[::n].tobytes(), n             # same times, same bits
    assert len(simulate(ssp, record_every=7)) == 29                  # ticks 0, 7, ..., 196
    # the CLI: the CSV with --record-every 7 holds exactly every 7th data line of the full CSV
    code, _, _ = run_cli(capsys, "run", ssp, "-o", tmp_path / "full.csv", "-q")
    code2, _, _ = run_cli(capsys, "run", ssp, "-o", tmp_path / "seven.csv", "-q", "--record-every", "7")
    assert code == code2 == 0
    full_lines, seven = _lines(tmp_path / "full.csv"), _lines(tmp_path / "seven.csv")
    assert seven[0] == full_lines[0] and seven[1:] == full_lines[1:][::7]
    for bad in ("0", "-3", "2.5", "x"):
        with pytest.raises(SystemExit) as e:
            main(["run", str(ssp), "--record-every", bad])
        assert e.value.code == 2
        assert "whole number of steps >= 1" in capsys.readouterr().err


def test_record_every_in_a_sweep_computes_the_metric_on_those_rows(capsys, test_build, tmp_path):
    from aicosim.metrics import compute
    from aicosim.stepping import simulate

    out_csv = tmp_path / "s.csv"
    code, _, _ = run_cli(capsys, "sweep", test_build.ssps["walk"], "--vary", "walk.sigma=0.5",
                         "--reference", "ramp.y", "--output-signal", "walk.x[2]", "--metric", "rms",
                         "--record-every", "10", "--workers", "1", "-o", out_csv, "-q")
    assert code == 0
    row = _lines(out_csv)[1].split(",")
    expect = compute(simulate(test_build.ssps["walk"], overrides=["walk.sigma=0.5"])[::10], "rms",
                     "ramp.y", "walk.x[2]")
    assert float(row[-1]) == expect


def test_building_before_a_run_is_shown_on_stderr_unless_quiet(capsys, monkeypatch, tmp_path):
    import aicosim.building

    monkeypatch.setattr(aicosim.building, "build_dir", lambda root: tmp_path / "cache")
    code, out, err = run_cli(capsys, "run", "lnt_ex2_map", "--stop-time", "0.01", "-o", tmp_path / "a.csv")
    assert code == 0
    lines = err.splitlines()
    assert lines[0] == (f"aicosim: building the FMUs and the SSP of lnt_ex2_map into {tmp_path / 'cache'} "
                        "(sources changed or not built yet)")
    assert sorted(line.strip() for line in lines[1:5]) == [
        "aicosim:   LNTController.fmu", "aicosim:   NoisyNonlinearMap.fmu", "aicosim:   SineSource.fmu",
        "aicosim:   lnt_ex2_map.ssp"]
    assert lines[5].startswith("aicosim: built 4 artefacts in ")
    # up to date: nothing is said
    code, out, err = run_cli(capsys, "run", "lnt_ex2_map", "--stop-time", "0.01", "-o", tmp_path / "b.csv")
    assert code == 0 and "building" not in err
    # -q: built silently
    (tmp_path / "cache" / "SineSource.fmu").unlink()
    code, out, err = run_cli(capsys, "run", "lnt_ex2_map", "--stop-time", "0.01", "-o", tmp_path / "c.csv", "-q")
    assert (code, out, err) == (0, "", "")
    assert (tmp_path / "cache" / "SineSource.fmu").is_file()


def test_an_unwritable_cache_is_a_clear_error(capsys, monkeypatch, tmp_path):
    import aicosim.building

    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(aicosim.building, "build_dir", lambda root: blocker / "cache")   # under a file
    code, out, err = run_cli(capsys, "run", "lnt_ex2_map", "--stop-time", "0.01", "-o", tmp_path / "a.csv")
    assert code == 2
    assert f"cannot write the build folder {blocker / 'cache'}" in err and "$AICOSIM_CACHE" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_docs_outside_a_checkout_says_so(capsys, monkeypatch, tmp_path):
    import aicosim.building

    monkeypatch.setattr(aicosim.building, "project_root", lambda: tmp_path)
    code, out, err = run_cli(capsys, "docs", "--check")
    assert code == 2 and f"{tmp_path / 'docs' / 'using-the-fmus.md'}: no such file" in err
    assert list(tmp_path.iterdir()) == []
