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
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from aicosim.errors import UserError

CHUNK = 512


class Recorder:
    """Records chosen bus columns at every macro step."""

    def __init__(self, names: list[str], columns: list[int], bus_np: np.ndarray, expected_rows: int,
                 check_columns: np.ndarray | None = None):
        self.names = names
        self.columns = np.asarray(columns, dtype=np.intp)
        self.bus = bus_np
        self.all_columns = (len(columns) == bus_np.size
                            and np.array_equal(self.columns, np.arange(bus_np.size)))
        self.width = bus_np.size   # the chunk keeps the whole bus: non-finite checks see every value
        self.chunk = np.empty((CHUNK, self.width))
        self.ticks = np.empty(CHUNK, dtype=np.int64)
        self.fill = 0
        cap = max(1, expected_rows)
        self.data = np.empty((cap, len(columns)))
        self.data_ticks = np.empty(cap, dtype=np.int64)
        self.rows = 0

    def sample(self, tick: int) -> bool:
        """Copy the bus into the chunk; returns True when the chunk is full."""
        i = self.fill
        self.chunk[i] = self.bus
        self.ticks[i] = tick
        self.fill = i + 1
        return self.fill == CHUNK

    def flush(self) -> tuple[int, int] | None:
        """Move the chunk into the results.

        Returns ``(tick, bus_column, value)`` of the first non-finite value,
        in which case only the rows before it are kept, or None.
        """
        n = self.fill
        if n == 0:
            return None
        block = self.chunk[:n]
        bad = None
        finite = np.isfinite(block)
        if not finite.all():
            rows = np.nonzero(~finite.all(axis=1))[0]
            r = int(rows[0])
            c = int(np.nonzero(~finite[r])[0][0])
            bad = (int(self.ticks[r]), c, float(block[r, c]))
            n = r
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
            self.data_ticks[self.rows:need] = self.ticks[:n]
        self.rows = need
        self.fill = 0
        return bad

    def result(self, t0, hn, den: float = 1.0) -> np.ndarray:
        """The rows so far; the time of tick k is ``(t0 + k*hn) / den`` (see stepping's clock)."""
        dtype = [("time", np.float64)] + [(n, np.float64) for n in self.names]
        out = np.empty(self.rows, dtype=dtype)
        ticks = self.data_ticks[:self.rows]
        out["time"] = (t0 + ticks * hn) / den if den != 1.0 else t0 + ticks * hn
        for j, n in enumerate(self.names):
            out[n] = self.data[:self.rows, j]
        return out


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


def write_csv(path: str | os.PathLike, result: np.ndarray) -> Path:
    """Write a result in the FMI cross-check CSV format (readable by ``fmpy.util.read_csv``)."""
    path = Path(path)
    tmp = _atomic_target(path)
    names = result.dtype.names
    try:
        with open(tmp, "w") as f:
            f.write(",".join(f'"{n}"' for n in names) + "\n")
            if result.size:
                cols = np.column_stack([result[n] for n in names])
                np.savetxt(f, cols, delimiter=",", fmt="%.17g")
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {e}") from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_savefig(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    tmp = _atomic_target(path)
    try:
        fig.savefig(tmp, format=path.suffix.lstrip(".").lower() or "png", dpi=110)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {e}") from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
