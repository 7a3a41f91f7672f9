"""The command line says what it does: version, pipes, suggestions, help, quiet, warnings, recording interval."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aicosim.cli import main

ROOT = Path(__file__).resolve().parent.parent


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err, err
    return code, out, err


def test_list_that_finds_no_loops_is_an_error_naming_the_folder(capsys, monkeypatch, tmp_path):
    import aicosim.building

    monkeypatch.setattr(aicosim.building, "ssp_dir", lambda root: tmp_path / "ssp")
    code, out, err = run_cli(capsys, "list")
    assert (code, out) == (2, "")
    assert f"no loops found: {tmp_path / 'ssp'}" in err and "does not exist" in err
    (tmp_path / "ssp").mkdir()
    code, out, err = run_cli(capsys, "list")
    assert code == 2 and "is empty" in err


def test_build_folders_of_a_checkout_and_of_an_installed_layout(tmp_path, monkeypatch):
    from aicosim.building import build_dir, cache_dir, default_packages, is_installed, project_root, ssp_dir

    root = project_root()
    assert root == ROOT and not is_installed(root)
    assert (build_dir(root), ssp_dir(root)) == (ROOT / "fmus", ROOT / "ssp")
    assert default_packages(root) == {"aicosim": ROOT / "aicosim", "aicosim.controllers": ROOT / "controllers",
                                      "aicosim.plants": ROOT / "plants"}
    site = tmp_path / "site"
    for sub in ("controllers", "plants", "ssp"):
        (site / "aicosim" / sub).mkdir(parents=True)
    monkeypatch.setenv("AICOSIM_CACHE", str(tmp_path / "cache"))
    assert is_installed(site)
    assert (build_dir(site), ssp_dir(site)) == (tmp_path / "cache", site / "aicosim" / "ssp")
    assert default_packages(site)["aicosim.plants"] == site / "aicosim" / "plants"
    monkeypatch.delenv("AICOSIM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "aicosim" / "build"
