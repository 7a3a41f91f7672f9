"""The README's two commands stay true: CI runs exactly its test command; the main job names a real loop."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)\n```", text, flags=re.S)
    return blocks[0].strip(), blocks[1].strip()


def test_ci_runs_exactly_the_readme_test_command():
    _, test_cmd = _readme_commands()
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.strip().startswith("#")]
    assert ci[-1] == test_cmd


def test_main_job_runs_an_existing_loop_to_csv_and_plot():
    main_cmd, _ = _readme_commands()
    m = re.search(r"aicosim run (\S+) --output (\S+\.csv) --plot (\S+\.png)", main_cmd)
    assert m, main_cmd
    assert (ROOT / "ssp" / m.group(1) / "SystemStructure.ssd").is_file()
    assert main_cmd.startswith("python3 -m pip install -e .")


def test_fmu_documentation_is_generated_from_the_current_fmus(project_build):
    from aicosim.fmudocs import update

    doc = ROOT / "docs" / "using-the-fmus.md"
    assert update(doc, list(project_build.fmus.values()), check=True), "run: aicosim docs"
    text = doc.read_text()
    for name in project_build.fmus:
        assert f"| `{name}` |" in text and f"### {name}" in text


def test_main_job_command_works_shortened(tmp_path, project_build, capsys):
    """The README's main-job command, with a shorter stop time, writes a CSV and a plot."""
    import numpy as np
    from fmpy.util import read_csv

    from aicosim.cli import main

    main_cmd, _ = _readme_commands()
    m = re.search(r"aicosim run (\S+) --output (\S+\.csv) --plot (\S+\.png)", main_cmd)
    csv_path, png = tmp_path / m.group(2), tmp_path / m.group(3)
    assert main(["run", m.group(1), "--stop-time", "5", "--output", str(csv_path), "--plot", str(png), "-q"]) == 0
    r = read_csv(str(csv_path))
    assert len(r) == 5001 and np.isfinite(r["plant.y"]).all()
    assert png.stat().st_size > 20_000
    capsys.readouterr()


# ---------------------------------------------------------------- docs/models.md and references

# Spelled in pieces so that this file does not contain what it forbids.
_FORBIDDEN = ("../" + "shared", "plant" + "_models", "shared" + "/design.md", "shared" + "/papers",
              "shared" + "/fmi_notes", "fmi" + "_notes.md", "seed" + "_papers")


def _tracked_files():
    import subprocess

    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
        names = [n for n in out.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):      # not a git checkout: every source file
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()
                 and not {".git", "fmus", "_build", "__pycache__"} & set(p.relative_to(ROOT).parts)]
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def _text(path):
    try:
        return path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return ""


def test_nothing_in_the_repository_refers_to_files_outside_it():
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}"
            for p in _tracked_files() for i, line in enumerate(_text(p).splitlines(), 1)
            if any(s in line for s in _FORBIDDEN)]
    assert not hits, "references to files outside the repository:\n" + "\n".join(hits)


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def _models_sections():
    """{anchor: section text} of docs/models.md, one per '## ' heading."""
    text = (ROOT / "docs" / "models.md").read_text()
    parts = re.split(r"^## (.+)$", text, flags=re.M)
    return {_slug(parts[i]): parts[i + 1] for i in range(1, len(parts), 2)}


def test_every_models_md_anchor_that_is_cited_exists():
    anchors = set(_models_sections())
    assert len(anchors) >= 25, sorted(anchors)       # 28 sections today
    cited = []
    for p in _tracked_files():
        text = _text(p)
        cited += [(p, a) for a in re.findall(r"models\.md#([A-Za-z0-9_\-]+)", text)]
        if p.name == "models.md":
            cited += [(p, a) for a in re.findall(r"\]\(#([A-Za-z0-9_\-]+)\)", text)]
    missing = sorted({f"{p.relative_to(ROOT)}: #{a}" for p, a in cited if a not in anchors})
    assert not missing, "cited anchors without a heading in docs/models.md:\n" + "\n".join(missing)
    # the code does point at it: FMU descriptions, docstrings and SSD comments (133 today)
    assert len(cited) >= 50, len(cited)


def _plant_facades():
    import importlib
    import inspect

    from aicosim.facade import AicoSlave

    out = []
    for f in sorted((ROOT / "plants").glob("*_fmu.py")):
        mod = importlib.import_module(f"aicosim.plants.{f.stem}")
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if (issubclass(cls, AicoSlave) and cls.__module__ == mod.__name__
                    and not cls.__dict__.get("abstract", False)):
                out.append(cls)
    return out


def _facade_defaults(cls):
    """{parameter name (vector elements as name[i]): default} of a facade, without 'decimation'."""
    import tempfile

    with tempfile.TemporaryDirectory() as res:
        slave = cls(instance_name="docs", resources=res)
    return {v.name: v.getter() for v in slave.vars.values()
            if v.causality.name == "parameter" and v.name != "decimation"}


def _number(item: str):
    tok = item.strip().split(" ")[0]
    if tok in ("true", "false"):
        return tok == "true"
    if re.fullmatch(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?/\d+(\.\d+)?", tok):
        a, b = tok.split("/")
        return float(a) / float(b)
    try:
        return float(tok)
    except ValueError:
        return None


def _table_defaults(section: str):
    """{name or name[i]: value} from the rows '| `name`, ... | value, ... | source |' of a section."""
    out = {}
    for row in re.findall(r"^\| (`[^|]+) \| ([^|]+) \|", section, flags=re.M):
        names, values = row
        items = [_number(v) for v in values.split(", ")]
        vec = re.fullmatch(r"`(\w+)\[1\]`\.\.`\1\[(\d+)\]`", names.strip())
        if vec:
            keys = [f"{vec.group(1)}[{i}]" for i in range(1, int(vec.group(2)) + 1)]
        else:
            keys = re.findall(r"`(\w+(?:\[\d+\])?)`", names)
        if len(items) == 1 and len(keys) > 1:
            items = items * len(keys)
        if len(items) == len(keys):
            out.update({k: v for k, v in zip(keys, items) if v is not None})
    return out


def test_every_plant_and_hardware_fmu_has_its_parameters_and_defaults_in_models_md():
    """Each FMU of plants/ is named in one section of docs/models.md ('FMU: `Name`' or 'FMUs: ...'),
    and that section's tables give every parameter with the facade's default value."""
    import math

    sections = _models_sections()
    facades = _plant_facades()
    assert len(facades) >= 20, [c.__name__ for c in facades]         # 23 today
    problems, checked = [], 0
    for cls in facades:
        name = cls.__name__
        home = [a for a, text in sections.items()
                if re.search(rf"^FMUs?: [^\n]*`{name}`", text, flags=re.M)]
        if len(home) != 1:
            problems.append(f"{name}: named in {len(home)} sections of docs/models.md ({home})")
            continue
        table = _table_defaults(sections[home[0]])
        for pname, default in _facade_defaults(cls).items():
            if pname not in table:
                problems.append(f"{name}.{pname}: no table row in docs/models.md#{home[0]}")
                continue
            doc = table[pname]
            ok = (doc == default) if isinstance(default, (bool, str)) else math.isclose(
                float(doc), float(default), rel_tol=1e-9, abs_tol=1e-12)
            checked += 1
            if not ok:
                problems.append(f"{name}.{pname}: docs/models.md#{home[0]} says {doc}, the FMU's default is "
                                f"{default}")
    assert not problems, "\n".join(problems)
    assert checked >= 200, checked        # every parameter of the 23 FMUs: 238 today


def _drive(slave, u, steps, h):
    slave.setup_experiment(0.0, None, None)
    slave.u = u
    slave.exit_initialization_mode()
    ys = []
    for k in range(steps):
        assert slave.do_step(k * h, h)
        ys.append((slave.y, slave.dy))
    return ys


def test_developing_md_facade_example_runs_and_matches_the_real_fmu(tmp_path):
    """The Python block of docs/developing.md is real: it imports, defines a facade whose variables
    are those of plants.lnt_plants_fmu.SingleLinkArm (same names, starts, units), and stepped like an
    importer would step it, it gives bit-identical outputs to the real FMU."""
    from aicosim.plants.lnt_plants_fmu import SingleLinkArm as Real

    text = (ROOT / "docs" / "developing.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    namespace = {"__name__": "developing_example"}
    exec(compile(blocks[0], "docs/developing.md", "exec"), namespace)
    Example = namespace["SingleLinkArm"]
    ex, real = (cls(instance_name="dev", resources=str(tmp_path)) for cls in (Example, Real))
    real_vars = {v.name: v for v in real.vars.values()}
    for v in ex.vars.values():
        assert v.name in real_vars, v.name
        r = real_vars[v.name]
        assert (v.causality, v.start, ex._units.get(v.name)) == (r.causality, r.start, real._units.get(v.name))
    got = _drive(ex, 1.0, 2000, 1e-3)
    want = _drive(real, 1.0, 2000, 1e-3)
    assert got == want
    # and it is the arm of docs/models.md#single-link-arm: y'' + y' + sin y = u, u = 1 held, from rest,
    # against scipy's solve_ivp at tight tolerance (RK4 at 1 ms: measured difference 9e-14 rad at 2 s)
    from scipy.integrate import solve_ivp
    import math

    sol = solve_ivp(lambda t, x: [x[1], 1.0 - x[1] - math.sin(x[0])], (0.0, 2.0), [0.0, 0.0],
                    rtol=1e-12, atol=1e-14)
    assert abs(got[-1][0] - sol.y[0, -1]) < 1e-9, (got[-1][0], sol.y[0, -1])


def test_every_loop_that_uses_a_plant_fmu_is_named_in_its_models_md_section():
    """docs/models.md says which loops use each model (by name, or by a pattern such as `robot_*`)."""
    import fnmatch

    from lxml import etree

    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    sections = _models_sections()
    home = {}
    for cls in _plant_facades():
        for anchor, text in sections.items():
            if re.search(rf"^FMUs?: [^\n]*`{cls.__name__}`", text, flags=re.M):
                home[cls.__name__] = text
    missing, pairs = [], 0
    for ssd in sorted((ROOT / "ssp").glob("*/SystemStructure.ssd")):
        loop = ssd.parent.name
        for fmu in sorted({c.get("source", "").rsplit("/", 1)[-1].removesuffix(".fmu")
                           for c in etree.parse(str(ssd)).getroot().iterfind(".//ssd:Component", ns)}):
            if fmu not in home:
                continue                           # a controller
            pairs += 1
            names = set(re.findall(r"`([a-z0-9_*]+)`", home[fmu]))
            if not any(fnmatch.fnmatch(loop, n) for n in names):
                missing.append(f"{loop} uses {fmu}, not named in its section")
    assert not missing, "\n".join(missing)
    assert pairs >= 100, pairs            # (loop, plant FMU) pairs: 105 today


def test_every_benchmark_the_docs_name_exists_and_every_generated_block_has_its_writer():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    named = {m for p in docs for m in re.findall(r"benchmarks/(\w+)\.py", p.read_text())}
    named |= {m for m in re.findall(r"`(\w+_cost)\.py`", (ROOT / "docs" / "performance.md").read_text())}
    missing = sorted(n for n in named if not (ROOT / "benchmarks" / f"{n}.py").is_file())
    assert named and not missing, f"benchmarks named in the docs but not in benchmarks/: {missing}"
    blocks = re.findall(r"<!-- begin generated: (\w+) -->", (ROOT / "docs" / "performance.md").read_text())
    writers = {m for p in (ROOT / "benchmarks").glob("*.py")
               for m in re.findall(r'replace_block\([^,]+, "(\w+)"', p.read_text())}
    assert blocks and set(blocks) <= writers, f"generated blocks without a benchmark writing them: {set(blocks) - writers}"


def test_compare_results_tells_a_one_ulp_change_from_an_identical_run(tmp_path):
    import math
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from compare_results import difference
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    rows = [(0.0, 1.0, -2.0), (0.001, 0.3, 4.5), (0.002, 0.7, 1e-3)]
    text = lambda rs: '"time","a.y","b.u"\n' + "".join(",".join(repr(v) for v in r) + "\n" for r in rs)  # noqa: E731
    before, same, nudged, short = (tmp_path / f"{n}.csv" for n in ("before", "same", "nudged", "short"))
    before.write_text(text(rows))
    same.write_text(text(rows))
    nudged.write_text(text([rows[0], (0.001, math.nextafter(0.3, 1.0), 4.5), rows[2]]))
    short.write_text(text(rows[:2]))
    assert difference(before, same, prefix=False) == "identical"
    d = difference(before, nudged, prefix=False)
    assert "max abs 5.55e-17" in d and "a.y" in d and "first difference at t = 0.001" in d, d
    assert difference(before, short, prefix=True) == "identical"
    assert "rows 3 before, 2 after" in difference(before, short, prefix=False)


def test_performance_md_lists_every_output_computed_when_read():
    import importlib
    import inspect

    from aicosim.facade import AicoSlave

    text = (ROOT / "docs" / "performance.md").read_text()
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| (\w+) \| (.*?) \|", text, flags=re.M)}
    missing = []
    for pkg in ("controllers", "plants"):
        for f in sorted((ROOT / pkg).glob("*_fmu.py")):
            mod = importlib.import_module(f"aicosim.{pkg}.{f.stem}")
            for _, cls in inspect.getmembers(mod, inspect.isclass):
                if not (issubclass(cls, AicoSlave) and cls.__module__ == mod.__name__
                        and not cls.__dict__.get("abstract")):
                    continue
                computed = {re.sub(r"\[\d+\]$", "[i]", n) for n in cls(instance_name="x")._computed}
                missing += [f"{cls.__name__}.{n}" for n in sorted(computed)
                            if f"`{n}`" not in rows.get(cls.__name__, "")]
    assert not missing, f"outputs computed when read but not in docs/performance.md's table: {missing}"


def test_profile_loop_sees_every_models_python_in_the_masters_process(project_build):
    """benchmarks/profile_loop.py's premise: the FMUs' Python runs on the master's thread, so
    cProfile counts each model's calls (one core step per macro step of a 1 kHz loop) and the
    per-file report attributes them to the model's source file."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from profile_loop import profile, report
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    steps = 300
    plain, stats = profile("backstepping_scalar", steps, warm=10)
    calls = {(Path(f).name, func): n for (f, _, func), (_, n, _, _, _) in stats.stats.items()}
    assert calls[("honn_backstepping.py", "step")] == steps        # the controller core, once per step
    assert calls[("honn_plants.py", "step")] == steps               # the plant core, once per step
    text = report("backstepping_scalar", steps, plain, stats, top=5)
    lines = text.splitlines()
    assert len([ln for ln in lines if "% " in ln and "(" in ln]) == 5, text
    by_file = {ln.split()[-1]: float(ln.split()[1]) for ln in lines[lines.index(next(
        ln for ln in lines if ln.startswith("  own time per project file"))) + 1:]}
    assert "controllers/honn_backstepping.py" in by_file and "plants/honn_plants.py" in by_file, text
    assert 0.0 < by_file["controllers/honn_backstepping.py"] < plain * 10, text
