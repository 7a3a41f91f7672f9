"""Our FMUs in any host: a C host with no Python in its environment, any unpack path, stated requirements.

* A minimal C host (``tests/c_host.c``, compiled here with the system C compiler)
  loads FMUs' binaries with nothing preloaded and no Python on PATH, from a folder
  whose path has spaces and non-ASCII characters, and gets exactly what fmpy gets.
* fmpy (a Python host) runs FMUs unpacked under such a path too (pythonfmu's own
  binary crashed there), with one interpreter: the libpython recorded in the FMU
  is not even looked at.
* Each FMU's stated packages are the truth: in a virtual environment without
  scipy, the FMUs that do not state scipy run and the ones that do fail at
  ``fmi2Instantiate`` with a message naming scipy (without debug logging).
* Without a C compiler the build keeps pythonfmu's binary and says so.
* A normal process exit after using FMUs (the C exit handlers run) is clean: the
  shim resets pythonfmu's static interpreter state before its destructors.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim_harness import bare_env

TESTS = Path(__file__).resolve().parent
ODD = "dir with späces ü€"          # spaces and non-ASCII in every unpack path below
C_HOST_FMUS = ["TransferFunction", "SingleLinkArm", "LNTController", "HeatingProcess"]


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    from aicosim.native import find_compiler

    cc = find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("chost") / "c_host"
    subprocess.run([cc, "-O1", "-Wall", "-o", str(exe), str(TESTS / "c_host.c"), "-ldl"], check=True, timeout=120)
    return exe


def _unpack(fmu: Path, where: Path) -> Path:
    d = where / ODD / fmu.stem
    d.mkdir(parents=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    return d


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def _case(md):
    """Inputs set to 0.5 (so that something happens) and every Real output recorded."""
    ins = {v.name: 0.5 for v in md.modelVariables if v.causality == "input" and v.type == "Real"}
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"][:8]
    return ins, outs


def _run_c_host(exe, d, md, ins, outs, steps, env):
    args = [str(exe), str(d), md.coSimulation.modelIdentifier, md.guid, repr(float(md.defaultExperiment.stepSize)),
            str(steps)] + [f"set:{_vr(md, n)}={v!r}" for n, v in ins.items()] + [str(_vr(md, n)) for n in outs]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("name", C_HOST_FMUS)
def test_c_host_without_python_in_its_environment_equals_fmpy(c_host, project_build, tmp_path, name):
    from fmpy import read_model_description, simulate_fmu

    fmu = project_build.fmus[name]
    md = read_model_description(str(fmu))
    ins, outs = _case(md)
    d = _unpack(fmu, tmp_path)
    env = bare_env()
    assert "LD_PRELOAD" not in env and "PYTHONHOME" not in env and env["PATH"] == "/usr/bin:/bin"
    r = _run_c_host(c_host, d, md, ins, outs, 20, env)
    # returncode 0: also the normal exit with the C exit handlers (pythonfmu's double destruction)
    assert r.returncode == 0, r.stderr[-3000:]
    got = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    h = float(md.defaultExperiment.stepSize)
    ref = simulate_fmu(str(fmu), stop_time=20 * h, output_interval=h, start_values=ins, output=outs)
    assert got.shape == (21, 1 + len(outs))
    for j, n in enumerate(outs):
        # the C host saved, serialised and restored the state midway: the run must not notice.  Not
        # bit-equal: fmpy steps with h = t_(k+1) - t_k of its float grid, the C host with one h
        scale = max(1.0, float(np.max(np.abs(ref[n]))))
        assert np.max(np.abs(got[:, 1 + j] - ref[n])) <= 1e-12 * scale, n
    assert np.ptp(got[:, 1:]) > 0    # measured: every case moves (TransferFunction y up to ~0.01)


def test_fmpy_runs_fmus_unpacked_under_an_odd_path_with_one_interpreter(project_build, tmp_path):
    """In a Python host the shim uses the process's Python: a bogus recorded libpython is never loaded."""
    names = ["TransferFunction", "NoisyNonlinearMap"]
    dirs = [str(_unpack(project_build.fmus[n], tmp_path)) for n in names]
    code = textwrap.dedent('''
        import json, sys
        from fmpy import simulate_fmu
        out = {}
        for d in sys.argv[1:]:
            r = simulate_fmu(d, stop_time=0.01, output_interval=0.001)
            out[d] = r[r.dtype.names[1]].tolist()
        libs = sorted({l.split()[-1] for l in open("/proc/self/maps") if "libpython" in l})
        print(json.dumps({"out": out, "libs": libs}), flush=True)
        import os; os._exit(0)
        ''')
    env = dict(os.environ, AICOSIM_LIBPYTHON="/nonexistent/libpython-must-not-be-loaded.so")
    r = subprocess.run([sys.executable, "-c", code, *dirs], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(res["libs"]) <= 1, res["libs"]          # one libpython mapped (or none: static python)
    for n, d in zip(names, dirs):
        assert len(res["out"][d]) == 11, n


@pytest.fixture(scope="module")
def venv_without_scipy(tmp_path_factory):
    """A virtual environment that sees this Python's site-packages except scipy (and the project)."""
    import sysconfig

    d = tmp_path_factory.mktemp("noscipy")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d / "env")], check=True, timeout=300)
    shadow = d / "site"
    shadow.mkdir()
    for e in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if e.name.startswith(("scipy", "aicosim", "__editable__", "pythonfmu")) or e.suffix == ".pth":
            continue
        (shadow / e.name).symlink_to(e)
    py = d / "env" / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "shadow.pth").write_text(str(shadow) + "\n")
    return py


_RUN_EACH = textwrap.dedent('''
    import importlib.util, json, os, sys
    assert importlib.util.find_spec("scipy") is None
    from fmpy import extract, read_model_description, simulate_fmu
    out = {}
    for path in sys.argv[1:]:
        md = read_model_description(path)
        h = float(md.defaultExperiment.stepSize)
        said = []
        # unpacked here (the test's folder): fmpy leaves its own temporary copy behind when the run fails
        unzipped = extract(path, unzipdir=os.path.abspath(md.modelName))
        try:
            simulate_fmu(unzipped, stop_time=10 * h, output_interval=h, debug_logging=False,
                         logger=lambda *a: said.append(a[-1].decode(errors="replace")))
            out[md.modelName] = None
        except Exception as e:
            out[md.modelName] = " ".join(said) + " | " + str(e)
    print(json.dumps(out), flush=True)
    import os; os._exit(0)
    ''')


def test_stated_packages_are_the_truth_in_a_python_without_scipy(venv_without_scipy, project_build, tmp_path):
    from aicosim.requirements import read_packages

    fmus = sorted(project_build.fmus.items())
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([str(venv_without_scipy), "-c", _RUN_EACH, *[str(f) for _n, f in fmus]], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    failed = json.loads(r.stdout.strip().splitlines()[-1])
    need_scipy = {n for n, f in fmus if "scipy" in read_packages(f)}
    assert need_scipy == {n for n, e in failed.items() if e is not None}, failed
    assert need_scipy == {"TransferFunction", "HeatingProcess"}    # measured with this build
    for n in need_scipy:
        assert "lacks the package scipy" in failed[n] and "python -m pip install scipy" in failed[n], failed[n]


def test_c_host_names_the_missing_packages(c_host, project_build, tmp_path):
    """A C host, pointed by AICOSIM_PYTHON at a venv with no packages at all."""
    from fmpy import read_model_description

    empty = tmp_path / "empty"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(empty)], check=True, timeout=300)
    fmu = project_build.fmus["TransferFunction"]
    md = read_model_description(str(fmu))
    d = _unpack(fmu, tmp_path)
    r = _run_c_host(c_host, d, md, {}, ["y"], 2, dict(bare_env(), AICOSIM_PYTHON=str(empty / "bin" / "python")))
    assert r.returncode == 1
    assert "FMU TransferFunction needs CPython 3.11 with numpy, scipy" in r.stderr, r.stderr
    assert "lacks the package numpy and the package scipy" in r.stderr, r.stderr
    # a Python that cannot be loaded: said, not crashed
    r = _run_c_host(c_host, d, md, {}, ["y"], 2, dict(bare_env(), AICOSIM_LIBPYTHON="/nonexistent/libpython3.so"))
    assert r.returncode == 1 and "cannot load libpython /nonexistent/libpython3.so" in r.stderr, r.stderr
    # built by a Python without a shared libpython (a static build): said, with what to set
    rec = d / "resources" / "aicosim_python.txt"
    rec.write_text("".join("libpython=\n" if ln.startswith("libpython=") else ln + "\n"
                           for ln in rec.read_text().splitlines()))
    r = _run_c_host(c_host, d, md, {}, ["y"], 2, bare_env())
    assert r.returncode == 1 and "set AICOSIM_LIBPYTHON to a shared libpython" in r.stderr, r.stderr
    from aicosim.native import libpython
    r = _run_c_host(c_host, d, md, {"u": 1.0}, ["y"], 2, dict(bare_env(), AICOSIM_LIBPYTHON=libpython()))
    assert r.returncode == 0, r.stderr     # and the override works


def test_a_static_python_builds_with_a_note(monkeypatch, tmp_path):
    import sysconfig

    from aicosim import native

    real = sysconfig.get_config_var
    monkeypatch.setattr(sysconfig, "get_config_var", lambda k: 0 if k == "Py_ENABLE_SHARED" else real(k))
    assert native.libpython() is None
    shim = native.compile_shim(tmp_path)
    assert shim.path is not None and "has no shared libpython" in shim.note and "AICOSIM_LIBPYTHON" in shim.note
    assert native.python_record().startswith("libpython=\n")


def test_requirements_follow_what_the_facade_reaches():
    """Static reachability: lazy scipy imports count only where the facade's code reaches them."""
    from aicosim.building import MODEL_PACKAGES, _module_name, default_packages, discover_facades, import_closure
    from aicosim.requirements import third_party_imports

    root = TESTS.parent
    packages = default_packages(root)
    got = {}
    for f in discover_facades(packages, list(MODEL_PACKAGES)):
        files = import_closure(f.file, packages)
        got[f.name] = third_party_imports(f.module, f.name, {_module_name(p, packages): (p, p.name == "__init__.py")
                                                             for p in files}, set(packages))
    # plants/lnt_plants.py bundles TransferFunction (scipy in its methods) with SingleLinkArm (none)
    assert got["SingleLinkArm"] == ["numpy"] and got["TransferFunction"] == ["numpy", "scipy"]
    assert got["HeatingProcess"] == ["numpy", "scipy"] and got["IMCSetpoints"] == ["numpy"]
    assert all("numpy" in v for v in got.values())


def test_without_a_c_compiler_the_build_keeps_pythonfmus_binary_and_says_so(tmp_path):
    import pythonfmu

    out = tmp_path / "out"
    code = ("from aicosim.building import build; from pathlib import Path; import json\n"
            f"r = build(Path({str(TESTS.parent)!r}), Path({str(out)!r}), "
            f"extra_packages={{'testfmus': Path({str(TESTS / 'testfmus')!r})}}, ssp_roots=[], only=['TestGain'])\n"
            "print(json.dumps(r.notes))")
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(tmp_path / "nothing-here")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    notes = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(notes) == 1 and notes[0].startswith("no C compiler (no cc or gcc on PATH)"), notes
    original = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
                / "libpythonfmu-export.so").read_bytes()
    with zipfile.ZipFile(out / "TestGain.fmu") as z:
        names = z.namelist()
        assert z.read("binaries/linux64/TestGain.so") == original
    assert "binaries/linux64/TestGain_pythonfmu.so" not in names
    assert shutil.which("cc") or shutil.which("gcc")     # and here, with one, the shim is in


def test_normal_exit_has_no_use_after_free_in_pythonfmu(c_host, project_build, tmp_path):
    """valgrind on the C host's normal exit: no invalid access in the FMU's libraries.

    pythonfmu's own binary, run the same way (libpython preloaded; TransferFunction, measured
    once), shows an invalid read in finalizePythonInterpreter called from _dl_fini (its static
    shared_ptr is assigned to after the exit handlers destroyed it) and one in Py_FinalizeEx
    (scipy's module freed twice).  The shim resets the pointer first and never finalises.
    """
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("no valgrind")
    from fmpy import read_model_description

    fmu = project_build.fmus["OutputFeedback"]
    md = read_model_description(str(fmu))
    d = _unpack(fmu, tmp_path)
    log = tmp_path / "valgrind.txt"
    env = dict(bare_env(), PYTHONMALLOC="malloc")
    args = [valgrind, "--undef-value-errors=no", f"--log-file={log}", str(c_host), str(d),
            md.coSimulation.modelIdentifier, md.guid, "0.001", "2", str(_vr(md, "u_new"))]
    r = subprocess.run(args, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    import re

    text = log.read_text()
    assert "ERROR SUMMARY" in text
    lines = [re.sub(r"^==\d+== ?", "", ln) for ln in text.splitlines()]
    blocks = "\n".join(lines).split("\n\n")
    # errors whose stack runs through the FMU's libraries (the shim, pythonfmu's, the model's)
    ours = [b for b in blocks if re.search(r"^Invalid (read|write|free)", b, re.M) and "OutputFeedback" in b]
    assert ours == [], ours[0][:3000]


def test_info_states_what_the_host_needs(project_build, capsys):
    from aicosim.cli import main

    assert main(["info", str(project_build.fmus["TransferFunction"])]) == 0
    out = capsys.readouterr().out
    assert "host needs: CPython 3.11 with numpy, scipy (built and tested with Python 3.11" in out
    assert main(["info", str(project_build.fmus["SingleLinkArm"])]) == 0
    assert "host needs: CPython 3.11 with numpy (built" in capsys.readouterr().out
