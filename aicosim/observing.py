"""Observing: recording the values of a run, finding non-finite values, writing results.

The execution keeps every connected or recorded Real variable in one ctypes
array (the *value bus*, see :mod:`aicosim.stepping`).  The :class:`Recorder`
copies the recorded columns of that bus into a pre-allocated chunk after
every macro step (one numpy call), and when a chunk is full it checks it for
NaN and Inf in one vectorised pass.  A non-finite value therefore stops the
run at most one chunk later, and the report names the first sample, time,
component and variable where it appeared; the rows before it are kept.

Results are a structured numpy array like fmpy's: ``time`` first, then one
``component.variable`` column per recorded variable.  :func:`write_csv` writes
the FMI cross-check CSV format that ``fmpy.util.read_csv`` reads back, to a
temporary file that is renamed when complete, so an interrupted write never
leaves a half-written file under the final name.

Long runs stream instead (the command line always does): a :class:`CsvStream`
given to the recorder writes every checked chunk to the temporary file at
once, in exactly the text :func:`write_csv` would write, and the recorder
keeps only a decimated copy (at most :data:`KEEP_ROWS` rows, every 2**k-th
row) for plots, so memory does not grow with the length of the run.
:meth:`CsvStream.finish` renames the file when the run ends, failed or
interrupted included (the rows so far); :meth:`CsvStream.abort` removes it.
"""
from __future__ import annotations

import contextlib
import fnmatch
import os
from pathlib import Path

import numpy as np

from aicosim.errors import UserError


class OutputError(UserError):
    """The output file could not be written while a run streamed to it (disk full, quota)."""


def match_variables(system, patterns: list[str]) -> list[tuple[str, str]]:
    """(component, variable) pairs of Real inputs/outputs matching glob patterns on ``comp.var``.

    ``*`` and ``?`` are wildcards; brackets are literal, so ``arm.q[*]`` matches
    ``arm.q[1]``, ``arm.q[2]``, ...
    """
    found: list[tuple[str, str]] = []
    for raw in patterns:
        pat = raw.replace("[", "[[]")
        hits = [(c.name, v.name) for c in system.components for v in c.md.modelVariables
                if v.type == "Real" and v.causality in ("input", "output")
                and fnmatch.fnmatchcase(f"{c.name}.{v.name}", pat)]
        if not hits:
            raise UserError(f"--record {raw!r} matches no Real input or output "
                            "(variables are named component.variable)")
        found += [h for h in hits if h not in found]
    return found


CHUNK = 512
#: rows of the decimated copy a streaming recorder keeps for plots
KEEP_ROWS = 8192


class Recorder:
    """Records chosen bus columns at every macro step.

    Without ``stream`` every row is kept in memory (:meth:`result` returns them
    all).  With a :class:`CsvStream` every checked chunk is written to it and
    only a decimated copy stays in memory: :meth:`result` then returns every
    ``stride``-th row (``stride`` a power of two, so that at most
    :data:`KEEP_ROWS` rows are kept) and the last row.

    ``every = n`` keeps only the rows of ticks that are multiples of ``n``
    (``--record-every``): the full recording's rows ``0, n, 2n, ...``, with
    the same values; every step is still sampled and checked for NaN and Inf.
    """

    def __init__(self, names: list[str], columns: list[int], bus_np: np.ndarray, expected_rows: int,
                 check_columns: np.ndarray | None = None, stream: "CsvStream | None" = None,
                 every: int = 1):
        self.names = names
        self.every = int(every)
        self.columns = np.asarray(columns, dtype=np.intp)
        self.bus = bus_np
        self.all_columns = (len(columns) == bus_np.size
                            and np.array_equal(self.columns, np.arange(bus_np.size)))
        self.width = bus_np.size   # the chunk keeps the whole bus: non-finite checks see every value
        self.chunk = np.empty((CHUNK, self.width))
        self.ticks = np.empty(CHUNK, dtype=np.int64)
        self._rows = list(self.chunk)          # a view of each row: sample() copies the bus into one
        self._ticks = [0] * CHUNK               # the ticks sampled, moved into ``ticks`` by flush()
        self.fill = 0
        self.stream = stream
        self.stride = 1
        self.kept = 0                   # rows in data (all rows without a stream)
        self._last: tuple[int, np.ndarray] | None = None
        full = max(1, expected_rows if self.every == 1 else (expected_rows - 1) // self.every + 1)
        cap = full if stream is None else KEEP_ROWS + CHUNK
        self.data = np.empty((cap, len(columns)))
        self.data_ticks = np.empty(cap, dtype=np.int64)
        self.rows = 0

    def sample(self, tick: int) -> None:
        """Copy the bus into the chunk (after every macro step; :meth:`flush` at most every CHUNK)."""
        i = self.fill
        self._rows[i][...] = self.bus
        self._ticks[i] = tick
        self.fill = i + 1

    def rows_for(self, n: int) -> list:
        """Views of the next ``n`` rows of the chunk, for an algorithm to copy the bus into after
        each of its next ``n`` steps; :meth:`taken` then counts the rows it filled."""
        return self._rows[self.fill:self.fill + n]

    def taken(self, first_tick: int, n: int) -> None:
        """The first ``n`` rows given by :meth:`rows_for` hold the bus at ticks ``first_tick, ...``."""
        i = self.fill
        self._ticks[i:i + n] = range(first_tick, first_tick + n)
        self.fill = i + n

    def flush(self) -> tuple[int, int] | None:
        """Move the chunk into the results.

        Returns ``(tick, bus_column, value)`` of the first non-finite value,
        in which case only the rows before it are kept, or None.
        """
        n = self.fill
        if n == 0:
            return None
        block = self.chunk[:n]
        self.ticks[:n] = self._ticks[:n]
        bad = None
        finite = np.isfinite(block)
        if not finite.all():
            rows = np.nonzero(~finite.all(axis=1))[0]
            r = int(rows[0])
            c = int(np.nonzero(~finite[r])[0][0])
            bad = (int(self.ticks[r]), c, float(block[r, c]))
            n = r
        ticks = self.ticks[:n]
        if self.every > 1:
            keep = np.flatnonzero(ticks % self.every == 0)
            block, ticks = block[keep], ticks[keep]
            n = keep.size
        if self.stream is not None:
            self.fill = 0
            if n:
                self._stream(block[:n], ticks)
            return bad
        need = self.rows + n
        if need > self.data.shape[0]:
            grow = max(need, 2 * self.data.shape[0])
            self.data = np.resize(self.data, (grow, self.data.shape[1]))
            self.data_ticks = np.resize(self.data_ticks, grow)
        if n:
            if self.all_columns:
                self.data[self.rows:need] = block[:n]
            else:
                np.take(block[:n], self.columns, axis=1, out=self.data[self.rows:need])
            self.data_ticks[self.rows:need] = ticks
        self.rows = self.kept = need
        self.fill = 0
        return bad

    def pending(self) -> int:
        """Rows the chunk adds when flushed."""
        if self.every == 1:
            return self.fill
        return sum(1 for t in self._ticks[:self.fill] if t % self.every == 0)

    def _stream(self, block: np.ndarray, ticks: np.ndarray) -> None:
        values = block if self.all_columns else block[:, self.columns]
        self.stream.write(ticks, values)
        # the decimated copy: rows whose global index is a multiple of the stride
        first = (-self.rows) % self.stride
        sel = slice(first, None, self.stride)
        k = len(range(first, len(ticks), self.stride))
        self.data[self.kept:self.kept + k] = values[sel]
        self.data_ticks[self.kept:self.kept + k] = ticks[sel]
        self.kept += k
        while self.kept > KEEP_ROWS:
            half = (self.kept + 1) // 2
            self.data[:half] = self.data[:self.kept:2]
            self.data_ticks[:half] = self.data_ticks[:self.kept:2]
            self.kept, self.stride = half, 2 * self.stride
        self._last = (int(ticks[-1]), values[-1].copy())
        self.rows += len(ticks)

    def mark(self):
        """Flush, then a position to :meth:`truncate` back to; returns ``(mark, non-finite or None)``."""
        bad = self.flush()
        return (self.rows, self.stream.tell() if self.stream is not None else None), bad

    def truncate(self, mark) -> None:
        """Drop the rows recorded after :meth:`mark` (a rollback)."""
        rows, pos = mark
        self.fill = 0
        if self.stream is not None:
            self.stream.truncate(pos)
            self.kept = min(self.kept, -(-rows // self.stride))
            self._last = None
        else:
            self.kept = min(self.kept, rows)
        self.rows = min(self.rows, rows)

    def result(self, t0, hn, den: float = 1.0) -> np.ndarray:
        """The rows so far; the time of tick k is ``(t0 + k*hn) / den`` (see stepping's clock)."""
        dtype = [("time", np.float64)] + [(n, np.float64) for n in self.names]
        kept = self.kept
        last = self._last is not None and (kept == 0 or self._last[0] != self.data_ticks[kept - 1])
        out = np.empty(kept + last, dtype=dtype)
        ticks = self.data_ticks[:kept]
        if last:
            ticks = np.append(ticks, self._last[0])
        out["time"] = times(ticks, t0, hn, den)
        for j, n in enumerate(self.names):
            out[n][:kept] = self.data[:kept, j]
            if last:
                out[n][kept] = self._last[1][j]
        return out


def times(ticks: np.ndarray, t0, hn, den: float = 1.0) -> np.ndarray:
    """Times of ticks (int64 array): ``(t0 + k*hn) / den`` (see stepping's clock)."""
    return (t0 + ticks * hn) / den if den != 1.0 else t0 + ticks * hn


class CsvStream:
    """Rows written as they come to a temporary file next to ``path``, renamed when the run ends.

    The text is what :func:`write_csv` writes for the same result (same header, ``%.17g``).
    A write that fails (disk full) truncates the file to the rows written completely before
    and raises :class:`OutputError`; :meth:`finish` still renames those rows into place.
    """

    def __init__(self, path: str | os.PathLike, names: list[str], t0, hn, den: float = 1.0):
        self.path = Path(path)
        self.tmp = _atomic_target(self.path)
        self.t0, self.hn, self.den = t0, hn, den
        self._line = ",".join(["%.17g"] * (len(names) + 1)) + "\n"
        self.rows = 0
        self.failed: OSError | None = None
        try:
            self.f = open(self.tmp, "w")
            self.f.write(",".join(f'"{n}"' for n in ["time", *names]) + "\n")
            self.f.flush()
        except OSError as e:
            self.tmp.unlink(missing_ok=True)
            raise UserError(f"cannot write {self.path}: {e}") from e
        self.good = self.f.tell()

    def write(self, ticks: np.ndarray, values: np.ndarray) -> None:
        if self.failed is not None:
            return
        cols = np.column_stack([times(ticks, self.t0, self.hn, self.den), values])
        # np.savetxt's text (row by row: "%.17g" joined by ",") with one formatting operation per chunk
        text = (self._line * len(cols)) % tuple(cols.ravel().tolist())
        try:
            self.f.write(text)
            self.f.flush()
        except OSError as e:
            self.failed = e
            try:
                os.ftruncate(self.f.fileno(), self.good)
            except OSError:
                pass
            raise OutputError(f"cannot write {self.path}: {e} (after {self.rows} rows)") from e
        self.good = self.f.tell()
        self.rows += len(ticks)

    def tell(self) -> int:
        return self.good

    def truncate(self, pos: int) -> None:
        self.f.flush()
        self.f.seek(pos)
        self.f.truncate()
        self.good = pos

    def finish(self) -> Path:
        """Close and rename into place (the rows written so far)."""
        try:
            if self.failed is None:
                self.f.flush()
            else:
                self.f.seek(self.good)
                self.f.truncate()
        except OSError:
            pass
        try:
            self.f.close()
        except OSError:
            pass
        try:
            os.replace(self.tmp, self.path)
        except OSError as e:
            self.abort()
            raise UserError(f"cannot write {self.path}: {e}") from e
        return self.path

    def abort(self) -> None:
        try:
            self.f.close()
        except OSError:
            pass
        self.tmp.unlink(missing_ok=True)


def _atomic_target(path: Path) -> Path:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"cannot write {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"cannot write {path}: folder {parent} is not writable")
    if path.is_dir():
        raise UserError(f"cannot write {path}: it is a folder")
    return parent / f".{path.name}.{os.getpid()}.part"


def check_writable(path: Path) -> None:
    """Fail early (before a long run) if ``path`` cannot be written."""
    _atomic_target(path)


@contextlib.contextmanager
def _written_atomically(path: Path):
    """Yield the temporary file to write; on success it replaces ``path``, on any failure it is removed
    (an ``OSError`` becomes a :class:`UserError` naming ``path``)."""
    tmp = _atomic_target(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {e}") from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_csv(path: str | os.PathLike, result: np.ndarray) -> Path:
    """Write a result in the FMI cross-check CSV format (readable by ``fmpy.util.read_csv``)."""
    path = Path(path)
    names = result.dtype.names
    with _written_atomically(path) as tmp, open(tmp, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        if result.size:
            cols = np.column_stack([result[n] for n in names])
            np.savetxt(f, cols, delimiter=",", fmt="%.17g")
    return path


def atomic_savefig(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    with _written_atomically(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".").lower() or "png", dpi=110)
    return path
