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

    Returns the lines (also in the JSON's ``warnings``).
    """
    from abshape.hierarchy.checks import COVERAGE_FRACTION, SUCCESS_FRACTION, VALUE_FRACTION

    lines = []
    for checks in hres.checks:
        if not checks:
            continue
        failed = [c for c in checks if not c.learnt or c.action.startswith("retrained")]
        if not failed:
            continue
        c0 = checks[0]
        replaced = sum(c.replaced for c in checks)
        retrained = sum(c.action.startswith("retrained") and c.learnt for c in checks)
        if solver == "learn":
            what = ("kept as learnt (--abstract-solver learn); --abstract-solver auto "
                    "retrains it, then uses its exact values")
        elif solver == "exact":
            continue
        else:
            what = (f"{retrained} learnt after retraining with a larger budget, {replaced} "
                    "replaced by the level's exact values (value iteration)")
        bad = [c for c in checks if not c.learnt or c.action.startswith("retrained")]
        v = min(c.learnt_v_start for c in bad)
        lines.append(
            f"warning: level {c0.level!r} did not learn in {len(bad)}/{len(checks)} seeds "
            f"(learnt V(start) down to {v:.3g}, exact {c0.exact_v_start:.3g}; coverage down to "
            f"{min(c.coverage for c in bad):.3g}; rule: greedy success >= {SUCCESS_FRACTION:g} "
            f"x exact, V(start) >= {VALUE_FRACTION:g} x exact, coverage >= "
            f"{COVERAGE_FRACTION:g}): {what}")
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
