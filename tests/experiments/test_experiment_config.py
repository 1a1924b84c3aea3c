"""Experiment configs: the SPEC §3 settings, the curve-name contract, validation errors."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

from abshape.core import AbshapeError
from abshape.experiments.experiment_config import (
    FIGURES,
    builtin_path,
    config_hash,
    from_dict,
    load_config,
)

CURVES = {
    "fig3a": {"q_learning", "delayed_q", "shaped", "delayed_q_unmasked"},
    "fig3b": {"q_learning", "delayed_q", "shaped", "delayed_q_unmasked"},
    "fig4a": {"shaped", "shaped_return_invariant"},
    "fig4b": {"shaped", "shaped_return_invariant"},
    "fig7": {"shaped_m2", "shaped_m2b", "shaped_m2c"},
    "hierarchy": {"shaped", "shaped_blocks4", "shaped_blocks2", "shaped_blocks4_2"},
}


def raw(name: str) -> dict:
    return json.loads(Path(builtin_path(name)).read_text())


@pytest.mark.parametrize("name", FIGURES)
def test_builtins_load_and_round_trip(name):
    c = load_config(name)
    assert c.name == name and c.runs == 10
    again = from_dict(c.to_dict())
    assert again == c and again.content_hash() == c.content_hash()


@pytest.mark.parametrize("name", sorted(CURVES))
def test_curve_names_are_the_public_contract(name):
    assert set(load_config(name).curve_names) == CURVES[name]


def test_spec_section3_settings():
    # Values copied from SPEC.md §3 and the paper's appendix, not from the configs.
    for name, steps, gamma, alpha, eps1, T, every, ab_steps in [
        ("fig3a", 50_000, 0.95, 0.1, 0.01, 50, 1000, 10_000),
        ("fig3b", 500_000, 0.98, 0.02, 0.005, 100, 2000, 50_000),
    ]:
        c = load_config(name)
        assert c.ground.gamma == gamma and c.ground.fail_prob == 0.05
        assert c.ground.time_limit == T
        q = c.curve_config("q_learning")
        assert (q.total_steps, q.alpha_start, q.alpha_end) == (steps, alpha, alpha / 10)
        assert (q.epsilon_start, q.epsilon_end) == (1.0, 0.0)
        assert (q.eval_every, q.eval_episodes, q.time_limit) == (every, 10, T)
        s = c.curve_config("shaped")
        assert s.algorithm == "active_passive" and (s.epsilon_start, s.epsilon_end) == (0.5, 0.0)
        assert s.end_mode == "kept" and not s.active_bootstrap_on_truncation
        d = c.curve_config("delayed_q")
        assert (d.delayed_m, d.delayed_epsilon1, d.delayed_delta) == (30, eps1, 0.1)
        assert d.delayed_mask_terminal and not c.curve_config("delayed_q_unmasked") \
            .delayed_mask_terminal
        a = c.abstract_config()
        assert (a.algorithm, a.total_steps, a.time_limit) == ("q_learning", ab_steps, 30)
        assert (a.alpha_start, a.alpha_end, a.epsilon_start, a.epsilon_end) == (0.1, 0.01, 1, 0)
        assert (c.abstract.gamma, c.abstract.fail_prob) == (0.9, 0.1)
    for name in ("fig4a", "fig4b", "fig7", "truncation"):
        c = load_config(name)
        for curve in c.curve_names:
            cfg = c.curve_config(curve)
            assert (cfg.total_steps, cfg.epsilon_start, cfg.epsilon_end) == (500_000, 0.9, 0.1)
            assert (cfg.alpha_start, cfg.alpha_end, cfg.eval_every) == (0.02, 0.002, 2000)
    c4 = load_config("fig4a")
    assert c4.curve_config("shaped_return_invariant").end_mode == "zeroed"
    c7 = load_config("fig7")
    assert c7.abstractions == {"m2": (), "m2b": ("p-G",), "m2c": ("p-G", "b-p")}
    tr = load_config("truncation")
    assert tr.curve_config("shaped_bootstrap").active_bootstrap_on_truncation


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(colour="red"), "unknown key 'colour'"),
    (lambda d: d["ground"].update(gamma=1.5), "ground.gamma"),
    (lambda d: d["ground"].pop("time_limit"), "missing key 'time_limit'"),
    (lambda d: d["curves"]["shaped"]["agent"].update(alpha_strat=0.1), "alpha_strat"),
    (lambda d: d["curves"]["shaped"]["agent"].update(alpha_start=-1.0), "alpha_start"),
    (lambda d: d["curves"]["shaped"]["agent"].update(time_limit=7),
     "time_limit: the time limit belongs"),
    (lambda d: d["curves"]["shaped"].update(abstraction="m9"), "'m9'"),
    (lambda d: d["curves"]["shaped"].update(potential_source="oracle"), "oracle"),
    (lambda d: d["claims"][0].update(curves=["nope"]), "'nope'"),
    (lambda d: d["claims"][0].update(check="vibes"), "vibes"),
    (lambda d: d.update(runs=0), "runs"),
    (lambda d: d["abstractions"].update(m3=["pG"]), "'pG'"),
    (lambda d: d.update(plot="bars"), "bars"),
    (lambda d: d["curves"]["shaped"]["agent"].update(exact_eval=False), "exact_eval is false"),
])
def test_bad_configs_name_the_problem(edit, message):
    d = raw("fig3b")
    edit(d)
    with pytest.raises(AbshapeError, match=message.replace("(", r"\(")):
        from_dict(d)


def test_configs_are_frozen():
    c = load_config("fig3a")
    with pytest.raises(AttributeError):
        c.runs = 3  # type: ignore[misc]


def test_config_file_with_relative_map(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "line.txt").write_text(
        "start: 1 1\ngoal: b\n\n#######\n#aaabb#\n#######\n")
    d = raw("fig3a")
    d["name"] = "mine"
    d["map"] = "maps/line.txt"
    (tmp_path / "mine.json").write_text(json.dumps(d))
    c = load_config(tmp_path / "mine.json")
    assert Path(c.map) == (tmp_path / "maps" / "line.txt").resolve()


def test_bad_files():
    with pytest.raises(AbshapeError, match="neither a built-in"):
        load_config("fig99")


def test_bad_json(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{ nope")
    with pytest.raises(AbshapeError, match="invalid JSON"):
        load_config(p)


def test_bad_json_names_line_and_column(tmp_path):
    p = tmp_path / "x.json"
    # the string opened on line 3, column 12 (1-based) is never closed
    p.write_text('{\n  "name": "x",\n  "title": "no end')
    with pytest.raises(AbshapeError) as info:
        load_config(p)
    assert str(info.value) == (f"{p}: invalid JSON at line 3, column 12: "
                               "Unterminated string starting here")
    p.write_text('{"name": "x",, "runs": 1}')
    with pytest.raises(AbshapeError, match=r"at line 1, column 14: Expecting property name"):
        load_config(p)


def test_misspelt_experiment_and_curve_get_a_suggestion():
    with pytest.raises(AbshapeError, match=r"nor a file; did you mean 'fig3b'\?$"):
        load_config("fig3bb")
    with pytest.raises(AbshapeError, match=r"curves: \[.*\]; did you mean 'shaped'\?$"):
        load_config("fig3b").curve("shapd")


def test_hash_ignores_key_order_but_not_values():
    assert config_hash({"a": 1, "b": [1, 2]}) == config_hash({"b": [1, 2], "a": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})


# ------------------------------------------------------------------ the one validation helper
@pytest.mark.parametrize(("build", "message"), [
    # the learner configs keep their wording: "is V; it must be ..." naming the field
    (lambda: _tabular(alpha_start=0.0), "alpha_start is 0.0; it must be in (0, 1]"),
    (lambda: _tabular(epsilon_end=1.5), "epsilon_end is 1.5; it must be in [0, 1]"),
    (lambda: _tabular(total_steps=0), "total_steps is 0; it must be an integer >= 1"),
    (lambda: _tabular(eval_episodes=-1), "eval_episodes is -1; it must be an integer >= 0"),
    (lambda: _tabular(q_init=float("inf")), "q_init is inf; it must be a finite number"),
    (lambda: _tabular(delayed_delta=1.0), "delayed_delta is 1.0; it must be in (0, 1)"),
    (lambda: _tabular(delayed_epsilon1=0.0), "delayed_epsilon1 is 0.0; it must be > 0"),
    (lambda: _tabular(exact_eval=1), "exact_eval is 1; it must be true or false"),
    (lambda: _dqn(batch_size=0), "DQNConfig.batch_size is 0; it must be an integer >= 1"),
    (lambda: _dqn(eval_every=-1), "DQNConfig.eval_every is -1; it must be an integer >= 0"),
    (lambda: _dqn(gamma=1.5), "DQNConfig.gamma is 1.5; it must be in [0, 1]"),
    (lambda: _dqn(lr=0.0), "DQNConfig.lr is 0.0; it must be > 0"),
    (lambda: _dqn(passive_cql_alpha=-1.0), "DQNConfig.passive_cql_alpha is -1.0; it must be >= 0"),
    (lambda: _dqn(epsilon_decay_fraction=2.0),
     "DQNConfig.epsilon_decay_fraction is 2.0; it must be in [0, 1]"),
    (lambda: _dqn(evaluate="pasive"), "DQNConfig.evaluate is 'pasive'; use 'active' or 'passive'"),
    # the experiment configs': "lie in", the bounds as floats
    (lambda: _experiment(ground={"fail_prob": 1.0}), "ground.fail_prob is 1.0; it must lie in"
     " [0.0, 1.0)"),
])
def test_every_config_layer_validates_through_the_one_helper(build, message):  # type: ignore[no-untyped-def]
    with pytest.raises(AbshapeError) as err:
        build()
    assert message in str(err.value)


def _tabular(**changes):  # type: ignore[no-untyped-def]
    from abshape.agents.config import TabularConfig
    return TabularConfig("q_learning", total_steps=100, time_limit=10).replace(**changes)


def _dqn(**changes):  # type: ignore[no-untyped-def]
    from abshape.agents.dqn.dqn_config import DQNConfig
    return DQNConfig(**changes)


def _experiment(ground):  # type: ignore[no-untyped-def]
    d = load_config("fig3a").to_dict()
    d["ground"] = {**d["ground"], **ground}
    return from_dict(d)


def test_the_helper_is_the_one_the_layers_import():
    import abshape.agents.config as tabular
    import abshape.agents.dqn.dqn_config as dqn
    import abshape.experiments.figure_config as figure
    import abshape.experiments.success_config as success
    import abshape.experiments.validate as old_path
    from abshape import validation
    experiment = importlib.import_module("abshape.experiments.config")  # the renamed module
    for module in (tabular, dqn, figure, success):
        assert module.check_number is validation.check_number
    with pytest.warns(DeprecationWarning, match=r"validate.check_keys is deprecated: it is "
                      r"abshape.validation now"):
        assert old_path.check_keys is validation.check_keys  # the import path before the move
    with pytest.warns(DeprecationWarning, match=r"config.check_int is deprecated: it is "
                      r"abshape.validation now"):
        assert experiment.check_int is validation.check_int  # re-exported before; not imported


@pytest.mark.parametrize("edge, ok", [("p-G", True), ("--p", True), ("p-p", False),
                                      ("pG", False), ("p-G-b", False), ("p - G", False)])
def test_a_config_and_parse_edges_read_one_edge_grammar(edge: str, ok: bool) -> None:
    """An experiment config's ``abstractions`` accepts exactly the edges ``--extra-edges``
    (abshape.envs.parse_edges) accepts: ``--p`` joins region ``-`` to ``p``, ``p-p`` is no edge."""
    from abshape.envs import parse_edges

    d = raw("fig7")
    d["abstractions"]["m2b"] = [edge]
    if ok:
        assert parse_edges([edge]) == ((edge[0], edge[2]),)
        assert from_dict(d).abstractions["m2b"] == (edge,)
    else:
        with pytest.raises(AbshapeError, match="extra edge"):
            parse_edges([edge])
        with pytest.raises(AbshapeError, match=r"fig7: abstractions.m2b: extra edge"):
            from_dict(d)
