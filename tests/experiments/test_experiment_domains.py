"""The domain registry: the office domain runs through the common pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.experiments.exp_helpers import tiny_dict

from abshape.agents.config import TabularConfig
from abshape.core import AbshapeError
from abshape.envs.office import grid_to_rooms_mapping, office_product
from abshape.experiments.domains import DOMAINS, get_domain
from abshape.experiments.experiment_config import EXTRA_CONFIGS, FIGURES, from_dict, load_config
from abshape.experiments.runner import run_sweep
from abshape.experiments.summary import summarize_figure
from abshape.experiments.tasks import TaskSpec, execute_spec, ground_model, make_tasks
from abshape.hierarchy import Level, train_hierarchy


def test_builtin_figures_are_gridworld_and_their_specs_name_no_domain() -> None:
    for name in FIGURES:
        config = load_config(name)
        assert config.domain == "gridworld" and "domain" not in config.to_dict()
        assert all("domain" not in json.loads(t.spec) for t in make_tasks(config, 1))
    assert set(DOMAINS) >= {"gridworld", "office"}
    assert "office-grid" in EXTRA_CONFIGS and "office-grid" not in FIGURES  # not in 'all'


def test_office_domain_builds_fig6s_levels(tmp_path) -> None:
    d = tiny_dict("office-grid", steps=3000, abstract_steps=1000, eval_every=1000, runs=1)
    config = from_dict(d)
    tasks = {t.curve: t for t in make_tasks(config)}
    spec = TaskSpec.from_json(tasks["shaped"].spec)
    assert spec.domain == "office" and json.loads(tasks["shaped"].spec)["domain"] == "office"
    # the ground model is the office grid product, exactly
    grid, rooms = office_product("grid"), office_product("rooms")
    g = ground_model(spec)
    for attr in ("next_state", "prob", "reward", "initial"):
        assert np.array_equal(getattr(g, attr), getattr(grid, attr))
    # the shaped run equals the hierarchy built by hand as fig6 builds it
    run, potential = execute_spec(tasks["shaped"].spec)
    cfg = TabularConfig.from_dict(json.loads(tasks["shaped"].spec)["agent"])
    rooms_cfg = TabularConfig.from_dict(json.loads(tasks["shaped"].spec)["shaping"]["agent"])
    ref = train_hierarchy([Level("rooms", rooms, rooms_cfg),
                           Level("grid", grid, cfg, mapping=grid_to_rooms_mapping())], [0],
                          workers=1)
    assert np.array_equal(run.q_passive, ref.ground[0].q_passive)
    assert potential is not None and np.array_equal(potential, ref.potentials[-1][0])
    # and the whole pipeline summarises it
    run_sweep([config], tmp_path, progress=False)
    summary, analysis = summarize_figure(config, tmp_path)
    assert list(summary) == ["q_learning", "delayed_q", "shaped"]
    assert summary["shaped"]["n_states"] == grid.n_states
    assert analysis["claims"][0]["verdict"] in ("reproduced", "partly reproduced",
                                                "not reproduced", "inconclusive")


def test_office_domain_refuses_what_it_cannot_build() -> None:
    d = tiny_dict("office-grid")
    d["abstractions"] = {"rooms": ["r-G"]}
    with pytest.raises(AbshapeError, match="no extra edges"):
        from_dict(d)
    d = tiny_dict("office-grid")
    d["domain"] = "offce"
    with pytest.raises(AbshapeError, match=r"unknown domain .offce.; use one of gridworld, office"):
        from_dict(d)
    with pytest.raises(AbshapeError, match="unknown domain"):
        get_domain("nope")


def test_a_new_domain_is_one_registration_plus_a_config(monkeypatch) -> None:
    from abshape.experiments import domains

    calls: list[str] = []

    def levels(spec: TaskSpec) -> list[Level]:
        calls.append(spec.domain)
        return domains.GRIDWORLD.levels(spec)

    class EntryPoint:  # what importlib.metadata gives for an installed plug-in
        name, value = "mirror", "plugin.module"

        def load(self) -> None:
            domains.register_domain(domains.Domain("mirror", "gridworld again",
                                                   domains.GRIDWORLD.ground, levels))

    monkeypatch.setattr(domains.ENTRY_POINTS, "loaded", False)
    monkeypatch.setattr("importlib.metadata.entry_points",
                        lambda group: [EntryPoint()] if group == "abshape.domains" else [])
    d = tiny_dict("fig4a", runs=1)
    plain = make_tasks(from_dict(d))[0]
    d["domain"] = "mirror"
    try:
        task = make_tasks(from_dict(d))[0]
        assert json.loads(task.spec)["domain"] == "mirror" and task.key != plain.key
        run, pot = execute_spec(task.spec)
    finally:
        domains.DOMAINS.pop("mirror", None)
    ref, ref_pot = execute_spec(plain.spec)
    assert calls == ["mirror"]
    assert np.array_equal(run.q_passive, ref.q_passive) and np.array_equal(pot, ref_pot)


def test_a_broken_plug_in_is_named(monkeypatch) -> None:
    from abshape.experiments import domains

    class Broken:
        name, value = "bad", "bad.module"

        def load(self) -> None:
            raise ImportError("no module named bad")

    monkeypatch.setattr(domains.ENTRY_POINTS, "loaded", False)
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: [Broken()])
    with pytest.raises(AbshapeError, match=r"entry point 'bad' \(bad\.module\) failed to import"):
        get_domain("bad")
