"""Issue 12, class 6: SIGINT (once or repeated), SIGTERM and SIGHUP end a run with 128 + the signal
number, the rows so far in the output file, and nothing left in the temp folder."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from fmpy.util import read_csv

from aicosim import fmi, observing
from aicosim.cli import main
from aicosim.ssdwrite import Comp

RAMP = Comp("ramp", "TestRamp", [], ["y"])
GAIN = Comp("gain", "TestGain", ["u"], ["y"], {"k": 2.0})


@pytest.mark.parametrize("sig, repeat, code", [
    (signal.SIGINT, 1, 130),
    (signal.SIGINT, 5, 130),          # Ctrl-C hammered: still a clean stop, never a fatal FMU error
    (signal.SIGTERM, 1, 143),
    (signal.SIGHUP, 1, 129),
])
def test_signal_stops_the_run_keeps_the_rows_and_leaves_nothing(loop_dir, tmp_path, sig, repeat, code):
    folder = loop_dir("long", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=2000.0, step=0.001)
    out_dir, tmp = tmp_path / "out", tmp_path / "tmp"
    out_dir.mkdir()
    tmp.mkdir()
    csv = out_dir / "long.csv"
    env = dict(os.environ, PYTHONUNBUFFERED="1", TMPDIR=str(tmp))
    png = tmp_path / "long.png"
    proc = subprocess.Popen([sys.executable, "-m", "aicosim.cli", "run", str(folder), "-o", str(csv), "-q",
                             "--plot", str(png)], cwd=tmp_path, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    # wait until rows are being written (the FMUs are instantiated and stepping)
    while not any(p.stat().st_size > 100_000 for p in out_dir.glob(".long.csv.*.part")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
        time.sleep(0.05)
    for _ in range(repeat):
        proc.send_signal(sig)
        time.sleep(0.02)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert f"interrupted ({signal.Signals(sig).name}); results so far" in err and "Traceback" not in err, err
    assert "fatal" not in err.lower()
    r = read_csv(str(csv))
    assert 1000 < len(r) < 2_000_001
    np.testing.assert_allclose(np.diff(r["time"]), 0.001, rtol=1e-6)
    np.testing.assert_allclose(r["gain.y"][1:], 2.0 * r["ramp.y"][:-1], rtol=1e-15)
    assert f"results so far ({len(r)} rows" in err
    assert [p.name for p in out_dir.iterdir()] == ["long.csv"]
    assert list(tmp.iterdir()) == []
    # Ctrl-C still draws the rows so far; after SIGTERM or SIGHUP the process ends without a plot
    assert png.exists() == (sig == signal.SIGINT)
    assert not list(tmp_path.glob(".long.png.*"))


def test_signal_while_the_fmus_are_instantiated(loop_dir, tmp_path, capsys, monkeypatch, private_tmp):
    folder = loop_dir("l", [RAMP, GAIN], [("ramp.y", "gain.u")])
    real = fmi.Instance.__init__

    def init(self, *a, **k):
        os.kill(os.getpid(), signal.SIGTERM)     # arrives while FMU code may run: only recorded
        real(self, *a, **k)

    monkeypatch.setattr(fmi.Instance, "__init__", init)
    out = tmp_path / "o.csv"
    code = main(["run", str(folder), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 143, err
    assert "interrupted (SIGTERM); results so far (0 rows, no rows)" in err and "Traceback" not in err
    assert out.read_text() == '"time","ramp.y","gain.u","gain.y"\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l", "o.csv", "tmp"]
    assert list(private_tmp.iterdir()) == []


def test_ctrl_c_while_the_finished_run_is_written_keeps_the_whole_file(loop_dir, tmp_path, capsys, monkeypatch,
                                                                       private_tmp):
    folder = loop_dir("l", [RAMP, GAIN], [("ramp.y", "gain.u")])
    real = observing.CsvStream.finish

    def finish(self):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        return real(self)

    monkeypatch.setattr(observing.CsvStream, "finish", finish)
    out = tmp_path / "o.csv"
    code = main(["run", str(folder), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 130, err
    assert "results so far (101 rows, t = 0 .. 1 s)" in err
    assert len(read_csv(str(out))) == 101
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l", "o.csv", "tmp"]
    assert list(private_tmp.iterdir()) == []


def test_a_run_in_another_thread_leaves_the_signals_alone(loop_dir, tmp_path, private_tmp):
    # signal handlers can only be installed in the main thread: the run must work without them
    import threading

    folder = loop_dir("l", [RAMP, GAIN], [("ramp.y", "gain.u")])
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    codes = []
    t = threading.Thread(target=lambda: codes.append(main(["run", str(folder), "-o", str(tmp_path / "t.csv"),
                                                           "-q"])))
    t.start()
    t.join(60)
    assert codes == [0]
    assert len(read_csv(str(tmp_path / "t.csv"))) == 101
    assert {s: signal.getsignal(s) for s in before} == before
