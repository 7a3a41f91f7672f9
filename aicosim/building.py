"""Build: facades -> self-contained FMUs, loop folders -> self-contained SSPs.

``aicosim build`` turns every FMU facade class (an :class:`~aicosim.facade.AicoSlave`
subclass in a ``*_fmu.py`` module of :mod:`aicosim.controllers` or
:mod:`aicosim.plants`) into ``<Name>.fmu`` and every loop folder ``<loop>/`` of
the loops folder into ``<loop>.ssp``, in the build folder.

Where things are (:func:`project_root`, :func:`default_packages`,
:func:`ssp_dir`, :func:`build_dir`): in a checkout the models are the
top-level folders ``controllers/`` and ``plants/``, the loops ``ssp/`` and the
build folder ``fmus/``.  Installed, the models are ``aicosim/controllers`` and
``aicosim/plants``, the loops ``aicosim/ssp`` (package data), and the build
folder is a per-user cache (``$AICOSIM_CACHE``, else the platform's user cache
folder from platformdirs): nothing is ever written into site-packages.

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
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from aicosim.errors import BuildError
from aicosim.loading import NS

BUILD_FORMAT = "1"
ENTRY_PREFIX = "aicofmu_"
MANIFEST = "resources/aicosim_build.json"
SSP_COMMENT_PREFIX = b"aicosim-build:"


MODEL_PACKAGES = ("aicosim.controllers", "aicosim.plants")
CACHE_ENV = "AICOSIM_CACHE"


def project_root() -> Path:
    """The folder holding the ``aicosim`` package: a checkout's root, or site-packages when installed."""
    return Path(__file__).resolve().parent.parent


def is_installed(root: Path) -> bool:
    """True for the installed layout (the models inside the ``aicosim`` package), False for a checkout."""
    return (root / "aicosim" / "controllers").is_dir()


def default_packages(root: Path) -> dict[str, Path]:
    """Project packages that facades live in or import from: dotted name -> folder.

    A checkout keeps the models in the top-level folders ``controllers/`` and
    ``plants/`` (see ``aicosim/__init__.py``); installed they are subfolders of
    ``aicosim/``.
    """
    packages = {"aicosim": root / "aicosim"}
    for name in MODEL_PACKAGES:
        leaf = name.rpartition(".")[2]
        inside = root / "aicosim" / leaf
        packages[name] = inside if inside.is_dir() else root / leaf
    return packages


def ssp_dir(root: Path) -> Path:
    """The folder of the project's loops: ``ssp/`` in a checkout, ``aicosim/ssp`` installed."""
    return root / "aicosim" / "ssp" if is_installed(root) else root / "ssp"


def cache_dir() -> Path:
    """The per-user build folder of an installed aicosim: ``$AICOSIM_CACHE``, else the user cache folder."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser().resolve()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("aicosim", appauthor=False)) / "build"


def build_dir(root: Path) -> Path:
    """Where built FMUs and SSPs go: ``fmus/`` in a checkout, :func:`cache_dir` when installed."""
    return cache_dir() if is_installed(root) else root / "fmus"


# ---------------------------------------------------------------- discovery
@dataclass
class Facade:
    name: str            # model identifier = class name
    module: str          # e.g. "aicosim.plants.signals_fmu"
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
    for parent in {str(p.parent) for name, p in packages.items() if "." not in name}:
        if parent not in sys.path:
            sys.path.insert(0, parent)


# -------------------------------------------------------- import closure
def _package_of(module: str, packages: dict[str, Path]) -> str | None:
    """The longest package name in ``packages`` that is ``module`` or a parent of it."""
    parts = module.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in packages:
            return ".".join(parts[:i])
    return None


def _module_file(module: str, packages: dict[str, Path]) -> Path | None:
    pkg = _package_of(module, packages)
    if pkg is None:
        return None
    base = packages[pkg].joinpath(*module.split(".")[pkg.count(".") + 1:])
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _module_name(file: Path, packages: dict[str, Path]) -> str:
    # the most specific package folder wins (installed, aicosim/plants is inside aicosim/)
    for pkg, base in sorted(packages.items(), key=lambda kv: -len(kv[1].parts)):
        try:
            rel = file.relative_to(base)
        except ValueError:
            continue
        parts = [*pkg.split("."), *rel.with_suffix("").parts]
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
def entry_script(facade: Facade, packages: list[str], base: str | None = None, tool: str = "aicosim build") -> str:
    """The FMU's entry module: class ``facade.name`` derived from ``facade.module``'s class ``base``
    (default: the same name)."""
    base = base or facade.name
    return (
        f'"""FMU entry module for {facade.name}, generated by {tool} (do not edit).\n\n'
        f"The facade itself is {facade.module}.{base}.\n"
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
        "    _dir = _os.path.join(_here, *_pkg.split('.'))\n"
        "    if _mod is not None and _os.path.isdir(_dir) and _dir not in list(getattr(_mod, '__path__', [])):\n"
        "        _mod.__path__.append(_dir)\n\n"
        "# pythonfmu passes on only the repr of an exception raised here (no traceback): say where.\n"
        "try:\n"
        f"    from {facade.module} import {base} as _Facade  # noqa: E402\n"
        "except Exception as _e:\n"
        "    import traceback as _tb\n\n"
        "    _at = _tb.extract_tb(_e.__traceback__)[-1]\n"
        f"    raise ImportError(f'importing {facade.module} failed: {{type(_e).__name__}}: {{_e}} '\n"
        "                      f'(at {_os.path.basename(_at.filename)} line {_at.lineno})') from None\n\n\n"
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
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / ".build.lock", "w")
    except OSError as e:
        raise BuildError(f"cannot write the build folder {out}: {e.strerror or e}"
                         f" (an installed aicosim builds into ${CACHE_ENV} if set)") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def build_fmu(facade: Facade, packages: dict[str, Path], out: Path, force: bool = False,
              announce=None, shim: "native.Shim | None" = None) -> tuple[Path, bool]:
    """Build one FMU; returns (path, rebuilt).  ``announce(path)`` is called before a (re)build."""
    import pythonfmu
    from pythonfmu import FmuBuilder

    from aicosim import native, requirements

    files = import_closure(facade.file, packages)
    names = {f: _module_name(f, packages) for f in files}
    # every package the FMU bundles (its entry script extends their __path__ in a shared process)
    used_pkgs = sorted({n if f.name == "__init__.py" else n.rpartition(".")[0] for f, n in names.items()} - {""})
    # what the FMU needs from its host's Python, stated in the FMU and checked first at instantiation
    needs = requirements.needs_for(requirements.third_party_imports(
        facade.module, facade.name, {names[f]: (f, f.name == "__init__.py") for f in files},
        set(packages)))
    script = _after_docstring(entry_script(facade, used_pkgs), needs.check_code(facade.name))
    shim = native.compile_shim(out) if shim is None else shim
    # inside the FMU every module sits at the path of its dotted name (aicosim/plants/signals.py)
    rels = [str(Path(*names[f].split("."), "__init__.py") if f.name == "__init__.py"
                else Path(*names[f].split(".")).with_suffix(".py")) for f in files]
    tops = sorted({n.split(".")[0] for n in names.values()})
    digest = _hash([BUILD_FORMAT.encode(), pythonfmu.__version__.encode(), script.encode(),
                    shim.key.encode(), native.python_record().encode(), needs.record().encode()]
                   + [r.encode() + b"\0" + f.read_bytes() for r, f in zip(rels, files)])
    target = out / f"{facade.name}.fmu"
    if not force and target.is_file() and fmu_build_hash(target) == digest:
        return target, False
    if announce:
        announce(target)

    from aicosim.safety import private_dir

    with private_dir("build") as tmp:
        stage = tmp / "stage"
        for rel, f in zip(rels, files):
            dst = stage / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(f.read_bytes())
        entry = tmp / f"{ENTRY_PREFIX}{facade.name}.py"
        entry.write_text(script)
        built = FmuBuilder.build_FMU(entry, dest=tmp / "out", project_files=[stage / p for p in tops])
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


def build_ssp(loop: Path, fmu_dir: Path, out: Path, force: bool = False, announce=None) -> tuple[Path, bool]:
    """Pack ``loop/SystemStructure.ssd``, its ``.ssv`` files and its FMUs into ``out/<loop>.ssp``.

    ``announce(path)`` is called before a (re)build.
    """
    from aicosim.loading import validate_ssd_schema
    from aicosim.safety import resolve_inside

    ssd = loop / "SystemStructure.ssd"
    validate_ssd_schema(ssd)
    fmus: dict[str, Path] = {}
    for src in ssd_sources(ssd):
        name = Path(src).name
        if not src.startswith("resources/") or not name.endswith(".fmu"):
            raise BuildError(f"{ssd}: component source {src!r} must be resources/<Name>.fmu")
        local = resolve_inside(loop, src, str(ssd), "source", "loop folder")   # no ../ or links out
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
    if announce:
        announce(target)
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
          progress=None, announce=None) -> BuildReport:
    """Build every facade and every loop (incrementally).

    ``extra_packages`` adds facade packages (e.g. the tests' ``testfmus``);
    their names are checked for uniqueness together with the project's.
    ``ssp_roots`` are folders of loop folders (default :func:`ssp_dir`).  ``only``
    restricts the build to the named FMUs/loops (names are still checked
    across everything).  ``progress(path, rebuilt)`` is called after each
    artefact, ``announce(path)`` before each one that is (re)built.
    """
    root = project_root() if root is None else Path(root)
    out = build_dir(root) if out is None else Path(out)
    packages = default_packages(root)
    facade_pkgs = list(MODEL_PACKAGES)
    if extra_packages:
        packages.update(extra_packages)
        facade_pkgs += list(extra_packages)
    ssp_roots = [ssp_dir(root)] if ssp_roots is None else ssp_roots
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
            path, rebuilt = build_fmu(f, packages, out, force, announce, shim=shim)
            report.fmus[f.name] = path
            if rebuilt:
                report.rebuilt.append(path.name)
            if progress:
                progress(path, rebuilt)
        for d in loops:
            if only and d.name not in only:
                continue
            path, rebuilt = build_ssp(d, out, out, force, announce)
            report.ssps[d.name] = path
            if rebuilt:
                report.rebuilt.append(path.name)
            if progress:
                progress(path, rebuilt)
    return report
