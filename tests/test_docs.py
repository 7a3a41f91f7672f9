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
