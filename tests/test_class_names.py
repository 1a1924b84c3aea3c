"""One class per name in abshape (issue 20): a second class of a taken name is a rename."""

from __future__ import annotations

import ast
import warnings
from collections import defaultdict
from pathlib import Path

import abshape

SRC = Path(abshape.__file__).parent


def test_no_two_classes_share_a_name() -> None:
    where: dict[str, list[str]] = defaultdict(list)
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                where[node.name].append(f"{path.relative_to(SRC)}:{node.lineno}")
    shared = {name: places for name, places in where.items() if len(places) > 1}
    assert not shared, shared


def test_the_renamed_env_records_keep_their_former_names_with_a_warning() -> None:
    from abshape.experiments import envs_experiment as e

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert e.CurveSummary is e.EnvCurveSummary and e.Comparison is e.EnvComparison
    assert [w.category for w in caught] == [DeprecationWarning, DeprecationWarning]
