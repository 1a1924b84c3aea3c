"""The package as others get it: `python -m build` makes a wheel and an sdist, and the wheel,
installed into a fresh venv, runs the command line and the guide's examples.

Offline and quick: the wheel is built without build isolation (setuptools of the dev extra),
installed with ``pip --no-deps --no-index``, and the fresh venv sees the dependencies through a
``.pth`` file naming this venv's site-packages. Python adds a ``.pth`` line to ``sys.path`` but
processes no ``.pth`` file inside it, so the editable install's path hook stays off: the
installed wheel, not src/, is what runs (checked through ``abshape.__file__``).

numba's on-disk cache in a read-only install: numba itself falls back from the package's
``__pycache__`` (``InTreeCacheLocator``, which it uses only where it can write a file) to the
user cache directory (``UserWideCacheLocator``: ``$XDG_CACHE_HOME/numba``, else
``~/.cache/numba``). Root writes anywhere, so that test runs the kernel as the user ``nobody``
(``setpriv``) on a site-packages made read-only with ``chmod -R a-w``.
"""

from __future__ import annotations

import doctest
import json
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = shutil.ignore_patterns(".git", ".venv", "results", "site", "build", "dist", "*.egg-info",
                              "__pycache__", ".mypy_cache", ".ruff_cache", ".pytest_cache",
                              ".hypothesis", "*.nbi", "*.nbc")
# The guide's section whose examples the installed wheel runs (maps, models, Gymnasium envs).
GUIDE_SECTION = "## 2. "
pytest.importorskip("build")


def run(*cmd: str | Path, **kwargs: object) -> str:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=300,
                          check=False, **kwargs)  # type: ignore[call-overload]
    assert done.returncode == 0, f"{cmd} failed:\n{done.stdout}\n{done.stderr}"
    return str(done.stdout)


@pytest.fixture(scope="module")
def work() -> Iterator[Path]:
    """A scratch folder that the user nobody can enter (pytest's tmp_path is root's only)."""
    path = Path(tempfile.mkdtemp(prefix="abshape-pkg-"))
    path.chmod(0o755)
    yield path
    for sub in path.rglob("*"):  # give the write bits back, so that it can be removed
        if sub.is_dir() and not sub.is_symlink():
            sub.chmod(sub.stat().st_mode | stat.S_IWUSR)
    shutil.rmtree(path)


@pytest.fixture(scope="module")
def dists(work: Path) -> dict[str, Path]:
    """The wheel and sdist built from a copy of the tree (so the tree gets no build/)."""
    tree = work / "tree"
    shutil.copytree(ROOT, tree, ignore=SKIP)
    run(sys.executable, "-m", "build", "--no-isolation", "--outdir", work / "dist", tree)
    (wheel,) = (work / "dist").glob("abshape-*.whl")
    (sdist,) = (work / "dist").glob("abshape-*.tar.gz")
    return {"wheel": wheel, "sdist": sdist}


@pytest.fixture(scope="module")
def venv(work: Path, dists: dict[str, Path]) -> Path:
    """A fresh venv with the wheel installed and this venv's packages visible."""
    env = work / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", env)
    py = env / "bin" / "python"
    purelib = Path(run(py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))").strip())
    (purelib / "_abshape_test_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    run(sys.executable, "-m", "pip", "--python", py, "install", "--quiet", "--no-deps",
        "--no-index", dists["wheel"])
    return env


def test_build_makes_a_wheel_and_an_sdist_with_the_package_data(dists: dict[str, Path]):
    with zipfile.ZipFile(dists["wheel"]) as whl:
        names = set(whl.namelist())
    src = ROOT / "src"
    data = {p.relative_to(src).as_posix() for p in (src / "abshape").rglob("*")
            if p.is_file() and p.suffix not in (".py", ".pyc", ".nbi", ".nbc")
            and "__pycache__" not in p.parts}
    assert {"abshape/py.typed", "abshape/envs/maps/rooms8.txt", "abshape/envs/tasks/office.json",
            "abshape/experiments/configs/fig3b.json"} <= data
    assert data <= names, f"package data missing from the wheel: {sorted(data - names)}"
    assert not any(n.endswith((".nbi", ".nbc", ".pyc")) for n in names)
    metadata = zipfile.ZipFile(dists["wheel"]).read("abshape-0.1.0.dist-info/METADATA").decode()
    assert "License-Expression: MIT" in metadata
    with tarfile.open(dists["sdist"]) as sdist:
        members = {name.split("/", 1)[1] for name in sdist.getnames() if "/" in name}
    assert {"CITATION.cff", "CHANGELOG.md", "docs/guide.md", "src/abshape/py.typed",
            "src/abshape/envs/maps/rooms8.txt", "pyproject.toml"} <= members
    assert not any(n.endswith((".nbi", ".nbc", ".pyc")) for n in members)


def test_installed_wheel_runs_the_command_line(venv: Path, work: Path):
    py, cli = venv / "bin" / "python", venv / "bin" / "abshape"
    where = run(py, "-c", "import abshape; print(abshape.__file__)", cwd=work).strip()
    assert Path(where).is_relative_to(venv), f"imported {where}, not the installed wheel"
    assert run(cli, "--version", cwd=work).split() == ["abshape", "0.1.0"]
    got = json.loads(run(cli, "solve", "rooms8", "--json", cwd=work))
    # The same command from the source tree, and the guide's 27.6 optimal expected steps.
    want = json.loads(run(sys.executable, "-m", "abshape.cli", "solve", "rooms8", "--json"))
    for key in ("states", "actions", "transitions", "v_start", "optimal_expected_steps",
                "time_limit", "iterations"):
        assert got[key] == want[key], key
    assert (got["states"], round(got["optimal_expected_steps"], 1)) == (144, 27.6)


def test_installed_wheel_runs_a_section_of_the_guide(venv: Path, work: Path):
    text = (ROOT / "docs" / "guide.md").read_text(encoding="utf-8")
    section = text.split(GUIDE_SECTION, 1)[1].split("\n## ", 1)[0]
    blocks = [b.split("```", 1)[0] for b in section.split("```python\n")[1:]]
    examples = doctest.DocTestParser().get_examples("\n".join(blocks))
    assert len(examples) >= 10
    script = work / "guide_section.py"
    script.write_text(
        "import doctest, sys\n"
        "test = doctest.DocTestParser().get_doctest(sys.stdin.read(), {}, 'guide', None, 0)\n"
        "runner = doctest.DocTestRunner()\n"
        "runner.run(test)\n"
        "print(runner.summarize(verbose=False))\n"
    )
    out = run(venv / "bin" / "python", script, input="\n".join(blocks), cwd=work)
    assert out.strip().splitlines()[-1] == f"TestResults(failed=0, attempted={len(examples)})"


def _as_nobody(py: Path) -> list[str]:
    """The command prefix that runs a process as nobody, with no capabilities."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run a process as another user")
    prefix = ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups", "--"]
    probe = subprocess.run([*prefix, str(py), "-c", "import os; print(os.geteuid())"],
                           capture_output=True, text=True, timeout=60, check=False)
    if probe.returncode != 0:
        pytest.skip(f"the user nobody cannot run {py}: {probe.stderr.strip()[-200:]}")
    assert probe.stdout.strip() == "65534"
    return prefix


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another file system
        shutil.copy2(src, dst)


def _deps_nobody_can_read(py: Path, nobody: list[str], work: Path) -> None:
    """Give the fresh venv dependencies that nobody can read, wherever this checkout lies.

    The venv sees this venv's site-packages through a ``.pth`` file; under a folder that nobody
    cannot enter (a clone in a fresh ``mktemp -d``, mode 0700) nobody could not import them.
    Then the packages the kernel's import loads (and their vendored ``*.libs``) are linked (or
    copied) into ``work/deps``, which the ``.pth`` file names instead.
    """
    ok = subprocess.run([*nobody, str(py), "-c", "import numba, numpy"], capture_output=True,
                        text=True, timeout=120, check=False)
    if ok.returncode == 0:
        return
    deps = sysconfig.get_path("purelib")
    names = run(py, "-c", "import os, sys\nfrom abshape.shaping.bonus import shaping_bonus\n"
                f"d = {deps!r}\n"
                "print('\\n'.join(sorted({os.path.relpath(m.__file__, d).split(os.sep)[0] for m "
                "in list(sys.modules.values()) if (getattr(m, '__file__', None) or '')"
                ".startswith(d + os.sep)})))", cwd=work).split()
    target = work / "deps"
    target.mkdir()
    for name in {*names, *(f"{n}.libs" for n in names)}:
        src = Path(deps) / name
        if src.is_dir():
            shutil.copytree(src, target / name, copy_function=_link_or_copy, symlinks=True)
        elif src.is_file():
            _link_or_copy(str(src), str(target / name))
    purelib = Path(run(py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))",
                       cwd=work).strip())
    (purelib / "_abshape_test_deps.pth").write_text(f"{target}\n")


def test_numba_cache_of_a_read_only_install_goes_to_the_user_cache(venv: Path, work: Path):
    py = venv / "bin" / "python"
    _deps_nobody_can_read(py, _as_nobody(py), work)
    pkg = Path(run(py, "-c", "import abshape, os; print(os.path.dirname(abshape.__file__))",
                   cwd=work).strip())
    purelib = pkg.parent
    home = work / "home"
    home.mkdir()
    shutil.chown(home, "nobody", "nogroup")
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home),
           "XDG_CACHE_HOME": str(home / "cache")}
    subprocess.run(["chmod", "-R", "a-w", str(purelib)], check=True)
    before = sorted(pkg.rglob("*.nb[ic]"))  # what root's runs of the other tests cached in-tree
    code = ("from abshape.shaping.bonus import KEPT, shaping_bonus\n"
            "print(round(shaping_bonus(0.5, 0.8, 0.9, False, KEPT), 6),"
            " sum(shaping_bonus.stats.cache_hits.values()))")
    nobody = _as_nobody(py)
    # Permission checks apply to nobody (they would not to root): the package is not writable.
    denied = subprocess.run([*nobody, str(py), "-c", f"open({str(pkg / 'x')!r}, 'w')"],
                            capture_output=True, text=True, timeout=60, check=False)
    assert denied.returncode != 0 and "PermissionError" in denied.stderr
    first = run(*nobody, py, "-c", code, cwd=work, env=env).split()
    second = run(*nobody, py, "-c", code, cwd=work, env=env).split()
    assert first[0] == second[0] == "0.22"  # 0.9 * 0.8 - 0.5, compiled
    assert (first[1], second[1]) == ("0", "1")  # compiled once, then loaded from the cache
    cached = sorted(p.name for p in (home / "cache" / "numba").rglob("*.nbi"))
    assert any(name.startswith("bonus.shaping_bonus") for name in cached), cached
    assert sorted(pkg.rglob("*.nb[ic]")) == before, "numba wrote into the read-only package"
    assert not any(p.name.startswith("bonus.shaping_bonus") for p in before)
