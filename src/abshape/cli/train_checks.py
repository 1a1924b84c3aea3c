"""``abshape train``: the abstract levels' checks in the output, the JSON and ``--out``.

Every abstract level is judged against its exact model after it trains
(:mod:`abshape.hierarchy.checks`); this module says what was found and done, per level: in
the human summary (one line per level, and a warning on stderr for every level that did not
learn), in the JSON (``abstract_levels``) and, with ``--out``, the levels' tables
(``OUT/levels/LEVEL/seed-NNNN.npz``, the run files' format: no pickle).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


def checks_json(hres: Any) -> list[dict[str, Any]]:
    """Per abstract level with a check: :func:`abshape.hierarchy.checks.level_checks_json`."""
    from abshape.hierarchy.checks import level_checks_json

    return [level_checks_json(checks) for checks in hres.checks if checks]


def warn_failed_levels(hres: Any, solver: str) -> list[str]:
    """One warning line per abstract level that did not learn in some seed (on stderr).

    The line is :func:`abshape.hierarchy.checks.not_learnt_line`'s. Returns the lines (also
    in the JSON's ``warnings``).
    """
    from abshape.hierarchy.checks import not_learnt_line

    lines = [f"warning: {line}" for checks in hres.checks if checks
             for line in [not_learnt_line(checks, solver)] if line is not None]
    for line in lines:
        print(f"abshape train: {line}", file=sys.stderr)
    return lines


def print_checks(hres: Any) -> None:
    """The human summary's lines: per abstract level, learnt vs exact and what was done."""
    from abshape.hierarchy.checks import check_summary

    for checks in hres.checks:
        if checks:
            print(f"    check: {check_summary(checks)}")


def save_level_tables(out: Path, hres: Any, seeds: list[int]) -> None:
    """Save every abstract level's run (its Q tables) as ``OUT/levels/LEVEL/seed-NNNN.npz``.

    Run files (:func:`abshape.experiments.results.save_run`, no pickle); ``meta`` has the
    level's check.
    """
    from abshape.experiments.results import save_run

    for level, runs, checks in zip(hres.levels[:-1], hres.runs[:-1], hres.checks[:-1],
                                   strict=True):
        for i, run in enumerate(runs):
            meta: dict[str, Any] = {"level": level.name, "seed": seeds[i],
                                    "command": "abshape train"}
            if checks:
                meta["check"] = checks[i].to_dict()
            save_run(out / "levels" / level.name / f"seed-{i:04d}.npz", run, meta)
