"""What training costs as the map grows: 1e3 to 1e6 cells (issue 12, "Depth at scale").

Maps: :func:`abshape.envs.generate.generate_rooms_map` with doors in the middle of every wall,
rooms of 9 x 9 cells, W x H rooms picked to come nearest each target size (:func:`pick_rooms`).
Ground: γ .98, failure .05, time limit T = 40 (W + H) (the issue's T = 80 n for n x n rooms).
Each size runs in its own subprocess, so sizes do not share memory, caches or the RSS peak.

Per size:

- ``build_s``: the map (``generate_rooms_map``) plus its exact model (``grid_mdp``).
- ``vi_s``: :func:`abshape.mdp.value_iteration` of the ground model (its defaults).
- ``setup_s``: the first ``train_tabular`` call on the freshly built model that does no work:
  Q-learning, ``total_steps=1``, no rollouts and no exact evaluation (``eval_episodes=0``,
  ``exact_eval=False``), one seed, one worker, after a warm-up call on a small map (compiled
  kernels loaded): the cost of the call up to the first step (checks, the model's conversion to
  the engine's arrays, logs, scratch, tables) plus one step and two evaluations that evaluate
  nothing. ``setup_again_s``: the same call again on the same model (best of 2: what the
  following seeds, levels and calls pay). ``engine_arrays_s``: that call's conversion alone
  (:func:`abshape.agents.engine.engine_arrays` without exact evaluation: the entries' ranks,
  one byte each, best of 2); ``model_arrays_s``: the sorted copies a run with exact evaluation
  adds (:func:`abshape.agents.engine.model_arrays`, best of 2).
- ``steps_per_s``: the per-step rate without evaluation: the same learner for ``STEPS`` steps,
  one evaluation at each end only (``eval_every=total_steps``), rate = ``STEPS / (wall -
  setup_again_s)``: the setup that call pays taken out. Q-learning as fig3b's (α .02 → .002,
  ε 1 → 0 over the run).
  ``steps_per_s_with_setup``: ``STEPS / wall``.
- ``exact_eval_s``: one exact evaluation of the greedy policy of Q* (from ``vi_s``'s Q values)
  over T steps from the start, as the engine does it every ``eval_every`` steps
  (:func:`abshape.agents.engine.exact_greedy_value`, fresh scratch: no reuse of a previous
  evaluation), scratch allocation not counted; best of 2 where one takes under 5 s. The
  greedy policy of Q* reaches the goal from everywhere, so its backward induction stops at a
  bitwise fixed point (:func:`abshape.mdp.kernels.chain_horizon_into`) long before T steps.
  ``exact_eval_learnt_s``: the same for the greedy policy of the table the rate run learnt
  (``STEPS`` steps: far from the goal it is still uniform over untried actions, so its chain
  loops and the backward induction runs all T steps, the worst case); one evaluation.
- ``peak_rss_mb``: the subprocess's peak resident memory (``ru_maxrss``) at its end.
- ``*_cpu``: the same from thread CPU time (``time.thread_time``; the calls run in this thread),
  robust to other processes on a shared machine.

Top level: ``targets``, the issue's two targets checked against the numbers: ``setup_s`` ≤ 0.3 s
at 1e6 cells, and ``steps_per_s`` at 1e6 cells ≥ 0.8 x its value at 1e3.

The machine is shared: wall times carry the noise of other processes (2 cores here).

Usage: python benchmarks/bench_scale.py [--json] [--sizes 1000,10000,...] [--steps N]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

SIZES = (1_000, 10_000, 100_000, 1_000_000)
ROOM_SIZE = 9
STEPS = 20_000_000
SETUP_TARGET_S = 0.3
RATE_TARGET = 0.8


def pick_rooms(cells: int, room_size: int = ROOM_SIZE) -> tuple[int, int]:
    """(W, H), W >= H >= 1, W - H <= 2, W·H >= 2, whose map comes nearest ``cells`` free cells.

    A map of W x H rooms of K x K cells has W·H·K² + (W - 1)·H + W·(H - 1) cells (a door in
    every inner wall).

    Example:
        >>> pick_rooms(1000), pick_rooms(1_000_000)
        ((4, 3), (111, 109))
    """
    def n_cells(w: int, h: int) -> int:
        return w * h * room_size ** 2 + (w - 1) * h + w * (h - 1)

    best: tuple[int, int, int] | None = None
    side = max(1, math.isqrt(cells // room_size ** 2))
    for h in range(max(1, side - 3), side + 4):
        for w in range(h, h + 3):
            if w * h < 2:
                continue
            err = abs(n_cells(w, h) - cells)
            if best is None or err < best[0]:
                best = (err, w, h)
    assert best is not None
    return best[1], best[2]


def _best_of(n: int, fn: Any) -> tuple[float, float]:
    """Best (wall, thread CPU) seconds of ``n`` calls of ``fn()``."""
    wall = cpu = math.inf
    for _ in range(n):
        t, tc = time.perf_counter(), time.thread_time()
        fn()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.thread_time() - tc)
    return wall, cpu


def measure(cells: int, steps: int) -> dict[str, Any]:
    """Every number of one size (run in a subprocess by :func:`main`)."""
    from abshape.agents import TabularConfig, train_tabular
    from abshape.agents.engine import (
        engine_arrays,
        eval_scratch,
        exact_greedy_value,
        model_arrays,
    )
    from abshape.envs import grid_mdp
    from abshape.envs.generate import generate_rooms_map
    from abshape.mdp import value_iteration

    w, h = pick_rooms(cells)
    limit = 40 * (w + h)

    def config(total: int) -> TabularConfig:
        return TabularConfig("q_learning", total_steps=total, time_limit=limit, alpha_start=0.02,
                             alpha_end=0.002, eval_every=total, eval_episodes=0,
                             exact_eval=False)

    # warm-up: kernels compiled or loaded from numba's cache, on a small map
    small = grid_mdp(generate_rooms_map(2, 2, 3), 0.05, 0.98)
    train_tabular(small, config(1000), [0], workers=1)
    m0 = model_arrays(small)
    exact_greedy_value(m0.ptr, m0.nxt, m0.prob, m0.rew, m0.term, m0.initial, small.gamma,
                       np.zeros((small.n_states, small.n_actions)), 10,
                       eval_scratch(small.n_states, small.n_actions, m0.nxt.shape[0]))

    t = time.perf_counter()
    grid = generate_rooms_map(w, h, ROOM_SIZE)
    mdp = grid_mdp(grid, 0.05, 0.98)
    build_s = time.perf_counter() - t

    t = time.perf_counter()
    sol = value_iteration(mdp)
    vi_s = time.perf_counter() - t

    setup_s, setup_cpu = _best_of(1, lambda: train_tabular(mdp, config(1), [0], workers=1))
    again_s, again_cpu = _best_of(2, lambda: train_tabular(mdp, config(1), [0], workers=1))
    engine_arrays_s, _ = _best_of(2, lambda: engine_arrays(mdp, exact=False))
    model_arrays_s, _ = _best_of(2, lambda: model_arrays(mdp))

    runs = []
    wall, cpu = _best_of(1, lambda: runs.append(train_tabular(mdp, config(steps), [0],
                                                              workers=1)[0]))
    run = runs[0]

    m = model_arrays(mdp)
    q = np.ascontiguousarray(sol.q_values, dtype=np.float64)

    def one_eval() -> float:
        scratch = eval_scratch(mdp.n_states, mdp.n_actions, m.nxt.shape[0])
        t = time.perf_counter()
        exact_greedy_value(m.ptr, m.nxt, m.prob, m.rew, m.term, m.initial, mdp.gamma, q, limit,
                           scratch)
        return time.perf_counter() - t

    exact_eval_s = one_eval()
    if exact_eval_s < 5.0:
        exact_eval_s = min(exact_eval_s, one_eval())
    q = np.ascontiguousarray(run.q_passive, dtype=np.float64)
    exact_eval_learnt_s = one_eval()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    return {
        "target_cells": cells, "cells": grid.n_cells, "rooms": [w, h], "room_size": ROOM_SIZE,
        "time_limit": limit, "nnz": int(mdp.nnz), "build_s": build_s, "vi_s": vi_s,
        "vi_iterations": int(getattr(sol, "iterations", -1)),
        "engine_arrays_s": engine_arrays_s, "model_arrays_s": model_arrays_s,
        "setup_s": setup_s, "setup_again_s": again_s,
        "setup_cpu_s": setup_cpu, "setup_again_cpu_s": again_cpu, "steps": steps,
        "train_wall_s": wall, "train_cpu_s": cpu, "episodes": int(run.n_episodes),
        "steps_per_s": steps / max(wall - again_s, 1e-9), "steps_per_s_with_setup": steps / wall,
        "steps_per_s_cpu": steps / max(cpu - again_cpu, 1e-9),
        "exact_eval_s": exact_eval_s, "exact_eval_learnt_s": exact_eval_learnt_s,
        "peak_rss_mb": peak,
    }


def targets(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The issue's targets against the numbers (None where a size was not run)."""
    by = {r["target_cells"]: r for r in rows}
    big, small = by.get(1_000_000), by.get(1_000)
    out: dict[str, Any] = {"setup_s_at_1e6": None, "setup_target_s": SETUP_TARGET_S,
                           "setup_met": None, "rate_ratio_1e6_over_1e3": None,
                           "rate_target": RATE_TARGET, "rate_met": None}
    if big is not None:
        out["setup_s_at_1e6"] = big["setup_s"]
        out["setup_met"] = big["setup_s"] <= SETUP_TARGET_S
    if big is not None and small is not None:
        ratio = big["steps_per_s"] / small["steps_per_s"]
        out["rate_ratio_1e6_over_1e3"] = ratio
        out["rate_met"] = ratio >= RATE_TARGET
        out["rate_ratio_cpu_1e6_over_1e3"] = big["steps_per_s_cpu"] / small["steps_per_s_cpu"]
    return out


def main(argv: list[str] | None = None) -> int:
    """Run every size in a subprocess and print the table (or one JSON object)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)),
                    help="comma-separated target cell counts (default 1e3 to 1e6)")
    ap.add_argument("--steps", type=int, default=STEPS, help=f"steps of the rate run ({STEPS})")
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one is not None:
        print(json.dumps(measure(args.one, args.steps)))
        return 0
    sizes = [int(float(s)) for s in args.sizes.split(",") if s.strip()]
    rows = []
    for cells in sizes:
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", str(cells),
                               "--steps", str(args.steps)], capture_output=True, text=True,
                              check=False)
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr)
            raise SystemExit(f"bench_scale: the {cells}-cell run failed")
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        if not args.json:
            r = rows[-1]
            print(f"{r['cells']:>9,} cells ({r['rooms'][0]}x{r['rooms'][1]} rooms, T "
                  f"{r['time_limit']}): build {r['build_s']:.2f} s, VI {r['vi_s']:.2f} s, "
                  f"setup {r['setup_s']:.3f} s (again {r['setup_again_s']:.3f}, engine_arrays "
                  f"{r['engine_arrays_s']:.3f}, model_arrays {r['model_arrays_s']:.3f}), "
                  f"{r['steps_per_s'] / 1e6:.1f}M steps/s, exact eval {r['exact_eval_s']:.3f} "
                  f"s (learnt table {r['exact_eval_learnt_s']:.3f} s), peak RSS "
                  f"{r['peak_rss_mb']:.0f} MB", flush=True)
    out: dict[str, Any] = {"machine": platform.machine(), "python": platform.python_version(),
                           "cpu_count": os.cpu_count(), "sizes": rows, "targets": targets(rows)}
    if args.json:
        print(json.dumps(out))
    else:
        t = out["targets"]
        print(f"targets: setup at 1e6 {t['setup_s_at_1e6']} s (<= {SETUP_TARGET_S}: "
              f"{t['setup_met']}); rate 1e6 / 1e3 {t['rate_ratio_1e6_over_1e3']} (>= "
              f"{RATE_TARGET}: {t['rate_met']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
