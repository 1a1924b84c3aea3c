"""``abshape reproduce minigrid``: its tasks, its statistics on made-up runs, its section."""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.experiments.minigrid_papers import (
    VARIANTS,
    MinigridConfig,
    frames_to,
    section_markdown,
    summarise,
)

ENV = "MiniGrid-FourRooms-v0"


def test_tasks_cover_env_variant_seed_with_distinct_keys() -> None:
    from abshape.experiments.experiment_config import config_hash

    c = MinigridConfig(envs=(ENV, "MiniGrid-DoorKey-8x8-v0"), frames=4096, seeds=3)
    tasks = c.tasks()
    assert len(tasks) == 2 * 4 * 3
    assert {(t.env, t.variant, t.seed) for t in tasks} == {
        (e, v, s) for e in c.envs for v in VARIANTS for s in range(3)}
    assert len({config_hash(t.spec()) for t in tasks}) == len(tasks)
    assert len({t.path(Path("x")) for t in tasks}) == len(tasks)
    assert {t.eval_every for t in tasks} == {512}


@pytest.mark.parametrize(("kwargs", "says"), [
    ({"frames": 0}, "--frames"), ({"seeds": 0}, "--seeds"), ({"learner": "q_learning"}, "learner"),
    ({"envs": ("FrozenLake-v1",)}, "MiniGrid ids"), ({"n_heldout": 10}, "n_heldout")])
def test_config_refuses_bad_settings(kwargs: dict[str, object], says: str) -> None:
    with pytest.raises(AbshapeError, match=says):
        MinigridConfig(**kwargs)  # type: ignore[arg-type]


def _fake(curve: list[float]) -> dict[str, object]:
    return {"eval_steps": [0, 100, 200, 300], "curve": curve, "kind": "exact", "train_s": 1.0,
            "eval_s": 0.5, "potential_builds": 0, "potential_s": 0.0, "seed": 0,
            "steps_done": 300}


def test_summary_on_made_up_runs() -> None:
    """Shaped curves reach 0.5 at 100 frames, unshaped never: P(faster) 1 with a CI above 0.5;
    means and frames to the threshold by hand."""
    c = MinigridConfig(envs=(ENV,), frames=300, seeds=4)
    curves = {"PPO": [0.0, 0.0, 0.1, 0.2], "PPO + count": [0.0, 0.1, 0.2, 0.3],
              "PPO + shaping": [0.0, 0.6, 0.8, 1.0], "PPO + shaping + count": [0.0, 0.5, 0.9, 1.0]}
    results = {(ENV, v, s): _fake([x + 0.01 * s for x in curves[v]])
               for v in VARIANTS for s in range(4)}
    out = summarise(c, results, reps=500)
    e = out["envs"][ENV]
    ppo = e["curves"]["PPO"]
    assert ppo["success_mean"] == pytest.approx([0.015, 0.015, 0.115, 0.215])
    assert ppo["frames_to_threshold"] == [None] * 4
    assert e["curves"]["PPO + shaping"]["frames_to_threshold"] == [100] * 4
    lo, hi = e["curves"]["PPO + shaping"]["success_ci95"][-1]
    assert 1.0 <= lo <= hi <= 1.03
    for p in e["p_faster"].values():
        assert p["p"] == 1.0 and p["ci_low"] > 0.5
    assert e["shaping_wins"] and out["shaping_wins"] == 1
    iqm = out["aggregate"]["iqm_success"]["PPO + shaping"]
    assert iqm == pytest.approx([0.015, 0.615, 0.815, 1.015])  # one env: IQM of 4 seeds
    summary = {**out, "settings": {"learner": "ppo", "frames": 300, "seeds": 4, "n_heldout": 50,
                                   "runs": 16, "workers": 1},
               "timing": {"train_wall_s": 60.0}}
    text = section_markdown(summary)
    assert "300 frames per run" in text and "rl_zoo3 2.0 hyperparams/ppo.yml" in text
    assert "arXiv:2012.08621" in text and "on 1 of 1 envs" in text
    assert f"![{ENV}](minigrid-fourrooms-v0.png)" in text


def test_frames_to_keeps_never() -> None:
    assert frames_to([0, 5, 9], [0.1, 0.2, 0.49]) is None
    assert frames_to([0, 5, 9], [0.1, 0.5, 0.0]) == 5


@pytest.mark.slow
@pytest.mark.skipif(find_spec("minigrid") is None or find_spec("torch") is None,
                    reason="needs abshape[minigrid,deep]")
def test_a_tiny_run_writes_summary_plot_section_and_resumes(tmp_path: Path) -> None:
    from abshape.experiments.minigrid_papers import run_minigrid

    kw = {"frames": 1024, "seeds": 2, "envs": ["MiniGrid-MultiRoom-N4-S5-v0"], "workers": 1,
          "progress": False}
    s = run_minigrid(tmp_path, **kw)  # type: ignore[arg-type]
    fig = tmp_path / "minigrid"
    assert (fig / "summary.json").exists() and (fig / "section.md").exists()
    assert (fig / "minigrid-multiroom-n4-s5-v0.png").exists()
    assert s["timing"]["runs_trained"] == 8
    c = s["envs"]["MiniGrid-MultiRoom-N4-S5-v0"]["curves"]["PPO + shaping"]
    assert c["potential_builds"] > 0 and len(c["success_mean"]) == 9
    again = run_minigrid(tmp_path, **kw)  # type: ignore[arg-type]
    assert again["timing"]["runs_trained"] == 0
    assert np.allclose(again["envs"]["MiniGrid-MultiRoom-N4-S5-v0"]["curves"]["PPO"]
                       ["success_mean"], s["envs"]["MiniGrid-MultiRoom-N4-S5-v0"]["curves"]
                       ["PPO"]["success_mean"])
