"""The build: valid, self-contained FMUs with truthful model structure; incremental; unique names."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from aicosim.building import build, fmu_build_hash

ROOT = Path(__file__).resolve().parent.parent


def _all_fmus(test_build, project_build):
    return sorted(set(test_build.fmus.values()) | set(project_build.fmus.values()))


def test_every_fmu_validates_with_no_messages(test_build, project_build):
    fmus = _all_fmus(test_build, project_build)
    assert len(fmus) >= 9
    problems = {f.name: validate_fmu(str(f)) for f in fmus}
    assert problems == {f.name: [] for f in fmus}


def test_every_variable_has_a_description_and_every_real_a_unit(test_build, project_build):
    for f in _all_fmus(test_build, project_build):
        md = read_model_description(str(f))
        assert md.description, f.name
        for v in md.modelVariables:
            assert v.description, f"{f.name}: {v.name} has no description"
            if v.type == "Real":
                assert v.unit, f"{f.name}: {v.name} has no unit"
            if v.type in ("Integer", "Boolean"):
                assert v.variability in ("fixed", "tunable", "discrete"), (f.name, v.name)
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_declared_dependencies_are_the_truth(test_build):
    deps = {}
    for name in ("TestGain", "TestIntegrator", "TestRanged"):
        md = read_model_description(str(test_build.fmus[name]))
        deps[name] = {u.variable.name: [v.name for v in u.dependencies] for u in md.outputs}
        assert {u.variable.name for u in md.initialUnknowns} == set(deps[name])
    assert deps == {"TestGain": {"y": ["u"]}, "TestIntegrator": {"x": []}, "TestRanged": {"y": ["u"]}}


def test_fmu_bundles_exactly_its_import_closure(test_build):
    with zipfile.ZipFile(test_build.fmus["TestGain"]) as zf:
        py = sorted(n[len("resources/"):] for n in zf.namelist()
                    if n.startswith("resources/") and n.endswith(".py") and "/pythonfmu/" not in n)
    assert py == ["aicofmu_TestGain.py", "aicosim/__init__.py", "aicosim/core.py", "aicosim/facade.py",
                  "testfmus/__init__.py", "testfmus/blocks_fmu.py"]


def test_second_build_rebuilds_nothing(test_build):
    again = build(ROOT, ROOT / "tests" / "_build", extra_packages={"testfmus": ROOT / "tests" / "testfmus"},
                  ssp_roots=[ROOT / "tests" / "ssp"])
    assert again.rebuilt == []


def _mini_project(tmp_path: Path) -> Path:
    root = tmp_path / "proj"
    shutil.copytree(ROOT / "aicosim", root / "aicosim", ignore=shutil.ignore_patterns("__pycache__"))
    for pkg in ("controllers", "plants"):
        (root / pkg).mkdir()
        (root / pkg / "__init__.py").write_text("")
    (root / "plants" / "shared.py").write_text("FACTOR = 2.0\n")
    (root / "plants" / "a_fmu.py").write_text(textwrap.dedent('''
        from aicosim.facade import AicoSlave
        from aicosim.plants.shared import FACTOR

        class MiniA(AicoSlave):
            description = "mini A"
            def define(self):
                self.input("u", 0.0, "1", "in")
                self.output("y", "1", "out", depends=("u",))
            def step(self, t, h):
                self.y = FACTOR * self.u
        '''))
    (root / "plants" / "b_fmu.py").write_text(textwrap.dedent('''
        from aicosim.facade import AicoSlave

        class MiniB(AicoSlave):
            description = "mini B"
            def define(self):
                self.output("y", "1", "out", depends=())
            def step(self, t, h):
                self.y = t
        '''))
    return root


def _run_isolated(code: str, cwd: Path) -> subprocess.CompletedProcess:
    """Python without the project importable: no site .pth processing (-S), only site-packages on the path."""
    import sysconfig

    site = sysconfig.get_paths()["purelib"]
    prog = f"import sys; sys.path = [p for p in sys.path if p]; sys.path.append({site!r})\n" + code
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}     # a worktree's PYTHONPATH
    return subprocess.run([sys.executable, "-S", "-c", prog], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=env)


def test_rebuilds_only_what_changed(tmp_path):
    # in a subprocess: the mini project's packages have the project's names (plants, ...)
    root = _mini_project(tmp_path)
    out = tmp_path / "out"
    code = ("from aicosim.building import build; from pathlib import Path; import sys\n"
            f"r = build(Path({str(root)!r}), Path({str(out)!r})); print(','.join(sorted(r.rebuilt)))")
    env = dict(os.environ, PYTHONPATH=str(root))
    run = lambda: subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True,  # noqa: E731
                                 text=True, timeout=120)
    first = run()
    assert first.returncode == 0, first.stderr
    assert first.stdout.split() == ["MiniA.fmu,MiniB.fmu"]
    assert run().stdout.split() == []
    (root / "plants" / "shared.py").write_text("FACTOR = 3.0\n")   # only MiniA imports it
    assert run().stdout.split() == ["MiniA.fmu"]
    h = fmu_build_hash(out / "MiniA.fmu")
    assert h and len(h) == 64


def test_duplicate_fmu_names_are_refused(tmp_path):
    root = _mini_project(tmp_path)
    (root / "controllers" / "c_fmu.py").write_text((root / "plants" / "b_fmu.py").read_text())
    code = ("from aicosim.building import build; from pathlib import Path\n"
            f"build(Path({str(root)!r}), Path({str(tmp_path / 'out')!r}))")
    r = subprocess.run([sys.executable, "-c", code], cwd=root, env=dict(os.environ, PYTHONPATH=str(root)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "duplicate FMU name 'MiniB'" in r.stderr
    assert "b_fmu.py" in r.stderr and "c_fmu.py" in r.stderr


def test_fmus_run_where_the_project_is_not_importable(test_build, tmp_path):
    """Only the FMUs' own resources: a subprocess without the project or pythonfmu on its path."""
    for name in ("TestGain", "TestWalk"):
        shutil.copy(test_build.fmus[name], tmp_path / f"{name}.fmu")
    code = textwrap.dedent('''
        import importlib.util, json
        import sys
        for mod in ("aicosim", "testfmus", "controllers", "plants"):
            assert importlib.util.find_spec(mod) is None, mod + " is importable"
        from fmpy import simulate_fmu
        g = simulate_fmu("TestGain.fmu", stop_time=0.05, output_interval=0.01, start_values={"k": 3.0, "u": 2.0})
        w = simulate_fmu("TestWalk.fmu", stop_time=0.05, output_interval=0.01, start_values={"seed": 7})
        origin = sys.modules["aicosim.facade"].__file__
        print(json.dumps({"y": list(g["y"]), "x1": list(w["x[1]"]), "origin": origin}), flush=True)
        import os; os._exit(0)   # skip pythonfmu's exit-time double destruction
        ''')
    r = _run_isolated(code, tmp_path)
    assert r.returncode == 0, r.stderr
    import json

    import numpy as np
    from fmpy import simulate_fmu

    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["origin"].endswith("resources/aicosim/facade.py")   # the FMU's own copy
    assert not out["origin"].startswith(str(ROOT))
    assert out["y"][1:] == [6.0] * 5
    here = simulate_fmu(str(test_build.fmus["TestWalk"]), stop_time=0.05, output_interval=0.01,
                        start_values={"seed": 7})
    np.testing.assert_array_equal(out["x1"], here["x[1]"])


def test_many_instantiations_in_one_process(test_build, tmp_path):
    """pythonfmu 0.7 drops a reference at every instantiation; the entry module compensates."""
    shutil.copy(test_build.fmus["TestGain"], tmp_path / "TestGain.fmu")
    code = textwrap.dedent('''
        import os
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description("TestGain.fmu")
        d = extract("TestGain.fmu", unzipdir=os.path.abspath("TestGain"))   # in the test's folder
        for i in range(200):
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="TestGain", instanceName=f"g{i}")
            f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
            f.exitInitializationMode(); f.doStep(0.0, 0.1); f.terminate(); f.freeInstance()
        print("ok", flush=True)
        import os; os._exit(0)   # skip pythonfmu's exit-time double destruction
        ''')
    r = _run_isolated(code, tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
