"""Speed of the tabular engine on 8-rooms (γ .98, fail .05, time limit 100), evaluation on.

Compiled: 500k steps per seed, 10 seeds, evaluation every 2000 steps (10 greedy rollouts plus the
exact evaluation), seeds spread over all cores. Per-core figure = total steps / wall / workers.
``compiled_active_passive_rollouts_only_steps_per_s``: the same without the exact evaluation
(``exact_eval=False``), to show what it costs.
Generic: the Python-driven learner on the Gymnasium env (``gym.make("abshape/Rooms8-v0")``,
i.e. with the wrappers its registration asks for: TimeLimit only, no env checker or order
enforcer; ``_raw_env``: the bare GridEnv), with the same evaluation, next to a hand-written
Gymnasium + numpy active-passive loop (no evaluation) on the same ``gym.make`` env as the
reference.

Rates: ``*_steps_per_s`` from wall time; ``*_cpu_steps_per_s`` from CPU time (thread time for
one-thread runs, process time over all threads for the multi-seed runs), robust to the other
processes on a shared machine (not to a busy SMT sibling). Multi-seed per-core figure = total
steps / wall / workers.

``compile_s`` is the first call in this process (numba's disk cache if warm);
``compile_cold_s`` compiles all kernels from scratch in a subprocess with an empty cache.

``reference_c_*``: the same active-passive training loop in plain C (``reference_loop.c``, no
evaluation, one thread), compiled here with ``cc -O3 -march=native``: the speed the machine allows
for this very algorithm, next to ``compiled_active_passive_one_core_no_eval_steps_per_s``;
``reference_c_matches_engine`` checks its Q tables equal the engine's bit for bit.

Usage: python benchmarks/bench_tabular.py [--json] [--quick] [--no-cold] [--no-c]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from abshape.agents import TabularConfig, train_generic, train_tabular
from abshape.agents.engine import model_arrays
from abshape.agents.kernels import seed_state
from abshape.mdp import TabularMDP, value_iteration

ROOMS8 = """\
#########################
#gggg#bbbb######ooooo####
#gggggbbbb#pppppooooo####
#gggg#bbbb#pppp#ooooo####
#gggg#bbbb#pppp#ooooo####
###r#######pppp#o########
#rrrr#yyyy#pppp#BBBBB#GG#
#rrrrryyyy#ppppBBBBBBBGG#
#rrrr#yyyyypppp#BBBBB####
#rrrr#yyyy######BBBBB####
#########################"""


def _fallback_rooms8(fail: float, gamma: float) -> TabularMDP:
    """8-rooms from SPEC's map text, in case abshape.envs is not importable."""
    rows = ROOMS8.splitlines()
    cells = [(x, y) for y, row in enumerate(rows) for x, ch in enumerate(row) if ch != "#"]
    index = {c: i for i, c in enumerate(cells)}
    goal = {i for i, (x, y) in enumerate(cells) if rows[y][x] == "G"}
    moves = ((-1, 0), (0, -1), (1, 0), (0, 1))
    trans = []
    for i, (x, y) in enumerate(cells):
        for a in range(4):
            if i in goal:
                trans.append((i, a, i, 1.0, 0.0, True))
                continue
            for e, (dx, dy) in enumerate(moves):
                p = fail / 4 + (1 - fail if e == a else 0.0)
                j = index.get((x + dx, y + dy), i)
                trans.append((i, a, j, p, float(j in goal), j in goal))
    initial = np.zeros(len(cells))
    initial[index[(2, 3)]] = 1.0
    return TabularMDP.from_transitions(len(cells), 4, trans, initial, gamma)


def rooms8(fail: float = 0.05, gamma: float = 0.98) -> tuple[TabularMDP, str]:
    try:
        from abshape.envs.grid import grid_mdp
        from abshape.envs.maps import load_map
    except ImportError:
        return _fallback_rooms8(fail, gamma), "fallback"
    return grid_mdp(load_map("rooms8"), fail, gamma), "abshape.envs.grid.grid_mdp"


def _cold_compile_s() -> float:
    code = ("import time, numpy as np\n"
            "t = time.perf_counter()\n"
            "from abshape.agents import TabularConfig, train_tabular\n"
            "from abshape.mdp import TabularMDP\n"
            "m = TabularMDP.from_transitions(2, 1, [(0, 0, 1, 1.0, 1.0, True), "
            "(1, 0, 1, 1.0, 0.0, True)], [1, 0], 0.9)\n"
            "for alg in ('active_passive', 'delayed_q'):\n"
            "    train_tabular(m, TabularConfig(alg, 10, 5, eval_every=5), [0], workers=1)\n"
            "print(time.perf_counter() - t)\n")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def _reference_c(mdp: TabularMDP, phi: np.ndarray, cfg: TabularConfig) -> dict[str, Any]:
    """Compile and run ``reference_loop.c`` (best of 3) and compare its tables with the engine's."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return {"reference_c_error": "no C compiler (cc or gcc) on PATH"}
    source = os.path.join(os.path.dirname(os.path.abspath(__file__)), "reference_loop.c")
    ptr, cum, nxt, _, rew, term, init_cum, _ = model_arrays(mdp)
    with tempfile.TemporaryDirectory() as tmp:
        exe, model, tables = (os.path.join(tmp, name) for name in ("loop", "model", "q"))
        subprocess.run([cc, "-O3", "-march=native", "-ffp-contract=off", source, "-o", exe],
                       check=True, capture_output=True)
        with open(model, "wb") as f:
            # the C loop reads int64 successors; the engine may keep them as int32
            for array in (np.array([mdp.n_states, mdp.n_actions, nxt.shape[0]]), ptr, cum,
                          nxt.astype(np.int64),
                          rew, term.astype(np.uint8), init_cum, phi, seed_state(0, 0)):
                f.write(np.ascontiguousarray(array).tobytes())
        args = [exe, model, tables] + [str(v) for v in (
            cfg.total_steps, cfg.time_limit, mdp.gamma, cfg.alpha_start, cfg.alpha_end,
            cfg.epsilon_start, cfg.epsilon_end)]
        best = max((json.loads(subprocess.run(args, check=True, capture_output=True,
                                              text=True).stdout) for _ in range(3)),
                   key=lambda r: r["steps_per_s"])
        q = np.fromfile(tables).reshape(2, mdp.n_states, mdp.n_actions)
    run = train_tabular(mdp, cfg.replace(eval_every=cfg.total_steps, eval_episodes=0), [0],
                        potential=phi, workers=1)[0]
    same = (np.array_equal(q[0], run.q_passive) and np.array_equal(q[1], run.q_active)
            and best["episodes"] == run.episode_length.shape[0])
    return {"reference_c_active_passive_no_eval_steps_per_s": round(best["steps_per_s"]),
            "reference_c_compiler": f"{os.path.basename(cc)} -O3 -march=native",
            "reference_c_matches_engine": bool(same)}


def _hand_loop(env: Any, steps: int, phi: np.ndarray, seed: int) -> float:
    """Reference: the plainest Gymnasium + numpy active-passive loop (no evaluation)."""
    rng = np.random.default_rng(seed)
    S, A = env.observation_space.n, env.action_space.n
    qa, qp = np.zeros((S, A)), np.zeros((S, A))
    gamma = 0.98
    obs, _ = env.reset(seed=seed)
    t0 = time.perf_counter()
    for t in range(steps):
        eps = 0.5 * (1 - t / steps)
        a = int(rng.integers(A)) if rng.random() < eps else int(np.argmax(qa[obs]))
        nxt, r, term, trunc, _ = env.step(a)
        alpha = 0.02 + (0.002 - 0.02) * t / steps
        end = term or trunc
        f = gamma * phi[nxt] - phi[obs]
        qa[obs, a] += alpha * (r + f + (0.0 if end else gamma * qa[nxt].max()) - qa[obs, a])
        qp[obs, a] += alpha * (r + (0.0 if term else gamma * qp[nxt].max()) - qp[obs, a])
        obs = env.reset()[0] if end else nxt
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="50k steps per seed (smoke run)")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-compile subprocess")
    ap.add_argument("--no-c", action="store_true", help="skip the C reference loop")
    args = ap.parse_args()

    steps = 50_000 if args.quick else 500_000
    n_seeds = 10
    workers = min(os.cpu_count() or 1, n_seeds)
    mdp, source = rooms8()
    phi = value_iteration(mdp).values  # a potential: any fixed array costs the same
    common: dict[str, Any] = dict(total_steps=steps, time_limit=100, eval_every=2000,
                                  eval_episodes=10)
    configs = {
        "active_passive": TabularConfig("active_passive", alpha_start=0.02, alpha_end=0.002,
                                        epsilon_start=0.5, epsilon_end=0.0, **common),
        "q": TabularConfig("q_learning", alpha_start=0.02, alpha_end=0.002, epsilon_start=1.0,
                           epsilon_end=0.0, **common),
        "delayed_q": TabularConfig("delayed_q", delayed_epsilon1=0.005, delayed_m=30, **common),
    }
    out: dict[str, Any] = {"domain": "rooms8", "model": source, "steps_per_seed": steps,
                           "seeds": n_seeds, "workers": workers, "eval_every": 2000,
                           "eval_episodes": 10, "cpu_count": os.cpu_count(),
                           "python": platform.python_version()}

    t0 = time.perf_counter()
    for name, cfg in configs.items():
        train_tabular(mdp, cfg.replace(total_steps=100, eval_every=50), [0],
                      potential=phi if name == "active_passive" else None, workers=1)
    out["compile_s"] = round(time.perf_counter() - t0, 3)
    if not args.no_cold:
        out["compile_cold_s"] = round(_cold_compile_s(), 3)

    for name, cfg in configs.items():
        pot = phi if name == "active_passive" else None
        best = best_cpu = np.inf
        for _ in range(3):  # best of 3: the machine is shared
            t, tc = time.perf_counter(), time.process_time()
            runs = train_tabular(mdp, cfg, range(n_seeds), potential=pot, workers=workers)
            best = min(best, time.perf_counter() - t)
            best_cpu = min(best_cpu, time.process_time() - tc)
        total = steps * n_seeds / best
        out[f"compiled_{name}_steps_per_s"] = round(total / workers)
        out[f"compiled_{name}_total_steps_per_s"] = round(total)
        # process CPU time over all threads: the per-core rate robust to other processes
        out[f"compiled_{name}_cpu_steps_per_s"] = round(steps * n_seeds / best_cpu)
        out[f"compiled_{name}_final_exact_length"] = round(
            float(np.mean([r.exact_length[-1] for r in runs])), 3)
        if name == "active_passive":  # the same with rollouts only: what the exact part costs
            rollouts = cfg.replace(exact_eval=False)
            best_r = np.inf
            for _ in range(3):
                t = time.perf_counter()
                train_tabular(mdp, rollouts, range(n_seeds), potential=pot, workers=workers)
                best_r = min(best_r, time.perf_counter() - t)
            out[f"compiled_{name}_rollouts_only_steps_per_s"] = round(
                steps * n_seeds / best_r / workers)
        # one seed in this thread: wall and thread CPU time (the latter is robust to other
        # processes on the machine, though not to a busy SMT sibling)
        noeval = cfg.replace(eval_every=steps, eval_episodes=0)
        for tag, c in (("", cfg), ("_no_eval", noeval)):
            wall = cpu = np.inf
            for _ in range(3):
                t, tc = time.perf_counter(), time.thread_time()
                train_tabular(mdp, c, [0], potential=pot, workers=1)
                wall = min(wall, time.perf_counter() - t)
                cpu = min(cpu, time.thread_time() - tc)
            out[f"compiled_{name}_one_core{tag}_steps_per_s"] = round(steps / wall)
            out[f"compiled_{name}_one_core{tag}_cpu_steps_per_s"] = round(steps / cpu)

    if not args.no_c:
        out.update(_reference_c(mdp, phi, configs["active_passive"]))

    import gymnasium as gym
    try:
        import abshape.envs  # noqa: F401  (registers the ids)
        env = gym.make("abshape/Rooms8-v0")
        out["generic_env"] = "gym.make('abshape/Rooms8-v0')"
    except Exception as err:  # pragma: no cover - only while envs is missing
        out["generic_env_error"] = str(err)
        env = None
    if env is not None:
        from abshape.envs.grid import GridEnv

        gsteps = 20_000 if args.quick else 200_000
        cfg = configs["active_passive"].replace(total_steps=gsteps)
        out["generic_steps"] = gsteps
        train_generic(env, cfg.replace(total_steps=3000), 0, potential=phi, mdp=mdp)  # compile
        # gym.make's env (TimeLimit around GridEnv, see abshape.envs.registration), and the
        # bare GridEnv (the loop applies the time limit itself: the same episodes)
        envs = (("", env), ("_raw_env", GridEnv("rooms8", 0.05)))
        for env_tag, e in envs:
            for tag, c in (("", cfg),
                           ("_no_eval", cfg.replace(eval_every=gsteps, eval_episodes=0))):
                if env_tag and tag:
                    continue
                wall = cpu = np.inf
                for _ in range(3):
                    tc = time.thread_time()
                    run = train_generic(e, c, 0, potential=phi, mdp=mdp)
                    wall = min(wall, run.wall_s)
                    cpu = min(cpu, time.thread_time() - tc)
                out[f"generic_active_passive{env_tag}{tag}_steps_per_s"] = round(gsteps / wall)
                out[f"generic_active_passive{env_tag}{tag}_cpu_steps_per_s"] = round(gsteps / cpu)
        tc = time.thread_time()
        out["generic_reference_hand_loop_steps_per_s"] = round(
            _hand_loop(gym.make("abshape/Rooms8-v0"), gsteps, phi, 0))
        out["generic_reference_hand_loop_cpu_steps_per_s"] = round(
            gsteps / (time.thread_time() - tc))
    with contextlib.suppress(OSError):
        out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:48s} {v}")


if __name__ == "__main__":
    main()
