"""Value iteration on generated grids from 1e4 to 1e6 cells (Issue 2: 1M cells in <= 10 s).

Maps: ``tiled_rooms_map(n, n, 9)`` (n x n rooms of 9x9 cells joined by one-cell doors, goal the
bottom-right room, start top-left) and, at the largest size, an open 1000x1000 grid with the goal
in the far corner. γ 0.95, fail 0.05, tolerance 1e-10, Gauss-Seidel sweeps (the default).

Prints one JSON object with ``--json``; otherwise a table. Timings are wall-clock on a shared
machine: the load average is reported next to them.

    python benchmarks/bench_vi.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from abshape.envs.grid import grid_mdp
from abshape.envs.maps import GridMap, tiled_rooms_map
from abshape.mdp import value_iteration

GAMMA, FAIL, TOL = 0.95, 0.05, 1e-10
TILED = (11, 19, 35, 61, 111)  # about 1e4, 3e4, 1e5, 3e5, 1e6 cells


def open_grid(side: int) -> GridMap:
    inner = ["." * side] * side
    inner[-1] = "." * (side - 1) + "G"
    rows = ["#" * (side + 2)] + [f"#{r}#" for r in inner] + ["#" * (side + 2)]
    return GridMap(f"open_{side}", tuple(rows), (1, 1), ("G",))


def measure(make_map, repeat: int) -> dict:
    t0 = time.perf_counter()
    grid = make_map()
    map_s = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    mdp = grid_mdp(grid, FAIL, GAMMA)
    mdp_s, mdp_cpu = time.perf_counter() - t0, time.process_time() - c0
    solve, solve_cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        sol = value_iteration(mdp, tol=TOL)
        solve.append(time.perf_counter() - t0)
        solve_cpu.append(time.process_time() - c0)
    return {
        "map": grid.name,
        "cells": grid.n_cells,
        "transitions": mdp.nnz,
        "map_build_s": round(map_s, 4),
        "mdp_build_s": round(mdp_s, 4),
        "build_s": round(map_s + mdp_s, 4),
        "solve_s": round(min(solve), 4),
        "solve_s_all": [round(s, 4) for s in solve],
        "mdp_build_cpu_s": round(mdp_cpu, 4),
        "solve_cpu_s": round(min(solve_cpu), 4),
        "sweeps": sol.iterations,
        "residual": sol.residual,
        "v_start": float(sol.values[mdp.start_state()]),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeat", type=int, default=1, help="solves per size (min is kept)")
    parser.add_argument("--max-rooms", type=int, default=TILED[-1],
                        help="largest n of the n x n tiled map (111: about 1M cells)")
    parser.add_argument("--no-open", action="store_true", help="skip the open 1000x1000 grid")
    args = parser.parse_args()

    # Compile (or load from numba's cache) before timing anything.
    t0 = time.perf_counter()
    value_iteration(grid_mdp(tiled_rooms_map(2, 2, 3), FAIL, GAMMA))
    warmup_s = time.perf_counter() - t0

    sizes = [n for n in TILED if n <= args.max_rooms]
    runs = [measure(lambda n=n: tiled_rooms_map(n, n, 9), args.repeat) for n in sizes]
    if not args.no_open:
        runs.append(measure(lambda: open_grid(1000), args.repeat))
    report = {
        "benchmark": "value_iteration",
        "gamma": GAMMA,
        "fail_prob": FAIL,
        "tol": TOL,
        "method": "gauss_seidel",
        "warmup_s": round(warmup_s, 3),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "note": "wall-clock (*_s) and process CPU (*_cpu_s) seconds on a shared machine; "
                "see load_avg_1min per run",
        "runs": runs,
    }
    if args.json:
        print(json.dumps(report))
        return
    print(f"{'map':>16} {'cells':>9} {'build s':>8} {'solve s':>8} {'sweeps':>7} {'load':>5}")
    for r in runs:
        print(f"{r['map']:>16} {r['cells']:>9} {r['build_s']:>8.3f} {r['solve_s']:>8.3f} "
              f"{r['sweeps']:>7} {r['load_avg_1min']:>5}")


if __name__ == "__main__":
    main()
