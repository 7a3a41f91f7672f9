"""Loops we did not write (issue 12, classes 1, 2, 5, 7, 8): nothing escapes the archive or folder.

Every test builds its malicious input here (small on disk), runs the CLI with a
private temporary folder (``TMPDIR`` and ``tempfile.tempdir`` point into
``tmp_path``, other processes write to /tmp concurrently) and asserts the exit
code, the message (file, line, attribute or member), that nothing was written
outside the declared output, and that the private temporary folder holds
nothing afterwards.
"""
from __future__ import annotations

import io
import os
import resource
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from aicosim.cli import main
from aicosim.ssdwrite import Comp, ssd_text

ROOT = Path(__file__).resolve().parent.parent
RAMP = Comp("ramp", "TestRamp", [], ["y"])
GAIN = Comp("gain", "TestGain", ["u"], ["y"], {"k": 2.0})
MiB = 1 << 20


# ------------------------------------------------------------------ helpers
@pytest.fixture
def tmpdir_private(tmp_path, monkeypatch):
    """A private temp folder for this test (in-process and for subprocesses)."""
    t = tmp_path / "tmp"
    t.mkdir()
    monkeypatch.setenv("TMPDIR", str(t))
    monkeypatch.setattr(tempfile, "tempdir", str(t))
    for v in ("AICOSIM_TMPDIR", "AICOSIM_MAX_UNPACKED", "AICOSIM_MAX_MEMBERS", "AICOSIM_MAX_RATIO",
              "AICOSIM_MAX_XML"):
        monkeypatch.delenv(v, raising=False)
    return t


def tree(root: Path, skip=()) -> dict:
    """Every file under root (skipping the given paths): {relative path: (size, mtime_ns, mode)}."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            if any(p == s or s in p.parents for s in skip):
                continue
            st = os.lstat(p)
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns, st.st_mode)
    return out


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return code, out, err


def loop_folder(root: Path, test_build, name="loop", comps=(RAMP, GAIN), conns=(("ramp.y", "gain.u"),),
                text=None, stop=0.2) -> Path:
    folder = root / name
    (folder / "resources").mkdir(parents=True)
    for c in sorted({c.fmu for c in comps}):
        (folder / "resources" / f"{c}.fmu").write_bytes(test_build.fmus[c].read_bytes())
    (folder / "SystemStructure.ssd").write_text(
        text if text is not None else ssd_text(name, list(comps), list(conns), stop=stop, step=0.01))
    return folder


def pack(folder: Path, out: Path, extra=(), skip=()) -> Path:
    """Zip a loop folder into an .ssp; ``extra``: (ZipInfo or name, bytes) members added as given."""
    with zipfile.ZipFile(out, "w") as zf:
        for p in sorted(folder.rglob("*")):
            rel = str(p.relative_to(folder))
            if p.is_file() and rel not in skip:
                zf.write(p, rel)
        for info, data in extra:
            zf.writestr(info, data)
    return out


def symlink_member(name: str, target: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def add_binding(text: str, comp: str, source: str) -> str:
    """Insert a ParameterBinding with ``source`` into component ``comp`` (after its connectors)."""
    at = text.index("</ssd:Connectors>", text.index(f'<ssd:Component name="{comp}"')) + len("</ssd:Connectors>")
    return (text[:at] + f'\n        <ssd:ParameterBindings><ssd:ParameterBinding source="{source}"/>'
            "</ssd:ParameterBindings>" + text[at:])


def line_of(text: str, needle: str) -> int:
    return next(i for i, s in enumerate(text.splitlines(), 1) if needle in s)


@pytest.fixture
def work(tmp_path, test_build, tmpdir_private):
    """(folder, archive) of a good two-component loop under tmp_path/work."""
    w = tmp_path / "work"
    w.mkdir()
    folder = loop_folder(w, test_build)
    return folder, pack(folder, w / "loop.ssp")


def assert_clean(tmpdir: Path) -> None:
    left = sorted(p.name for p in tmpdir.iterdir())
    assert left == [], left


# ----------------------------------------------- class 1: confinement
BAD_SOURCES = [("../outside/TestGain.fmu", "a '..' component"), ("resources/../../outside/TestGain.fmu",
               "a '..' component"), ("{abs}", "an absolute path"), ("file://{abs}", "a URI scheme"),
               ("resources\\TestGain.fmu", "a backslash"), ("C:/TestGain.fmu", "a drive letter")]


@pytest.mark.parametrize("kind", ["archive", "folder"])
@pytest.mark.parametrize("source,why", BAD_SOURCES)
def test_component_source_outside_the_loop_is_refused(capsys, tmp_path, test_build, tmpdir_private, kind,
                                                      source, why):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "TestGain.fmu").write_bytes(test_build.fmus["TestGain"].read_bytes())   # would run today
    source = source.format(abs=outside / "TestGain.fmu")
    text = ssd_text("esc", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=0.2, step=0.01)
    text = text.replace('source="resources/TestGain.fmu"', f'source="{source}"')
    w = tmp_path / "work"
    folder = loop_folder(w, test_build, "esc", text=text)
    target = pack(folder, w / "esc.ssp") if kind == "archive" else folder
    before = tree(tmp_path, skip=[tmpdir_private])
    out = w / "out.csv"
    code, _, err = cli(capsys, "run", target, "-o", out)
    line = line_of(text, 'name="gain"')
    assert code == 2
    assert f'SystemStructure.ssd line {line}: component \'gain\': attribute source="{source}" has {why}' in err
    assert tree(tmp_path, skip=[tmpdir_private]) == before         # no output, nothing anywhere else
    assert_clean(tmpdir_private)
    code, vout, _ = cli(capsys, "validate", target)
    assert code == 2 and f"FAIL {target}" in vout and f'attribute source="{source}"' in vout


@pytest.mark.parametrize("kind", ["archive", "folder"])
@pytest.mark.parametrize("binding", ["{abs}", "../outside/x.ssv", "/etc/passwd"])
def test_ssv_binding_outside_the_loop_is_refused(capsys, tmp_path, test_build, tmpdir_private, kind, binding):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.ssv").write_text(
        '<?xml version="1.0"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructure'
        'ParameterValues" version="1.0" name="default"><ssv:Parameters><ssv:Parameter name="k">'
        '<ssv:Real value="7"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>')
    binding = binding.format(abs=outside / "x.ssv")
    text = ssd_text("ssv", [RAMP, Comp("gain", "TestGain", ["u"], ["y"])], [("ramp.y", "gain.u")], stop=0.2,
                    step=0.01)
    text = add_binding(text, "gain", binding)
    w = tmp_path / "work"
    folder = loop_folder(w, test_build, "ssv", text=text)
    target = pack(folder, w / "ssv.ssp") if kind == "archive" else folder
    before = tree(tmp_path, skip=[tmpdir_private])
    code, _, err = cli(capsys, "run", target, "-o", w / "out.csv")
    assert code == 2
    line = line_of(text, "ParameterBinding source")
    assert (f"SystemStructure.ssd line {line}: parameter binding of component 'gain': "
            f'attribute source="{binding}"') in err and "must be a relative path inside the" in err
    assert tree(tmp_path, skip=[tmpdir_private]) == before
    assert_clean(tmpdir_private)
    code, vout, _ = cli(capsys, "validate", target)
    assert code == 2 and "FAIL" in vout and f'source="{binding}"' in vout


def test_archive_member_missing_does_not_fall_back_to_the_checkout(capsys, tmp_path, project_build,
                                                                   tmpdir_private):
    """fmus/SineSource.fmu exists in the checkout; an archive that lacks it must not run it."""
    assert (ROOT / "fmus" / "SineSource.fmu").is_file()
    comp = Comp("src", "SineSource", [], ["y"])
    text = ssd_text("nofmu", [comp], [], stop=0.2, step=0.01)
    ssp = tmp_path / "nofmu.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", text)
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    line = line_of(text, 'name="src"')
    assert code == 2
    assert (f"{ssp}!SystemStructure.ssd line {line}: component 'src': "
            'attribute source="resources/SineSource.fmu": the archive has no member resources/SineSource.fmu') in err
    assert not (tmp_path / "o.csv").exists()
    assert_clean(tmpdir_private)
    code, vout, _ = cli(capsys, "validate", ssp)
    assert code == 2 and "the archive has no member" in vout
    # the documented fallback stays for source loop folders
    folder = tmp_path / "srcloop"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(text)
    code, _, err = cli(capsys, "run", folder, "-o", tmp_path / "o.csv", "-q")
    assert code == 0, err
    assert len(read_csv(str(tmp_path / "o.csv"))) == 21
    assert_clean(tmpdir_private)


UNSAFE_MEMBERS = [("/evil.txt", "an absolute path"), ("../evil.txt", "a '..' component"),
                  ("resources/../../evil.txt", "a '..' component"), ("resources\\evil.txt", "a backslash"),
                  ("C:/evil.txt", "a drive letter")]


@pytest.mark.parametrize("name,why", UNSAFE_MEMBERS + [("link", "is a symbolic link")])
def test_unsafe_member_of_the_ssp_is_refused(capsys, tmp_path, work, tmpdir_private, name, why):
    folder, _ = work
    member = (symlink_member("resources/link.fmu", "/etc/passwd"), "/etc/passwd") if name == "link" \
        else (zipfile.ZipInfo(name), b"evil")
    ssp = pack(folder, tmp_path / "work" / "bad.ssp", extra=[member])
    shown = member[0].filename
    with zipfile.ZipFile(ssp) as zf:
        assert shown in zf.namelist()                     # the archive really holds that name
    before = tree(tmp_path, skip=[tmpdir_private])
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "work" / "o.csv")
    assert code == 2 and f"{ssp}: member {shown!r}" in err and why in err
    assert tree(tmp_path, skip=[tmpdir_private]) == before
    assert not (tmp_path / "evil.txt").exists() and not Path("/evil.txt").exists()
    assert_clean(tmpdir_private)
    code, vout, _ = cli(capsys, "validate", ssp)
    assert code == 2 and f"member {shown!r}" in vout


def _rebuild_fmu(src: Path, dst: Path, extra=(), edit_md=None) -> Path:
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item)
            if edit_md and item.filename == "modelDescription.xml":
                data = edit_md(data.decode()).encode()
            zo.writestr(item, data)
        for info, data in extra:
            zo.writestr(info, data)
    return dst


@pytest.mark.parametrize("name,why", [("../../evil.txt", "a '..' component"), ("/evil.txt", "an absolute path"),
                                      ("link", "is a symbolic link")])
def test_unsafe_member_inside_an_fmu_is_refused(capsys, tmp_path, work, test_build, tmpdir_private, name, why):
    folder, _ = work
    member = (symlink_member("resources/link.py", "/etc/passwd"), "/etc/passwd") if name == "link" \
        else (zipfile.ZipInfo(name), b"evil")
    _rebuild_fmu(test_build.fmus["TestGain"], folder / "resources" / "TestGain.fmu", [member])
    ssp = pack(folder, tmp_path / "work" / "bad.ssp")
    shown = member[0].filename
    for target in (folder, ssp):
        code, _, err = cli(capsys, "run", target, "-o", tmp_path / "work" / "o.csv")
        assert code == 2, err
        assert "component 'gain': FMU resources/TestGain.fmu" in err and f"member {shown!r}" in err and why in err
        assert not (tmp_path / "work" / "o.csv").exists()
        assert_clean(tmpdir_private)
    code, vout, _ = cli(capsys, "validate", folder / "resources" / "TestGain.fmu")
    assert code == 2 and f"member {shown!r}" in vout


def test_model_identifier_that_leaves_the_fmu_is_refused(capsys, tmp_path, work, test_build, tmpdir_private):
    folder, _ = work
    _rebuild_fmu(test_build.fmus["TestGain"], folder / "resources" / "TestGain.fmu",
                 edit_md=lambda s: s.replace('modelIdentifier="TestGain"', 'modelIdentifier="../../../../tmp/x"'))
    code, _, err = cli(capsys, "run", folder, "-o", tmp_path / "work" / "o.csv")
    assert code == 2 and "component 'gain'" in err and "modelIdentifier '../../../../tmp/x'" in err
    assert_clean(tmpdir_private)


def test_symlinked_fmu_leaving_a_loop_folder_is_refused(capsys, tmp_path, work, test_build, tmpdir_private):
    folder, _ = work
    outside = tmp_path / "elsewhere.fmu"
    outside.write_bytes(test_build.fmus["TestGain"].read_bytes())
    (folder / "resources" / "TestGain.fmu").unlink()
    (folder / "resources" / "TestGain.fmu").symlink_to(outside)
    code, _, err = cli(capsys, "run", folder, "-o", tmp_path / "work" / "o.csv")
    assert code == 2
    assert ('attribute source="resources/TestGain.fmu" leads outside the loop folder' in err
            and str(outside) in err)
    assert_clean(tmpdir_private)


@pytest.mark.parametrize("where", ["content", "attribute"])
def test_xml_entities_cannot_read_other_files(capsys, tmp_path, test_build, tmpdir_private, where):
    secret = tmp_path / "secret.txt"
    secret.write_text("s3cret")
    text = ssd_text("xxe", [RAMP, GAIN], [("ramp.y", "gain.u")], stop=0.2, step=0.01)
    text = text.replace('<?xml version="1.0" encoding="UTF-8"?>',
                        f'<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE x [<!ENTITY e SYSTEM "file://{secret}">]>')
    text = (text.replace("<ssd:Elements>", "<ssd:Elements>&e;") if where == "content"
            else text.replace('description=""', 'description="&e;"'))
    folder = loop_folder(tmp_path / "work", test_build, "xxe", text=text)
    code, _, err = cli(capsys, "run", folder, "-o", tmp_path / "o.csv")
    assert code == 2 and "s3cret" not in err
    assert (("SystemStructure.ssd: a DOCTYPE declaration is not allowed" in err) if where == "content"
            else ("SystemStructure.ssd: malformed XML: Attribute references external entity 'e'" in err)), err
    assert_clean(tmpdir_private)


# -------------------------------------------------- class 2: limits
def _zeros_member(zf: zipfile.ZipFile, name: str, size: int) -> None:
    info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    with zf.open(info, "w", force_zip64=True) as f:
        block = bytes(MiB)
        for _ in range(size // MiB):
            f.write(block)


def _bomb_ssp(folder: Path, out: Path, size: int) -> Path:
    pack(folder, out)
    with zipfile.ZipFile(out, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.compression = zipfile.ZIP_DEFLATED
        _zeros_member(zf, "resources/data.bin", size)
    return out


def test_zip_bomb_in_the_ssp_is_refused_by_its_ratio(capsys, tmp_path, work, tmpdir_private):
    folder, _ = work
    ssp = _bomb_ssp(folder, tmp_path / "work" / "bomb.ssp", 64 * MiB)
    with zipfile.ZipFile(ssp) as zf:
        info = zf.getinfo("resources/data.bin")
    assert info.file_size == 64 * MiB and info.compress_size < 100_000     # measured: 65 KB (ratio ~1000)
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "work" / "o.csv")
    assert code == 2 and f"{ssp}: member 'resources/data.bin' expands" in err and "AICOSIM_MAX_RATIO" in err
    assert not (tmp_path / "work" / "o.csv").exists()
    assert_clean(tmpdir_private)


def test_bomb_of_many_small_members_is_refused_by_the_archive_ratio(capsys, tmp_path, work, tmpdir_private):
    """40 members of 512 KiB zeros: each under the 1 MiB from which one member's ratio counts."""
    folder, _ = work
    ssp = pack(folder, tmp_path / "work" / "many.ssp", skip=("resources/TestGain.fmu", "resources/TestRamp.fmu"))
    with zipfile.ZipFile(ssp, "a") as zf:
        for i in range(40):
            info = zipfile.ZipInfo(f"resources/d{i}.bin", date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, bytes(512 << 10))
    with zipfile.ZipFile(ssp) as zf:
        infos = zf.infolist()
    ratio = sum(i.file_size for i in infos) / sum(i.compress_size for i in infos)
    assert ratio > 100, ratio                                    # measured: 922
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{ssp}: its members expand" in err and "-fold together" in err
    assert_clean(tmpdir_private)


def test_xml_size_limit_applies_to_the_ssd(capsys, tmp_path, work, tmpdir_private, monkeypatch):
    folder, ssp = work
    size = (folder / "SystemStructure.ssd").stat().st_size              # 1.6 KB
    monkeypatch.setenv("AICOSIM_MAX_XML", str(size - 1))
    for target, shown in ((folder, folder / "SystemStructure.ssd"), (ssp, f"{ssp}!SystemStructure.ssd")):
        code, _, err = cli(capsys, "run", target, "-o", tmp_path / "o.csv")
        assert code == 2 and f"{shown}: " in err and "over the limit of" in err and "AICOSIM_MAX_XML" in err
    assert_clean(tmpdir_private)


def test_total_and_member_limits_are_adjustable(capsys, tmp_path, work, tmpdir_private, monkeypatch):
    folder, ssp = work
    unpacked = sum(i.file_size for i in zipfile.ZipFile(ssp).infolist())     # ~1.4 MB: two FMUs and the SSD
    monkeypatch.setenv("AICOSIM_MAX_UNPACKED", str(unpacked - 1))
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and f"{ssp}: its members declare" in err and "AICOSIM_MAX_UNPACKED" in err
    # the budget is shared with the FMUs the run unpacks: enough for the archive and either FMU (so the
    # load passes), not for both (so unpacking the second one for the run is refused)
    sizes = [sum(i.file_size for i in zipfile.ZipFile(folder / "resources" / f"{f}.fmu").infolist())
             for f in ("TestGain", "TestRamp")]
    fmus = sum(sizes)
    monkeypatch.setenv("AICOSIM_MAX_UNPACKED", str(unpacked + max(sizes) + 1))
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and "cannot instantiate FMU resources/Test" in err and "AICOSIM_MAX_UNPACKED" in err
    assert not (tmp_path / "o.csv").exists()
    monkeypatch.setenv("AICOSIM_MAX_UNPACKED", str(unpacked + fmus + 1))
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv", "-q")
    assert code == 0, err
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system:                 # each execution unpacks the FMUs anew, within the limit
        for _ in range(3):
            with Execution(system, stop_time=0.05) as ex:
                ex.advance()
                assert len(ex.result()) == 6
    monkeypatch.delenv("AICOSIM_MAX_UNPACKED")
    monkeypatch.setenv("AICOSIM_MAX_MEMBERS", "3")
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and "members exceed the limit of 3" in err and "AICOSIM_MAX_MEMBERS" in err
    monkeypatch.setenv("AICOSIM_MAX_MEMBERS", "lots")
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and "environment variable AICOSIM_MAX_MEMBERS='lots'" in err
    assert_clean(tmpdir_private)


def test_bomb_inside_an_fmu_is_refused(capsys, tmp_path, work, test_build, tmpdir_private):
    folder, _ = work
    fmu = folder / "resources" / "TestGain.fmu"
    _rebuild_fmu(test_build.fmus["TestGain"], fmu)
    with zipfile.ZipFile(fmu, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        _zeros_member(zf, "resources/data.bin", 64 * MiB)
    assert fmu.stat().st_size < 1 * MiB                                       # measured: ~0.8 MB
    ssp = pack(folder, tmp_path / "work" / "b.ssp")
    for target in (folder, ssp):
        code, _, err = cli(capsys, "run", target, "-o", tmp_path / "o.csv")
        assert code == 2 and "FMU resources/TestGain.fmu" in err and "'resources/data.bin' expands" in err
        assert_clean(tmpdir_private)


def test_header_sizes_are_not_trusted(capsys, tmp_path, work, tmpdir_private):
    """A member whose central-directory size says 1000 bytes but holds 8 MiB: refused, nothing left."""
    folder, _ = work
    ssp = _bomb_ssp(folder, tmp_path / "work" / "liar.ssp", 8 * MiB)
    blob = bytearray(ssp.read_bytes())
    with zipfile.ZipFile(ssp) as zf:
        info = zf.getinfo("resources/data.bin")
    # patch the central directory entry (zip64: the size lives in the extra field) and the local header
    cd = blob.rfind(b"resources/data.bin")             # the last occurrence: the central directory
    start = blob.rfind(b"PK\x01\x02", 0, cd)
    name_len, extra_len = struct.unpack("<HH", blob[start + 28:start + 32])
    extra = start + 46 + name_len
    if struct.unpack("<I", blob[start + 24:start + 28])[0] == 0xFFFFFFFF:
        assert struct.unpack("<H", blob[extra:extra + 2])[0] == 1
        blob[extra + 4:extra + 12] = struct.pack("<Q", 1000)
    else:
        blob[start + 24:start + 28] = struct.pack("<I", 1000)
    ssp.write_bytes(bytes(blob))
    with zipfile.ZipFile(ssp) as zf:
        assert zf.getinfo("resources/data.bin").file_size == 1000
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert code == 2 and str(ssp) in err and ("corrupt archive" in err or "more than the 1000 bytes" in err)
    assert_clean(tmpdir_private)


def _peak_of(code: str, env: dict) -> tuple[int, str, int]:
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    peak = int(proc.stdout.strip().splitlines()[-1]) if proc.stdout.strip() else -1
    return proc.returncode, proc.stderr, peak


def test_huge_model_description_is_refused_before_it_is_read(tmp_path, work, test_build, tmpdir_private):
    """A 200 MiB modelDescription.xml in a ~1 MB FMU: refused, and the process stays small."""
    folder, _ = work
    fmu = folder / "resources" / "TestGain.fmu"
    with zipfile.ZipFile(test_build.fmus["TestGain"]) as zi, zipfile.ZipFile(fmu, "w") as zo:
        for item in zi.infolist():
            if item.filename != "modelDescription.xml":
                zo.writestr(item, zi.read(item))
        md = zi.read("modelDescription.xml").decode()
        head, tail = md.split("<ModelVariables>", 1)
        info = zipfile.ZipInfo("modelDescription.xml", date_time=(2020, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        with zo.open(info, "w", force_zip64=True) as f:
            f.write((head + "<!--").encode())
            for _ in range(200):
                f.write(b" " * MiB)
            f.write(("-->" + "<ModelVariables>" + tail).encode())
    assert fmu.stat().st_size < 2 * MiB
    env = dict(os.environ, PYTHONPATH=str(ROOT), AICOSIM_MAX_RATIO="1000000")
    # the peak of this process's own memory (VmHWM): ru_maxrss would also count the forked copy of
    # the pytest process that exec replaced (Linux keeps the larger of the two)
    probe = ("import sys,os\nfrom aicosim.cli import main\n"
             f"c = main(['run', {str(folder)!r}, '-o', {str(tmp_path / 'o.csv')!r}])\n"
             "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')][0].split()[1]\n"
             "print(hwm); sys.stdout.flush(); os._exit(c)")
    code, err, peak_kib = _peak_of(probe, env)
    assert code == 2, err
    assert "modelDescription.xml is 200 MiB, over the limit of 64 MiB" in err and "AICOSIM_MAX_XML" in err
    print(f"peak RSS refusing a 200 MiB modelDescription.xml: {peak_kib / 1024:.0f} MiB")
    assert peak_kib < 200_000, peak_kib          # measured: 62 MiB (the interpreter, numpy, lxml, fmpy)
    assert_clean(tmpdir_private)


def _run_limited(args: list, env: dict, fsize: int):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    return subprocess.run([sys.executable, "-m", "aicosim.cli"] + [str(a) for a in args], capture_output=True,
                          text=True, env=env, preexec_fn=limit, timeout=300)


def test_file_size_limit_during_extraction_is_a_clean_error(tmp_path, work, tmpdir_private):
    """ulimit -f below the size of an FMU: EFBIG (Python ignores SIGXFSZ), exit 2, nothing left."""
    _, ssp = work
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = _run_limited(["run", ssp, "-o", tmp_path / "o.csv"], env, 200_000)    # FMUs are ~700 KB
    assert proc.returncode == 2, proc.stderr
    assert "cannot unpack" in proc.stderr and "file too large" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o.csv").exists()
    assert_clean(tmpdir_private)


def test_disk_full_during_extraction_is_a_clean_error(capsys, tmp_path, work, tmpdir_private, monkeypatch):
    """ENOSPC (simulated: writes fail once 300 KB were written): exit 2, nothing left."""
    import builtins
    import errno

    from aicosim import safety

    _, ssp = work
    real_open = builtins.open
    written = [0]

    class Full(io.RawIOBase):
        def __init__(self, f):
            self.f = f

        def write(self, b):
            written[0] += len(b)
            if written[0] > 300_000:
                raise OSError(errno.ENOSPC, "No space left on device")
            return self.f.write(b)

        def close(self):
            self.f.close()

    def fake_open(path, mode="r", *a, **k):
        f = real_open(path, mode, *a, **k)
        return Full(f) if mode == "xb" else f

    monkeypatch.setattr(safety, "open", fake_open, raising=False)
    code, _, err = cli(capsys, "run", ssp, "-o", tmp_path / "o.csv")
    assert written[0] > 300_000
    assert code == 2 and f"{ssp}: cannot unpack" in err and "no space left on the device" in err
    assert_clean(tmpdir_private)


# -------------------------------------------------- class 5: outputs
@pytest.mark.parametrize("which", ["archive", "ssd", "fmu", "ssv", "fallback-fmu"])
def test_output_that_is_an_input_is_refused(capsys, tmp_path, test_build, tmpdir_private, which):
    w = tmp_path / "work"
    folder = loop_folder(w, test_build)
    ssv = folder / "gain.ssv"
    ssv.write_text('<?xml version="1.0"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/System'
                   'StructureParameterValues" version="1.0" name="default"><ssv:Parameters/></ssv:ParameterSet>')
    text = add_binding((folder / "SystemStructure.ssd").read_text(), "ramp", "gain.ssv")
    (folder / "SystemStructure.ssd").write_text(text)
    ssp = pack(folder, w / "loop.ssp")
    target, out = {"archive": (ssp, ssp), "ssd": (folder, folder / "SystemStructure.ssd"),
                   "fmu": (folder, folder / "resources" / "TestGain.fmu"), "ssv": (folder, ssv),
                   "fallback-fmu": (folder, None)}[which]
    if which == "fallback-fmu":           # the FMU comes from the project's fmus/ folder
        (folder / "resources" / "TestGain.fmu").unlink()
        fb = tmp_path / "fmus"
        fb.mkdir()
        out = fb / "TestGain.fmu"
        out.write_bytes(test_build.fmus["TestGain"].read_bytes())
        from aicosim.loading import load_system
        from aicosim.safety import check_outputs
        from aicosim.errors import UserError

        with load_system(folder, fmu_dirs=[fb]) as system:
            with pytest.raises(UserError, match=r"--output .*TestGain.fmu: is an input of this run"):
                check_outputs([("--output", out)], system.inputs, system.input_dirs)
        assert_clean(tmpdir_private)
        return
    before = tree(tmp_path, skip=[tmpdir_private])
    for option in ("-o", "--plot"):
        args = ["run", target, option, out] + (["-o", w / "x.csv"] if option == "--plot" else [])
        code, _, err = cli(capsys, *args)
        assert code == 2 and f"{'--output' if option == '-o' else '--plot'} {out}: is an input of this run" in err
    for args in (["sweep", ssp, "--vary", "gain.k=1,2", "--reference", "ramp.y", "--output-signal", "gain.y",
                  "-o", out], ["export", target, "-o", out]):
        if args[0] == "sweep" and which != "archive":
            continue
        code, _, err = cli(capsys, *args)
        assert code == 2 and f"--output {out}: is an input of this run" in err
    assert tree(tmp_path, skip=[tmpdir_private]) == before        # the inputs are untouched
    assert_clean(tmpdir_private)


def test_project_loop_output_cannot_be_its_source_folder_or_built_archive(capsys, project_build, tmpdir_private):
    """``aicosim run honn_scalar`` runs fmus/honn_scalar.ssp, built from ssp/honn_scalar/: both are inputs."""
    for out in (ROOT / "ssp" / "honn_scalar" / "SystemStructure.ssd", project_build.ssps["honn_scalar"]):
        before = out.read_bytes()
        code, _, err = cli(capsys, "run", "honn_scalar", "-o", out)
        assert code == 2 and f"--output {out}: is an input of this run" in err
        assert out.read_bytes() == before
    assert_clean(tmpdir_private)


@pytest.mark.parametrize("kind", ["symlink", "fifo", "folder", "device", "hardlink", "same-as-plot"])
def test_output_must_be_a_regular_file_or_absent(capsys, tmp_path, work, tmpdir_private, kind):
    folder, ssp = work
    out = tmp_path / "work" / "out.csv"
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    extra = []
    if kind == "symlink":
        out.symlink_to(victim)
        why = "is a symbolic link"
    elif kind == "fifo":
        os.mkfifo(out)
        why = "is a FIFO"
    elif kind == "folder":
        out.mkdir()
        why = "folder"
    elif kind == "device":
        try:
            os.mknod(out, stat.S_IFCHR | 0o600, os.makedev(1, 3))      # a /dev/null twin in tmp_path
        except PermissionError:
            pytest.skip("creating a device needs root")
        why = "is a character device"
    elif kind == "hardlink":
        os.link(ssp, out)
        why = "is an input of this run"
    else:
        extra = ["--plot", out]
        why = "is also the --output file"
    before = tree(tmp_path, skip=[tmpdir_private])
    code, _, err = cli(capsys, "run", ssp, "-o", out, *extra)
    assert code == 2 and str(out) in err and why in err, err
    assert tree(tmp_path, skip=[tmpdir_private]) == before
    assert victim.read_text() == "keep me"
    assert_clean(tmpdir_private)


# ------------------------------------------------ class 7: temp hygiene
def test_temp_folder_is_empty_after_success_user_error_and_failure(capsys, tmp_path, test_build, tmpdir_private):
    w = tmp_path / "work"
    ok = pack(loop_folder(w, test_build), w / "ok.ssp")
    code, _, err = cli(capsys, "run", ok, "-o", w / "ok.csv", "-q")
    assert code == 0, err
    assert len(read_csv(str(w / "ok.csv"))) == 21
    assert_clean(tmpdir_private)
    code, _, err = cli(capsys, "run", ok, "-o", w / "bad.csv", "--set", "gain.nope=1")
    assert code == 2 and "no variable 'nope'" in err
    assert_clean(tmpdir_private)
    nan = pack(loop_folder(w, test_build, "nan", comps=(Comp("ramp", "TestRamp", [], ["y"],
                                                              {"fault_time": 0.05, "fault": 1}), GAIN)),
               w / "nan.ssp")
    code, _, err = cli(capsys, "run", nan, "-o", w / "nan.csv")
    assert code == 1 and "simulation failed" in err
    assert_clean(tmpdir_private)
    code, _, err = cli(capsys, "export", ok, "-o", w / "ok.fmu")
    assert code == 0, err
    assert_clean(tmpdir_private)


def test_sweep_leaves_no_archive_copies_or_scratch(capsys, tmp_path, work, tmpdir_private):
    _, ssp = work
    out = tmp_path / "work" / "sweep.csv"
    code, _, err = cli(capsys, "sweep", ssp, "--vary", "gain.k=1,2,3", "--reference", "ramp.y",
                       "--output-signal", "gain.y", "--workers", "1", "-q", "-o", out)
    assert code == 0, err
    rows = out.read_text().splitlines()
    assert len(rows) == 4 and all(",ok," in r for r in rows[1:])
    assert_clean(tmpdir_private)


def _wait_for(pred, timeout=60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError("timed out")


def test_killed_run_leftovers_are_removed_by_the_next_run_but_live_ones_kept(capsys, tmp_path, test_build,
                                                                              tmpdir_private):
    w = tmp_path / "work"
    long = pack(loop_folder(w, test_build, "long", stop=5000.0), w / "long.ssp")
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def start():
        return subprocess.Popen([sys.executable, "-m", "aicosim.cli", "run", str(long), "-q", "-o",
                                 str(w / f"long{time.time_ns()}.csv")], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)

    def dirs_of(pid):
        return sorted(p.name for p in tmpdir_private.iterdir() if f".{pid}." in p.name)

    killed = start()
    names = _wait_for(lambda: len(dirs_of(killed.pid)) == 2 and dirs_of(killed.pid))   # archive + run folder
    assert {n.split(".")[0] for n in names} == {"aicosim_ssp", "aicosim_run"}
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=30)
    assert dirs_of(killed.pid) == names                      # a killed run cannot remove its folders
    live = start()
    try:
        _wait_for(lambda: len(dirs_of(live.pid)) == 2)
        assert dirs_of(killed.pid) == []                     # the next run (here: live) removed them
        ok = pack(loop_folder(w, test_build, "ok"), w / "ok.ssp")
        code, _, err = cli(capsys, "run", ok, "-q", "-o", w / "ok.csv")          # the next run
        assert code == 0, err
        assert len(dirs_of(live.pid)) == 2                   # a running process's folders are kept
    finally:
        live.send_signal(signal.SIGINT)
        live.wait(timeout=60)
    assert live.returncode == 130                            # interrupted: its own folders removed
    assert_clean(tmpdir_private)


# ------------------------------------------- class 8: non-ASCII temp folder
def test_non_ascii_temp_folder_does_not_crash_the_fmus(tmp_path, work, monkeypatch):
    """pythonfmu 0.7 segfaults in fmi2Instantiate under a non-ASCII path: FMUs are unpacked elsewhere."""
    _, ssp = work
    odd = tmp_path / "tmp é ü"
    odd.mkdir()
    cache = tmp_path / "cache"
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(odd), XDG_CACHE_HOME=str(cache))
    env.pop("XDG_RUNTIME_DIR", None)
    env.pop("AICOSIM_TMPDIR", None)
    out = tmp_path / "work" / "out é.csv"
    proc = subprocess.run([sys.executable, "-m", "aicosim.cli", "run", str(ssp), "-q", "-o", str(out)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = read_csv(str(out))
    np.testing.assert_allclose(r["gain.y"][1:], 2.0 * r["ramp.y"][:-1], rtol=1e-15)
    assert list(odd.iterdir()) == []
    assert sorted(p.name for p in (cache / "aicosim" / "tmp").iterdir()) == []     # the fallback, cleaned
    mine = tmp_path / "mine"
    env["AICOSIM_TMPDIR"] = str(mine)                  # an explicit plain folder is used as it is
    probe = ("import os, sys\nfrom aicosim.safety import work_base\nfrom aicosim.cli import main\n"
             f"print(work_base()); c = main(['run', {str(ssp)!r}, '-q', '-o', {str(out)!r}])\n"
             "sys.stdout.flush(); os._exit(c)")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == str(mine), proc.stderr
    assert list(mine.iterdir()) == [] and list(odd.iterdir()) == []
    env["AICOSIM_TMPDIR"] = str(tmp_path / "ä")
    proc = subprocess.run([sys.executable, "-m", "aicosim.cli", "run", str(ssp), "-q", "-o", str(out)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 2 and "AICOSIM_TMPDIR=" in proc.stderr and "plain ASCII" in proc.stderr
