"""Speed of MiniGrid as a simulator and as an exact model (issue 11), one thread.

Per env (FourRooms, MultiRoom-N4-S5, DoorKey-8x8, LavaGapS7; layout seed 0):
- ``n_states``, ``state_bound`` and ``enumerate_s``: :func:`abshape.envs.minigrid.minigrid_model`
  (the bound is what is checked against ``max_states`` before the search);
- ``render_steps_per_s``: ``gym.make(id)`` stepped as is (MiniGrid renders its partial view,
  ``gen_obs``, at every step), random actions, ``reset(seed=0)`` at each episode end;
- ``raw_steps_per_s``: MiniGrid's own ``step`` on the unwrapped env with ``gen_obs`` switched off
  (what the learner needs when it ignores the view), same actions, same resets;
- ``index_env_steps_per_s``: :class:`abshape.envs.minigrid.MiniGridIndexEnv` (no view, the state
  index read from the env as the observation, resets into the start state).

Top level, on DoorKey-8x8: ``minigrid_raw_steps_per_s``, ``minigrid_render_steps_per_s``,
``minigrid_index_env_steps_per_s``, and ``compiled_minigrid_steps_per_s``: ``train_tabular`` on
the exact model (Q-learning, time limit = MiniGrid's ``max_steps`` 640, ``exact_eval=False``, 10
greedy rollouts every 500k steps), one seed in this thread (one core);
``compiled_minigrid_active_passive_steps_per_s`` the same for active-passive with Φ = V*.
``*_cpu_steps_per_s`` use thread CPU time, robust to other processes on a shared machine.
Rates are the best of 3.

``generic_minigrid_steps_per_s``: the generic learner (:func:`abshape.agents.train_generic`,
Q-learning, its fused loop) on the same DoorKey-8x8 layout as a Gymnasium env
(:func:`abshape.envs.minigrid.minigrid_layout_env`: ``gym.make`` pinned to the layout) with the
exact model's ``obs_index(obs, env)``, so that the rendering of the view is skipped; ε held at 1
so that it acts as the raw loop does (uniformly random actions, the same episode lengths and
resets), ``exact_eval=False``, no rollouts: what is timed is the training steps. It is measured
in rounds interleaved with the raw loop (``generic_minigrid_raw_steps_per_s``, the same 3
rounds), and ``generic_minigrid_vs_raw`` is the ratio of the two bests (target >= 0.7). That run
takes the generic path's fast lane: the fused loop steps the unwrapped env itself and reads the
state with :meth:`abshape.envs.minigrid.MiniGridIndex.reader`, resets unrendered, and plain
Q-learning calls the one-table kernel (:mod:`abshape.agents.loops`, same results bit for bit).
``generic_minigrid_rendered_steps_per_s``: the same run with ``skip_render=False``;
``generic_minigrid_cell_index_steps_per_s`` (and ``_vs_raw``, same rounds): with the cheapest
index a user could write instead, agent cell x direction read from ``env.unwrapped`` (not the
layout's full state: door and key are left out), to separate the learner's cost from the exact
index's.

Usage: python benchmarks/bench_envs.py [--json] [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import time
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from abshape.agents import TabularConfig, train_generic, train_tabular
from abshape.envs.minigrid import MiniGridIndexEnv, minigrid_layout_env, minigrid_model
from abshape.mdp import value_iteration

ENVS = ("MiniGrid-FourRooms-v0", "MiniGrid-MultiRoom-N4-S5-v0", "MiniGrid-DoorKey-8x8-v0",
        "MiniGrid-LavaGapS7-v0")
COMPILED_ENV = "MiniGrid-DoorKey-8x8-v0"
LAYOUT_SEED = 0


def _none() -> None:
    return None


def _best_rate(fn: Any, steps: int) -> tuple[float, float]:
    """Best of 3 (wall, thread-CPU) steps per second of ``fn()``."""
    wall = cpu = np.inf
    for _ in range(3):
        t, tc = time.perf_counter(), time.thread_time()
        fn()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.thread_time() - tc)
    return steps / wall, steps / cpu


def _loop_plain(env: gym.Env, actions: np.ndarray) -> None:
    env.reset(seed=LAYOUT_SEED)
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset(seed=LAYOUT_SEED)


def _loop_raw(env: gym.Env, actions: np.ndarray) -> None:
    base = env.unwrapped
    base.gen_obs = _none  # MiniGrid's view, which the learner ignores, switched off
    try:
        base.reset(seed=LAYOUT_SEED)
        for a in actions:
            _, _, term, trunc, _ = base.step(int(a))
            if term or trunc:
                base.reset(seed=LAYOUT_SEED)
    finally:
        del base.gen_obs


def _loop_index(env: MiniGridIndexEnv, actions: np.ndarray) -> None:
    env.reset()
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()


def _cell_dir(obs: Any, env: Any) -> int:
    """Agent cell x direction, read from the env (the observation is None: not rendered)."""
    base = env.unwrapped
    pos = base.agent_pos
    return (int(pos[0]) + base.width * int(pos[1])) * 4 + int(base.agent_dir)


def _generic(out: dict[str, Any], model: Any, steps: int, rng: np.random.Generator) -> None:
    """``generic_minigrid_*``: train_generic on the layout, rounds interleaved with raw."""
    cfg = TabularConfig("q_learning", steps, time_limit=model.index.max_steps,
                        epsilon_start=1.0, epsilon_end=1.0, eval_every=steps, eval_episodes=0,
                        exact_eval=False)
    actions = rng.integers(0, 7, size=steps)
    plain = gym.make(COMPILED_ENV)

    def generic(skip: bool | None, lean: bool = False) -> tuple[float, float]:
        """(wall of the training loop, thread-CPU of the whole call) steps per second."""
        env = minigrid_layout_env(COMPILED_ENV, LAYOUT_SEED)
        tc = time.thread_time()
        if lean:
            w, h = env.unwrapped.width, env.unwrapped.height
            run = train_generic(env, cfg, 0, obs_index=_cell_dir, n_states=w * h * 4,
                                gamma=model.mdp.gamma, skip_render=skip)
        else:
            run = train_generic(env, cfg, 0, obs_index=model.index.obs_index, mdp=model.mdp,
                                skip_render=skip)
        return steps / run.wall_s, steps / (time.thread_time() - tc)

    generic(None)  # warm up (numba entry points)
    best: dict[str, tuple[float, float]] = {}
    for _ in range(3):
        for tag in ("raw", "generic", "cell"):
            wall, cpu = (_once(plain, actions, steps) if tag == "raw"
                         else generic(None, lean=tag == "cell"))
            b = best.get(tag, (0.0, 0.0))
            best[tag] = (max(b[0], wall), max(b[1], cpu))
    n_rendered = min(steps, 20_000)
    cfg = cfg.replace(total_steps=n_rendered, eval_every=n_rendered)
    rendered = max(n_rendered / train_generic(minigrid_layout_env(COMPILED_ENV, LAYOUT_SEED), cfg,
                                              0, obs_index=model.index.obs_index,
                                              mdp=model.mdp, skip_render=False).wall_s
                   for _ in range(3))
    out["generic_minigrid_steps_per_s"] = round(best["generic"][0])
    out["generic_minigrid_cpu_steps_per_s"] = round(best["generic"][1])
    out["generic_minigrid_raw_steps_per_s"] = round(best["raw"][0])
    out["generic_minigrid_raw_cpu_steps_per_s"] = round(best["raw"][1])
    out["generic_minigrid_vs_raw"] = round(best["generic"][0] / best["raw"][0], 3)
    out["generic_minigrid_cpu_vs_raw"] = round(best["generic"][1] / best["raw"][1], 3)
    out["generic_minigrid_rendered_steps_per_s"] = round(rendered)
    out["generic_minigrid_cell_index_steps_per_s"] = round(best["cell"][0])
    out["generic_minigrid_cell_index_vs_raw"] = round(best["cell"][0] / best["raw"][0], 3)
    out["generic_minigrid_cell_index_cpu_vs_raw"] = round(best["cell"][1] / best["raw"][1], 3)
    out["generic_steps"] = steps


def _once(env: gym.Env, actions: np.ndarray, steps: int) -> tuple[float, float]:
    """(wall, thread-CPU) steps per second of one raw loop."""
    t, tc = time.perf_counter(), time.thread_time()
    _loop_raw(env, actions)
    return steps / (time.perf_counter() - t), steps / (time.thread_time() - tc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # MultiRoom-N4-S5-v0
    import minigrid

    render_steps = 1_000 if args.quick else 5_000
    raw_steps = 5_000 if args.quick else 50_000
    out: dict[str, Any] = {"layout_seed": LAYOUT_SEED, "minigrid": minigrid.__version__,
                           "render_steps": render_steps, "raw_steps": raw_steps,
                           "python": platform.python_version(), "cpu_count": os.cpu_count()}
    per_env: dict[str, dict[str, Any]] = {}
    models = {}
    rng = np.random.default_rng(0)
    for env_id in ENVS:
        t = time.perf_counter()
        model = minigrid_model(gym.make(env_id), LAYOUT_SEED, gamma=0.99)
        total_s = time.perf_counter() - t
        models[env_id] = model
        row: dict[str, Any] = {"n_states": model.mdp.n_states, "state_bound": model.estimate,
                               "enumerate_s": round(model.enumerate_s, 4),
                               "enumerate_total_s": round(total_s, 4)}
        actions = rng.integers(0, 7, size=raw_steps)
        plain = gym.make(env_id)
        fast = MiniGridIndexEnv(gym.make(env_id), model.index)
        for tag, loop, env, n in (("render", _loop_plain, plain, render_steps),
                                  ("raw", _loop_raw, plain, raw_steps),
                                  ("index_env", _loop_index, fast, raw_steps)):
            wall, cpu = _best_rate(lambda f=loop, e=env, a=actions[:n]: f(e, a), n)
            row[f"{tag}_steps_per_s"] = round(wall)
            row[f"{tag}_cpu_steps_per_s"] = round(cpu)
        per_env[env_id] = row
    out["per_env"] = per_env
    top = per_env[COMPILED_ENV]
    for tag in ("raw", "render", "index_env"):
        out[f"minigrid_{tag}_steps_per_s"] = top[f"{tag}_steps_per_s"]
        out[f"minigrid_{tag}_cpu_steps_per_s"] = top[f"{tag}_cpu_steps_per_s"]
    out["minigrid_env"] = COMPILED_ENV

    _generic(out, models[COMPILED_ENV], 20_000 if args.quick else 200_000, rng)

    mdp = models[COMPILED_ENV].mdp
    steps = 1_000_000 if args.quick else 5_000_000
    phi = value_iteration(mdp).values
    for name, alg, pot in (("", "q_learning", None), ("_active_passive", "active_passive", phi)):
        cfg = TabularConfig(alg, steps, time_limit=models[COMPILED_ENV].index.max_steps,
                            eval_every=500_000, eval_episodes=10, exact_eval=False)
        train_tabular(mdp, cfg.replace(total_steps=2000, eval_every=1000), [0], potential=pot,
                      workers=1)  # compile
        wall, cpu = _best_rate(lambda c=cfg, p=pot: train_tabular(mdp, c, [0], potential=p,
                                                                  workers=1), steps)
        out[f"compiled_minigrid{name}_steps_per_s"] = round(wall)
        out[f"compiled_minigrid{name}_cpu_steps_per_s"] = round(cpu)
    out["compiled_steps"] = steps
    out["compiled_states"] = mdp.n_states
    with contextlib.suppress(OSError):
        out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            if k == "per_env":
                for env_id, row in v.items():
                    print(env_id)
                    for kk, vv in row.items():
                        print(f"    {kk:44s} {vv}")
            else:
                print(f"{k:48s} {v}")


if __name__ == "__main__":
    main()
