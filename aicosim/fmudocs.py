"""Generate the FMU reference of ``docs/using-the-fmus.md`` from the built modelDescriptions.

``aicosim docs`` rewrites the part of the document between the markers
``<!-- fmu-list:begin -->`` and ``<!-- fmu-list:end -->`` (a one-line table of
every FMU) and between ``<!-- fmu-reference:begin -->`` / ``end`` (inputs,
outputs with their dependencies, parameters with units, default step of each
FMU), so nothing about an FMU is written twice.  ``aicosim docs --check``
fails if the document is stale (a test runs it).
"""
from __future__ import annotations

from pathlib import Path

from aicosim.errors import UserError

LIST = ("<!-- fmu-list:begin -->", "<!-- fmu-list:end -->")
REF = ("<!-- fmu-reference:begin -->", "<!-- fmu-reference:end -->")


def _md(path: Path):
    from fmpy import read_model_description

    return read_model_description(str(path))


def host_needs(fmu: Path) -> str:
    """The Python packages the FMU states it needs (``documentation/requirements.txt``, written by the
    build from the import closure it bundles; see :mod:`aicosim.requirements`)."""
    from aicosim.requirements import read_packages

    pk = read_packages(fmu)
    if pk is None:
        raise UserError(f"{fmu}: no documentation/requirements.txt (built by an older aicosim? rebuild it)")
    return ", ".join(pk) or "-"


def fmu_list(fmus: list[Path]) -> str:
    rows = ["| FMU | what it is | inputs | outputs | default step | host needs |", "|---|---|---|---|---|---|"]
    for f in sorted(fmus, key=lambda p: p.stem):
        md = _md(f)
        ins = sum(v.causality == "input" for v in md.modelVariables)
        outs = sum(v.causality == "output" for v in md.modelVariables)
        step = md.defaultExperiment.stepSize if md.defaultExperiment else ""
        rows.append(f"| `{md.modelName}` | {md.description or ''} | {ins} | {outs} | {step} s | {host_needs(f)} |")
    return "\n".join(rows)


def fmu_reference(fmus: list[Path]) -> str:
    out = []
    for f in sorted(fmus, key=lambda p: p.stem):
        md = _md(f)
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        out.append(f"### {md.modelName}\n\n{md.description or ''}\n")
        for kind, title in (("input", "Inputs"), ("output", "Outputs"), ("parameter", "Parameters")):
            vs = [v for v in md.modelVariables if v.causality == kind]
            if not vs:
                continue
            out.append(f"*{title}:* " + "; ".join(_one(v, deps) for v in vs) + "\n")
    return "\n".join(out)


def _one(v, deps) -> str:
    unit = f" [{v.unit}]" if v.unit else ""
    start = f" = {v.start}" if v.start is not None and v.causality != "output" else ""
    extra = ""
    if v.causality == "output":
        d = deps.get(v.name)
        extra = " (all inputs)" if d is None else (" (state)" if not d else
                                                   " (from " + ", ".join(x.name for x in d) + ")")
    desc = f": {v.description}" if v.description else ""
    return f"`{v.name}`{unit}{start}{extra}{desc}"


def _replace(text: str, markers: tuple[str, str], body: str, doc: Path) -> str:
    a, b = markers
    if a not in text or b not in text:
        raise UserError(f"{doc}: markers {a} / {b} are missing")
    head, rest = text.split(a, 1)
    _, tail = rest.split(b, 1)
    return f"{head}{a}\n{body}\n{b}{tail}"


def update(doc: Path, fmus: list[Path], check: bool = False) -> bool:
    """Rewrite (or, with ``check``, compare) the generated parts; True if the file is up to date."""
    text = doc.read_text()
    new = _replace(text, LIST, fmu_list(fmus), doc)
    new = _replace(new, REF, fmu_reference(fmus), doc)
    if new == text:
        return True
    if not check:
        doc.write_text(new)
    return False
