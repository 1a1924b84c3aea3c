"""Ours with ``--abstraction objects`` vs ours with ``rooms`` vs Q-learning on MiniGrid (issue 22).

Prints JSON: per env and variant the final exact greedy success (mean and per seed) and the
IQM of the steps to 90% success with its 95% bootstrap CI
(:func:`abshape.experiments.stats.iqm_ci`; a seed that never stays at 90% is censored as
"never"). The model is built once per env; seeds ``0..--seeds-1``; ``--steps`` per env as
``ID=STEPS`` or one budget for all. ``--abstract-solver auto`` (or ``exact``) trains the ``ours``
variants by :func:`abshape.hierarchy.train_hierarchy` with that solver (the compiled path, a
constant goal reward): an abstract run that fails its check against the exact abstract model
is retrained, then replaced by V* (``abshape train``'s default); ``learn``, the default, is
``abshape env``'s path, the paper's method. E.g.::

    PYTHONPATH=src python benchmarks/bench_objects.py --seeds 10 --steps 1000000
    PYTHONPATH=src python benchmarks/bench_objects.py --ids MiniGrid-KeyCorridorS3R3-v0 \
        --steps 150000 --abstract-solver auto --variants ours+objects q_learning
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from typing import Any

ENVS = ("MiniGrid-KeyCorridorS3R3-v0", "MiniGrid-UnlockPickup-v0",
        "MiniGrid-BlockedUnlockPickup-v0", "MiniGrid-ObstructedMaze-1Dlh-v0",
        "MiniGrid-DoorKey-8x8-v0")
VARIANTS = (("ours", "objects"), ("ours", "rooms"), ("q_learning", "rooms"))
SOLVERS = ("learn", "auto", "exact")


def _name(learner: str, abstraction: str) -> str:
    return f"{learner}+{abstraction}" if learner == "ours" else learner


def solved_curves(plan: Any, solver: str) -> tuple[list[list[float]], list[str]]:
    """``ours``' success curves with the abstract level's ``solver``, and what it did per seed.

    :func:`abshape.hierarchy.train_hierarchy` on the plan's two levels
    (:func:`abshape.experiments.env_train.levels`), the ground evaluated exactly inside each
    run on the success model, as ``abshape env``'s compiled path does with ``learn``.
    """
    from abshape.experiments.env_success import success_mdp
    from abshape.experiments.env_train import levels
    from abshape.experiments.envs import tabular_configs
    from abshape.hierarchy import train_hierarchy

    _, ground = tabular_configs(plan)
    result = train_hierarchy(levels(plan, ground, success_mdp(plan.model)), plan.seeds,
                             workers=plan.workers, abstract_solver=solver)
    actions = [c.action for c in result.checks[0]] if result.checks[0] else []
    return [[float(x) for x in r.exact_return] for r in result.ground], actions


def _solved_record(plan: Any, solver: str) -> dict[str, Any]:
    """The fields of one variant's record, ``ours`` trained with ``solver``."""
    from abshape.experiments.env_plan import eval_points
    from abshape.experiments.env_success import steps_to_success
    from abshape.experiments.stats import mean_std

    curves, actions = solved_curves(plan, solver)
    finals = [c[-1] for c in curves]
    points = eval_points(plan.steps, plan.eval_every)
    return {"success": mean_std(finals), "success_per_seed": finals,
            "steps_to_90pct": [steps_to_success(points, c) for c in curves],
            "abstract_solver": solver, "abstract_actions": actions}


def run_env(env_id: str, steps: int, seeds: int, max_states: int | None,
            solver: str = "learn", variants: tuple[str, ...] | None = None,
            evaluations: int | None = None) -> dict[str, Any]:
    """Every variant (or those named in ``variants``) on one env, ``evaluations`` per run."""
    from abshape.core import AbshapeError
    from abshape.experiments.envs import plan_env_run, train_on_env
    from abshape.experiments.stats import iqm_ci, mean_std

    every = None if evaluations is None else max(1, -(-steps // evaluations))
    out: dict[str, Any] = {"steps": steps, "seeds": seeds, "eval_every": every}
    for learner, abstraction in VARIANTS:
        name = _name(learner, abstraction)
        if variants is not None and name not in variants:
            continue
        t0 = time.perf_counter()
        try:
            plan = plan_env_run(env_id, learner=learner, abstraction=abstraction, steps=steps,
                                seeds=range(seeds), max_states=max_states, eval_every=every)
        except AbshapeError as err:
            out[name] = {"error": str(err)}
            continue
        out["states"] = plan.model.mdp.n_states
        if learner == "ours" and solver != "learn":
            rec = _solved_record(plan, solver)
        else:
            r = train_on_env(plan)
            rec = {"success": mean_std(r.success_rate_per_seed),
                   "success_per_seed": r.success_rate_per_seed,
                   "steps_to_90pct": list(r.steps_to_90pct_success)}
        rec["success_per_seed"] = [round(x, 4) for x in rec["success_per_seed"]]
        out[name] = {"blocks": plan.abstraction.n_blocks, **rec,
                     "steps_to_90pct_iqm_ci": iqm_ci(rec["steps_to_90pct"]),
                     "seconds": round(time.perf_counter() - t0, 1)}
        print(json.dumps({env_id: {name: out[name]}}), file=sys.stderr, flush=True)  # (so far)
    return out


def _k(v: float | None) -> str:
    return "never" if v is None else f"{v / 1000:.3g}k"


def markdown(out: dict[str, Any]) -> str:
    """The rows of docs/envs.md's table: success and IQM steps to 90% [95% CI] (blocks)."""
    lines = ["| env (states, budget) | ours + objects (blocks) | ours + rooms (blocks) | "
             "Q-learning |", "|---|---|---|---|"]
    for env_id, r in out.items():
        cells = []
        for name in (_name(a, b) for a, b in VARIANTS):
            v = r.get(name, {})
            if "error" in v or not v:
                cells.append(f"- ({v.get('error', 'not run')[:80]})")
                continue
            reached = sum(x is not None for x in v["steps_to_90pct"])
            ci = v["steps_to_90pct_iqm_ci"]
            cell = (f"{v['success']['mean']:.3f}, {_k(ci['iqm'])} [{_k(ci['ci_low'])}, "
                    f"{_k(ci['ci_high'])}], {reached}/{len(v['steps_to_90pct'])} at 90%")
            cells.append(cell + (f" ({v['blocks']})" if name != "q_learning" else ""))
        short = env_id.removeprefix("MiniGrid-").removesuffix("-v0")
        lines.append(f"| {short} ({r.get('states', 0):,}, {r['steps'] / 1000:g}k) | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ids", nargs="*", default=list(ENVS))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--steps", nargs="*", default=["1000000"],
                   help="STEPS for all, or ID=STEPS per env")
    p.add_argument("--markdown", metavar="JSON", default=None,
                   help="only print the Markdown rows of a JSON this benchmark wrote")
    p.add_argument("--max-states", type=int, default=None,
                   help="MiniGrid's search limit (default: what fits in half the memory)")
    p.add_argument("--abstract-solver", choices=SOLVERS, default="learn",
                   help="the ours variants' abstract level: learn (abshape env's), auto, exact")
    p.add_argument("--evaluations", type=int, default=None,
                   help="exact evaluations per run (default: abshape env's, 50); each costs "
                        "states x actions x the time limit")
    p.add_argument("--variants", nargs="*", default=None,
                   choices=[_name(a, b) for a, b in VARIANTS], help="default: all")
    args = p.parse_args()
    warnings.simplefilter("ignore")
    if args.markdown:
        with open(args.markdown, encoding="utf-8") as f:
            print(markdown(json.load(f)))
        return
    budget = {k: int(v) for k, v in (s.split("=") for s in args.steps if "=" in s)}
    default = next((int(s) for s in args.steps if "=" not in s), 1_000_000)
    from abshape.experiments.envs_minigrid import one_model_per_env

    out = {}
    with one_model_per_env():
        for env_id in args.ids:
            out[env_id] = run_env(env_id, budget.get(env_id, default), args.seeds,
                                  args.max_states, args.abstract_solver,
                                  None if args.variants is None else tuple(args.variants),
                                  args.evaluations)
            print(json.dumps({env_id: out[env_id]}), file=sys.stderr, flush=True)  # (so far)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
