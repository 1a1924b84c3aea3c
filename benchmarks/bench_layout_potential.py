"""The per-layout potential's cost at reset, against the training time of an episode.

Per env (DoorKey-8x8, MultiRoom-N6, KeyCorridorS3R3), a new layout every episode:

- ``build_ms_*``: :func:`abshape.abstraction.minigrid_layout.layout_abstraction` on the layouts
  of seeds 0..N-1 (after one warm-up build): median, 95th percentile, max; ``reset_ms``: the
  env's own ``reset`` (the grid generation and the first view), median;
- a short Stable-Baselines3 PPO run, as papers train on MiniGrid (the 7x7x3 view through
  ``ImgObsWrapper``, the small CNN of MiniGrid's training docs, 8 envs, one thread), shaped
  through ``PotentialShaping(potential_factory=layout_potential_factory())``: its wall clock,
  steps per second, episodes and mean episode length, and ``build_share``: the seconds spent
  building potentials (summed by :class:`LayoutPotential`, every reset of the run) over the
  run's wall clock. That is the cost per reset over the training time of an episode, summed
  over the run; the target is at most 0.05.

Early in training (what a short run measures) episodes mostly run to MiniGrid's time limit;
later ones are shorter, and the share grows as they shorten: ``break_even_episode_length`` is
the episode length (in steps, at the run's steps per second and the median build) below which
the share would exceed 0.05.

The machine may be shared: timings vary with its load (``load_average``).

Usage: python benchmarks/bench_layout_potential.py [--json] [--layouts N] [--steps N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from typing import Any

import numpy as np

ENVS = ("MiniGrid-DoorKey-8x8-v0", "MiniGrid-MultiRoom-N6-v0", "MiniGrid-KeyCorridorS3R3-v0")


def _extractor_class() -> Any:
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from torch import nn

    class MinigridFeaturesExtractor(BaseFeaturesExtractor):  # MiniGrid's training docs
        def __init__(self, observation_space: Any, features_dim: int = 128) -> None:
            super().__init__(observation_space, features_dim)
            n = observation_space.shape[0]
            self.cnn = nn.Sequential(
                nn.Conv2d(n, 16, (2, 2)), nn.ReLU(), nn.Conv2d(16, 32, (2, 2)), nn.ReLU(),
                nn.Conv2d(32, 64, (2, 2)), nn.ReLU(), nn.Flatten())
            with torch.no_grad():
                n_flat = self.cnn(torch.as_tensor(observation_space.sample()[None]).float())
            self.linear = nn.Sequential(nn.Linear(n_flat.shape[1], features_dim), nn.ReLU())

        def forward(self, obs: Any) -> Any:
            return self.linear(self.cnn(obs))

    return MinigridFeaturesExtractor


def _build_times(env_id: str, n: int) -> dict[str, Any]:
    import gymnasium as gym

    from abshape.abstraction.minigrid_layout import layout_abstraction

    env = gym.make(env_id)
    env.reset(seed=n)
    layout_abstraction(env)  # warm-up (imports, compiled value iteration)
    builds, resets, blocks = [], [], []
    for seed in range(n):
        t0 = time.perf_counter()
        env.reset(seed=seed)
        resets.append(time.perf_counter() - t0)
        a = layout_abstraction(env)
        builds.append(a.build_s)
        blocks.append(a.mdp.n_states)
    b = np.array(builds) * 1e3
    return {"build_ms_median": round(float(np.median(b)), 3),
            "build_ms_p95": round(float(np.percentile(b, 95)), 3),
            "build_ms_max": round(float(b.max()), 3),
            "reset_ms": round(float(np.median(resets)) * 1e3, 3),
            "blocks_median": int(np.median(blocks))}


def _ppo_run(env_id: str, steps: int, n_envs: int) -> dict[str, Any]:
    import gymnasium as gym
    import torch
    from minigrid.wrappers import ImgObsWrapper
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from abshape.abstraction.minigrid_layout import layout_potential_factory
    from abshape.shaping import PotentialShaping

    torch.set_num_threads(1)
    factory = layout_potential_factory()
    shaped: list[Any] = []

    def make(i: int) -> Any:
        def thunk() -> Any:
            env = PotentialShaping(gym.make(env_id), None, 0.99, potential_factory=factory)
            shaped.append(env)
            return Monitor(ImgObsWrapper(env))
        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(0)
    model = PPO("CnnPolicy", venv, n_steps=128, batch_size=256, seed=0, verbose=0,
                policy_kwargs={"features_extractor_class": _extractor_class()})
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    potentials = [factory(env.env) for env in shaped]
    build_s = sum(p.build_s for p in potentials)
    builds = sum(p.builds for p in potentials)
    lengths = [n for env in venv.envs for n in env.get_episode_lengths()]  # type: ignore[attr-defined]
    return {"ppo_steps": int(model.num_timesteps), "ppo_wall_s": round(wall, 2),
            "ppo_steps_per_s": round(model.num_timesteps / wall),
            "episodes": len(lengths), "builds": builds,
            "mean_episode_length": round(float(np.mean(lengths)), 1) if lengths else None,
            "build_s": round(build_s, 3), "build_share": round(build_s / wall, 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--layouts", type=int, default=50, help="layouts timed per env (50)")
    ap.add_argument("--steps", type=int, default=4096, help="PPO steps per env (4096)")
    ap.add_argument("--envs", type=int, default=8, help="PPO's parallel envs (8)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    import minigrid
    import stable_baselines3

    from abshape.abstraction.minigrid_layout import LayoutPotential

    out: dict[str, Any] = {"minigrid": minigrid.__version__,
                           "sb3": stable_baselines3.__version__,
                           "python": platform.python_version(), "cpu_count": os.cpu_count(),
                           "layouts": args.layouts, "ppo_envs": args.envs, "envs": {}}
    for env_id in ENVS:
        row = _build_times(env_id, args.layouts)
        row.update(_ppo_run(env_id, args.steps, args.envs))
        import gymnasium as gym

        env = gym.make(env_id)
        env.reset(seed=0)
        v0 = LayoutPotential(env)(None)
        # abstract moves from the start of layout 0 (V = 0.9/0.91 (0.81/0.91)^(k-1))
        k = 1 + round(np.log(v0 / (0.9 / 0.91)) / np.log(0.81 / 0.91)) if v0 > 0 else None
        per_step = row["ppo_wall_s"] / max(row["ppo_steps"], 1)
        row["abstract_moves_from_start"] = k
        row["max_steps"] = int(env.unwrapped.max_steps)
        row["break_even_episode_length"] = round(row["build_ms_median"] / 1e3 / 0.05 / per_step,
                                                 1)
        if row["mean_episode_length"]:
            row["share_at_mean_length"] = round(
                row["build_ms_median"] / 1e3 / (row["mean_episode_length"] * per_step), 4)
        out["envs"][env_id] = row
    with_load = getattr(os, "getloadavg", None)
    if with_load is not None:
        out["load_average"] = [round(x, 2) for x in with_load()]
    print(json.dumps(out) if args.json else json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
