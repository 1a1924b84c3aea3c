"""abshape's lean PPO against SB3's PPO, side by side, on MiniGrid's image setting.

Both learners train on ``MiniGrid-DoorKey-8x8-v0`` through ``ImgObsWrapper`` (the 7x7x3 partial
view) with MiniGrid's docs' CNN (``features_dim`` 128), 8 envs, a new layout every episode, torch
on one thread, in one of two settings (``--setting``; default both):

- ``zoo``: the SB3 zoo's MiniGrid settings that ``abshape reproduce minigrid`` runs
  (:data:`abshape.experiments.envs_layouts.MINIGRID_PPO`: ``n_steps`` 128, learning rate 2.5e-4);
- ``sb3``: SB3's own defaults (:class:`abshape.agents.ppo.PPOConfig`: ``n_steps`` 2048).

Rounds alternate (SB3, ours, SB3, ours, ...) so that the machine's shared load falls on both
alike; each round is a fresh learner trained for ``--steps`` env steps (whole rollouts; at least
one rollout). Reported per setting and learner: each round's CPU seconds per 1,000 frames
(``time.process_time``: this process's CPU, robust to other processes' load) and their median;
each round's wall-clock steps/s and the best; the CPU seconds of the two phases (collecting
rollouts, training on them); the ratios SB3 / ours of the median CPU per frame and of the best
wall steps/s. Also the env's own CPU per 1,000 frames (random actions, the same wrappers), the
floor both share, and the load average before and after.

Usage: python benchmarks/bench_ppo.py [--json] [--setting zoo|sb3|both] [--steps N] [--rounds K]
    [--n-steps T]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
import warnings
from typing import Any

ENV = "MiniGrid-DoorKey-8x8-v0"
N_ENVS = 8


def _make(i: int) -> Any:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)
    from minigrid.wrappers import ImgObsWrapper

    from abshape.envs.layouts import LayoutSplit, TrainingLayouts
    from abshape.envs.minigrid.wrappers import fast_view

    # the experiment's env (envs_layouts._make) for both learners
    env = fast_view(gym.make(ENV))
    return ImgObsWrapper(TrainingLayouts(env, LayoutSplit("random", seed=i)))


def _timed(obj: Any, names: tuple[str, str], spent: dict[str, float]) -> None:
    """Wrap the two phases (collect, train) of ``obj`` to add their CPU seconds to ``spent``."""
    for name in names:
        method = getattr(obj, name)

        def wrapper(*a: Any, _m: Any = method, _n: str = name, **k: Any) -> Any:
            t = time.process_time()
            try:
                return _m(*a, **k)
            finally:
                spent[_n] = spent.get(_n, 0.0) + time.process_time() - t

        setattr(obj, name, wrapper)


def _clock(learn: Any) -> tuple[float, float, int]:
    """(wall seconds, CPU seconds, steps) of ``learn()``, which returns the steps it took."""
    w, c = time.perf_counter(), time.process_time()
    steps = int(learn())
    return time.perf_counter() - w, time.process_time() - c, steps


def _sb3_round(steps: int, config: Any, seed: int, spent: dict[str, float]
               ) -> tuple[float, float, int]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from abshape.agents.ppo.sb3_cnn import sb3_image_policy_kwargs
    from abshape.experiments.envs_sb3 import silent_sb3_logger

    env = DummyVecEnv([lambda i=i: _make(i) for i in range(N_ENVS)])
    agent = PPO("CnnPolicy", env, policy_kwargs=sb3_image_policy_kwargs(config.features_dim),
                seed=seed, device="cpu", verbose=0, **config.sb3_kwargs())
    agent.set_logger(silent_sb3_logger())
    _timed(agent, ("collect_rollouts", "train"), spent)
    return _clock(lambda: agent.learn(total_timesteps=steps).num_timesteps)


def _ours_round(steps: int, config: Any, seed: int, spent: dict[str, float]
                ) -> tuple[float, float, int]:
    from abshape.agents.ppo import PPO, VecEnvs

    agent = PPO(VecEnvs([_make(i) for i in range(N_ENVS)], seed=seed), config, seed=seed)
    _timed(agent, ("_collect", "_update"), spent)
    return _clock(lambda: agent.learn(steps).num_timesteps)


def _env_floor(steps: int) -> float:
    """The env's CPU seconds per 1,000 frames under random actions."""
    import numpy as np

    from abshape.agents.ppo import VecEnvs

    v = VecEnvs([_make(i) for i in range(N_ENVS)], seed=0)
    v.reset()
    rng = np.random.default_rng(0)
    t = time.process_time()
    for _ in range(steps // N_ENVS):
        v.step(rng.integers(0, v.n_actions, N_ENVS))
    return 1000 * (time.process_time() - t) / steps


def _setting(name: str, n_steps: int | None) -> Any:
    from abshape.agents.ppo import PPOConfig
    from abshape.experiments.envs_layouts import MINIGRID_PPO

    config = MINIGRID_PPO if name == "zoo" else PPOConfig()
    return config if n_steps is None else dataclasses.replace(config, n_steps=n_steps)


def _compare(config: Any, steps: int, rounds: int) -> dict[str, Any]:
    """Alternating rounds of both learners in one setting; the figures of the module docstring."""
    steps = max(steps, config.n_steps * N_ENVS)
    runs: dict[str, list[tuple[float, float, int]]] = {"sb3": [], "ours": []}
    spent: dict[str, dict[str, float]] = {"sb3": {}, "ours": {}}
    for r in range(rounds):
        runs["sb3"].append(_sb3_round(steps, config, r, spent["sb3"]))
        runs["ours"].append(_ours_round(steps, config, r, spent["ours"]))
    out: dict[str, Any] = {"n_steps": config.n_steps, "learning_rate": config.learning_rate,
                           "steps": steps}
    for who, rs in runs.items():
        cpu = [1000 * c / n for _, c, n in rs]
        wall = [n / w for w, _, n in rs]
        out[who] = {"cpu_s_per_1000_frames": [round(x, 3) for x in cpu],
                    "cpu_median": round(statistics.median(cpu), 3),
                    "wall_steps_per_s": [round(x) for x in wall], "wall_best": round(max(wall)),
                    "phase_cpu_s": {k: round(v, 2) for k, v in spent[who].items()}}
    out["cpu_ratio"] = round(out["sb3"]["cpu_median"] / out["ours"]["cpu_median"], 2)
    out["wall_ratio"] = round(out["ours"]["wall_best"] / out["sb3"]["wall_best"], 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--setting", choices=("zoo", "sb3", "both"), default="both",
                    help="zoo (n_steps 128, the experiment's), sb3 (SB3's defaults) or both")
    ap.add_argument("--steps", type=int, default=16384,
                    help="env steps per round (16384; at least one rollout)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds per learner (3)")
    ap.add_argument("--n-steps", type=int, default=None, help="override PPO's n_steps per env")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    import stable_baselines3
    import torch

    from abshape.agents.dqn import set_torch_threads
    from abshape.agents.ppo import PPOConfig

    set_torch_threads(1)
    load_before = [round(x, 2) for x in os.getloadavg()]
    _ours_round(N_ENVS * 8, PPOConfig(n_steps=8, batch_size=64), 0, {})  # torch's first-use
    _sb3_round(N_ENVS * 8, PPOConfig(n_steps=8, batch_size=64), 0, {})
    names = ("zoo", "sb3") if args.setting == "both" else (args.setting,)
    out: dict[str, Any] = {
        "env": ENV, "obs": "image 7x7x3 (ImgObsWrapper), MiniGrid docs' CNN", "n_envs": N_ENVS,
        "rounds": args.rounds, "torch_threads": 1, "sb3": stable_baselines3.__version__,
        "torch": torch.__version__,
        **{name: _compare(_setting(name, args.n_steps), args.steps, args.rounds)
           for name in names},
        "env_only_cpu_s_per_1000_frames": round(_env_floor(min(args.steps, 8192)), 3),
        "load_average_before": load_before,
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
