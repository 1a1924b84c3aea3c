"""benchmarks/bench_objects.py's ``--abstract-solver``: ``ours`` by ``train_hierarchy``'s solvers.

Independent expectations: with ``learn`` the benchmark's own path (``solved_curves``) gives the
success curves of ``abshape env``'s path (``train_on_env``) bit for bit; with ``exact`` every
seed's abstract level is reported as solved, not trained, and its ground curves are those of a
hierarchy built by hand with the abstract level's V* (value iteration) as the potential.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("minigrid") is None,
                                reason="minigrid is not installed")

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_objects.py"


def _bench() -> Any:
    spec = importlib.util.spec_from_file_location("bench_objects", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _plan() -> Any:
    from abshape.experiments.envs import plan_env_run

    return plan_env_run("MiniGrid-DoorKey-5x5-v0", learner="ours", abstraction="objects",
                        steps=3000, seeds=[0, 1], workers=1)


def test_learn_is_abshape_envs_path() -> None:
    from abshape.experiments.envs import train_on_env

    plan = _plan()
    curves, actions = _bench().solved_curves(plan, "learn")
    assert [list(c) for c in train_on_env(plan).success_curves] == curves
    assert len(actions) == 2 and all("learn" in a or a == "kept" for a in actions)


def test_exact_passes_v_star_down() -> None:
    from abshape.agents.engine import train_tabular
    from abshape.experiments.env_success import success_mdp
    from abshape.experiments.envs import tabular_configs
    from abshape.hierarchy import derive_seed
    from abshape.mdp import value_iteration

    plan = _plan()
    curves, actions = _bench().solved_curves(plan, "exact")
    assert actions == ["exact (not trained)"] * 2
    # by hand: Φ = V*_abstract ∘ φ, the ground's active-passive run on the ground seed
    _, ground = tabular_configs(plan)
    a = plan.abstraction
    phi = value_iteration(a.mdp).values[a.labels]
    runs = [train_tabular(plan.model.mdp, ground, [derive_seed(s, 1)], potential=phi,
                          eval_mdp=success_mdp(plan.model), workers=1)[0] for s in plan.seeds]
    assert [[float(x) for x in r.exact_return] for r in runs] == curves
