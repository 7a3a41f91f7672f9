"""Untrusted input: archives, references, outputs and private temporary folders.

A loop handed to aicosim may come from anyone.  What this module guarantees
(and ``README.md``, "Running loops you did not write", documents):

* **Confinement.**  Every reference of a loop (a component ``source``, a
  ``ParameterBinding`` ``source``) is a relative path that resolves inside the
  ``.ssp`` archive or the loop folder (:func:`resolve_inside`); an archive
  member or FMU member with an unsafe name (absolute, ``..``, a backslash, a
  drive letter) or that is a link or a device is refused (:func:`check_zip`),
  and the model identifier that names an FMU's library is a plain name.
* **Limits.**  Extraction streams every member and counts the bytes actually
  written (header sizes are not trusted): total bytes per load (the archive
  and the FMUs unpacked for the run share one budget), members per archive,
  and the compression ratio of each member; XML files are refused before they
  are read if larger than a bound (:class:`Limits`, adjustable through
  environment variables).  A failed extraction (a limit, a full disk, a
  file-size limit) is a :class:`~aicosim.errors.UserError` and leaves nothing.
* **Outputs** are never one of the run's inputs and are regular files or do
  not exist yet (:func:`check_outputs`).
* **Temporary folders** are private (:func:`private_dir`): named with the
  owner's PID and locked (``flock``) for their lifetime, removed at the end;
  those of killed processes (lock free) are removed by the next aicosim
  process.  They are created under a directory whose path is plain ASCII
  (:func:`work_base`): pythonfmu 0.7's ``fmi2Instantiate`` crashes (SIGSEGV)
  when the FMU is unpacked under a path with non-ASCII characters.

None of this is a sandbox: an FMU is native code and runs with the user's
rights (see the README).
"""
from __future__ import annotations

import errno
import os
import re
import shutil
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from aicosim.errors import UserError

MiB = 1 << 20
#: a member's compression ratio is checked once it has produced this many bytes (small members
#: compress arbitrarily well and are bounded by the total anyway)
RATIO_FLOOR = 1 * MiB
_CHUNK = 1 * MiB

# ------------------------------------------------------------------ limits
_UNITS = {"": 1, "k": 1000, "kb": 1000, "kib": 1 << 10, "m": 10**6, "mb": 10**6, "mib": 1 << 20,
          "g": 10**9, "gb": 10**9, "gib": 1 << 30, "t": 10**12, "tb": 10**12, "tib": 1 << 40}


def _env_number(name: str, default: float, *, size: bool, integer: bool = True) -> float:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return default
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    unit = m.group(2).lower() if m else ""
    if not m or unit not in _UNITS or (unit and not size):
        what = "a size such as 512MiB, 2GB or 1000000" if size else "a positive number"
        raise UserError(f"environment variable {name}={text!r}: expected {what}")
    value = float(m.group(1)) * _UNITS[unit]
    if value <= 0:
        raise UserError(f"environment variable {name}={text!r}: must be > 0")
    return int(value) if integer else value


@dataclass(frozen=True)
class Limits:
    """Bounds on what one load of a loop may unpack and read (see the README for the defaults).

    ``unpacked``: bytes written in total for one loop (``.ssp`` members plus the
    FMUs unpacked for the run), env ``AICOSIM_MAX_UNPACKED``; ``members``: members
    per archive, ``AICOSIM_MAX_MEMBERS``; ``ratio``: uncompressed/compressed size
    of one member and of a whole archive (checked past 1 MiB), ``AICOSIM_MAX_RATIO``; ``xml``: bytes of
    one XML file (SSD, ``.ssv``, ``modelDescription.xml``), ``AICOSIM_MAX_XML``.
    """

    unpacked: int = 512 * MiB
    members: int = 10_000
    ratio: float = 100.0
    xml: int = 64 * MiB

    @classmethod
    def from_env(cls) -> "Limits":
        d = cls()
        return cls(unpacked=_env_number("AICOSIM_MAX_UNPACKED", d.unpacked, size=True),
                   members=_env_number("AICOSIM_MAX_MEMBERS", d.members, size=False),
                   ratio=_env_number("AICOSIM_MAX_RATIO", d.ratio, size=False, integer=False),
                   xml=_env_number("AICOSIM_MAX_XML", d.xml, size=True))


class Budget:
    """Bytes one load may still write (shared by the archive and the FMUs unpacked for the run)."""

    def __init__(self, limits: Limits | None = None):
        self.limits = limits or Limits.from_env()
        self.left = self.limits.unpacked

    def fork(self) -> "Budget":
        """A copy with what is left now: each execution of a loaded loop unpacks its FMUs anew."""
        b = Budget(self.limits)
        b.left = self.left
        return b

    def _over(self, where: str, what: str) -> UserError:
        return UserError(f"{where}: {what} exceeds the limit of {_size(self.limits.unpacked)} unpacked per loop "
                         "(AICOSIM_MAX_UNPACKED; a zip bomb, or raise the limit)")


def _size(n: float) -> str:
    for unit, f in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{int(n)} B"


# ---------------------------------------------------------- member names
_DRIVE = re.compile(r"^[A-Za-z]:")


def unsafe_name(name: str) -> str | None:
    """Why an archive member name (or a relative reference) is unsafe, or None."""
    if not name:
        return "an empty name"
    if "\0" in name:
        return "a NUL character"
    if "\\" in name:
        return "a backslash (zip names use forward slashes)"
    if name.startswith("/"):
        return "an absolute path"
    if _DRIVE.match(name):
        return "a drive letter"
    if any(part == ".." for part in name.split("/")):
        return "a '..' component"
    return None


def _kind(info: zipfile.ZipInfo) -> str | None:
    """'a symbolic link', 'a device' ... for a non-regular member, else None."""
    mode = info.external_attr >> 16
    if info.create_system != 3 or not mode:          # not written on Unix: no file type recorded
        return None
    fmt = stat.S_IFMT(mode)
    if fmt in (0, stat.S_IFREG, stat.S_IFDIR):
        return None
    return {stat.S_IFLNK: "a symbolic link", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
            stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket"}.get(fmt, "not a regular file")


def check_zip(zf: zipfile.ZipFile, where: str, limits: Limits, budget_left: int | None = None) -> list:
    """Check every member of an open archive before anything is extracted or read.

    Refuses unsafe names, links and special files, duplicates, encrypted
    members, too many members, and (from the headers) a total over the budget
    or a member whose declared ratio exceeds the limit.  Returns the members.
    """
    infos = zf.infolist()
    if len(infos) > limits.members:
        raise UserError(f"{where}: {len(infos)} members exceed the limit of {limits.members} per archive "
                        "(AICOSIM_MAX_MEMBERS)")
    seen: set[str] = set()
    total = packed = 0
    for info in infos:
        name = info.filename
        why = unsafe_name(name)
        if why is not None:
            raise UserError(f"{where}: member {name!r} has {why}; refusing the archive")
        kind = _kind(info)
        if kind is not None:
            raise UserError(f"{where}: member {name!r} is {kind}; archives may hold only files and folders")
        if info.flag_bits & 0x1:
            raise UserError(f"{where}: member {name!r} is encrypted")
        key = str(PurePosixPath(name))
        if key in seen:
            raise UserError(f"{where}: member {name!r} appears twice")
        seen.add(key)
        total += info.file_size
        packed += info.compress_size
        if info.file_size > RATIO_FLOOR and info.file_size > limits.ratio * max(1, info.compress_size):
            raise UserError(f"{where}: member {name!r} expands {info.file_size / max(1, info.compress_size):.0f}"
                            f"-fold ({_size(info.compress_size)} -> {_size(info.file_size)}), over the limit of "
                            f"{limits.ratio:g} (AICOSIM_MAX_RATIO; a zip bomb, or raise the limit)")
    if total > RATIO_FLOOR and total > limits.ratio * max(1, packed):
        raise UserError(f"{where}: its members expand {total / max(1, packed):.0f}-fold together "
                        f"({_size(packed)} -> {_size(total)}), over the limit of {limits.ratio:g} "
                        "(AICOSIM_MAX_RATIO; a zip bomb, or raise the limit)")
    if budget_left is not None and total > budget_left:
        raise UserError(f"{where}: its members declare {_size(total)} unpacked, over the "
                        f"{_size(budget_left)} left of the limit of {_size(limits.unpacked)} per loop "
                        "(AICOSIM_MAX_UNPACKED; a zip bomb, or raise the limit)")
    return infos


def _open_zip(source, where: str) -> zipfile.ZipFile:
    import io

    try:
        return zipfile.ZipFile(io.BytesIO(source) if isinstance(source, (bytes, bytearray)) else source)
    except (zipfile.BadZipFile, zipfile.LargeZipFile) as e:
        raise UserError(f"{where}: not a valid zip archive ({e})") from None
    except OSError as e:
        raise UserError(f"{where}: cannot read: {e.strerror or e}") from None


def _os_error(where: str, e: OSError) -> UserError:
    why = {errno.ENOSPC: "no space left on the device", errno.EFBIG: "file too large (the file-size limit, ulimit -f)",
           errno.EDQUOT: "disk quota exceeded"}.get(e.errno, e.strerror or str(e))
    return UserError(f"{where}: cannot unpack into {work_base()}: {why}; nothing was kept")


def extract(source, dest: Path, where: str, budget: Budget) -> Path:
    """Extract an archive (a path or bytes) into the new folder ``dest``, within ``budget``.

    Streams each member, counting the bytes actually written against the
    budget, the member's declared size and the ratio limit.  On any failure
    ``dest`` is removed and a :class:`UserError` raised.
    """
    dest = Path(dest)
    limits = budget.limits
    with _open_zip(source, where) as zf:
        infos = check_zip(zf, where, limits, budget.left)
        dest.mkdir()
        packed = unpacked = 0                  # so far: the ratio of the whole archive is bounded too
        try:
            for info in infos:
                packed += info.compress_size
                target = dest.joinpath(*[p for p in info.filename.split("/") if p not in ("", ".")])
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                written = 0
                with zf.open(info) as src, open(target, "xb") as out:
                    while True:
                        chunk = src.read(_CHUNK)
                        if not chunk:
                            break
                        written += len(chunk)
                        if written > budget.left:
                            raise budget._over(where, f"member {info.filename!r}: unpacking it")
                        if written > info.file_size:
                            raise UserError(f"{where}: member {info.filename!r} unpacks to more than the "
                                            f"{info.file_size} bytes its header declares; refusing the archive")
                        if written > RATIO_FLOOR and written > limits.ratio * max(1, info.compress_size):
                            raise UserError(f"{where}: member {info.filename!r} expands more than "
                                            f"{limits.ratio:g}-fold (AICOSIM_MAX_RATIO; a zip bomb, "
                                            "or raise the limit)")
                        if unpacked + written > RATIO_FLOOR and unpacked + written > limits.ratio * max(1, packed):
                            raise UserError(f"{where}: its members expand more than {limits.ratio:g}-fold "
                                            "together (AICOSIM_MAX_RATIO; a zip bomb, or raise the limit)")
                        out.write(chunk)
                budget.left -= written
                unpacked += written
        except UserError:
            shutil.rmtree(dest, ignore_errors=True)
            raise
        except OSError as e:
            shutil.rmtree(dest, ignore_errors=True)
            raise _os_error(where, e) from None
        except (zipfile.BadZipFile, EOFError, NotImplementedError, ValueError) as e:
            shutil.rmtree(dest, ignore_errors=True)
            raise UserError(f"{where}: corrupt archive: {e}") from None
        except BaseException:
            shutil.rmtree(dest, ignore_errors=True)
            raise
    return dest


def read_member(source, name: str, where: str, limits: Limits, budget_left: int | None = None) -> bytes:
    """Read one member (``modelDescription.xml``) of an archive, at most ``limits.xml`` bytes.

    The archive's names and links are checked first; the size is checked on
    the header and again on the bytes actually decompressed; the archive's
    declared total must fit ``budget_left``.
    """
    with _open_zip(source, where) as zf:
        check_zip(zf, where, limits, budget_left)
        try:
            info = zf.getinfo(name)
        except KeyError:
            raise UserError(f"{where}: the archive has no {name}") from None
        if info.file_size > limits.xml:
            raise UserError(f"{where}: {name} is {_size(info.file_size)}, over the limit of {_size(limits.xml)} "
                            "for an XML file (AICOSIM_MAX_XML)")
        try:
            with zf.open(info) as f:
                data = f.read(limits.xml + 1)
        except (zipfile.BadZipFile, EOFError, NotImplementedError, ValueError, OSError) as e:
            raise UserError(f"{where}: cannot read {name}: {e}") from None
        if len(data) > limits.xml or len(data) > info.file_size:
            raise UserError(f"{where}: {name} unpacks to more than its header declares or over the limit of "
                            f"{_size(limits.xml)} (AICOSIM_MAX_XML)")
        return data


# ------------------------------------------------------------------- XML
_PARSER = None


def xml_parser():
    """lxml parser for untrusted XML: no DTD loading, no entity expansion, no network."""
    global _PARSER
    if _PARSER is None:
        from lxml import etree

        _PARSER = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True, huge_tree=False)
    return _PARSER


def parse_xml(path: Path | None, where: str, limits: Limits | None = None, data: bytes | None = None):
    """Parse an XML file (or bytes) of bounded size with :func:`xml_parser`; refuse a DOCTYPE."""
    from lxml import etree

    limits = limits or Limits.from_env()
    try:
        if data is None:
            st = os.stat(path)
            if not stat.S_ISREG(st.st_mode):
                raise UserError(f"{where}: not a regular file")
            if st.st_size > limits.xml:
                raise UserError(f"{where}: {_size(st.st_size)}, over the limit of {_size(limits.xml)} for an XML "
                                "file (AICOSIM_MAX_XML)")
            with open(path, "rb") as f:
                data = f.read(limits.xml + 1)
            if len(data) > limits.xml:
                raise UserError(f"{where}: over the limit of {_size(limits.xml)} for an XML file (AICOSIM_MAX_XML)")
        tree = etree.ElementTree(etree.fromstring(data, xml_parser()))
    except OSError as e:
        raise UserError(f"{where}: cannot read: {e.strerror or e}") from e
    except etree.XMLSyntaxError as e:
        raise UserError(f"{where}: malformed XML: {e}") from e
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise UserError(f"{where}: a DOCTYPE declaration is not allowed (entities could read other files)")
    return tree


# ------------------------------------------------------------- references
def resolve_inside(root: Path, ref: str | None, where: str, attribute: str, container: str) -> Path:
    """``root / ref`` for a reference that must stay inside ``root`` (the archive or the loop folder).

    ``ref`` must be a relative path without ``..``, backslashes, drive letters
    or a URI scheme, and must not leave ``root`` through a symbolic link.
    """
    if ref is None:
        raise UserError(f"{where}: attribute {attribute} is missing")
    shown = f'attribute {attribute}="{ref}"'
    why = "a URI scheme" if re.match(r"^[A-Za-z][A-Za-z0-9+.-]+:", ref) else unsafe_name(ref)
    if why is not None:
        raise UserError(f"{where}: {shown} has {why}; it must be a relative path inside the {container} "
                        "(such as resources/X.fmu)")
    path = root / ref
    real, top = os.path.realpath(path), os.path.realpath(root)
    if os.path.commonpath([real, top]) != top:
        raise UserError(f"{where}: {shown} leads outside the {container} (to {real}, through a symbolic link)")
    return path


# ---------------------------------------------------------------- outputs
def _describe(mode: int) -> str | None:
    if stat.S_ISREG(mode):
        return None
    return ("a symbolic link" if stat.S_ISLNK(mode) else "a folder" if stat.S_ISDIR(mode) else
            "a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode) else
            "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def check_outputs(outputs: list[tuple[str, Path]], inputs, input_dirs=()) -> None:
    """Refuse outputs that are an input of the run, or exist and are not regular files.

    ``outputs``: (option, path) pairs such as ``("--output", out.csv)``;
    ``inputs``: every file the run reads (archive, SSD, ``.ssv``, FMUs);
    ``input_dirs``: loop folders, none of whose files may be overwritten.
    """
    ids: dict[tuple[int, int], Path] = {}
    reals: dict[str, Path] = {}
    for p in inputs:
        p = Path(p)
        reals[os.path.realpath(p)] = p
        try:
            st = os.stat(p)
            ids[(st.st_dev, st.st_ino)] = p
        except OSError:
            pass
    dirs = [os.path.realpath(d) for d in input_dirs]
    taken: dict[str, str] = {}
    for option, out in outputs:
        out = Path(out)
        try:
            st = os.lstat(out)
        except FileNotFoundError:
            st = None
        except OSError as e:
            raise UserError(f"{option} {out}: cannot check it: {e.strerror or e}") from None
        if st is not None:
            kind = _describe(st.st_mode)
            if kind is not None:
                raise UserError(f"{option} {out}: is {kind}; the output must be a regular file or not exist yet")
        real = os.path.realpath(out)
        hit = reals.get(real) or (ids.get((st.st_dev, st.st_ino)) if st is not None else None)
        if hit is None and st is not None:
            hit = next((Path(d) for d in dirs if os.path.commonpath([real, d]) == d), None)
        if hit is not None:
            raise UserError(f"{option} {out}: is an input of this run ({hit}); choose another output file")
        if real in taken:
            raise UserError(f"{option} {out}: is also the {taken[real]} file; choose another name")
        taken[real] = option


# --------------------------------------------------------- temp folders
_PLAIN = re.compile(r"[A-Za-z0-9_./+-]+")
_OURS = re.compile(r"aicosim_[a-z]+\.([0-9]+)\.[A-Za-z0-9_]+")
_OWNER = ".owner"
_cleaned: set[str] = set()


def is_plain(path: str) -> bool:
    """True when ``path`` is plain ASCII (letters, digits, ``_./+-``): FMU hosts handle it."""
    return bool(_PLAIN.fullmatch(path))


def _own_dir(path: Path) -> bool:
    """Create (0700) or accept a folder that is ours: not a link, owned by us, private."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(path)
    except OSError:
        return False
    return (stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o022
            and os.access(path, os.W_OK | os.X_OK))


def work_base() -> Path:
    """Where aicosim's temporary folders go: the temp folder if its path is plain ASCII.

    Otherwise (pythonfmu 0.7 crashes when an FMU is unpacked under a
    non-ASCII path) the first usable of: ``$AICOSIM_TMPDIR``,
    ``$XDG_RUNTIME_DIR/aicosim``, ``$XDG_CACHE_HOME`` (or ``~/.cache``)
    ``/aicosim/tmp``, ``/tmp/aicosim-<uid>``, ``/var/tmp/aicosim-<uid>``, whose
    path is plain and that is a private folder of ours.
    """
    explicit = os.environ.get("AICOSIM_TMPDIR")
    if explicit:
        if not is_plain(explicit):
            raise UserError(f"AICOSIM_TMPDIR={explicit!r}: the path must be plain ASCII (FMUs crash otherwise)")
        if not _own_dir(Path(explicit)):
            raise UserError(f"AICOSIM_TMPDIR={explicit!r}: not a writable folder of this user")
        return Path(explicit)
    tmp = tempfile.gettempdir()
    if is_plain(tmp):
        return Path(tmp)
    cands = []
    if os.environ.get("XDG_RUNTIME_DIR"):
        cands.append(Path(os.environ["XDG_RUNTIME_DIR"]) / "aicosim")
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    cands += [Path(cache) / "aicosim" / "tmp", Path(f"/tmp/aicosim-{os.getuid()}"),
              Path(f"/var/tmp/aicosim-{os.getuid()}")]
    for c in cands:
        if c.is_absolute() and is_plain(str(c)) and _own_dir(c):
            return c
    raise UserError(f"the temporary folder {tmp!r} has a non-ASCII path (FMUs crash when unpacked there) and "
                    "no plain fallback is usable; set AICOSIM_TMPDIR to a plain ASCII folder")


class PrivateDir:
    """A temporary folder owned by this process: ``aicosim_<kind>.<pid>.<random>``, locked while alive."""

    def __init__(self, kind: str):
        import fcntl

        base = work_base()
        clean_stale(base)
        self.path = Path(tempfile.mkdtemp(prefix=f"aicosim_{kind}.{os.getpid()}.", dir=base))
        try:
            self._fd = os.open(self.path / _OWNER, os.O_CREAT | os.O_EXCL | os.O_WRONLY | os.O_CLOEXEC, 0o600)
            fcntl.flock(self._fd, fcntl.LOCK_EX)
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    def remove(self) -> None:
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            self.path = None
            os.close(self._fd)

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc) -> None:
        self.remove()

    def __del__(self) -> None:
        try:
            self.remove()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def private_dir(kind: str) -> PrivateDir:
    return PrivateDir(kind)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(base: Path | None = None, *, force: bool = False) -> list[Path]:
    """Remove the temporary folders of dead aicosim processes in ``base`` (once per process and base).

    A folder's owner holds an exclusive ``flock`` on its ``.owner`` file; a lock
    that can be taken means the owner is gone.  A folder without the file (its
    owner died between creating the folder and locking it) is removed once its
    PID is not running and it is a minute old.  Others' folders are not touched.
    """
    import fcntl
    import time

    base = Path(base or work_base())
    if str(base) in _cleaned and not force:
        return []
    _cleaned.add(str(base))
    removed = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return []
    for e in entries:
        m = _OURS.fullmatch(e.name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            st = os.lstat(e.path)
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
                continue
            try:
                fd = os.open(os.path.join(e.path, _OWNER), os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
            except FileNotFoundError:
                if not _alive(int(m.group(1))) and time.time() - st.st_mtime > 60:
                    shutil.rmtree(e.path, ignore_errors=True)
                    removed.append(Path(e.path))
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue                              # its owner is alive
            try:
                shutil.rmtree(e.path, ignore_errors=True)
                removed.append(Path(e.path))
            finally:
                os.close(fd)
        except OSError:
            continue
    return removed
