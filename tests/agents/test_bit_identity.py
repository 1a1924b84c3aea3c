"""Bit-identity guard: every number a covering set of small trainings produces, pinned by digest.

Each case trains once (compiled engine, both generic loops, a 3-level hierarchy, the DQN) and
every result array is reduced to its SHA-256 (of dtype, shape and bytes); the seed derivations
are pinned by value. The digests in ``bit_identity_digests.json`` were recorded from the code
before the refactors of issue 13 (one step, one loop, one seed function, the learner registry):
a refactor that changes any number fails here, naming the case and the array.

The file may only change with a bug fix that is meant to change results (say so in the commit).
Regenerate it with::

    ABSHAPE_WRITE_DIGESTS=1 .venv/bin/python -m pytest -q -p no:cacheprovider \
        tests/agents/test_bit_identity.py

and review the diff: only the cases the fix is meant to change may move.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tabular_models import ModelEnv, random_mdp, slippery_chain

from abshape.agents import TabularConfig, train_generic, train_tabular
from abshape.agents.results import RunResult
from abshape.envs.grid import GridEnv, grid_mdp
from abshape.envs.maps import load_map
from abshape.envs.rooms import block_partition, partition_mdp, room_mdp
from abshape.hierarchy import Level, train_hierarchy
from abshape.mdp import value_iteration
from abshape.shaping import TabularMapping

DIGESTS = Path(__file__).with_name("bit_identity_digests.json")
WRITE = os.environ.get("ABSHAPE_WRITE_DIGESTS") == "1"


def _digest(array: Any) -> str:
    a = np.ascontiguousarray(np.asarray(array))
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _run_digests(run: RunResult) -> dict[str, str]:
    arrays = run.to_arrays()
    del arrays["meta"]  # timing (wall_s, steps_per_s); the config is pinned by the case itself
    out = {name: _digest(a) for name, a in sorted(arrays.items())}
    out["seed"] = str(run.seed)
    return out


# --------------------------------------------------------------------------- the cases
def _cfg(algorithm: str, steps: int, **kw: Any) -> TabularConfig:
    fields: dict[str, Any] = dict(total_steps=steps, time_limit=25, eval_every=400,
                                  eval_episodes=3)
    return TabularConfig(algorithm, **{**fields, **kw})  # type: ignore[arg-type]


def _ap(steps: int, **kw: Any) -> TabularConfig:
    return _cfg("active_passive", steps, **{"alpha_start": 0.3, "alpha_end": 0.02,
                                            "epsilon_start": 0.6, "epsilon_end": 0.05, **kw})


def _q(steps: int, **kw: Any) -> TabularConfig:
    return _cfg("q_learning", steps, **{"alpha_start": 0.3, "alpha_end": 0.02, **kw})


def _dq(steps: int, **kw: Any) -> TabularConfig:
    return _cfg("delayed_q", steps, **{"delayed_m": 3, "delayed_epsilon1": 0.02, **kw})


def _engine_cases() -> dict[str, Callable[[], list[RunResult]]]:
    chain = slippery_chain(6, 0.2, 0.9)
    dense = random_mdp(3, n_states=6, n_actions=3, gamma=0.9)
    grid = grid_mdp(load_map("rooms4"), 0.05, 0.95)  # 4 actions: the literal-width copy
    phi_chain = value_iteration(chain).values * 0.7
    phi_dense = np.linspace(0.0, 1.0, dense.n_states)
    phi_grid = value_iteration(grid).values
    seeds = [0, 5]
    return {
        "engine/q/chain": lambda: train_tabular(chain, _q(2000), seeds),
        "engine/q/chain/shaped-zeroed": lambda: train_tabular(
            chain, _q(2000, end_mode="zeroed", passive_bootstrap_on_truncation=False), seeds,
            potential=phi_chain),
        "engine/q/grid/shaped": lambda: train_tabular(grid, _q(3000), seeds, potential=phi_grid),
        "engine/ap/chain/kept": lambda: train_tabular(chain, _ap(2000), seeds,
                                                      potential=phi_chain),
        "engine/ap/dense/zeroed-boot": lambda: train_tabular(
            dense, _ap(2000, end_mode="zeroed", active_bootstrap_on_truncation=True,
                       passive_bootstrap_on_truncation=False, epsilon_decay_steps=700,
                       q_init=0.5), seeds, potential=phi_dense),
        "engine/ap/grid/kept-rollouts-only": lambda: train_tabular(
            grid, _ap(3000, exact_eval=False), seeds, potential=phi_grid, workers=2),
        "engine/dq/chain/masked": lambda: train_tabular(chain, _dq(2500), seeds),
        "engine/dq/dense/unmasked-noboot": lambda: train_tabular(
            dense, _dq(2500, delayed_mask_terminal=False,
                       passive_bootstrap_on_truncation=False), seeds),
        "engine/dq/grid/eval-off-block": lambda: train_tabular(
            grid, _dq(3000, eval_every=700, eval_episodes=0), seeds),
    }


def _generic_cases() -> dict[str, Callable[[], list[RunResult]]]:
    chain = slippery_chain(6, 0.2, 0.9)
    dense = random_mdp(3, n_states=6, n_actions=3, gamma=0.9)
    grid = grid_mdp(load_map("rooms4"), 0.05, 0.95)
    phi_chain = value_iteration(chain).values * 0.7
    phi_grid = value_iteration(grid).values

    def callable_phi(obs: Any) -> float:
        return float(phi_chain[int(obs)])

    return {
        # the fused fast loop (QLearner, index observations, array potential)
        "generic/fast/ap/grid": lambda: [train_generic(GridEnv("rooms4", 0.05), _ap(2500), 0,
                                                       potential=phi_grid, mdp=grid)],
        "generic/fast/q/chain-zeroed": lambda: [train_generic(
            ModelEnv(chain), _q(2000, end_mode="zeroed"), 3, potential=phi_chain, mdp=chain)],
        "generic/fast/ap/dense-boot": lambda: [train_generic(
            ModelEnv(dense), _ap(2000, active_bootstrap_on_truncation=True,
                                 passive_bootstrap_on_truncation=False), 1, mdp=dense)],
        # run_loop (a callable potential, an obs_index, Delayed Q)
        "generic/loop/ap/chain-callable": lambda: [train_generic(
            ModelEnv(chain), _ap(2000), 2, potential=callable_phi, mdp=chain)],
        "generic/loop/q/chain-index": lambda: [train_generic(
            ModelEnv(chain), _q(2000), 4, potential=phi_chain, obs_index=lambda o: int(o),
            mdp=chain)],
        "generic/loop/dq/chain-masked": lambda: [train_generic(ModelEnv(chain), _dq(2500), 0,
                                                               mdp=chain)],
        "generic/loop/dq/dense-unmasked": lambda: [train_generic(
            ModelEnv(dense), _dq(2500, delayed_mask_terminal=False), 6, gamma=0.9)],
    }


def _hierarchy_case() -> dict[str, Callable[[], list[RunResult]]]:
    grid_map = load_map("rooms4")
    labels, blocks_to_rooms = block_partition(grid_map, block=2)
    levels = [
        Level("rooms", room_mdp(grid_map, 0.1, 0.9),
              TabularConfig("q_learning", total_steps=1500, time_limit=30, eval_every=500)),
        Level("blocks", partition_mdp(grid_map, labels, 0.1, 0.9),
              _ap(2000, end_mode="zeroed"), mapping=blocks_to_rooms),
        Level("cells", grid_mdp(grid_map, 0.05, 0.95), _ap(3000),
              mapping=TabularMapping(labels, blocks_to_rooms.n_ground)),
    ]

    def run() -> list[RunResult]:
        res = train_hierarchy(levels, seeds=[0, 7], workers=2)
        return [r for runs in res.runs for r in runs]

    return {"hierarchy/3-levels": run}


def _compute() -> dict[str, Any]:
    out: dict[str, Any] = {}
    cases = {**_engine_cases(), **_generic_cases(), **_hierarchy_case()}
    for name, case in cases.items():
        out[name] = [_run_digests(r) for r in case()]
    return out


def _seed_values() -> dict[str, list[int]]:
    """Every seed-derivation scheme, pinned by value (the one ``derive_seed`` must keep them)."""
    from abshape.agents.dqn.results import derive_seed as dqn_seed
    from abshape.agents.kernels import seed_state
    from abshape.hierarchy import derive_seed as level_seed

    seeds = (0, 1, 7, 2**31 + 5)
    return {
        "hierarchy": [level_seed(s, k) for s in seeds for k in (0, 1, 2)],
        "dqn": [dqn_seed(s, *keys) for s in seeds for keys in ((3,), (1, 0), (2, 4))],
        "kernel_streams": [int(w) for s in seeds for st in (0, 1) for w in seed_state(s, st)],
        "generic_eval": [int(np.random.SeedSequence(s).generate_state(3, dtype=np.uint32)[2])
                         for s in seeds],
    }


def _check(section: str, actual: Any) -> None:
    recorded = json.loads(DIGESTS.read_text()) if DIGESTS.exists() else {}
    if WRITE:
        recorded[section] = actual
        DIGESTS.write_text(json.dumps(recorded, indent=1, sort_keys=True) + "\n")
        return
    assert section in recorded, f"no digests for {section}; see this module's docstring"
    expected = recorded[section]
    if isinstance(actual, dict):
        assert sorted(actual) == sorted(expected)
        for name in actual:
            assert actual[name] == expected[name], f"{section}: {name} changed"
    else:
        assert actual == expected


def test_training_results_are_bit_identical_to_the_recorded_ones() -> None:
    _check("runs", _compute())


def test_seed_derivations_are_unchanged() -> None:
    _check("seeds", _seed_values())


def test_dqn_results_are_bit_identical_to_the_recorded_ones() -> None:
    torch = pytest.importorskip("torch")
    from abshape.agents.dqn import DQNConfig, train_dqn
    from abshape.agents.dqn.testing import CorridorEnv

    torch.set_num_threads(1)
    cfg = DQNConfig(total_steps=400, learning_starts=100, hidden=(16,), train_freq=2,
                    target_update_interval=50, eval_every=200, eval_episodes=2, gamma=0.9)
    out = {}
    for name, pot in (("plain", None), ("shaped", lambda obs: float(obs[0]))):
        run = train_dqn(CorridorEnv(length=5, time_limit=20), cfg, seed=3, potential=pot,
                        head_index=1)
        arrays = run.to_arrays()
        del arrays["meta"]
        out[name] = {k: _digest(v) for k, v in sorted(arrays.items())}
        out[name]["gradient_steps"] = str(run.gradient_steps)
    _check("dqn", out)
