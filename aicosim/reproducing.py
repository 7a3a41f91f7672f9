"""``aicosim reproduce``: the numbers of docs/reproduction.md regenerated from runs, and checked.

The document keeps its hand-written prose; each number that comes from a run is
a *marked value*::

    <!--n:lnt.r1.y_sys-->0.2506<!--/n-->

HTML comments are not rendered (on GitHub either), so a reader sees ``0.2506``.
An *experiment* (``aicosim/experiments/<paper>.py``) runs loops through the
library (:func:`aicosim.stepping.simulate` on the built SSPs) and returns named
numbers; each name is declared with its printed format (a Python format spec,
e.g. ``.4f``, ``.2g``, ``.1e``, ``d``).  ``aicosim reproduce [PAPER|EXPERIMENT ...]``
runs the experiments (in parallel, one Dask task each, as ``aicosim sweep``
does), rewrites the marked values and redraws the experiments' figures in
``docs/figures/``.  ``--check`` rewrites nothing and fails (exit 1) naming the
section, the row and the number when a committed value differs from the
regenerated one by more than half a unit of its last printed digit (i.e. it
would print differently, up to a 1e-9 relative slack for the rounding edge).

Rules that ``--check`` enforces on the document as well:

* a marker whose name no experiment declares is an error (a typo cannot pass);
* a *converted row* is a table row holding at least one marker; in its "ours"
  (or "result") column every number must be inside a marker, except numbers in code spans
  (test names and the bounds tests assert, e.g. ```assert < 1e-10```), in
  references (``eq. (17)``, ``Ex. 1``, ``Fig. 6(b)``, ``row 8``, ``ordering 1``, ...),
  inside identifiers (``w1``, ``u_C0``, ``e(k-1)``), and explicitly *given*
  values (settings, not results) written ``<!--g-->T = 10 ms<!--/g-->``;
* a format spec that starts with ``~`` (``~.1e``) declares a number that depends on the CPU's
  rounding: a rounding residual (1e-15 of a closed form), or a draw of a chaotic or diverging run
  (docs/reproduction.md, "Numbers and the CPU").  It is filled like any other; ``--check`` lists a
  changed one as *varies* (printed, not a failure), since another CPU's numpy and OpenBLAS kernels
  legitimately give another value;
* ``<paper>.wall`` markers hold the reproduction's wall time; they are filled
  by a run of the whole paper and never checked (they vary from run to run).

Rows without a marker are listed by ``--check`` as "not converted" (not an
error): that list is what remains to be turned into experiments.
"""
from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from aicosim.errors import UserError

MARKER = re.compile(r"<!--n:([A-Za-z0-9_.\-]+)-->(.*?)<!--/n-->")
GIVEN = re.compile(r"<!--g-->(.*?)<!--/g-->")
CODE = re.compile(r"`[^`]*`")
REFERENCE = re.compile(
    r"\b(?:eqs?\.|Eqs?\.|Ex\.|Figs?\.|Rem\.|Remark|Sec\.|Secs\.|rows?|orderings?|Theorem|Lemma|App\.|Table|"
    r"Assumptions?|finding)\s*\(?\d+(?:\.\d+)?\)?(?:\([a-z]\))?"
    r"(?:\s*(?:,|and|-|\+|or)\s*\(?\d+(?:\.\d+)?\)?(?:\([a-z]\))?)*")
IDENT = re.compile(r"[A-Za-z_][A-Za-z_0-9]*\d[A-Za-z_0-9]*|\([^()]*[a-z][^()]*\)|\^\d+|\(-1\)|\bk\s*=\s*-?\d+|"
                   r"\b1/(?=[a-z(])")
WALL = "wall"
#: the format-spec prefix of a number that depends on the CPU's rounding (see the module docstring)
VARIES = "~"


# ------------------------------------------------------------------ experiments
@dataclass
class Context:
    """What an experiment gets: the built artefacts, a private temp folder, the figure folder or None."""
    ssps: dict[str, Path]
    fmus: dict[str, Path]
    tmp: Path
    figures: Path | None          # None: do not draw (a --check run)


@dataclass(frozen=True)
class Experiment:
    name: str                     # "lnt.open_loop"
    paper: str                    # "lnt"
    func: Callable[[Context], dict]
    numbers: dict[str, str]       # number name -> format spec
    figures: tuple[str, ...] = ()  # files in docs/figures it draws
    fast: bool = False            # part of the CI subset (seconds, not minutes)


REGISTRY: dict[str, Experiment] = {}


def experiment(paper: str, name: str, numbers: dict[str, str], figures: tuple[str, ...] = (), fast: bool = False):
    """Declare an experiment: ``func(ctx) -> {number name: value}`` producing exactly ``numbers``."""
    def deco(func):
        full = f"{paper}.{name}"
        for n in numbers:
            if not n.startswith(paper + ".") or n.endswith("." + WALL):
                raise ValueError(f"experiment {full}: number {n!r} must start with {paper!r}. and not be a wall time")
            for other in REGISTRY.values():
                if n in other.numbers:
                    raise ValueError(f"number {n!r} declared by {other.name} and {full}")
        REGISTRY[full] = Experiment(full, paper, func, dict(numbers), tuple(figures), fast)
        return func
    return deco


def load_registry() -> dict[str, Experiment]:
    import aicosim.experiments  # noqa: F401  (registers every paper's experiments)

    return REGISTRY


def papers() -> list[str]:
    return sorted({e.paper for e in load_registry().values()})


def select(names: list[str], fast: bool = False) -> list[Experiment]:
    """PAPER or PAPER.EXPERIMENT names (none: everything); ``fast`` keeps only the CI subset."""
    reg = load_registry()
    if not names:
        chosen = list(reg.values())
    else:
        chosen = []
        for n in names:
            hit = [e for e in reg.values() if e.paper == n or e.name == n]
            if not hit:
                raise UserError(f"reproduce: no paper or experiment {n!r} (papers: {', '.join(papers())}; "
                                f"experiments: {', '.join(sorted(reg))})")
            chosen += [e for e in hit if e not in chosen]
    return [e for e in chosen if e.fast or not fast]


def declared_numbers() -> dict[str, str]:
    out = {}
    for e in load_registry().values():
        out.update(e.numbers)
    return out


def format_value(value, spec: str) -> str:
    """``format(value, spec)``; a ``g`` spec keeps its trailing zeros (0.090 for ``.2g``, not 0.09).

    Exponents are written the way the document writes them: 4.95e-6, 1e39 (not 4.95e-06, 1e+39).
    """
    if isinstance(value, str):
        return value
    spec = spec.removeprefix(VARIES)
    if spec.endswith("g") and "#" not in spec:
        text = format(value, "#" + spec)
        mant, e, exp = text.partition("e")
        text = mant.rstrip(".") + e + exp
    else:
        text = format(value, spec)
    mant, e, exp = text.partition("e")
    if e:
        sign = "-" if exp.startswith("-") else ""
        text = f"{mant}e{sign}{exp.lstrip('+-').lstrip('0') or '0'}"
    return text


# ------------------------------------------------------------------ running
def run_experiment(name: str, ssps: dict, fmus: dict, figures: str | None) -> dict:
    """One experiment (executed on a Dask worker or in this process): {"values", "wall"} or {"error"}."""
    from aicosim.building import _ensure_importable, default_packages, project_root
    from aicosim.sweeping import _exit_quietly_at_shutdown

    _exit_quietly_at_shutdown()
    _ensure_importable(default_packages(project_root()))
    exp = load_registry()[name]
    import logging

    logging.getLogger().setLevel(logging.ERROR)      # the FMUs' guard reports: the numbers are the output
    from aicosim.safety import private_dir

    t0 = time.perf_counter()
    # a private folder (aicosim_reproduce.<pid>.*): a killed worker's is removed by the next aicosim process
    with private_dir("reproduce") as tmp:
        ctx = Context({k: Path(v) for k, v in ssps.items()}, {k: Path(v) for k, v in fmus.items()}, Path(tmp),
                      Path(figures) if figures else None)
        started = time.time()
        values = exp.func(ctx)
    wall = time.perf_counter() - t0
    if figures:
        stale = [f for f in exp.figures if not (Path(figures) / f).is_file()
                 or (Path(figures) / f).stat().st_mtime < started - 1.0]
        if stale:
            return {"error": f"experiment {name} declares figures it did not draw: {', '.join(stale)}"}
    missing = sorted(set(exp.numbers) - set(values))
    extra = sorted(set(values) - set(exp.numbers))
    if missing or extra:
        return {"error": f"experiment {name} returned {len(values)} numbers: missing {missing}, undeclared {extra}"}
    for k, v in values.items():
        if not isinstance(v, str) and not (isinstance(v, (int, float)) and math.isfinite(v)):
            return {"error": f"experiment {name}: number {k} = {v!r} is not a finite number"}
    return {"values": values, "wall": wall}


def run_all(experiments: list[Experiment], *, figures: Path | None, workers: int | None = None,
            progress: bool = True) -> dict[str, dict]:
    """Run the experiments, in parallel on a local Dask cluster unless ``workers == 1``."""
    from aicosim.building import build

    report = build()
    ssps = {k: str(v) for k, v in report.ssps.items()}
    fmus = {k: str(v) for k, v in report.fmus.items()}
    fig = str(figures) if figures else None
    n = min(workers or os.cpu_count() or 1, len(experiments))
    results: dict[str, dict] = {}
    # longest first, so the two cores finish together
    order = sorted(experiments, key=lambda e: e.fast)
    if n <= 1:
        for e in order:
            results[e.name] = _guarded(e.name, ssps, fmus, fig)
            if progress:
                _say(e.name, results[e.name])
        return results
    from dask.distributed import as_completed

    from aicosim.sweeping import local_client

    with local_client("reproduce", n) as client:
        futures = {client.submit(_guarded, e.name, ssps, fmus, fig, key=f"aicosim-reproduce-{e.name}-{time.time_ns()}",
                                 pure=False): e.name for e in order}
        for fut in as_completed(futures):
            name = futures[fut]
            try:
                results[name] = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker died
                results[name] = {"error": f"experiment {name}: task failed: {exc!r}"}
            if progress:
                _say(name, results[name])
    return results


def _guarded(name, ssps, fmus, fig) -> dict:
    try:
        return run_experiment(name, ssps, fmus, fig)
    except Exception as exc:  # noqa: BLE001 - reported as the experiment's failure, the others go on
        import traceback

        return {"error": f"experiment {name} failed: {exc!r}\n{traceback.format_exc()}"}


def _say(name: str, out: dict) -> None:
    import sys

    msg = f"failed: {out['error'].splitlines()[0]}" if "error" in out else f"{len(out['values'])} numbers, {out['wall']:.1f} s"
    print(f"  {name}: {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------ the document
@dataclass
class Mark:
    name: str
    text: str
    line: int                     # 1-based
    start: int                    # offsets of the value text in the document
    end: int


@dataclass
class Row:
    line: int
    section: str
    label: str
    cells: list[str]
    header: list[str]


@dataclass
class Problem:
    line: int
    where: str
    message: str
    file: str = "docs/reproduction.md"

    def __str__(self):
        return f"{self.file}:{self.line}: {self.where}: {self.message}"


def split_cells(line: str) -> list[str]:
    """Cells of a markdown table row (``\\|`` is an escaped pipe, not a separator)."""
    body = line.strip()
    if body.startswith("|"):
        body = body[1:]
    if body.endswith("|") and not body.endswith("\\|"):
        body = body[:-1]
    return [c.strip() for c in re.split(r"(?<!\\)\|", body)]


def parse_document(text: str) -> tuple[list[Mark], dict[int, Row]]:
    """The marks (with line numbers) and the table rows (by line) of the document."""
    marks = []
    line_starts = [0] + [m.end() for m in re.finditer("\n", text)]
    import bisect

    for m in MARKER.finditer(text):
        line = bisect.bisect_right(line_starts, m.start())
        marks.append(Mark(m.group(1), m.group(2), line, m.start(2), m.end(2)))
    rows: dict[int, Row] = {}
    lines = text.split("\n")
    section, header = "", None
    for i, ln in enumerate(lines):
        if ln.startswith("#"):
            section = ln.lstrip("#").strip()
            header = None
        if not ln.startswith("|"):
            header = None if not ln.strip() else header
            continue
        if i + 1 < len(lines) and re.match(r"^\|\s*:?-{3}", lines[i + 1]) and header is None:
            header = [c.lower() for c in split_cells(ln)]
            continue
        if re.match(r"^\|\s*:?-{3}", ln) or header is None:
            continue
        cells = split_cells(ln)
        label = MARKER.sub(lambda mm: mm.group(2), cells[0]) if cells else ""
        if label.isdigit() and len(cells) > 1:
            label = f"row {label} ({_short(cells[1])})"
        else:
            label = f"row '{_short(label)}'"
        rows[i + 1] = Row(i + 1, section, label, cells, header)
    return marks, rows


def _short(s: str, n: int = 50) -> str:
    s = MARKER.sub(lambda m: m.group(2), s)
    return s if len(s) <= n else s[:n - 3] + "..."


def bare_numbers(cell: str) -> list[str]:
    """Numbers in a cell that are neither marked, nor code, references, identifiers or given values."""
    s = MARKER.sub(" ", cell)
    s = GIVEN.sub(" ", s)
    s = CODE.sub(" ", s)
    s = REFERENCE.sub(" ", s)
    s = IDENT.sub(" ", s)
    return re.findall(r"\d[\d.eE+\-]*", s)


def within_precision(committed: str, value, spec: str) -> bool:
    """True if ``value`` prints as ``committed`` or lies within half a unit of its last printed digit."""
    if format_value(value, spec) == committed:
        return True
    if isinstance(value, str):
        return False
    spec = spec.removeprefix(VARIES)
    txt = committed.strip().replace("\u2212", "-")
    try:
        c = float(txt)
    except ValueError:
        return False
    mant, _, exp = txt.lower().partition("e")
    decimals = len(mant.partition(".")[2]) if "." in mant else 0
    unit = 10.0 ** (-decimals + (int(exp) if exp else 0))
    if "g" in spec and "." not in mant and not exp:
        unit = 1.0
    return abs(float(value) - c) <= 0.5 * unit * (1 + 1e-9) + 1e-300


def where(rows: dict[int, Row], mark_line: int, section_of) -> str:
    r = rows.get(mark_line)
    if r:
        return f"{r.section}, {r.label}"
    return f"{section_of(mark_line)}, prose"


def _section_finder(text: str):
    heads = [(i + 1, ln.lstrip("#").strip()) for i, ln in enumerate(text.split("\n")) if ln.startswith("#")]

    def section_of(line):
        s = ""
        for ln, h in heads:
            if ln <= line:
                s = h
        return s
    return section_of


def lint(text: str, declared: dict[str, str]) -> list[Problem]:
    """Unknown marker names, converted rows with bare numbers in "ours", rows with mismatched cells."""
    marks, rows = parse_document(text)
    section_of = _section_finder(text)
    probs = []
    seen = {}
    for m in marks:
        if m.name.endswith("." + WALL):
            if m.name[: -len(WALL) - 1] not in {n.split(".")[0] for n in declared}:
                probs.append(Problem(m.line, where(rows, m.line, section_of), f"wall-time marker {m.name!r}: no such paper"))
            continue
        if m.name not in declared:
            probs.append(Problem(m.line, where(rows, m.line, section_of),
                                 f"marker {m.name!r}: no experiment produces this number"))
        if m.name in seen and seen[m.name] != m.text:
            probs.append(Problem(m.line, where(rows, m.line, section_of),
                                 f"marker {m.name!r} appears twice with different values ({seen[m.name]} / {m.text})"))
        seen[m.name] = m.text
    for row in rows.values():
        raw_line = text.split("\n")[row.line - 1]
        if not MARKER.search(raw_line):
            continue
        if len(row.cells) != len(row.header):
            probs.append(Problem(row.line, f"{row.section}, {row.label}",
                                 f"{len(row.cells)} cells under a header of {len(row.header)} (an unescaped '|'?)"))
            continue
        col = _ours(row.header)
        if col is None:
            continue
        bare = bare_numbers(row.cells[col])
        if bare:
            probs.append(Problem(row.line, f"{row.section}, {row.label}",
                                 f"numbers in 'ours' without a marker: {', '.join(bare)}"))
    return probs


OURS = ("ours", "result")


def _ours(header: list[str]) -> int | None:
    """The column holding our numbers ("ours"; "result" in the sweep tables)."""
    return next((j for j, h in enumerate(header) if h in OURS), None)


def unconverted_rows(text: str) -> list[Row]:
    """Table rows without a marker whose "ours" column holds numbers (what is left to convert)."""
    marks, rows = parse_document(text)
    lines = text.split("\n")
    out = []
    for r in rows.values():
        col = _ours(r.header)
        if col is not None and not MARKER.search(lines[r.line - 1]):
            if col < len(r.cells) and bare_numbers(r.cells[col]):
                out.append(r)
    return out


def compare(text: str, values: dict[str, object], declared: dict[str, str], *,
            varying: bool = False) -> list[Problem]:
    """Marked values that differ from the regenerated ones beyond their printed precision: those
    declared exact (the check's failures), or with ``varying`` those declared ``~`` (CPU-dependent)."""
    marks, rows = parse_document(text)
    section_of = _section_finder(text)
    probs = []
    for m in marks:
        if m.name not in values:
            continue
        spec = declared[m.name]
        if spec.startswith(VARIES) != varying:
            continue
        if not within_precision(m.text, values[m.name], spec):
            probs.append(Problem(m.line, where(rows, m.line, section_of),
                                 f"{m.name}: committed {m.text}, regenerated {format_value(values[m.name], spec)}"))
    return probs


def fill(text: str, values: dict[str, object], declared: dict[str, str]) -> tuple[str, list[str]]:
    """The document with every marked value in ``values`` rewritten; and the list of changes."""
    marks, _ = parse_document(text)
    out, pos, changes = [], 0, []
    for m in marks:
        if m.name not in values:
            continue
        new = format_value(values[m.name], declared.get(m.name, ".0f"))
        if new != m.text:
            changes.append(f"line {m.line}: {m.name}: {m.text} -> {new}")
        out.append(text[pos:m.start])
        out.append(new)
        pos = m.end
    out.append(text[pos:])
    return "".join(out), changes


def missing_markers(text: str, experiments: list[Experiment]) -> list[str]:
    """Declared numbers of the chosen experiments that the document does not show (informational)."""
    names = {m.name for m in parse_document(text)[0]}
    return sorted(n for e in experiments for n in e.numbers if n not in names)


# ------------------------------------------------------------------ the command
@dataclass
class Outcome:
    problems: list[Problem] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    changes: list[str] = field(default_factory=list)
    unconverted: list[Row] = field(default_factory=list)
    walls: dict[str, float] = field(default_factory=dict)
    varies: list[Problem] = field(default_factory=list)     # CPU-dependent numbers that differ (not failures)


def reproduce(doc: Path, names: list[str], *, check: bool, fast: bool = False, workers: int | None = None,
              figures: Path | None = None, progress: bool = True) -> Outcome:
    """Run the chosen experiments; fill (or, with ``check``, compare) the document's marked values."""
    from aicosim.observing import _atomic_target

    text = doc.read_text()
    declared = declared_numbers()
    out = Outcome()
    out.problems = lint(text, declared)
    out.unconverted = unconverted_rows(text)
    chosen = select(names, fast)
    if not chosen:
        raise UserError("reproduce: the selection holds no experiment")
    if figures is not None and not check:
        try:
            figures.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UserError(f"reproduce: cannot create the figure folder {figures}: {e.strerror}") from None
    results = run_all(chosen, figures=None if check else figures, workers=workers, progress=progress)
    values: dict[str, object] = {}
    for e in chosen:
        r = results[e.name]
        if "error" in r:
            out.failures.append(r["error"])
        else:
            values.update(r["values"])
    reg = load_registry()
    for paper in {e.paper for e in chosen}:
        mine = [e for e in reg.values() if e.paper == paper]
        if all(e in chosen and "error" not in results[e.name] for e in mine):
            out.walls[paper] = sum(results[e.name]["wall"] for e in mine)
    if check:
        out.problems += compare(text, values, declared)
        out.varies = compare(text, values, declared, varying=True)
    for p in out.problems + out.varies:
        p.file = str(doc)
    if check:
        return out
    allvals = dict(values)
    allvals.update({f"{p}.{WALL}": w for p, w in out.walls.items()})
    decl = dict(declared)
    decl.update({f"{p}.{WALL}": ".0f" for p in out.walls})
    text = doc.read_text()          # again: the document may have been edited while the experiments ran
    new, out.changes = fill(text, allvals, decl)
    if new != text:
        tmp = _atomic_target(doc)
        tmp.write_text(new)
        os.replace(tmp, doc)
    return out
