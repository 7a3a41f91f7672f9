"""Shared fixtures: the built test FMUs/loops and the built project FMUs/loops.

Builds are incremental (hash per artefact), so these fixtures cost a few
milliseconds when nothing changed.  Test artefacts go to ``tests/_build``;
project artefacts to ``fmus/`` (the same place ``aicosim build`` uses).
"""
from __future__ import annotations

import os
import sys
import tempfile

# One BLAS thread: the models' matrices are tiny, and OpenBLAS's thread pool shutting down after
# FMU libraries were unloaded was seen to corrupt the heap at process exit.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"
TEST_BUILD = TESTS / "_build"
sys.path.insert(0, str(TESTS))


@pytest.fixture(scope="session")
def test_build():
    """Build tests/testfmus/*_fmu.py and tests/ssp/* into tests/_build."""
    from aicosim.building import build

    return build(ROOT, TEST_BUILD, extra_packages={"testfmus": TESTS / "testfmus"},
                 ssp_roots=[TESTS / "ssp"])


@pytest.fixture(scope="session")
def project_build():
    """Build every project FMU and loop into fmus/."""
    from aicosim.building import build

    return build(ROOT)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """A private folder for the temporary files of the code under test (``tempfile.tempdir``), below tmp_path."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


@pytest.fixture
def loop_dir(tmp_path, test_build):
    """Factory: write a self-contained loop folder (SSD + resources/ with the named FMUs)."""
    import shutil

    from aicosim.ssdwrite import ssd_text

    def make(name, comps, connections, stop=1.0, step=0.01, text=None, fmus=None):
        folder = tmp_path / name
        (folder / "resources").mkdir(parents=True, exist_ok=True)
        for c in (sorted({c.fmu for c in comps}) if fmus is None else fmus):
            shutil.copy(test_build.fmus[c], folder / "resources" / f"{c}.fmu")
        (folder / "SystemStructure.ssd").write_text(
            text if text is not None else ssd_text(name, comps, connections, stop=stop, step=step))
        return folder

    return make


# pythonfmu 0.7's FMU libraries destroy their interpreter state twice at a normal process exit (a
# static shared_ptr is destroyed by the C exit handlers, then the library destructor assigns to
# it: valgrind shows the use after free; glibc sometimes aborts with "corrupted double-linked
# list").  After pytest has reported everything, leave with os._exit and the session's final status,
# read from the session at the last moment (a later sessionfinish hook or plugin may still change
# it after the exitstatus argument was passed).
_SESSION = {}


def pytest_sessionstart(session):
    _SESSION["session"] = session


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    session = _SESSION.get("session")
    if session is not None and not hasattr(config, "workerinput"):
        # Python's own exit handlers still run (only the C ones are skipped): among them pytest's
        # removal of its basetemp lock, without which no old /tmp/pytest-of-* folder is ever
        # cleaned (measured: 239 kept, 17 GB, after a day of runs)
        import atexit
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(session.exitstatus))
