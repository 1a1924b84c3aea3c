"""Env steps/s of abshape's Dueling DQN vs Stable-Baselines3's DQN at equal settings.

Both learners: batch 64, one gradient step per env step, hidden layers (64, 64, 64), Adam, the
same buffer, learning start, target-update interval and ε schedule, one torch thread, on the
same env (the continuous robot of the interaction task when available, else the corridor).
SB3's DQN has no dueling head (it does slightly less work per step than ours).

Wall clock on a shared machine moves each learner by 25% between runs minutes apart, so the
rounds alternate and the best of each learner is kept. ``--instructions`` adds, in the same
run, a count the load cannot move: instructions per env step of both learners under valgrind
(``bench_dqn_instructions.py``: one thread, AVX2 kernels, a few minutes on an idle machine),
its keys added to the JSON (``ours_instructions_per_step``, ``sb3_instructions_per_step``,
``instructions_ratio``, ...).

    python benchmarks/bench_dqn.py [--json] [--steps N] [--env robot|corridor] [--threads T]
                                   [--repeats R] [--instructions]
                                   [--instruction-budgets 150 250]
                                   [--instruction-learning-starts 100]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np


def make_env(name: str) -> tuple[gym.Env[Any, Any], int | None, str]:
    """(env, head_index, description)."""
    if name == "robot":
        try:
            from abshape.experiments.fig6 import make_robot_env
            env, head_index = make_robot_env()
            return env, head_index, "office robot (interaction task product), obs Box"
        except Exception as err:  # pragma: no cover - the robot env is optional here
            print(f"# robot env unavailable ({err}); using the corridor")
    from abshape.agents.dqn.testing import CorridorEnv
    return CorridorEnv(length=20, time_limit=100), 1, "corridor (Box obs, 2 actions)"


def ours_learner(name: str, steps: int, learning_starts: int, threads: int
                 ) -> Callable[[], object]:
    """Our Dueling DQN at the benchmark's settings, built; returns its training call."""
    import torch

    from abshape.agents.dqn import DQNConfig, train_dqn
    torch.set_num_threads(threads)
    env, head_index, _ = make_env(name)
    cfg = DQNConfig(total_steps=steps, batch_size=64, train_freq=1, gradient_steps=1,
                    hidden=(64, 64, 64), learning_starts=learning_starts, buffer_size=50_000,
                    target_update_interval=1000, eval_every=0, eval_episodes=1,
                    num_threads=threads, lr=1e-4)
    return lambda: train_dqn(env, cfg, seed=0, head_index=head_index)


def sb3_learner(name: str, steps: int, learning_starts: int, threads: int
                ) -> Callable[[], object]:
    """SB3's DQN at the same settings, built; returns its training call."""
    import torch
    from stable_baselines3 import DQN
    torch.set_num_threads(threads)
    env, _, _ = make_env(name)
    model = DQN("MlpPolicy", env, learning_rate=1e-4, buffer_size=50_000,
                learning_starts=learning_starts, batch_size=64, train_freq=1, gradient_steps=1,
                target_update_interval=1000, exploration_fraction=0.5,
                policy_kwargs={"net_arch": [64, 64, 64]}, device="cpu", seed=0, verbose=0)
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))  # no /tmp/SB3-<date> folder
    return lambda: model.learn(total_timesteps=steps)


LEARNERS: dict[str, Callable[[str, int, int, int], Callable[[], object]]] = {
    "ours": ours_learner, "sb3": sb3_learner}
"""Each learner's builder, by name: ``LEARNERS[name](env, steps, learning_starts, threads)``
returns the training call that the benchmarks time (wall clock here, instructions in
``bench_dqn_instructions.py``)."""


def steps_per_s(learner: str, name: str, steps: int, learning_starts: int, threads: int
                ) -> float:
    """Env steps per second of wall time of one training call of ``learner``."""
    train = LEARNERS[learner](name, steps, learning_starts, threads)
    t0 = time.perf_counter()
    train()
    return steps / (time.perf_counter() - t0)


def bench_ours(name: str, steps: int, learning_starts: int, threads: int) -> float:
    """Our DQN's env steps/s (wall)."""
    return steps_per_s("ours", name, steps, learning_starts, threads)


def bench_sb3(name: str, steps: int, learning_starts: int, threads: int) -> float:
    """SB3's DQN's env steps/s (wall)."""
    return steps_per_s("sb3", name, steps, learning_starts, threads)


def wall_rounds(name: str, steps: int, learning_starts: int, threads: int, repeats: int
                ) -> dict[str, Any]:
    """Steps/s of ours and SB3 in ``repeats`` alternating rounds: the best of each, the ratio
    of the bests (the machine is shared: the best run is the least disturbed) and every round."""
    ours_all, sb3_all = [], []
    for _ in range(repeats):
        ours_all.append(bench_ours(name, steps, learning_starts, threads))
        sb3_all.append(bench_sb3(name, steps, learning_starts, threads))
    ours, sb3 = max(ours_all), max(sb3_all)
    return {
        "ours_steps_per_s": round(ours, 1),
        "sb3_steps_per_s": round(sb3, 1),
        "ratio": round(ours / sb3, 3),
        "ratio_per_repeat": [round(o / b, 3) for o, b in zip(ours_all, sb3_all, strict=True)],
        "ours_all": [round(v, 1) for v in ours_all],
        "sb3_all": [round(v, 1) for v in sb3_all],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--learning-starts", type=int, default=1_000)
    parser.add_argument("--env", default="robot", choices=["robot", "corridor"])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3,
                        help="alternate ours/SB3 this many times; report the best of each "
                        "(the machine is shared: the best run is the least disturbed)")
    parser.add_argument("--instructions", action="store_true",
                        help="also count instructions per env step of both learners under "
                        "valgrind (bench_dqn_instructions.py: a few minutes; one thread, AVX2)")
    parser.add_argument("--instruction-budgets", type=int, nargs=2, default=(150, 250),
                        metavar=("BASE", "STEPS"), help="the two step budgets of the count")
    parser.add_argument("--instruction-learning-starts", type=int, default=100,
                        help="learning_starts of the counted runs (below BASE)")
    args = parser.parse_args()
    _, _, description = make_env(args.env)
    result = wall_rounds(args.env, args.steps, args.learning_starts, args.threads, args.repeats)
    result.update({
        "env": description,
        "steps": args.steps,
        "learning_starts": args.learning_starts,
        "batch_size": 64,
        "gradient_steps_per_env_step": 1,
        "hidden": [64, 64, 64],
        "torch_threads": args.threads,
        "numpy": np.__version__,
    })
    if args.instructions:
        from bench_dqn_instructions import count_learners
        base, top = args.instruction_budgets
        if not args.instruction_learning_starts < base < top:
            raise SystemExit("need --instruction-learning-starts < BASE < STEPS")
        result.update(count_learners(args.env, (base, top), args.instruction_learning_starts))
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


if __name__ == "__main__":
    main()
