"""Instructions per env step: the compiled engine against its C copy, immune to machine load.

Wall-clock ratios of the engine and ``reference_loop.c`` swing from 0.38x to 0.58x on a shared
2-core machine (issue 24). An instruction count does not: this benchmark runs both programs
under valgrind (``callgrind``, which counts every instruction executed) at
two step budgets and divides the difference by the difference of steps. The C loop is counted
whole (its start-up is exactly the same at both budgets); the engine only inside its
``train_tabular`` call, after a warm-up call (callgrind's collection switched on and off around
it through a two-line C helper), because Python's and numba's start-up vary by tens of millions
of instructions from one process to the next. Same loop for both: 8-rooms, γ .98,
fail .05, time limit 100, active-passive, one thread, no evaluation (``bench_tabular.py``'s
``compiled_active_passive_one_core_no_eval`` and ``reference_c_*``); the schedules decay over
each budget in both programs alike.

valgrind does not run AVX-512, which this machine has and ``-march=native`` would use: both
programs are built for ``haswell`` (AVX2) here, the C loop by ``-march=haswell`` and the
engine by ``NUMBA_CPU_NAME=haswell`` with haswell's features (its kernels compiled once,
outside valgrind, into a fresh numba cache), so the counts compare the same instruction set.

Instructions are not cycles: a loop can run fewer instructions and still wait longer on
memory or mispredicted branches. Hardware counters (``perf stat -e instructions,cycles``) give
both where the machine exposes them; this container's virtual machine does not (``perf`` reports
``<not supported>``), so ``perf_stat`` below says whether it could be used; the wall-clock
rates of ``bench_tabular.py`` (best of rounds) stand beside the count.

    python benchmarks/bench_instructions.py --json [--annotate kernel.txt]
    python benchmarks/bench_instructions.py --learner delayed-q --json

``--learner delayed-q`` counts the Delayed Q kernel on the same model and budgets (m 30, ε1
.005, ``bench_tabular.py``'s ``compiled_delayed_q_one_core_no_eval``), alone: the C copy is
active-passive's, so its keys (``c_*``, ``tables_equal_at_*``, ``engine_over_c_instructions``)
are left out, and ``tables_sha256_at_*`` digest the learnt table instead, so a change to the
kernel can be seen to keep its results.

``--annotate FILE`` writes where the engine's instructions go: its kernel disassembled, each
instruction with its executions per step (numba's code has no symbols for valgrind's own
annotation, so the kernel's bytes are dumped from the process and joined with callgrind's count
per address).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CPU = "haswell"
"""The instruction set of both programs: AVX2, which valgrind runs (it has no AVX-512)."""
CPU_FEATURES = ("+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+cx8,+f16c,+fma,+fsgsbase,+fxsr,"
                "+lzcnt,+mmx,+movbe,+pclmul,+popcnt,+rdrnd,+sahf,+sse,+sse2,+sse3,+sse4.1,"
                "+sse4.2,+ssse3,+x87,+xsave,+xsaveopt")
"""Haswell's features, written out: numba would otherwise ask the CPU, which answers
differently under valgrind, and miss its cache (compiling under valgrind takes many minutes)."""
SETTINGS = {"time_limit": 100, "gamma": 0.98, "alpha_start": 0.02, "alpha_end": 0.002,
            "epsilon_start": 0.5, "epsilon_end": 0.0, "delayed_m": 30, "delayed_epsilon1": 0.005}
"""The run's settings; Delayed Q's m and ε1 are ``bench_tabular.py``'s (the others unused)."""
LEARNERS = {"active-passive": {"algorithm": "active_passive", "shaped": True,
                               "kernel": "_run_q_two_tables"},
            "delayed-q": {"algorithm": "delayed_q", "shaped": False,
                          "kernel": "_run_delayed_q"}}
"""``--learner``: the config's algorithm, whether it takes Φ, the compiled kernel annotated.
The C copy (``reference_loop.c``) is active-passive's: Delayed Q is counted alone."""

TOGGLE = """
#include <valgrind/callgrind.h>
void toggle_collect(void) { CALLGRIND_TOGGLE_COLLECT; }
"""

ENGINE = """
import ctypes
import sys
import numpy as np
from abshape.agents import TabularConfig, train_tabular
from abshape.envs.grid import grid_mdp
from abshape.envs.maps import load_map
from abshape.mdp import value_iteration
steps = int(sys.argv[1])
toggle = ctypes.CDLL(sys.argv[3]).toggle_collect if len(sys.argv) > 3 else lambda: None
mdp = grid_mdp(load_map("rooms8"), 0.05, {gamma})
phi = value_iteration(mdp).values
cfg = TabularConfig({algorithm!r}, total_steps=steps, time_limit={time_limit},
                    alpha_start={alpha_start}, alpha_end={alpha_end},
                    epsilon_start={epsilon_start}, epsilon_end={epsilon_end},
                    delayed_m={delayed_m}, delayed_epsilon1={delayed_epsilon1},
                    eval_every=steps, eval_episodes=0)
phi = phi if {shaped} else None
train_tabular(mdp, cfg.replace(total_steps=1000, eval_every=1000), [0], potential=phi, workers=1)
toggle()
run = train_tabular(mdp, cfg, [0], potential=phi, workers=1)[0]
toggle()
np.save(sys.argv[2], np.stack([run.q_passive, run.q_active]) if {shaped} else run.q_passive)
if len(sys.argv) > 4:  # the kernel's machine code and address, for --annotate
    from abshape.agents import engine
    kernel = engine.{kernel}
    compiled = kernel.overloads[kernel.signatures[0]]
    addr = compiled.library.get_pointer_to_function(compiled.fndesc.llvm_func_name)
    size = 1 << 16
    for line in open("/proc/self/maps"):  # up to the end of its mapping, at most 256 kB
        lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
        if lo <= addr < hi:
            size = min(hi - addr, 1 << 18)
    with open(sys.argv[4], "wb") as f:
        f.write(addr.to_bytes(8, "little") + ctypes.string_at(addr, size))
"""


def model_file(path: Path) -> tuple[int, int]:
    """Write the C loop's model file (as bench_tabular.py does); returns (states, actions)."""
    from abshape.agents.engine import model_arrays
    from abshape.agents.kernels import seed_state
    from abshape.envs.grid import grid_mdp
    from abshape.envs.maps import load_map
    from abshape.mdp import value_iteration

    mdp = grid_mdp(load_map("rooms8"), 0.05, SETTINGS["gamma"])
    phi = value_iteration(mdp).values
    ptr, cum, nxt, _, rew, term, init_cum, _ = model_arrays(mdp)
    with open(path, "wb") as f:
        for array in (np.array([mdp.n_states, mdp.n_actions, nxt.shape[0]]), ptr, cum,
                      nxt.astype(np.int64), rew, term.astype(np.uint8), init_cum, phi,
                      seed_state(0, 0)):
            f.write(np.ascontiguousarray(array).tobytes())
    return mdp.n_states, mdp.n_actions


def instructions(cmd: list[str], env: dict[str, str], at_start: bool) -> int:
    """Instructions the command executes, counted by callgrind: all of them (``at_start``), or
    only between the command's own two toggles of the collection."""
    done = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                           f"--collect-atstart={'yes' if at_start else 'no'}", *cmd], env=env,
                          capture_output=True, text=True, check=True)
    match = re.search(r"Collected\s*:\s*(\d+)", done.stderr)
    if match is None:
        raise RuntimeError(f"no instruction count in valgrind's output:\n{done.stderr[-2000:]}")
    return int(match.group(1))


def instruction_counts(path: str) -> dict[int, int]:
    """Instructions executed per address (self cost), from a ``--dump-instr=yes
    --dump-line=no`` callgrind file."""
    counts: dict[int, int] = {}
    pos, after_call = 0, False
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("calls="):
                after_call = True  # the next cost line is the call's inclusive cost
            if not line or line[0] not in "0123456789+-*":
                continue
            first, *cost = line.split()
            if first.startswith("0x"):
                pos = int(first, 16)
            elif first[0] in "+-":
                pos += int(first, 0) if first[1:].startswith("0x") else int(first)
            elif first != "*":
                pos = int(first)
            if after_call:
                after_call = False
            elif cost:
                counts[pos] = counts.get(pos, 0) + int(cost[0])
    return counts


def annotate(cmd: list[str], env: dict[str, str], code: str, steps: int) -> str:
    """The engine's kernel disassembled, each instruction with how often it ran per step.

    numba's code has no symbols valgrind can name, so the engine writes its kernel's bytes
    and address (``code``) and this joins them with callgrind's count per address.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "callgrind.out")
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        "--dump-instr=yes", "--dump-line=no", "--collect-atstart=no", *cmd],
                       env=env, capture_output=True, check=True)
        counts = instruction_counts(out)
        blob = Path(code).read_bytes()
        addr, body = int.from_bytes(blob[:8], "little"), os.path.join(tmp, "kernel.bin")
        Path(body).write_bytes(blob[8:])
        asm = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64",
                              f"--adjust-vma={addr:#x}", body], capture_output=True, text=True,
                             check=True).stdout
    inside = sum(c for a, c in counts.items() if addr <= a < addr + len(blob) - 8)
    lines = [f"# instructions per step over {steps} steps: {sum(counts.values()) / steps:.2f} "
             f"in the train_tabular call, {inside / steps:.2f} in the kernel; each line: "
             "executions per step, the instruction (those run at least 0.01 times per step)"]
    for line in asm.splitlines():
        match = re.match(r"\s*([0-9a-f]+):\s+(.*)", line)
        if match and counts.get(int(match.group(1), 16), 0) >= 0.01 * steps:
            lines.append(f"{counts[int(match.group(1), 16)] / steps:7.3f}  {match.group(2)}")
    return "\n".join(lines) + "\n"


def counted_env(cache: str, **extra: str) -> dict[str, str]:
    """The environment of a counted process: haswell for numba, its cache in ``cache``."""
    return dict(os.environ, PYTHONHASHSEED="0", NUMBA_CPU_NAME=CPU,
                NUMBA_CPU_FEATURES=CPU_FEATURES, NUMBA_CACHE_DIR=cache, **extra)


def shared_library(cc: str, folder: str, source: str, name: str) -> str:
    """Compile the C ``source`` into ``folder/name.so`` (a callgrind switch); its path."""
    c_file, library = os.path.join(folder, f"{name}.c"), os.path.join(folder, f"{name}.so")
    Path(c_file).write_text(source, encoding="utf-8")
    subprocess.run([cc, "-O2", "-shared", "-fPIC", c_file, "-o", library], check=True)
    return library


def perf_available() -> bool:
    if shutil.which("perf") is None:
        return False
    done = subprocess.run(["perf", "stat", "-x,", "-e", "instructions", "true"],
                          capture_output=True, text=True, check=False)
    return done.returncode == 0 and "not supported" not in done.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="the larger budget")
    ap.add_argument("--base-steps", type=int, default=100_000, help="the smaller budget")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--learner", choices=sorted(LEARNERS), default="active-passive",
                    help="the engine's learner (default active-passive, against the C copy; "
                         "delayed-q: the Delayed Q kernel alone, no C copy)")
    ap.add_argument("--annotate", metavar="FILE",
                    help="also write the engine's kernel, each instruction with its executions "
                         "per step at --steps (one more valgrind run; needs objdump)")
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        sys.exit("valgrind is not on PATH (apt-get install valgrind)")
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        sys.exit("no C compiler (cc or gcc) on PATH")
    cache = tempfile.mkdtemp(prefix="numba-haswell-")
    env = counted_env(cache)
    learner = LEARNERS[args.learner]
    with_c = args.learner == "active-passive"
    out: dict = {"cpu": CPU, "domain": "rooms8", "learner": learner["algorithm"],
                 "evaluation": False, "steps": args.steps, "base_steps": args.base_steps,
                 "load_before": os.getloadavg()[0], "perf_stat": perf_available()}
    s = SETTINGS
    with tempfile.TemporaryDirectory() as tmp:
        exe, model, tables = (os.path.join(tmp, n) for n in ("loop", "model", "q"))
        subprocess.run([cc, "-O3", f"-march={CPU}", "-ffp-contract=off",
                        str(HERE / "reference_loop.c"), "-o", exe], check=True)
        n_states, n_actions = model_file(Path(model))
        toggle = shared_library(cc, tmp, TOGGLE, "toggle")
        script = os.path.join(tmp, "engine.py")
        Path(script).write_text(ENGINE.format(**s, **learner), encoding="utf-8")
        t0 = time.perf_counter()  # compile the engine's kernels for CPU, outside valgrind
        subprocess.run([sys.executable, script, "1000", os.path.join(tmp, "q_engine.npy")],
                       env=env, check=True)
        out["engine_compile_s"] = round(time.perf_counter() - t0, 1)
        names = ("c", "engine") if with_c else ("engine",)
        counts: dict[str, dict[int, int]] = {name: {} for name in names}
        walls: dict[str, dict[int, float]] = {name: {} for name in names}
        for steps in (args.base_steps, args.steps):
            c_cmd = [exe, model, tables, str(steps), str(s["time_limit"]), str(s["gamma"]),
                     str(s["alpha_start"]), str(s["alpha_end"]), str(s["epsilon_start"]),
                     str(s["epsilon_end"])]
            e_cmd = [sys.executable, script, str(steps), os.path.join(tmp, "q_engine.npy"),
                     toggle]
            for name, cmd in (("c", c_cmd), ("engine", e_cmd)):
                if name in counts:
                    t0 = time.perf_counter()
                    counts[name][steps] = instructions(cmd, env, at_start=name == "c")
                    walls[name][steps] = time.perf_counter() - t0
            q_engine = np.load(os.path.join(tmp, "q_engine.npy"))
            if with_c:
                q_c = np.fromfile(tables).reshape(2, n_states, n_actions)
                out[f"tables_equal_at_{steps}"] = bool(np.array_equal(q_c, q_engine))
            else:  # what the run learnt, to tell a changed kernel's results from the old ones
                out[f"tables_sha256_at_{steps}"] = hashlib.sha256(q_engine.tobytes()).hexdigest()
        if args.annotate:
            code = os.path.join(tmp, "kernel.code")
            Path(args.annotate).write_text(annotate(
                [*e_cmd, code], env, code, args.steps), encoding="utf-8")
            out["annotated"] = args.annotate
    steps = args.steps - args.base_steps
    for name in names:
        out[f"{name}_instructions"] = {str(k): v for k, v in counts[name].items()}
        out[f"{name}_instructions_per_step"] = round(
            (counts[name][args.steps] - counts[name][args.base_steps]) / steps, 2)
        out[f"{name}_valgrind_wall_s"] = {str(k): round(v, 1) for k, v in walls[name].items()}
    if with_c:
        out["engine_over_c_instructions"] = round(
            out["engine_instructions_per_step"] / out["c_instructions_per_step"], 3)
    out["load_after"] = os.getloadavg()[0]
    shutil.rmtree(cache, ignore_errors=True)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")


if __name__ == "__main__":
    main()
