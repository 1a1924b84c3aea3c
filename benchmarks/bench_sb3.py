"""Stable-Baselines3's training speed on a MiniGrid layout: one-hot index, several envs, features.

Per learner (PPO, DQN), ``abshape.experiments.envs.train_on_env`` on DoorKey-8x8 (layout seed 0,
unshaped, one seed, one thread, no evaluation but the first and last) with:
- ``index_1``: the state index (SB3 one-hot encodes it: 9210 columns), one env (the main
  curves of ``reproduce envs``);
- ``index_vec``: the same with 8 (PPO) or 4 (DQN) envs at once (the optional SB3 stage);
- ``features_vec``: the state's feature row (40 columns) with the same envs.

Reported: training steps per second, wall clock (``*_steps_per_s``), the best of ``--repeats``.
The reference is SB3 itself at its one-env setting; the env's own step (MiniGrid unrendered,
~5 µs) is under 1% of SB3's.

Usage: python benchmarks/bench_sb3.py [--json] [--steps N] [--repeats K]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import warnings
from typing import Any

ENV = "MiniGrid-DoorKey-8x8-v0"
VEC = {"sb3-ppo": 8, "sb3-dqn": 4}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--steps", type=int, default=8192, help="training steps per run (8192)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per setting, best kept (1)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    import stable_baselines3
    import torch

    from abshape.experiments.envs import plan_env_run, train_on_env

    out: dict[str, Any] = {"env": ENV, "steps": args.steps, "repeats": args.repeats,
                           "sb3": stable_baselines3.__version__, "torch": torch.__version__,
                           "python": platform.python_version(), "cpu_count": os.cpu_count()}
    for learner, n_envs in VEC.items():
        for tag, obs, envs in (("index_1", "index", 1), ("index_vec", "index", n_envs),
                               ("features_vec", "features", n_envs)):
            plan = plan_env_run(ENV, learner=learner, steps=args.steps, seeds=[0],
                                eval_every=args.steps, shaping=False, workers=1, sb3_obs=obs,
                                sb3_envs=envs)
            best = max(train_on_env(plan).steps_per_s for _ in range(args.repeats))
            out[f"{learner[4:]}_{tag}_steps_per_s"] = round(best)
        out[f"{learner[4:]}_vec_envs"] = n_envs
    with_load = getattr(os, "getloadavg", None)
    if with_load is not None:
        out["load_average"] = [round(x, 2) for x in with_load()]
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:36s} {v}")


if __name__ == "__main__":
    main()
