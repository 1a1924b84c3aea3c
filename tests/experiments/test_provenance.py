"""Provenance: versions, git commit, machine and command line, recorded without ever failing."""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess

import numpy as np
import pytest
from exp_helpers import tiny

from abshape.experiments import provenance as prov
from abshape.experiments.reproduce import reproduce


def git(cwd, *args):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_commit_of_a_work_tree(tmp_path):
    git(tmp_path, "init", "-q")
    (tmp_path / "a.txt").write_text("1")
    git(tmp_path, "add", "a.txt")
    git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    head = git(tmp_path, "rev-parse", "HEAD")
    (tmp_path / "sub").mkdir()
    got = prov.git_commit(tmp_path / "sub")
    assert got == {"commit": head, "dirty": False, "root": str(tmp_path.resolve())}
    (tmp_path / "a.txt").write_text("2")
    assert prov.git_commit(tmp_path)["dirty"] is True  # type: ignore[index]


def test_no_git_is_not_an_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no git executable to be found
    assert prov.git_commit(tmp_path) is None
    p = prov.collect("abshape reproduce fig3a", cwd=tmp_path)
    assert p["git"] == {"cwd": None, "abshape_source": None}
    assert "- **Git commit**: none (not run from a git work tree)" in prov.markdown(p)


def test_reproduce_records_its_provenance(tmp_path):
    cmd = "abshape reproduce --config my file.json"
    result = reproduce([tiny("fig3a", steps=3000, runs=2)], tmp_path, progress=False,
                       command=cmd)
    p = json.loads((tmp_path / "provenance.json").read_text())
    assert p == result["provenance"]
    assert p["command"] == cmd
    v = p["versions"]
    assert v["python"] == platform.python_version() and v["numpy"] == np.__version__
    import gymnasium
    import numba

    import abshape

    assert v["abshape"] == abshape.__version__ and v["numba"] == numba.__version__
    assert v["gymnasium"] == gymnasium.__version__
    assert "torch" in v  # a version, or None when not installed
    assert p["machine"]["cpu_count"] == os.cpu_count()
    md = (tmp_path / "report.md").read_text()
    prov_section = md.split("\n## Provenance\n", 1)[1]
    assert f"- **Command**: `{cmd}`" in prov_section
    assert f"numpy {np.__version__}" in prov_section and f"python {v['python']}" in prov_section
    assert f"{os.cpu_count()} CPUs" in prov_section
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["command"] == cmd  # timing.json keeps its keys


def test_no_report_still_writes_provenance(tmp_path):
    reproduce([tiny("fig3a", steps=3000, runs=2)], tmp_path, progress=False, report=False)
    assert json.loads((tmp_path / "provenance.json").read_text())["versions"]["numpy"] == \
        np.__version__
    assert not (tmp_path / "report.md").exists()


def test_command_line_quotes_arguments():
    assert prov.command_line(["/x/bin/abshape", "reproduce", "--out", "a b"]) == \
        "abshape reproduce --out 'a b'"
