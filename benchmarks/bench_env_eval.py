"""The cost of ``abshape env``'s exact success curves (issue 20, item 4).

``abshape env MiniGrid-DoorKey-8x8-v0 --seeds 5`` (``ours``, 200k steps, 50 evaluations): the
ground runs evaluate the greedy policy exactly on the success model inside the run
(``train_tabular(..., eval_mdp=success)`` through ``Level.eval_mdp``), where the curves used to
be recomputed after training by replaying each run to each evaluation step.

Printed (JSON), each the best of ``--rounds`` in-process calls of
:func:`abshape.experiments.envs.train_on_env` after one warm-up (numba compiled):

- ``wall_s`` and ``eval_s``: the result's fields (training with the in-run evaluations, and
  the evaluation time after training: 0 now);
- ``train_only_s``: the same ground runs (same seeds, potentials and config) with
  ``exact_eval=False``: training alone;
- ``in_run_eval_s``: ``wall_s`` minus the hierarchy's training without evaluation
  (``train_only_s`` plus the abstract level), the evaluations' cost inside the runs;
- ``eval_vs_train``: ``in_run_eval_s / train_only_s``.

Usage: python benchmarks/bench_env_eval.py [--json] [--rounds N] [--seeds K]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import warnings
from typing import Any

from abshape.agents.engine import train_tabular
from abshape.experiments import envs
from abshape.hierarchy import Level, train_hierarchy
from abshape.shaping import TabularMapping

ENV = "MiniGrid-DoorKey-8x8-v0"


def _hierarchy(plan: Any, exact: bool) -> float:
    """Seconds of the ``ours`` hierarchy, its ground runs with or without exact evaluation."""
    a_cfg, g_cfg = envs._tabular_configs(plan)
    a = plan.abstraction
    mapping = TabularMapping(a.labels, a.n_blocks, require_surjective=True)
    success = envs.success_mdp(plan.model)
    ground = Level("ground", plan.model.mdp, g_cfg.replace(exact_eval=exact), mapping=mapping,
                   failure_states=plan.failure_states, eval_mdp=success if exact else None)
    t0 = time.perf_counter()
    train_hierarchy([Level("abstract", a.mdp, a_cfg), ground], plan.seeds, workers=plan.workers)
    return time.perf_counter() - t0


def _abstract_only(plan: Any) -> float:
    a_cfg, _ = envs._tabular_configs(plan)
    from abshape.hierarchy import derive_seed

    t0 = time.perf_counter()
    train_tabular(plan.abstraction.mdp, a_cfg, [derive_seed(s, 0) for s in plan.seeds],
                  workers=plan.workers)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    plan = envs.plan_env_run(ENV, seeds=list(range(args.seeds)))
    envs.train_on_env(plan)  # warm-up: numba's compilation or cache load
    walls, evals, hier, tops = [], [], [], []
    for _ in range(args.rounds):  # alternating: the shared machine's load hits both alike
        r = envs.train_on_env(plan)
        walls.append(r.wall_s)
        evals.append(r.eval_s)
        hier.append(_hierarchy(plan, exact=False))
        tops.append(_abstract_only(plan))
    trains = [h - t for h, t in zip(hier, tops, strict=True)]
    wall, train_only = min(walls), min(trains)
    in_run = wall - min(hier)
    out = {"env": ENV, "seeds": args.seeds, "rounds": args.rounds, "n_states": r.n_states,
           "wall_s": wall, "eval_s": min(evals), "hierarchy_without_eval_s": min(hier),
           "train_only_s": train_only, "in_run_eval_s": in_run,
           "eval_vs_train": in_run / train_only if train_only > 0 else None,
           "success_rate": r.success_rate, "machine": platform.machine()}
    print(json.dumps(out, indent=None if args.json else 2))


if __name__ == "__main__":
    main()
