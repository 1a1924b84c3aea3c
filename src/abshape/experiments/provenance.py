"""Provenance of a result folder: software versions, git commit, machine and command line.

Written by ``abshape reproduce`` to ``OUT/provenance.json`` and quoted in the report, so that a
report read months later says what produced it. Collecting it never fails: a package that is not
installed is ``null``, and without git (or outside a repository) the commit is ``null``.
Versions are read from the installed distributions' metadata (:mod:`importlib.metadata`), so
torch is never imported just to learn its version.
"""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from abshape.core import available_cores

PACKAGES = ("abshape", "numpy", "scipy", "numba", "gymnasium", "matplotlib", "torch")
"""The distributions whose versions a provenance records (``python`` is added)."""

GIT_TIMEOUT_S = 5.0


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str | None]:
    """``{"python": "3.11.x", name: version or None}`` from the installed metadata.

    Example:
        >>> v = package_versions(["numpy", "surely-not-installed-xyz"])
        >>> v["python"] == platform.python_version(), v["surely-not-installed-xyz"]
        (True, None)
        >>> import numpy
        >>> v["numpy"] == numpy.__version__
        True
    """
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    if out.get("abshape") is None and "abshape" in names:
        from abshape import __version__

        out["abshape"] = __version__
    return out


def _git(directory: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(directory), *args], capture_output=True,
                              text=True, timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None  # no git, or it hung
    return done.stdout.strip() if done.returncode == 0 else None


def git_commit(directory: str | os.PathLike[str]) -> dict[str, Any] | None:
    """``{"commit", "dirty", "root"}`` of the git work tree holding ``directory``, else None.

    ``dirty`` says whether tracked files differ from the commit. None when git is not installed,
    ``directory`` is not inside a work tree, or git fails.

    Example:
        >>> import tempfile
        >>> git_commit(tempfile.mkdtemp()) is None   # not a repository
        True
    """
    d = Path(directory)
    if not d.is_dir():
        return None
    root = _git(d, "rev-parse", "--show-toplevel")
    commit = _git(d, "rev-parse", "HEAD") if root else None
    if not root or not commit:
        return None
    status = _git(d, "status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if status is None else bool(status), "root": root}


def machine() -> dict[str, Any]:
    """Platform, processor and CPU counts of this machine (not its host name).

    Example:
        >>> m = machine()
        >>> m["cpu_count"] >= m["available_cores"] >= 1
        True
    """
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count() or 1,
            "available_cores": available_cores()}


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command line of this process, shell-quoted (``abshape`` for the entry point).

    Example:
        >>> command_line(["/usr/bin/abshape", "reproduce", "--out", "my results"])
        "abshape reproduce --out 'my results'"
    """
    args = list(sys.argv if argv is None else argv)
    if not args:
        return ""
    head = Path(args[0]).name
    if head in ("abshape", "__main__.py"):
        head = "abshape"
    return shlex.join([head, *args[1:]])


def collect(command: str | None = None, cwd: str | os.PathLike[str] | None = None,
            ) -> dict[str, Any]:
    """Everything a report records about how it was made (JSON-ready).

    Args:
        command: the command as the caller names it (``abshape reproduce all --out r``);
            default: this process's command line.
        cwd: the folder whose git commit is recorded (default: the current directory); the
            commit of abshape's own source tree is recorded as well when it is a work tree.

    Example:
        >>> p = collect("abshape reproduce fig3a")
        >>> sorted(p)
        ['command', 'created_utc', 'cwd', 'git', 'machine', 'process_command_line', 'versions']
        >>> p["command"], p["versions"]["python"] == platform.python_version()
        ('abshape reproduce fig3a', True)
    """
    here = Path(cwd) if cwd is not None else Path.cwd()
    source = Path(__file__).resolve().parents[1]
    git: dict[str, Any] = {"cwd": git_commit(here), "abshape_source": git_commit(source)}
    process = command_line()
    return {
        "command": command or process,
        "process_command_line": process,
        "cwd": str(here.resolve()),
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "versions": package_versions(),
        "git": git,
        "machine": machine(),
    }


def markdown(p: dict[str, Any]) -> list[str]:
    """The report's "Provenance" section (markdown lines) of a :func:`collect` dict.

    Example:
        >>> lines = markdown({"command": "abshape reproduce fig3a", "versions": {"abshape": "0.1",
        ...                   "python": "3.11.9", "torch": None}, "git": {"cwd": None},
        ...                   "machine": {"platform": "Linux", "cpu_count": 2,
        ...                               "available_cores": 2}, "created_utc": "2026-01-01"})
        >>> lines[2]
        '- **Command**: `abshape reproduce fig3a`'
        >>> lines[3]
        '- **Software**: abshape 0.1, python 3.11.9 (torch not installed)'
    """
    versions = p.get("versions", {})
    have = [f"{k} {v}" for k, v in versions.items() if v is not None]
    missing = [k for k, v in versions.items() if v is None]
    software = ", ".join(have) + (f" ({', '.join(missing)} not installed)" if missing else "")
    lines = ["## Provenance", "", f"- **Command**: `{p.get('command', '')}`",
             f"- **Software**: {software}"]
    seen: set[str] = set()
    for label, g in (p.get("git") or {}).items():
        if not g or g["commit"] in seen:
            continue
        seen.add(g["commit"])
        dirty = " (with uncommitted changes)" if g.get("dirty") else ""
        where = "the current folder" if label == "cwd" else "abshape's source tree"
        lines.append(f"- **Git commit** of {where} (`{g.get('root', '')}`): "
                     f"`{g['commit']}`{dirty}")
    if not seen:
        lines.append("- **Git commit**: none (not run from a git work tree)")
    m = p.get("machine", {})
    lines += [f"- **Machine**: {m.get('platform', '?')}, {m.get('cpu_count', '?')} CPUs "
              f"({m.get('available_cores', '?')} available to the process)",
              f"- **Written**: {p.get('created_utc', '?')} (UTC); also in `provenance.json`",
              ""]
    return lines
