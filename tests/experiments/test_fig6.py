"""Figure 6 (continuous robot, Dueling DQN) and fig6-grid (tabular) experiments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from abshape.agents.dqn.results import DQNRunResult
from abshape.core import AbshapeError
from abshape.experiments import fig6


def _run(seed: int, success: list[float], ends: list[int], rets: list[float]) -> DQNRunResult:
    return DQNRunResult(
        seed=seed, config={}, shaped=True,
        eval_step=np.array([0, 100, 200, 300]), eval_success=np.array(success),
        eval_return=np.array(success), eval_length=np.zeros(4),
        eval_success_passive=np.full(4, np.nan), eval_return_passive=np.full(4, np.nan),
        episode_end_step=np.array(ends), episode_length=np.diff([0, *ends]),
        episode_return=np.array(rets), episode_shaped_return=np.array(rets),
        episode_terminated=np.array(rets) > 0)


def test_dqn_summary_on_hand_made_runs() -> None:
    a = _run(0, [0.0, 0.5, 0.8, 1.0], [50, 150, 250, 300], [0.0, 1.0, 1.0, 1.0])
    b = _run(1, [0.0, 0.0, 0.1, 0.2], [120, 300], [0.0, 0.0])
    s = fig6._dqn_curve_summary([a, b])
    assert s["steps_to_80pct_success"] == [200, None]
    assert s["final_success_rate"] == pytest.approx(0.6)
    assert s["training_success_rate"] == pytest.approx((3 / 4 + 0) / 2)
    # cumulative reward at steps 0, 100, 200, 300: run a 0, 0, 1, 3; run b 0 throughout
    assert s["curves"]["cumulative_reward_mean"] == pytest.approx([0, 0, 0.5, 1.5])
    assert s["final_cumulative_reward"] == [3.0, 0.0]


def test_verdict_counts_never_as_beyond_the_budget() -> None:
    summary = {"dqn": {"steps_to_80pct_success": [None, None, 150_000],
                       "final_cumulative_reward": [0.0, 0.0, 20.0], "final_success_rate": 0.3},
               "dqn_shaped": {"steps_to_80pct_success": [60_000, 80_000, None],
                              "final_cumulative_reward": [300.0, 250.0, 10.0],
                              "final_success_rate": 0.7}}
    v = fig6.fig6_verdict(summary, total_steps=200_000)
    assert v["holds"] and "shaped 80000 vs plain never" in v["text"]
    swapped = {"dqn": summary["dqn_shaped"], "dqn_shaped": summary["dqn"]}
    assert not fig6.fig6_verdict(swapped, total_steps=200_000)["holds"]


def test_robot_potential_reads_the_grid_value_of_the_start_cell() -> None:
    from abshape.envs.office import office_product
    env, head = fig6.make_robot_env()
    grid = office_product("grid")
    values = np.arange(grid.n_states, dtype=float)
    potential = fig6.robot_potential(values)
    obs, info = env.reset(seed=0)
    # The start cell with the automaton in its initial state 0: index cell * 10 + 0.
    assert potential(obs) == info["cell_index"] * 10
    assert obs[head] == 0
    with pytest.raises(AbshapeError, match="shape"):
        fig6.robot_potential(values[:-1])


def test_fig6_grid_writes_summary_and_resumes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    s = fig6.run_fig6_grid(tmp_path, runs=2, steps=6000, workers=2, progress=False)
    on_disk = json.loads((tmp_path / "fig6-grid" / "summary.json").read_text())
    for key in ("q_learning", "delayed_q", "shaped"):
        for field in ("final_success_rate", "steps_to_80pct_success", "training_success_rate"):
            assert field in on_disk[key]
        assert len(on_disk[key]["steps_to_80pct_success"]) == 2
        assert len(list((tmp_path / "fig6-grid" / "runs").glob(f"{key}_seed*.npz"))) == 2
    assert (tmp_path / "fig6-grid" / "fig6-grid.png").exists()
    assert (tmp_path / "fig6-grid" / "fig6-grid.svg").exists()
    assert on_disk["verdict"]["verdict"] in ("holds", "does not hold")
    # A rerun reuses the run files: identical results.
    mtimes = {p: p.stat().st_mtime_ns for p in (tmp_path / "fig6-grid" / "runs").iterdir()}
    again = fig6.run_fig6_grid(tmp_path, runs=2, steps=6000, workers=2, progress=False)
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    assert again["shaped"]["final_exact_return"] == s["shaped"]["final_exact_return"]
    # Other settings over the same files: refused unless asked to rerun.
    with pytest.raises(AbshapeError, match="different config"):
        fig6.run_fig6_grid(tmp_path, runs=2, steps=5000, workers=2, progress=False)


@pytest.mark.slow
@pytest.mark.deep
def test_fig6_at_a_reduced_budget(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("torch")
    monkeypatch.setattr(fig6, "CHECKPOINT_EVERY", 1000)  # the runs checkpoint as they train
    s = fig6.run_fig6(tmp_path, runs=2, steps=4000, workers=2, progress=False)
    assert not list((tmp_path / "fig6" / "runs").glob("*_ckpt.*"))  # removed once saved
    on_disk = json.loads((tmp_path / "fig6" / "summary.json").read_text())
    for key in ("dqn", "dqn_shaped", "dqn_shaped_passive"):
        for field in ("final_success_rate", "steps_to_80pct_success", "training_success_rate"):
            assert field in on_disk[key]
        assert len(on_disk[key]["steps_to_80pct_success"]) == 2
        assert on_disk[key]["curves"]["eval_step"][-1] == 4000
    assert (tmp_path / "fig6" / "fig6.png").exists() and (tmp_path / "fig6" / "fig6.svg").exists()
    assert s["timing"]["runs_trained"] == 4
    again = fig6.run_fig6(tmp_path, runs=2, steps=4000, workers=2, progress=False)
    assert again["timing"]["runs_trained"] == 0
    key = "final_cumulative_reward"
    assert again["dqn_shaped"][key] == s["dqn_shaped"][key]


def test_rescale_discount_matches_value_iteration_at_the_new_discount() -> None:
    # On a deterministic goal MDP V = γ^(τ-1) exactly, so the transform must give the values
    # that value iteration finds at the new discount.
    from abshape.envs.grid import grid_mdp
    from abshape.mdp import value_iteration
    v98 = value_iteration(grid_mdp("rooms4", fail_prob=0.0, gamma=0.98)).values
    v95 = value_iteration(grid_mdp("rooms4", fail_prob=0.0, gamma=0.95)).values
    assert np.allclose(fig6.rescale_discount(v98, 0.98, 0.95), v95, atol=1e-9)
    with pytest.raises(AbshapeError, match="gamma_to"):
        fig6.rescale_discount(v98, 0.98, 1.0)


def test_time_scaled_potential_stops_penalising_progress_at_the_robots_pace() -> None:
    # The robot drives along the bottom corridor (row 7) in +x at v = 0.2, so it crosses one
    # cell every 5 steps. Φ is 0.98^(cells to x = 19): each cell crossed multiplies it by
    # 1/0.98. The discounted shaping over one cell is γ^5 Φ(next) − Φ(cur)
    # = Φ(cur) (0.99^5 / 0.98 − 1) < 0 for the raw values; with time_scale 5 the values are
    # re-expressed at γ' = 0.99^5 and the bonus for a cell crossed at that pace is 0.
    from abshape.envs.maps import load_map
    from abshape.envs.office import make_office_env, office_product
    g = load_map("office")
    values = np.zeros(office_product("grid").n_states)
    for x in range(1, 20):
        values[int(g.cell_index[7, x]) * 10] = 0.98 ** (19 - x)
    gamma = 0.99
    sums: dict[str, list[float]] = {}
    for name, scale in (("raw", None), ("scaled", 5.0)):
        phi = fig6.robot_potential(values, time_scale=scale, robot_gamma=gamma)
        env = make_office_env("robot", fail_prob=0.0)
        env.reset(seed=0)
        robot = env.unwrapped
        robot.set_pose(2.0, 7.0, heading=0, speed_level=1)
        obs, *_ = env.step(5)               # no-op: moves to x = 2.2
        cell, start_phi, t, seg = robot.cell, phi(obs), 0, []
        while robot.pose[0] < 17.0:
            obs, *_ = env.step(5)
            t += 1
            if robot.cell != cell:          # one cell crossed in t steps
                seg.append(gamma ** t * phi(obs) - start_phi)
                cell, start_phi, t = robot.cell, phi(obs), 0
        sums[name] = seg
    raw, scaled = np.array(sums["raw"][1:]), np.array(sums["scaled"][1:])
    assert raw.size >= 10 and raw.size == scaled.size
    per_cell = np.array([0.98 ** (19 - x) for x in range(3, 3 + raw.size)])
    assert np.allclose(raw, per_cell * (gamma ** 5 / 0.98 - 1.0), rtol=1e-6)
    assert (raw < 0).all()
    assert np.allclose(scaled, 0.0, atol=1e-12)


def test_run_fig6_refuses_an_unknown_potential_source(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(AbshapeError, match="potential_values"):
        fig6.run_fig6(tmp_path, runs=1, steps=10, progress=False, potential_values="oracle")
    with pytest.raises(AbshapeError, match="time_scale"):
        fig6.robot_potential(np.zeros(1520), time_scale=0.0)


def test_exploring_starts_give_the_grid_values_where_the_robot_goes() -> None:
    # Against value iteration on the exact grid model, over every cell with the automaton in a
    # waiting or entering state (W1, E1, W2, E2): from the start cell only, the learnt values
    # stay 0 off the learner's path; from uniform starts they approach V* everywhere.
    from abshape.envs.office import office_product
    from abshape.mdp import value_iteration
    exact = value_iteration(office_product("grid")).values
    live = np.isin(np.arange(exact.size) % 10, [0, 1, 4, 5])
    _, ref = fig6.train_grid_levels([0], fig6.GRID_CONFIG, workers=1, grid_starts="start")
    _, fix = fig6.train_grid_levels([0], fig6.POTENTIAL_GRID_CONFIG, workers=1,
                                    grid_starts="uniform")
    v_ref, v_fix = ref[0].q_passive.max(axis=1), fix[0].q_passive.max(axis=1)
    assert np.mean(v_ref[live] <= 0.0) > 0.3
    assert np.mean(v_fix[live] <= 0.0) == 0.0
    assert np.mean(np.abs(v_fix[live] - exact[live])) < 0.05
    with pytest.raises(AbshapeError, match="grid_starts"):
        fig6.train_grid_levels([0], grid_starts="everywhere")


def test_an_interrupted_dqn_run_resumes_from_its_checkpoint(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("torch")
    from abshape.agents.dqn import save_checkpoint, train_dqn
    from abshape.envs.office import office_product, office_task
    from abshape.mdp import value_iteration

    monkeypatch.setattr(fig6, "CHECKPOINT_EVERY", 400)
    cfg = fig6.fig6_dqn_config(1_200, passive=False, hidden=(8,), eval_every=600,
                               eval_episodes=1)
    v_grid = value_iteration(office_product("grid")).values  # shaped: returns tell runs apart
    spec = {"config": cfg.to_dict(), "seed": 1, "time_limit": 60, "v_grid": v_grid.tolist()}
    full = fig6._run_dqn_task(spec)
    potential = fig6.robot_potential(v_grid, robot_gamma=cfg.gamma)

    def interrupted(seed: int, key: str) -> str:
        """A run of ``seed`` stopped after ~500 steps, its checkpoint tagged ``key``."""
        base = tmp_path / f"seed{seed}_{key}"
        env, head = fig6.make_robot_env(60)
        eval_env, _ = fig6.make_robot_env(60)
        train_dqn(env, cfg, seed=seed, potential=potential, eval_env=eval_env, head_index=head,
                  n_heads=office_task().n_states, stop_at=500,
                  on_checkpoint=lambda t, m: save_checkpoint(base, t, dict(m, settings_hash=key)))
        return str(base)

    def same(a: dict, b: dict) -> bool:  # type: ignore[type-arg]
        return all(np.array_equal(a[k], b[k]) for k in ("eval_return", "episode_end_step",
                                                        "episode_shaped_return"))

    # its own checkpoint: the resumed run is the uninterrupted one, bit for bit
    own = fig6._run_dqn_task(dict(spec, checkpoint=interrupted(1, "k"), settings_hash="k"))
    assert same(own, full)
    # another seed's checkpoint under the same hash is resumed (so resuming did happen) ...
    foreign = interrupted(2, "k")
    assert not same(fig6._run_dqn_task(dict(spec, checkpoint=foreign, settings_hash="k")), full)
    # ... and ignored when the settings hash differs: a fresh start
    fresh = fig6._run_dqn_task(dict(spec, checkpoint=interrupted(2, "old"), settings_hash="new"))
    assert same(fresh, full)


# ------------------------------------------------------------------ the common pipeline
def _small_grid_config(steps: int = 3000, runs: int = 2, **changes):  # type: ignore[no-untyped-def]
    import dataclasses

    from abshape.experiments.experiment_config import SuccessConfig, load_config
    return dataclasses.replace(load_config("fig6-grid", SuccessConfig), steps=steps, runs=runs,
                               **changes)


def test_packaged_configs_round_trip_and_match_the_module_constants(capsys) -> None:  # type: ignore[no-untyped-def]
    from abshape.cli import main
    from abshape.experiments.experiment_config import (
        SuccessConfig,
        load_any_config,
        load_config,
        success_from_dict,
    )
    for name in ("fig6", "fig6-grid"):
        config = load_config(name, SuccessConfig)
        assert success_from_dict(config.to_dict()) == config
        assert main(["config", "show", name]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert success_from_dict(shown) == config == load_any_config(name)
    grid, robot = load_config("fig6-grid", SuccessConfig), load_config("fig6", SuccessConfig)
    assert grid.rooms == robot.rooms == fig6.ROOMS_CONFIG
    assert grid.grid == fig6.GRID_CONFIG and robot.grid == fig6.POTENTIAL_GRID_CONFIG
    assert {c: grid.curve_config(c) for c in grid.curve_names} == fig6.fig6_grid_configs()
    assert robot.curve_config("dqn") == fig6.fig6_dqn_config(200_000, passive=False)
    assert robot.curve_config("dqn_shaped") == fig6.fig6_dqn_config(200_000, passive=True)
    assert main(["config", "list"]) == 0
    listed = capsys.readouterr().out
    assert "fig6-grid" in listed and "Interaction task, grid level" in listed
    with pytest.raises(AbshapeError, match="success-rate experiment"):
        load_config("fig6-grid")  # the tabular schema refuses it, naming the other kind


def test_success_configs_refuse_bad_fields_naming_their_path() -> None:
    from abshape.experiments.experiment_config import SuccessConfig, load_config, success_from_dict
    d = load_config("fig6-grid", SuccessConfig).to_dict()
    cases = [
        ({"task": "office-robt"}, "task is 'office-robt'; use 'office-grid' or 'office-robot'"),
        ({"stpes": 10}, "unknown key 'stpes'"),
        ({"curves": {**d["curves"], "shaped": {"label": "x", "agent": {"alpha_end": 2.0}}}},
         r"curves.shaped.agent \(over defaults\): alpha_end is 2.0; it must be in \[0, 1\]"),
        ({"claims": [{"text": "t", "check": "faster", "curves": ["shaped", "q_learning"]}]},
         "claims.0..check is 'faster'"),
        ({"grid_starts": "uniform"}, "only task 'office-robot' uses it"),
        ({"rooms": {**d["rooms"], "algorithm": "sarsa"}}, "fig6-grid: rooms: algorithm is"),
    ]
    for change, message in cases:
        with pytest.raises(AbshapeError, match=message.replace("claims.0.", r"claims\[0\]")):
            success_from_dict({**d, **change})


def test_fig6_grid_runs_are_the_office_domains_tasks_paired_by_seed(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Independent of the pipeline: the baseline is the grid product trained alone with the seed
    # of the hierarchy's grid level, the shaped curve the two-level hierarchy on the products.
    from abshape.agents.engine import train_tabular
    from abshape.experiments.results import load_run, load_run_meta
    from abshape.hierarchy import derive_seed
    config = _small_grid_config(runs=1)
    fig6.run_success(config, tmp_path, progress=False)
    runs = tmp_path / "fig6-grid" / "runs"
    cfgs = {c: config.curve_config(c) for c in config.curve_names}
    grid = fig6.office_product("grid")
    direct = train_tabular(grid, cfgs["q_learning"], [derive_seed(0, 1)], workers=1)[0]
    _, shaped = fig6.train_grid_levels([0], cfgs["shaped"], config.rooms, workers=1)
    for curve, expected in (("q_learning", direct), ("shaped", shaped[0])):
        got = load_run(runs / f"{curve}_seed0.npz")
        for name, arr in expected.to_arrays().items():
            if name == "meta":  # the run's metadata: equal but for its timing
                mine, ref = json.loads(str(got.to_arrays()[name])), json.loads(str(arr))
                for d in (mine, ref):
                    del d["wall_s"], d["steps_per_s"]
                assert mine == ref
            else:
                assert np.array_equal(got.to_arrays()[name], arr), (curve, name)
        meta = load_run_meta(runs / f"{curve}_seed0.npz")
        assert meta["key"] == fig6.grid_task_spec(config, curve, 0).key()
        assert meta["settings_hash"] == fig6.fig6_grid_keys(3000)[curve]
    assert json.loads((tmp_path / "fig6-grid" / "config.json").read_text()) == config.to_dict()


def test_fig6_grid_resumes_through_the_runner_and_refuses_or_reruns_a_changed_config(
        tmp_path) -> None:  # type: ignore[no-untyped-def]
    from abshape.experiments.results import META_KEY, load_arrays, load_run_meta, save_run
    from abshape.experiments.runner import run_pending
    config = _small_grid_config()
    first = fig6.run_success(config, tmp_path, progress=False)
    runs = tmp_path / "fig6-grid" / "runs"
    assert len(list(runs.glob("*.npz"))) == 6
    # A run file written before the runner keyed them (settings_hash only) still resumes.
    old = runs / "delayed_q_seed1.npz"
    arrays = load_arrays(old)
    meta = load_run_meta(old)
    arrays.pop(META_KEY)
    save_run(old, arrays, {k: meta[k] for k in ("figure", "curve", "seed", "settings_hash")})
    mtimes = {p: p.stat().st_mtime_ns for p in runs.iterdir()}
    stats = run_pending([("fig6-grid", fig6.grid_tasks(config))], tmp_path, progress=False)
    assert (stats.tasks, stats.skipped, stats.trained) == (6, 6, 0)
    again = fig6.run_success(config, tmp_path, progress=False)
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    for key in ("q_learning", "delayed_q", "shaped"):
        assert again[key]["final_exact_return"] == first[key]["final_exact_return"]
    # An edited learner changes the shaped curve's key: refused, or retrained on request.
    changed = _small_grid_config(defaults={"alpha_end": 0.02})
    with pytest.raises(AbshapeError, match="different config"):
        fig6.run_success(changed, tmp_path, progress=False)
    stats = run_pending([("fig6-grid", fig6.grid_tasks(changed))], tmp_path, progress=False,
                        on_change="rerun")
    assert stats.trained == 6
    rerun = fig6.run_success(changed, tmp_path, progress=False)
    assert rerun["settings"]["shaped"]["alpha_end"] == 0.02
    assert load_run_meta(runs / "shaped_seed0.npz")["key"] == fig6.grid_task_spec(
        changed, "shaped", 0).key()


def test_reproduce_runs_an_edited_copy_of_fig6_grid(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from abshape.cli import main
    assert main(["config", "show", "fig6-grid"]) == 0
    d = json.loads(capsys.readouterr().out)
    d.update(name="mine", steps=2000, runs=1)
    d["curves"].pop("delayed_q")
    d["claims"][0]["curves"] = ["shaped", "q_learning"]
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "out"
    assert main(["reproduce", "--config", str(path), "--out", str(out), "--no-report"]) == 0
    s = json.loads((out / "mine" / "summary.json").read_text())
    assert set(s) == {"q_learning", "shaped", "verdict", "settings", "timing", "plot"}
    assert s["settings"]["steps"] == 2000 and s["q_learning"]["runs"] == 1
    assert s["verdict"]["claim"] == d["claims"][0]["text"]
    assert sorted(p.name for p in (out / "mine" / "runs").iterdir()) == [
        "q_learning_seed0.npz", "shaped_seed0.npz"]
    assert main(["reproduce", "fig3a", "--config", str(path), "--out", str(out)]) != 0
    assert "on its own" in capsys.readouterr().err


def test_a_robot_task_is_keyed_without_its_checkpoint_path(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from abshape.experiments.experiment_config import SuccessConfig, load_config
    from abshape.experiments.tasks import RobotTaskSpec
    config = load_config("fig6", SuccessConfig).with_runs(1)
    v = [np.linspace(0.0, 1.0, fig6.office_product("grid").n_states)]
    a = fig6.robot_tasks(config, tmp_path / "a", v)
    b = fig6.robot_tasks(config, tmp_path / "b", v)
    assert [t.key for t in a] == [t.key for t in b]           # the folder is no part of the key
    assert [t.spec for t in a] != [t.spec for t in b]         # but the worker gets its own
    plain, shaped = a
    spec = RobotTaskSpec.from_dict(json.loads(shaped.spec))
    assert spec.settings["v_grid"] == v[0].tolist() and spec.levels is not None
    assert RobotTaskSpec.from_dict(json.loads(plain.spec)).levels is None
    # The legacy hash: fig6's settings_hash, computed as run_fig6 always did.
    from abshape.history import short_hash
    old_plain = {"config": fig6.fig6_dqn_config(200_000, passive=False).to_dict(), "seed": 0,
                 "time_limit": 200, "v_grid": None}
    old_shaped = {"config": fig6.fig6_dqn_config(200_000).to_dict(), "seed": 0,
                  "time_limit": 200, "v_grid": v[0].tolist(), "grid_starts": "uniform"}
    levels = {"rooms": fig6.ROOMS_CONFIG.to_dict(), "grid": fig6.POTENTIAL_GRID_CONFIG.to_dict()}
    assert plain.legacy_keys == (short_hash({"spec": old_plain}),
                                 short_hash({"spec": old_plain, **levels}))
    assert shaped.legacy_keys == (short_hash({"spec": old_shaped, **levels}),)
    assert shaped.file == "runs/dqn_shaped_seed0.npz" and len(shaped.scratch) == 2
