"""The FMUs' Linux binary: a small C shim that finds Python itself, in front of pythonfmu's library.

pythonfmu 0.7's ``binaries/linux64/<model>.so`` does not link libpython, so a
C/C++ host could load our FMUs only with libpython preloaded and the right
``python`` first on ``PATH``.  ``aicosim build`` therefore compiles
``aicosim/fmushim.c`` (once per build folder and compiler) and packs every FMU as

* ``binaries/linux64/<model>.so``: the shim (what every host loads);
* ``binaries/linux64/<model>_pythonfmu.so``: pythonfmu's library, unchanged;
* ``resources/aicosim_python.txt``: the Python that built the FMU (``libpython=``,
  ``executable=``, ``version=``), which the shim uses when the host process has no
  Python of its own.  ``$AICOSIM_LIBPYTHON`` and ``$AICOSIM_PYTHON`` override it.

A host that already runs Python (fmpy, libcosimpy, ecospy) keeps its own
interpreter: the shim loads no libpython when Python's symbols are already in
the process.  What the shim fixes besides (resource paths with spaces and
non-ASCII characters, error messages without debug logging, pythonfmu's
exit-time double destruction) is described at the top of ``fmushim.c``.

Where no C compiler is found (``$CC``, else ``cc``/``gcc`` on ``PATH``), the
FMU keeps pythonfmu's binary as ``<model>.so`` (C/C++ hosts then need the
preload described in ``docs/using-the-fmus.md``) and the build says so.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from dataclasses import dataclass
from pathlib import Path

SHIM_SOURCE = Path(__file__).with_name("fmushim.c")
PYTHON_RECORD = "resources/aicosim_python.txt"
CFLAGS = ["-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wl,-z,nodelete"]
LIBS = ["-ldl", "-lpthread"]


def find_compiler() -> str | None:
    """``$CC`` if set (None if it does not exist), else ``cc`` or ``gcc`` on ``PATH``."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def libpython() -> str | None:
    """The shared libpython of this interpreter, or None (a statically linked Python)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and os.path.isfile(os.path.join(libdir, name)):
            return os.path.join(libdir, name)
    return None


def python_executable() -> str:
    """``sys.executable``, spelt ``<its folder>/python3`` when that is the same file.

    One spelling, so that ``python3 -m ...`` and a console script whose interpreter is
    ``python3.11`` record the same Python (and do not rebuild each other's FMUs).  The folder
    is kept as it is: a virtual environment's ``bin/python3`` is a symlink to the base Python,
    and only its own path tells the interpreter to use the environment's site-packages.
    """
    exe = sys.executable
    alias = os.path.join(os.path.dirname(exe), "python3")
    try:
        if alias != exe and os.path.samefile(alias, exe):
            return alias
    except OSError:
        pass
    return exe


def python_record() -> str:
    """The text of ``resources/aicosim_python.txt`` for FMUs built by this interpreter."""
    return (f"libpython={libpython() or ''}\n"
            f"executable={python_executable()}\n"
            f"version={sys.version_info.major}.{sys.version_info.minor}.{sys.version_info.micro}\n")


@dataclass
class Shim:
    path: Path | None      # the compiled shim, or None (no compiler: pythonfmu's binary stays)
    note: str              # what the build says about it
    key: str               # goes into every FMU's build hash


def compile_shim(out: Path) -> Shim:
    """Compile the shim into ``out/.native/`` (cached by source, flags and compiler)."""
    cc = find_compiler()
    if cc is None:
        why = f"$CC={os.environ['CC']!r} was not found" if os.environ.get("CC") else "no cc or gcc on PATH"
        return Shim(None, f"no C compiler ({why}): FMUs keep pythonfmu's binary, which C/C++ hosts can load "
                          "only with libpython preloaded (docs/using-the-fmus.md)", "no-shim")
    if not SHIM_SOURCE.is_file():
        return Shim(None, f"{SHIM_SOURCE} is missing (a broken installation): FMUs keep pythonfmu's binary, "
                          "which C/C++ hosts can load only with libpython preloaded", "no-shim")
    src = SHIM_SOURCE.read_bytes()
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        version = ""
    key = hashlib.sha256(src + " ".join(CFLAGS + LIBS).encode() + version.encode()).hexdigest()[:16]
    target = out / ".native" / f"fmushim-{key}.so"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        r = subprocess.run([cc, *CFLAGS, "-o", str(tmp), str(SHIM_SOURCE), *LIBS],
                           capture_output=True, text=True, timeout=300)
        if r.returncode != 0:
            tmp.unlink(missing_ok=True)
            return Shim(None, f"the C compiler {cc} failed on {SHIM_SOURCE.name} ({r.stderr.strip()[-500:]}): "
                              "FMUs keep pythonfmu's binary (C/C++ hosts need libpython preloaded)", "no-shim")
        os.replace(tmp, target)
    note = ""
    if libpython() is None:
        note = (f"this Python ({sys.executable}) has no shared libpython: the FMUs load in Python hosts, "
                "and in C/C++ hosts only with AICOSIM_LIBPYTHON set to one")
    return Shim(target, note, f"shim-{key}")


def install_shim(fmu: Path, model: str, shim: Shim, record: str = "") -> None:
    """Rewrite the FMU zip: the shim as ``<model>.so``, pythonfmu's library beside it, the Python record."""
    so = f"binaries/linux64/{model}.so"
    tmp = fmu.with_name(f".{fmu.name}.shim.tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == so and shim.path is not None:
                zout.writestr(f"binaries/linux64/{model}_pythonfmu.so", data)
                zout.writestr(so, shim.path.read_bytes())
            elif info.filename != PYTHON_RECORD:
                zout.writestr(info, data)
        zout.writestr(PYTHON_RECORD, python_record() + record)
    os.replace(tmp, fmu)
