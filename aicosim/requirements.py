"""What an FMU needs from the Python that runs it, found from the code it bundles, and said by the FMU.

:func:`third_party_imports` reads the import closure the FMU bundles (``ast``):

* an import at module level of a bundled module is needed (the module runs when
  the FMU is instantiated);
* an import inside a function or class (a lazy one, like ``from scipy.signal
  import cont2discrete`` in a core's method) is needed only if that function or
  class is reachable from the facade: from the facade class, every name its body
  uses is followed to the top-level function or class it denotes (through
  ``from m import X as Y`` and ``import m as y; y.X``), transitively.

Standard-library modules and the bundled packages (the project's and
pythonfmu's runtime) are not requirements.  The build writes what it found to
the FMU's ``documentation/`` (``_main.html``, ``requirements.txt``) and to
``resources/aicosim_python.txt``, and the entry module checks it before anything
else: a missing package or another Python version fails ``fmi2Instantiate``
with a message naming them (the FMU shim passes it to the host even without
debug logging).
"""
from __future__ import annotations

import ast
import html
import importlib.metadata
import sys
from dataclasses import dataclass
from pathlib import Path

BUNDLED = {"pythonfmu"}


@dataclass
class _Module:
    name: str
    defs: dict[str, ast.AST]            # top-level functions and classes
    aliases: dict[str, tuple[str, str | None]]   # local name -> (module, attribute or None for a module)
    eager: set[str]                     # top-level modules imported when the module runs
    lazy: dict[str, set[str]]           # top-level def -> top-level modules imported inside it


def _imports(node: ast.AST, package: str) -> list[tuple[str, str, str | None]]:
    """(local name, module, attribute) for an import statement."""
    out = []
    if isinstance(node, ast.Import):
        for a in node.names:
            out.append((a.asname or a.name.split(".")[0], a.name if a.asname else a.name.split(".")[0], None))
    elif isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            anchor = package.split(".")
            if node.level > 1:
                anchor = anchor[: -(node.level - 1)]
            base = ".".join(anchor + ([node.module] if node.module else []))
        for a in node.names:
            out.append((a.asname or a.name, base, a.name))
    return out


def _parse(name: str, file: Path, is_pkg: bool) -> _Module:
    tree = ast.parse(file.read_text(), filename=str(file))
    package = name if is_pkg else name.rpartition(".")[0]
    m = _Module(name, {}, {}, set(), {})

    def top_level(stmts):
        for node in stmts:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                m.defs[node.name] = node
                m.lazy[node.name] = {mod.split(".")[0] for sub in ast.walk(node)
                                     for _l, mod, _a in _imports(sub, package)}
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                for local, mod, attr in _imports(node, package):
                    m.aliases[local] = (mod, attr)
                    m.eager.add(mod.split(".")[0])
            else:   # if/try/with blocks at module level run too
                for field in ("body", "orelse", "finalbody", "handlers"):
                    sub = getattr(node, field, None)
                    if isinstance(sub, list):
                        top_level([s for s in sub if isinstance(s, ast.stmt)] +
                                  [s for h in sub if isinstance(h, ast.ExceptHandler) for s in h.body])

    top_level(tree.body)
    return m


def third_party_imports(facade_module: str, facade_name: str, files: dict[str, tuple[Path, bool]],
                        project: set[str]) -> list[str]:
    """Top-level non-standard, non-bundled modules the facade's FMU needs (sorted).

    ``files`` maps each bundled module name to (file, is_package).
    """
    mods = {name: _parse(name, f, is_pkg) for name, (f, is_pkg) in files.items()}
    bundled = project | BUNDLED

    def foreign(top: str) -> bool:
        return top not in bundled and top not in sys.stdlib_module_names and top != "__future__"

    needed = {t for m in mods.values() for t in m.eager if foreign(t)}
    seen: set[tuple[str, str]] = set()
    todo = [(facade_module, facade_name)]
    while todo:
        mod, name = todo.pop()
        if (mod, name) in seen or mod not in mods:
            continue
        seen.add((mod, name))
        m = mods[mod]
        if name not in m.defs:
            if name in m.aliases:           # re-exported: follow the alias
                target, attr = m.aliases[name]
                if attr is not None:
                    todo.append((target, attr))
            continue
        needed |= {t for t in m.lazy[name] if foreign(t)}
        for node in ast.walk(m.defs[name]):
            if isinstance(node, ast.Name):
                if node.id in m.defs:
                    todo.append((mod, node.id))
                elif node.id in m.aliases:
                    target, attr = m.aliases[node.id]
                    if attr is not None:
                        todo.append((target, attr))
            elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                alias = m.aliases.get(node.value.id)
                if alias and alias[1] is None:
                    todo.append((alias[0], node.attr))
                elif alias:                   # from pkg import module; module.X
                    todo.append((f"{alias[0]}.{alias[1]}", node.attr))
    return sorted(needed)


def distributions(modules: list[str]) -> list[tuple[str, str, str]]:
    """(module, distribution, version installed here) for each needed module."""
    dists = importlib.metadata.packages_distributions()
    out = []
    for mod in modules:
        dist = (dists.get(mod) or [mod])[0]
        try:
            version = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            version = "?"
        out.append((mod, dist, version))
    return out


@dataclass
class Needs:
    """What one FMU needs: the Python minor version and packages."""
    python: str                         # "3.11"
    built_with: str                     # "3.11.7"
    packages: list[tuple[str, str, str]]   # (module, distribution, version built with)

    def sentence(self) -> str:
        pk = ", ".join(d for _m, d, _v in self.packages) or "no packages beyond the standard library"
        tested = ", ".join(f"{d} {v}" for _m, d, v in self.packages)
        return (f"CPython {self.python} with {pk} (built and tested with Python {self.built_with}"
                + (f", {tested}" if tested else "") + ")")

    def short(self) -> str:
        return ", ".join(d for _m, d, _v in self.packages) or "-"

    def requirements_txt(self, model: str) -> str:
        lines = [f"# {model}: Python packages the FMU imports from the Python that runs it",
                 f"# Python: CPython {self.python} (built and tested with {self.built_with})"]
        lines += [f"{d}  # built and tested with {v}" for _m, d, v in self.packages]
        return "\n".join(lines) + "\n"

    def check_code(self, model: str) -> str:
        """Python source run first in the entry module: fail with a message naming what is missing."""
        mods = tuple(m for m, _d, _v in self.packages)
        dists = {m: d for m, d, _v in self.packages}
        major, minor = self.python.split(".")
        return (
            "def _aicosim_requirements():\n"
            "    import importlib.util as _u\n"
            "    import sys as _s\n"
            f"    missing = [{dists!r}[m] for m in {mods!r} if _u.find_spec(m) is None]\n"
            f"    wrong = _s.version_info[:2] != ({int(major)}, {int(minor)})\n"
            "    if missing or wrong:\n"
            "        have = f'{_s.executable} (Python {_s.version.split()[0]})'\n"
            "        what = ([f'Python {_s.version_info[0]}.{_s.version_info[1]} instead of "
            f"{self.python}'] if wrong else []) + [f'the package {{m}}' for m in missing]\n"
            f"        raise ImportError('FMU {model} needs {self.sentence()}; the Python running it, ' + have + "
            "', lacks ' + ' and '.join(what) + (': python -m pip install ' + ' '.join(missing) if missing else ''))\n\n\n"
            "_aicosim_requirements()\n"
            "del _aicosim_requirements\n\n")

    def record(self) -> str:
        return f"requires={','.join(d for _m, d, _v in self.packages)}\npython={self.python}\n"

    def main_html(self, model: str, description: str) -> str:
        e = html.escape
        rows = "".join(f"<li>{e(d)} (built and tested with {e(v)})</li>" for _m, d, v in self.packages)
        return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{e(model)}</title></head><body>\n"
                f"<h1>{e(model)}</h1>\n<p>{e(description)}</p>\n"
                f"<h2>What the host needs</h2>\n<p>{e(self.sentence())}.</p>\n"
                f"<ul>{rows}</ul>\n"
                "<p>The model is Python.  A Python host (fmpy, libcosimpy, ecospy) runs it in its own interpreter; "
                "a C/C++ host loads the Python recorded in <code>resources/aicosim_python.txt</code> "
                "(override: <code>AICOSIM_LIBPYTHON</code>, <code>AICOSIM_PYTHON</code>).  When a package or "
                "the Python version is missing, <code>fmi2Instantiate</code> fails with an error message "
                "naming it.  Also in <code>requirements.txt</code> next to this page.</p>\n</body></html>\n")


def needs_for(modules: list[str]) -> Needs:
    v = sys.version_info
    return Needs(f"{v.major}.{v.minor}", f"{v.major}.{v.minor}.{v.micro}", distributions(modules))


def read_needs(fmu: Path) -> str | None:
    """The requirement sentence recorded in an FMU (its documentation), or None for an FMU without one."""
    import re
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as zf:
            text = zf.read("documentation/_main.html").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    m = re.search(r"<h2>What the host needs</h2>\n<p>(.*?)\.</p>", text, re.S)
    return html.unescape(m.group(1)) if m else None


def read_packages(fmu: Path) -> list[str] | None:
    """The package list recorded in an FMU's ``documentation/requirements.txt``, or None."""
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as zf:
            text = zf.read("documentation/requirements.txt").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    return [ln.split("#")[0].strip() for ln in text.splitlines() if ln.split("#")[0].strip()]
