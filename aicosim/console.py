"""What the command line prints besides results: log lines, build progress, closed pipes.

* Log lines read ``aicosim: warning: <instance>: t=... s: <text>`` (the FMU's
  own ``[instance]`` prefix is dropped by :class:`aicosim.fmi.LogSink`, so the
  instance is named once); other libraries' lines keep their logger's name.
* :class:`BuildProgress` prints one line on stderr per FMU or SSP that is
  (re)built before a run, and how long it took; nothing when all is up to date
  or with ``-q``.
* :func:`stdout_closed` lets ``aicosim list | head -1`` end quietly: the
  reader closing the pipe is not an error of ours.
"""
from __future__ import annotations

import logging
import os
import sys
import time


class LogFormat(logging.Formatter):
    """``aicosim: warning: text`` for aicosim's loggers, ``name: warning: text`` for others."""

    def format(self, record: logging.LogRecord) -> str:
        who = "aicosim" if record.name.split(".")[0] == "aicosim" else record.name
        text = f"{who}: {record.levelname.lower()}: {record.getMessage()}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return text


def configure_logging(verbose: bool) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(LogFormat())
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, handlers=[handler], force=True)


class BuildProgress:
    """``announce`` callback of :func:`aicosim.building.build`: a line on stderr per artefact built."""

    def __init__(self, what: str, quiet: bool = False, stream=None):
        self.what, self.quiet = what, quiet
        self.stream = sys.stderr if stream is None else stream
        self.count = 0
        self.t0 = None

    def __call__(self, path) -> None:
        now = time.perf_counter()
        if self.t0 is None:
            self.t0 = now
            self._say(f"aicosim: building {self.what} into {path.parent} (sources changed or not built yet)")
        self.count += 1
        self._say(f"aicosim:   {path.name}")

    def done(self) -> None:
        if self.count:
            self._say(f"aicosim: built {self.count} artefact{'s' if self.count != 1 else ''} "
                      f"in {time.perf_counter() - self.t0:.1f} s")

    def _say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)


def stdout_closed() -> None:
    """After a BrokenPipeError on stdout: send what is left to /dev/null so the exit flush is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass
