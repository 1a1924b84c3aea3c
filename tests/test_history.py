"""abshape.history: the one place of every key transform and moved name (issue 20, item 7)."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import abshape
from abshape import history
from abshape.history import LATER_KEYS, MOVED, MOVED_MODULES, RELEASES, without_later_defaults

SRC = Path(abshape.__file__).parent
ROOT = SRC.parents[1]


def test_every_later_key_names_a_release_and_every_record_uses_its_entry() -> None:
    sources = "\n".join(p.read_text() for p in SRC.rglob("*.py") if p.name != "history.py")
    for record, keys in LATER_KEYS.items():
        assert keys and all(k.since in RELEASES for k in keys), record
        # the record hands its dict to history by name: no ad-hoc "only when set" left behind
        assert re.search(rf'(without_later_defaults|is_later_default|later_defaults)\(\s*'
                         rf'"{re.escape(record)}"', sources), record


def test_a_later_key_is_left_out_at_its_default_only() -> None:
    d = {"seed": 0, "domain": "gridworld", "seed_level": 0, "shaping": None}
    assert without_later_defaults("TaskSpec", d) == {"seed": 0, "shaping": None}
    assert without_later_defaults("TaskSpec", {**d, "domain": "office"}) == {
        "seed": 0, "domain": "office", "shaping": None}
    assert list(without_later_defaults("TaskSpec", {**d, "seed_level": 1})) == [
        "seed", "seed_level", "shaping"]  # the order of the other keys is kept


def test_the_records_leave_their_later_keys_out_at_the_defaults() -> None:
    from abshape.agents.config import TabularConfig
    from abshape.agents.dqn.dqn_config import DQNConfig
    from abshape.envs.maps import load_map, parse_map
    from abshape.experiments.experiment_config import load_config
    from abshape.experiments.tasks import make_tasks

    tab = TabularConfig("q_learning", total_steps=10, time_limit=5)
    assert not {"exact_eval", "truncation_end_mode"} & set(tab.to_dict())
    changed = tab.replace(exact_eval=False, truncation_end_mode="zeroed").to_dict()
    assert (changed["exact_eval"], changed["truncation_end_mode"]) == (False, "zeroed")
    assert not {"failure_end_mode", "truncation_end_mode"} & set(DQNConfig().to_dict())
    assert DQNConfig(failure_end_mode="kept").to_dict()["failure_end_mode"] == "kept"
    fig3a, hierarchy, office = (load_config(n) for n in ("fig3a", "hierarchy", "office-grid"))
    assert not {"middle", "domain", "plot_max_episodes"} & set(fig3a.to_dict())
    assert set(hierarchy.to_dict()["middle"]) == {"blocks4", "blocks2"}
    assert office.to_dict()["domain"] == "office"
    assert "domain" not in make_tasks(fig3a, 1)[0].spec and '"domain":"office"' in (
        make_tasks(office, 1)[0].spec)
    assert "time_limit" not in load_map("rooms8").to_text()
    assert "time_limit: 7" in parse_map("time_limit: 7\nstart: 1 1\n\n####\n#ab#\n####\n").to_text()


def test_fig6_settings_carry_the_shaped_options_only_when_set(tmp_path) -> None:
    from abshape.experiments.fig6 import fig6_config, robot_tasks

    config = dataclasses.replace(fig6_config(), runs=1, potential_time_scale=None,
                                 potential_values="learned", grid_starts="start")
    v_grid = [np.zeros(3)]

    def settings(cfg):
        return {t.curve: json.loads(t.spec)["settings"] for t in robot_tasks(cfg, tmp_path,
                                                                             v_grid)}

    later = {"potential_time_scale", "potential_values", "grid_starts"}
    assert all(not later & set(s) for s in settings(config).values())
    scaled = settings(dataclasses.replace(config, potential_time_scale=2))
    shaped = [c.name for c in config.curves if c.shaped]
    assert shaped and all(scaled[c]["potential_time_scale"] == 2.0 for c in shaped)
    assert all("potential_time_scale" not in s for c, s in scaled.items() if c not in shaped)


@pytest.mark.parametrize(("module", "name"),
                         [(m, n) for m, names in MOVED.items() for n in names])
def test_a_moved_name_warns_and_is_the_object_of_its_new_home(module: str, name: str) -> None:
    target = history.moved_target(module, name)
    assert target is not None
    new = getattr(importlib.import_module(target[0]), target[1])
    with pytest.warns(DeprecationWarning, match=rf"^{re.escape(module)}\.{name} is deprecated: "
                                                rf"it is {re.escape(target[0])}"):
        assert getattr(importlib.import_module(module), name) is new


def test_an_unknown_name_of_a_shim_is_an_attribute_error() -> None:
    from abshape.experiments import success

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
            _ = success.nothing


def _imports_of_moved_names(path: Path, text: str) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module in MOVED:
            found += [f"{path}:{node.lineno} {node.module}.{a.name}" for a in node.names
                      if a.name in MOVED[node.module]]
        if isinstance(node, ast.ImportFrom) and node.module in MOVED_MODULES:
            found.append(f"{path}:{node.lineno} {node.module} (renamed)")
    return found


def test_no_code_or_doc_imports_a_moved_name() -> None:
    found = []
    for path in [*SRC.rglob("*.py"), *(ROOT / "tests").rglob("*.py"),
                 *(ROOT / "examples").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py")]:
        found += _imports_of_moved_names(path, path.read_text())
    for path in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]:
        code = "\n".join(line.strip()[4:] for line in path.read_text().splitlines()
                         if line.strip().startswith((">>> from", ">>> import")))
        found += _imports_of_moved_names(path, code)
    assert not found, found


@pytest.mark.parametrize(("old", "new"), sorted(MOVED_MODULES.items()))
def test_a_renamed_module_serves_every_public_name_with_a_warning(old: str, new: str) -> None:
    module = importlib.import_module(new)
    shim = importlib.import_module(old)
    public = [n for n in dir(module) if not n.startswith("_") and n not in vars(shim)]
    assert public
    for name in public:
        with pytest.warns(DeprecationWarning, match=rf"^{re.escape(old)}\.{name} is deprecated"):
            assert getattr(shim, name) is getattr(module, name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
            _ = shim.nothing
