"""Sweeps on Dask: rows equal single runs, failures are rows, reruns are identical."""
from __future__ import annotations

import csv
import math

import pytest
from fmpy.util import read_csv

from aicosim.cli import main
from aicosim.metrics import compute
from aicosim.ssdwrite import Comp


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def walk_sweep(test_build, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "walk.csv"
    code = main(["sweep", str(test_build.ssps["walk"]), "--vary", "walk.sigma=0.2,0.8", "--seeds", "2",
                 "--metric", "rms", "--metric", "max:last-half", "--reference", "ramp.y",
                 "--output-signal", "walk.x[2]", "--workers", "2", "-o", str(out), "-q"])
    assert code == 0
    return out


def test_sweep_rows_equal_the_same_runs_one_by_one(walk_sweep, test_build, tmp_path, capsys):
    rows = _rows(walk_sweep)
    assert [r["run"] for r in rows] == ["0", "1", "2", "3"]
    assert {r["walk.sigma"] for r in rows} == {"0.2", "0.8"}
    assert rows[0]["walk.seed"] == rows[2]["walk.seed"] != rows[1]["walk.seed"]   # seeds per seed index
    for r in rows:
        assert r["status"] == "ok"
        csv_path = tmp_path / f"run{r['run']}.csv"
        code = main(["run", str(test_build.ssps["walk"]), "--set", f"walk.sigma={r['walk.sigma']}",
                     "--set", f"walk.seed={r['walk.seed']}", "-o", str(csv_path), "-q"])
        assert code == 0
        res = read_csv(str(csv_path))
        assert float(r["rms"]) == compute(res, "rms", "ramp.y", "walk.x[2]")
        assert float(r["max:last-half"]) == compute(res, "max:last-half", "ramp.y", "walk.x[2]")
    capsys.readouterr()


def test_rerun_gives_identical_rows(walk_sweep, test_build, tmp_path):
    again = tmp_path / "again.csv"
    code = main(["sweep", str(test_build.ssps["walk"]), "--vary", "walk.sigma=0.2,0.8", "--seeds", "2",
                 "--metric", "rms", "--metric", "max:last-half", "--reference", "ramp.y",
                 "--output-signal", "walk.x[2]", "--workers", "1", "-o", str(again), "-q"])
    assert code == 0
    assert again.read_text() == walk_sweep.read_text()


def test_a_diverging_point_is_a_failed_row_and_the_others_complete(loop_dir, tmp_path, capsys):
    folder = loop_dir("nansweep", [Comp("ramp", "TestRamp", [], ["y"], {"fault_time": 0.5}),
                                   Comp("gain", "TestGain", ["u"], ["y"])], [("ramp.y", "gain.u")])
    from aicosim.building import build_ssp

    ssp, _ = build_ssp(folder, folder / "resources", tmp_path)
    out = tmp_path / "nan.csv"
    code = main(["sweep", str(ssp), "--vary", "ramp.fault=0,1,0", "--vary", "gain.k=1.0,2.0",
                 "--metric", "mse", "--reference", "ramp.y", "--output-signal", "gain.y",
                 "--workers", "2", "-o", str(out), "--plot", str(tmp_path / "nan.png")])   # not -q: the summary
    assert code == 0
    rows = _rows(out)
    assert len(rows) == 6
    failed = [r for r in rows if r["status"] == "failed"]
    assert [(r["ramp.fault"], r["gain.k"]) for r in failed] == [("1", "1.0"), ("1", "2.0")]
    for r in failed:
        assert "ramp.y became nan at t = 0.5 s" in r["error"] and float(r["fail_time"]) == 0.5
        assert r["mse"] == ""
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 4 and all(math.isfinite(float(r["mse"])) for r in ok)
    # gain k = 1 tracks the ramp with one sample of lag: e = 0.01 per sample except at t = 0
    assert float(ok[0]["mse"]) == pytest.approx(1e-4 * 100 / 101, rel=1e-9)
    assert (tmp_path / "nan.png").stat().st_size > 5000
    assert "2 failed" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--vary", "walk.sigma"], "expected comp.var=v1,v2"),
    (["--vary", "walk.nope=1,2"], "has no variable 'nope'"),
    (["--metric", "rmsx"], "unknown metric 'rmsx'"),
])
def test_bad_sweep_options(test_build, capsys, args, message):
    code = main(["sweep", str(test_build.ssps["walk"]), "--reference", "ramp.y", "--output-signal", "walk.x[1]",
                 *args])
    assert code == 2 and message in capsys.readouterr().err
