"""Build: facades -> self-contained FMUs, loop folders -> self-contained SSPs.

``aicosim build`` turns every FMU facade class (an :class:`~aicosim.facade.AicoSlave`
subclass in a ``*_fmu.py`` module of ``controllers/`` or ``plants/``) into
``fmus/<Name>.fmu`` and every loop folder ``ssp/<loop>/`` into
``fmus/<loop>.ssp``.

What the build guarantees:

* **Unique module names, enforced.**  All pythonfmu FMUs in one process share
  one interpreter and ``sys.modules``; two FMUs whose entry scripts have the
  same module name silently run the first one's code.  The build therefore
  writes the entry script itself, named ``aicofmu_<Name>.py`` after the model
  identifier, and refuses two facades with the same name (across the project
  and any extra facade packages, such as the tests').
* **Self-contained.**  Each FMU's ``resources/`` holds exactly the project
  modules its facade imports, found by following the import statements
  (``ast``) through the project packages, plus pythonfmu's runtime; what the
  host's Python needs (numpy, scipy where the facade's code reaches it) is found
  from those files and stated in the FMU and checked first by its entry module
  (:mod:`aicosim.requirements`).  Its Linux binary is a small C shim that finds
  Python by itself in front of pythonfmu's library (:mod:`aicosim.native`).  The entry
  script appends the FMU's own package folders to the ``__path__`` of any
  project package already imported in the process, so FMUs that bundle
  different subsets of the same packages can share one interpreter.
* **Incremental.**  Each artefact records a hash of everything that went into
  it (sources, entry script, pythonfmu version; for an SSP also its SSD, SSV
  files and FMU hashes).  An artefact whose hash is unchanged is not rebuilt,
  so the test suite can call the build in a fixture.  Builds are serialised by
  a lock file and every artefact is written to a temporary name and renamed,
  so concurrent builds never leave a half-written file.
"""
from __future__ import annotations

import ast
import fcntl
import hashlib
import importlib
import inspect
import json
import os
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from aicosim.errors import BuildError

BUILD_FORMAT = "1"
ENTRY_PREFIX = "aicofmu_"
MANIFEST = "resources/aicosim_build.json"
SSP_COMMENT_PREFIX = b"aicosim-build:"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}


def project_root() -> Path:
    """The source tree: ``$AICOSIM_ROOT``, else the folder holding the ``aicosim`` package."""
    env = os.environ.get("AICOSIM_ROOT")
    if env:
        return Path(env).resolve()
    return Path(__file__).resolve().parent.parent


def default_packages(root: Path) -> dict[str, Path]:
    """Project packages that facades live in or import from."""
    return {name: root / name for name in ("aicosim", "controllers", "plants")}


# ---------------------------------------------------------------- discovery
@dataclass
class Facade:
    name: str            # model identifier = class name
    module: str          # e.g. "controllers.gain_fmu"
    file: Path
    cls: type = field(repr=False)


def _facade_files(packages: dict[str, Path], facade_packages: list[str]) -> list[tuple[str, Path]]:
    found = []
    for pkg in facade_packages:
        base = packages[pkg]
        for f in sorted(base.rglob("*_fmu.py")):
            rel = f.relative_to(base).with_suffix("")
            found.append((".".join((pkg, *rel.parts)), f))
    return found


def discover_facades(packages: dict[str, Path], facade_packages: list[str]) -> list[Facade]:
    """Import every ``*_fmu.py`` module and return its concrete AicoSlave subclasses.

    Raises :class:`BuildError` if two facades share a name: the name is the
    FMU's model identifier and its entry-module name, and a collision would
    make one FMU silently run the other's code in a shared process.
    """
    from aicosim.facade import AicoSlave

    _ensure_importable(packages)
    facades: dict[str, Facade] = {}
    for module, file in _facade_files(packages, facade_packages):
        try:
            mod = importlib.import_module(module)
        except Exception as e:  # noqa: BLE001 - report which facade is broken
            raise BuildError(f"{file}: cannot import facade module {module}: {e!r}") from e
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if (issubclass(cls, AicoSlave) and cls.__module__ == module
                    and not cls.__dict__.get("abstract", False)):
                name = cls.__name__
                if not name.isidentifier():
                    raise BuildError(f"{file}: facade name {name!r} is not a valid identifier")
                if name in facades:
                    other = facades[name]
                    raise BuildError(
                        f"duplicate FMU name {name!r}: {other.file} and {file} both define it; "
                        "FMU names are model identifiers and entry-module names and must be unique "
                        "(two FMUs with one module name silently share code in one process)")
                facades[name] = Facade(name, module, file, cls)
    return list(facades.values())


def _ensure_importable(packages: dict[str, Path]) -> None:
    for parent in {str(p.parent) for p in packages.values()}:
        if parent not in sys.path:
            sys.path.insert(0, parent)


# -------------------------------------------------------- import closure
def _module_file(module: str, packages: dict[str, Path]) -> Path | None:
    parts = module.split(".")
    if parts[0] not in packages:
        return None
    base = packages[parts[0]].joinpath(*parts[1:])
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _module_name(file: Path, packages: dict[str, Path]) -> str:
    for pkg, base in packages.items():
        try:
            rel = file.relative_to(base)
        except ValueError:
            continue
        parts = [pkg, *rel.with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        return ".".join(parts)
    raise BuildError(f"{file} is not inside a project package")


def import_closure(start: Path, packages: dict[str, Path]) -> list[Path]:
    """Project source files ``start`` needs: its imports, transitively, with package ``__init__`` files.

    Only imports that resolve inside ``packages`` are followed; everything else
    (numpy, scipy, the standard library, pythonfmu) is the host's business.
    """
    seen: set[Path] = set()
    todo = [start]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        mod = _module_name(f, packages)
        is_pkg = f.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        # parents' __init__ files are executed on import
        parts = mod.split(".")
        for i in range(1, len(parts) + (0 if is_pkg else 0)):
            init = _module_file(".".join(parts[:i]), packages)
            if init is not None and init.name == "__init__.py":
                todo.append(init)
        tree = ast.parse(f.read_text(), filename=str(f))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    anchor = package.split(".")
                    if node.level > 1:
                        anchor = anchor[: -(node.level - 1)]
                    base = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            for name in names:
                target = _module_file(name, packages)
                if target is not None:
                    todo.append(target)
    return sorted(seen)


# ------------------------------------------------------------- FMU build
def entry_script(facade: Facade, packages: list[str]) -> str:
    return (
        f'"""FMU entry module for {facade.name}, generated by aicosim build (do not edit).\n\n'
        f"The facade itself is {facade.module}.{facade.name}.\n"
        '"""\n'
        "import os as _os\n"
        "import sys as _sys\n\n"
        "# pythonfmu 0.7's loader re-executes this file in the module's namespace at every\n"
        "# fmi2Instantiate and then drops one reference to the namespace dict that it never\n"
        "# took (Py_DECREF of the borrowed PyModule_GetDict result).  Each execution adds the\n"
        "# reference back, so any number of instantiations in one process is safe.\n"
        "globals().setdefault('_aicosim_keepalive', []).append(globals())\n\n"
        "# In a C/C++ host this module is the first to import numpy: one BLAS thread (the models'\n"
        "# matrices are tiny, and OpenBLAS's thread pool aborted ecos at exit after the FMU\n"
        "# libraries were unloaded).  A Python host that imported numpy already keeps its setting.\n"
        "_os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')\n\n"
        "_here = _os.path.dirname(_os.path.abspath(__file__))\n"
        f"for _pkg in {tuple(packages)!r}:\n"
        "    _mod = _sys.modules.get(_pkg)\n"
        "    _dir = _os.path.join(_here, _pkg)\n"
        "    if _mod is not None and _os.path.isdir(_dir) and _dir not in list(getattr(_mod, '__path__', [])):\n"
        "        _mod.__path__.append(_dir)\n\n"
        f"from {facade.module} import {facade.name} as _Facade  # noqa: E402\n\n\n"
        f"class {facade.name}(_Facade):\n"
        f"    __doc__ = _Facade.__doc__\n"
    )


def _after_docstring(script: str, code: str) -> str:
    """Insert ``code`` right after the entry script's module docstring."""
    end = script.index('"""\n', 3) + 4
    return script[:end] + code + script[end:]


def _hash(parts: list[bytes]) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return h.hexdigest()


def fmu_build_hash(fmu: Path) -> str | None:
    """The build hash recorded inside an FMU, or None."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(MANIFEST))["hash"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


@contextmanager
def _build_lock(out: Path):
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def build_fmu(facade: Facade, packages: dict[str, Path], out: Path, force: bool = False,
              shim: "native.Shim | None" = None) -> tuple[Path, bool]:
    """Build one FMU; returns (path, rebuilt)."""
    import pythonfmu
    from pythonfmu import FmuBuilder

    from aicosim import native, requirements

    files = import_closure(facade.file, packages)
    used_pkgs = sorted({_module_name(f, packages).split(".")[0] for f in files})
    # what the FMU needs from its host's Python, stated in the FMU and checked first at instantiation
    needs = requirements.needs_for(requirements.third_party_imports(
        facade.module, facade.name, {_module_name(f, packages): (f, f.name == "__init__.py") for f in files},
        set(packages)))
    script = _after_docstring(entry_script(facade, used_pkgs), needs.check_code(facade.name))
    shim = native.compile_shim(out) if shim is None else shim
    root_of = {f: packages[_module_name(f, packages).split(".")[0]].parent for f in files}
    rels = [str(f.relative_to(root_of[f])) for f in files]
    digest = _hash([BUILD_FORMAT.encode(), pythonfmu.__version__.encode(), script.encode(),
                    shim.key.encode(), native.python_record().encode(), needs.record().encode()]
                   + [r.encode() + b"\0" + f.read_bytes() for r, f in zip(rels, files)])
    target = out / f"{facade.name}.fmu"
    if not force and target.is_file() and fmu_build_hash(target) == digest:
        return target, False

    with tempfile.TemporaryDirectory(prefix="aicosim_build_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        for rel, f in zip(rels, files):
            dst = stage / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(f.read_bytes())
        entry = tmp / f"{ENTRY_PREFIX}{facade.name}.py"
        entry.write_text(script)
        built = FmuBuilder.build_FMU(entry, dest=tmp / "out", project_files=[stage / p for p in used_pkgs])
        sys.modules.pop(entry.stem, None)
        with zipfile.ZipFile(built, "a") as zf:
            zf.writestr(MANIFEST, json.dumps({"hash": digest, "facade": f"{facade.module}.{facade.name}",
                                              "sources": rels}, indent=1))
            zf.writestr("documentation/_main.html",
                        needs.main_html(facade.name, getattr(facade.cls, "description", "") or ""))
            zf.writestr("documentation/requirements.txt", needs.requirements_txt(facade.name))
        native.install_shim(built, facade.name, shim, needs.record())
        tmp_target = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        os.replace(built, tmp_target)
        os.replace(tmp_target, target)
    return target, True


# ------------------------------------------------------------- SSP build
def loop_dirs(ssp_root: Path) -> list[Path]:
    if not ssp_root.is_dir():
        return []
    return sorted(p for p in ssp_root.iterdir() if (p / "SystemStructure.ssd").is_file())


def ssd_sources(ssd: Path) -> list[str]:
    """Component ``source`` attributes of an SSD (for packing)."""
    try:
        tree = etree.parse(str(ssd))
    except etree.XMLSyntaxError as e:
        raise BuildError(f"{ssd}: malformed XML: {e}") from e
    return [c.get("source") for c in tree.getroot().iterfind(".//ssd:Component", NS)]


def ssp_build_hash(ssp: Path) -> str | None:
    try:
        with zipfile.ZipFile(ssp) as zf:
            c = zf.comment
    except (OSError, zipfile.BadZipFile):
        return None
    return c[len(SSP_COMMENT_PREFIX):].decode() if c.startswith(SSP_COMMENT_PREFIX) else None


def build_ssp(loop: Path, fmu_dir: Path, out: Path, force: bool = False) -> tuple[Path, bool]:
    """Pack ``loop/SystemStructure.ssd``, its ``.ssv`` files and its FMUs into ``out/<loop>.ssp``."""
    from aicosim.loading import validate_ssd_schema

    ssd = loop / "SystemStructure.ssd"
    validate_ssd_schema(ssd)
    fmus: dict[str, Path] = {}
    for src in ssd_sources(ssd):
        name = Path(src).name
        if not src.startswith("resources/") or not name.endswith(".fmu"):
            raise BuildError(f"{ssd}: component source {src!r} must be resources/<Name>.fmu")
        local = loop / src
        fmu = local if local.is_file() else fmu_dir / name
        if not fmu.is_file():
            raise BuildError(f"{ssd}: component source {src!r}: no FMU {name} was built "
                             f"(looked in {loop / 'resources'} and {fmu_dir})")
        fmus[src] = fmu
    extra = sorted(p for p in loop.rglob("*.ssv"))
    parts = [BUILD_FORMAT.encode(), ssd.read_bytes()]
    parts += [str(p.relative_to(loop)).encode() + b"\0" + p.read_bytes() for p in extra]
    parts += [src.encode() + b"\0" + (fmu_build_hash(f) or f.read_bytes().hex()).encode()
              for src, f in sorted(fmus.items())]
    digest = _hash(parts)
    target = out / f"{loop.name}.ssp"
    if not force and target.is_file() and ssp_build_hash(target) == digest:
        return target, False
    tmp_target = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp_target, "w") as zf:
        zf.write(ssd, "SystemStructure.ssd")
        for p in extra:
            zf.write(p, str(p.relative_to(loop)))
        for src, f in sorted(fmus.items()):
            zf.write(f, src)
        zf.comment = SSP_COMMENT_PREFIX + digest.encode()
    os.replace(tmp_target, target)
    return target, True


# ------------------------------------------------------------- build all
@dataclass
class BuildReport:
    fmus: dict[str, Path] = field(default_factory=dict)
    ssps: dict[str, Path] = field(default_factory=dict)
    rebuilt: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)     # what the user should know (e.g. no C compiler)


def build(root: Path | None = None, out: Path | None = None, *, extra_packages: dict[str, Path] | None = None,
          ssp_roots: list[Path] | None = None, force: bool = False, only: list[str] | None = None,
          progress=None) -> BuildReport:
    """Build every facade and every loop (incrementally).

    ``extra_packages`` adds facade packages (e.g. the tests' ``testfmus``);
    their names are checked for uniqueness together with the project's.
    ``ssp_roots`` are folders of loop folders (default ``root/ssp``).  ``only``
    restricts the build to the named FMUs/loops (names are still checked
    across everything).
    """
    root = project_root() if root is None else Path(root)
    out = (root / "fmus") if out is None else Path(out)
    packages = default_packages(root)
    facade_pkgs = ["controllers", "plants"]
    if extra_packages:
        packages.update(extra_packages)
        facade_pkgs += list(extra_packages)
    ssp_roots = [root / "ssp"] if ssp_roots is None else ssp_roots
    report = BuildReport()
    with _build_lock(out):
        facades = discover_facades(packages, facade_pkgs)
        loops = [d for r in ssp_roots for d in loop_dirs(r)]
        names = [f.name for f in facades]
        from aicosim.native import compile_shim
        shim = compile_shim(out)
        if shim.note:
            report.notes.append(shim.note)
        for d in loops:
            if d.name in names:
                raise BuildError(f"loop {d} has the same name as an FMU; rename one")
        for f in facades:
            if only and f.name not in only and not any(
                    f"resources/{f.name}.fmu" in ssd_sources(d / "SystemStructure.ssd")
                    for d in loops if d.name in only):
                continue
            path, rebuilt = build_fmu(f, packages, out, force, shim=shim)
            report.fmus[f.name] = path
            if rebuilt:
                report.rebuilt.append(path.name)
            if progress:
                progress(path, rebuilt)
        for d in loops:
            if only and d.name not in only:
                continue
            path, rebuilt = build_ssp(d, out, out, force)
            report.ssps[d.name] = path
            if rebuilt:
                report.rebuilt.append(path.name)
            if progress:
                progress(path, rebuilt)
    return report
