"""Issue 12, class 3: rows stream to the output file as they come, memory stays flat, the text is
what write_csv writes, and a run that cannot fit is refused before it starts."""
from __future__ import annotations

import errno

import numpy as np
import pytest
from fmpy.util import read_csv

from aicosim import observing
from aicosim.cli import main
from aicosim.errors import UserError
from aicosim.loading import load_system
from aicosim.observing import KEEP_ROWS, write_csv
from aicosim.ssdwrite import Comp
from aicosim.stepping import Execution, available_memory, simulate

RAMP = Comp("ramp", "TestRamp", [], ["y"], {"slope": 0.3})
GAIN = Comp("gain", "TestGain", ["u"], ["y"], {"k": -1.7})


@pytest.fixture
def long_loop(loop_dir):
    # 20,000 steps: more rows than the decimated copy keeps, so decimation is exercised
    return loop_dir("long", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=20.0, step=0.001)


def test_streamed_csv_is_the_text_write_csv_writes(long_loop, tmp_path, capsys, private_tmp):
    streamed, whole, png = tmp_path / "streamed.csv", tmp_path / "whole.csv", tmp_path / "p.png"
    assert main(["run", str(long_loop), "-o", str(streamed), "-q", "--plot", str(png)]) == 0
    write_csv(whole, simulate(long_loop))
    assert streamed.read_bytes() == whole.read_bytes()
    assert len(read_csv(str(streamed))) == 20_001
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000      # drawn from the decimated copy
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long", "p.png", "streamed.csv", "tmp", "whole.csv"]
    assert list(private_tmp.iterdir()) == []


@pytest.mark.parametrize("loop, kwargs", [
    ("multirate", {"algorithm": "jacobi"}),
    ("multirate", {"step_size": 0.01, "stop_time": 7.77}),
    ("walk", {"clock": "accumulate"}),
    ("walk", {"step_size": 0.1 / 3, "stop_time": 10.0}),     # not whole nanoseconds: float clock
])
def test_streaming_equals_memory_for_algorithms_and_clocks(test_build, tmp_path, loop, kwargs):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    with load_system(test_build.ssps[loop]) as system:
        with Execution(system, **kwargs) as ex:
            ex.advance()
            write_csv(a, ex.result())
        with Execution(system, output=b, **kwargs) as ex:
            ex.advance()
            ex.finish_output()
    assert a.read_bytes() == b.read_bytes() and len(a.read_bytes()) > 1000


def test_decimated_copy_holds_every_stride_th_row_and_the_last(long_loop, tmp_path):
    full = simulate(long_loop)
    with load_system(long_loop) as system, Execution(system, output=tmp_path / "o.csv") as ex:
        ex.advance()
        ex.finish_output()
        kept = ex.result()
        stride = ex.recorder.stride
    assert ex.rows == len(full) == 20_001
    assert KEEP_ROWS // 2 <= len(kept) <= KEEP_ROWS + 1 and stride == 4      # 20,001 rows / 4 = 5,001
    idx = np.r_[np.arange(0, len(full), stride), len(full) - 1]
    idx = np.unique(idx)
    assert kept.tobytes() == full[idx].tobytes()


def test_what_a_streaming_run_holds_does_not_grow_with_its_length(long_loop, tmp_path):
    sizes = []
    with load_system(long_loop) as system:
        for stop in (20.0, 2e4):            # 2e4 and 2e7 steps: the buffers are allocated up front
            with Execution(system, stop_time=stop, output=tmp_path / "o.csv") as ex:
                rec = ex.recorder
                sizes.append(rec.data.nbytes + rec.data_ticks.nbytes + rec.chunk.nbytes)
    # kept copy: 3 columns + ticks; chunk: the 3 bus values of 512 steps
    assert sizes[0] == sizes[1] == (KEEP_ROWS + 512) * 8 * (3 + 1) + 512 * 8 * 3
    assert not (tmp_path / "o.csv").exists() and not list(tmp_path.glob(".o.csv.*"))


def test_rollback_truncates_the_streamed_file(test_build, tmp_path):
    ssp = test_build.ssps["walk"]
    straight, rolled = tmp_path / "straight.csv", tmp_path / "rolled.csv"
    with load_system(ssp) as system:
        with Execution(system, output=straight) as ex:
            ex.advance(130)
            ex.finish_output()
        with Execution(system, output=rolled) as ex:
            ex.advance(50)
            snap = ex.save()
            ex.advance(700)                 # more than a chunk: rows already on disk are dropped
            ex.restore(snap)
            ex.advance(80)
            ex.free(snap)
            ex.finish_output()
    assert rolled.read_bytes() == straight.read_bytes()
    assert len(read_csv(str(rolled))) == 131


class _FillingFile:
    """A text file that runs out of space at its n-th write, after writing part of it."""

    def __init__(self, f, fail_at):
        self._f, self._n, self._fail_at = f, 0, fail_at

    def write(self, text):
        self._n += 1
        if self._n == self._fail_at:
            self._f.write(text[: len(text) // 2])
            self._f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._f.write(text)

    def __getattr__(self, name):
        return getattr(self._f, name)


def test_disk_full_mid_run_keeps_the_complete_rows_and_is_exit_2(long_loop, tmp_path, capsys, monkeypatch,
                                                                  private_tmp):
    out = tmp_path / "full.csv"
    real_init = observing.CsvStream.__init__

    def init(self, *a, **k):
        real_init(self, *a, **k)
        self.f = _FillingFile(self.f, 4)     # initial row, two chunks, then the disk is full

    monkeypatch.setattr(observing.CsvStream, "__init__", init)
    code = main(["run", str(long_loop), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert f"aicosim: error: cannot write {out}: [Errno 28] No space left on device (after 1025 rows)" in err, err
    assert "results so far (1025 rows, t = 0 .. 1.024 s)" in err and "Traceback" not in err
    r = read_csv(str(out))
    assert len(r) == 1025                    # the initial row and two chunks of 512; the half chunk is gone
    np.testing.assert_array_equal(r, simulate(long_loop)[:1025])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full.csv", "long", "tmp"]
    assert list(private_tmp.iterdir()) == []


def test_a_run_too_large_for_memory_is_refused_before_it_starts(long_loop, private_tmp):
    avail = available_memory()
    assert avail is not None
    steps = 2 * avail // (16 * 4) // 1000 * 1000        # 4 columns: twice what fits
    with pytest.raises(UserError, match=r"records .* in memory, about .* GiB, more than the .* GiB available"):
        simulate(long_loop, stop_time=steps * 0.001)
    assert list(private_tmp.iterdir()) == []


def test_a_run_too_large_for_the_disk_is_refused_with_exit_2(long_loop, tmp_path, capsys, private_tmp):
    out = tmp_path / "huge.csv"
    code = main(["run", str(long_loop), "--stop-time", "1e13", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "MemoryError" not in err, err
    assert f"cannot write {out}: this run writes 10000000000000001 rows x 4 columns" in err, err
    assert "GiB free" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["long", "tmp"]
    assert list(private_tmp.iterdir()) == []


def test_a_sweep_whose_runs_cannot_fit_in_memory_is_refused_before_starting(test_build, tmp_path, capsys,
                                                                            private_tmp):
    avail = available_memory()
    steps = avail // (16 * 3) // 1000 * 1000        # 2 signals + time, 2 workers: twice what fits
    out = tmp_path / "s.csv"
    code = main(["sweep", str(test_build.ssps["walk"]), "--reference", "ramp.y", "--output-signal", "walk.x[1]",
                 "--vary", "walk.sigma=0.1,0.2", "--workers", "2", "--stop-time", repr(steps * 0.01),
                 "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    assert f"each run keeps {steps + 1} rows x 3 columns in memory; 2 workers need about" in err, err
    assert not out.exists() and list(private_tmp.iterdir()) == []
