"""Instructions per env step: our Dueling DQN against SB3's DQN, immune to machine load.

``bench_dqn.py``'s wall-clock ratio moves by 25% between runs minutes apart on a shared 2-core
machine (3.41x and 4.31x on one tree). An instruction count does not move: this benchmark runs
each learner under valgrind's ``callgrind`` at two step budgets and divides the difference of
instructions by the difference of steps, as ``bench_instructions.py`` does for the tabular
engine (its ``instructions`` counter is reused). The learners and their settings are
``bench_dqn.py``'s (``LEARNERS``: batch 64, one gradient step per env step, hidden (64, 64, 64),
Adam, the same buffer, target interval and ε schedule, the robot env), one torch thread.

Each learner runs in its own process: a warm-up training call first (outside the count: it
loads numba's and torch's lazy parts and MKL's kernels), then the measured call built at the
budget, with valgrind's instrumentation started and collection switched on just before it and
off just after it (a two-line C helper; ``--instr-atstart=no`` keeps valgrind at its fast
uninstrumented speed through the imports, so a run takes minutes, not tens of minutes). Both
budgets start after ``learning_starts``, so every step of the difference is an env step and
its gradient step; the ε schedules scale with the budget in both learners alike (decay over
half of it).

valgrind runs no AVX-512, which this machine has: torch picks its kernels by the CPU's
capability, so both learners run with ``ATEN_CPU_CAPABILITY=avx2`` and
``MKL_ENABLE_INSTRUCTIONS=AVX2`` (MKL's GEMMs), and numba compiles ours for haswell (AVX2,
``bench_instructions.CPU``) into a fresh cache filled outside valgrind. One OpenMP thread
(``OMP_NUM_THREADS=1``), so no worker thread spins inside the count.

Instructions are not time: SB3's Python-level work and our fewer, larger torch calls may cost
different cycles per instruction, so the wall-clock ratio, best of alternating rounds, is
printed beside the count (``--wall-repeats``, ``bench_dqn.py``'s measurement; 0 skips it).

    python benchmarks/bench_dqn_instructions.py --json [--steps 250] [--base-steps 150]
        [--learning-starts 100] [--wall-repeats 3] [--wall-steps 20000]
        [--wall-learning-starts 1000]

``bench_dqn.py --instructions`` runs the same count after its wall-clock rounds and adds its
keys to that benchmark's JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_instructions import CPU, counted_env, instructions, shared_library  # noqa: E402

HELPER = """
#include <valgrind/callgrind.h>
void count_on(void) { CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void count_off(void) { CALLGRIND_TOGGLE_COLLECT; }
"""
"""Instrumentation on (valgrind was started with ``--instr-atstart=no``) and collection on
around the measured call; collection off after it."""

CHILD = """
import ctypes
import sys
sys.path.insert(0, {here!r})
from bench_dqn import LEARNERS
learner, env, steps, starts = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
build = LEARNERS[learner]
build(env, starts + 200, starts, 1)()  # warm-up: lazy imports, kernels, first dispatches
train = build(env, steps, starts, 1)
helper = ctypes.CDLL(sys.argv[5]) if len(sys.argv) > 5 else None
if helper is not None:
    helper.count_on()
train()
if helper is not None:
    helper.count_off()
"""

CAPABILITY = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2",
              "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""What both learners' processes run with: AVX2 kernels (valgrind has no AVX-512), one thread."""


def count_learners(env_name: str, budgets: tuple[int, int], learning_starts: int,
                   learners: tuple[str, ...] = ("ours", "sb3")) -> dict[str, Any]:
    """Instructions of each learner's training call at both budgets, and per env step."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if shutil.which("valgrind") is None or cc is None:
        sys.exit("valgrind and a C compiler are needed (apt-get install valgrind gcc)")
    cache = tempfile.mkdtemp(prefix="numba-haswell-")
    env = counted_env(cache, **CAPABILITY)  # (also the warm-up that fills numba's cache)
    out: dict[str, Any] = {"instructions_cpu": CPU, "instructions_env": dict(CAPABILITY),
                           "instructions_budgets": list(budgets),
                           "instructions_learning_starts": learning_starts}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            library = shared_library(cc, tmp, HELPER, "count")
            script = os.path.join(tmp, "child.py")
            Path(script).write_text(CHILD.format(here=str(HERE)), encoding="utf-8")
            for learner in learners:  # natively once: compiles numba's kernels for CPU
                subprocess.run([sys.executable, script, learner, env_name,
                                str(learning_starts + 200), str(learning_starts)],
                               env=env, check=True, capture_output=True)
            fast = dict(env, VALGRIND_OPTS="--instr-atstart=no")
            for learner in learners:
                counts, walls = {}, {}
                for steps in budgets:
                    t0 = time.perf_counter()
                    counts[steps] = instructions([sys.executable, script, learner, env_name,
                                                  str(steps), str(learning_starts), library],
                                                 fast, at_start=False)
                    walls[str(steps)] = round(time.perf_counter() - t0, 1)
                    print(f"# {learner} at {steps} steps: {counts[steps]} instructions "
                          f"({walls[str(steps)]} s)", file=sys.stderr, flush=True)
                out[f"{learner}_instructions"] = {str(k): v for k, v in counts.items()}
                out[f"{learner}_instructions_per_step"] = round(
                    (counts[budgets[1]] - counts[budgets[0]]) / (budgets[1] - budgets[0]), 1)
                out[f"{learner}_valgrind_wall_s"] = walls
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    if len(learners) == 2:
        out["instructions_ratio"] = round(
            out["sb3_instructions_per_step"] / out["ours_instructions_per_step"], 3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=250, help="the larger budget")
    ap.add_argument("--base-steps", type=int, default=150, help="the smaller budget")
    ap.add_argument("--learning-starts", type=int, default=100,
                    help="of the counted runs (small: the ε schedule, half of each budget, "
                         "then mixes random and greedy steps as in a long run)")
    ap.add_argument("--env", default="robot", choices=["robot", "corridor"])
    ap.add_argument("--wall-repeats", type=int, default=3,
                    help="alternating wall-clock rounds of bench_dqn.py beside the count "
                         "(best of each learner; 0: none)")
    ap.add_argument("--wall-steps", type=int, default=20_000)
    ap.add_argument("--wall-learning-starts", type=int, default=1_000)
    ap.add_argument("--learners", default="ours,sb3",
                    help="whose instructions to count (ours, sb3 or both, comma-separated)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    learners = tuple(args.learners.split(","))
    if not learners or set(learners) - {"ours", "sb3"}:
        sys.exit(f"--learners is {args.learners!r}; give ours, sb3 or ours,sb3")
    if not args.learning_starts < args.base_steps < args.steps:
        sys.exit("need --learning-starts < --base-steps < --steps")
    out: dict[str, Any] = {"env": args.env, "load_before": os.getloadavg()[0]}
    out.update(count_learners(args.env, (args.base_steps, args.steps), args.learning_starts,
                              learners))
    if args.wall_repeats:
        from bench_dqn import wall_rounds
        out.update(wall_rounds(args.env, args.wall_steps, args.wall_learning_starts, 1,
                               args.wall_repeats))
        out.update(wall_steps=args.wall_steps, wall_learning_starts=args.wall_learning_starts)
    out["load_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key}: {value}")


if __name__ == "__main__":
    main()
