"""Model building speed of :func:`abshape.envs.minigrid.minigrid_model`: states per second.

Prints JSON: per env id (layout seed 0) the state count, the search's wall seconds and the
whole call's CPU seconds (best of ``--repeat`` each), and states per CPU-second (the CPU time
is steadier than the wall time on a shared machine). Run before and after a change to the
search, e.g. ``PYTHONPATH=src python benchmarks/bench_minigrid_model.py``; timings depend on the
machine and its load, so compare runs made side by side. ``--workers N`` searches over ``N``
processes (``minigrid_model(workers=N)``): the CPU seconds are then the main process's and its
workers' (``workers_cpu_s``, counted once they have ended), and the states the same.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import time

import minigrid

from abshape.envs.minigrid import minigrid_model

IDS = ("MiniGrid-DoorKey-8x8-v0", "MiniGrid-MultiRoom-N6-v0", "MiniGrid-FourRooms-v0")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ids", nargs="*", default=list(IDS))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--workers", type=int, default=1)
    args = p.parse_args()
    out: dict[str, object] = {"minigrid": minigrid.__version__,
                              "python": platform.python_version(), "workers": args.workers,
                              "envs": {}}
    for env_id in args.ids:
        best = cpu = main = float("inf")
        n = 0
        for _ in range(args.repeat):
            t0, k0 = time.process_time(), _children_cpu()
            m = minigrid_model(env_id, layout_seed=0, gamma=0.99, workers=args.workers)
            t1 = time.process_time() - t0
            if t1 + _children_cpu() - k0 < cpu:
                cpu, main = t1 + _children_cpu() - k0, t1
            best = min(best, m.enumerate_s)
            n = m.mdp.n_states
        out["envs"][env_id] = {"n_states": n, "enumerate_s": round(best, 4),  # type: ignore[index]
                               "states_per_s": round(n / best), "cpu_s": round(cpu, 4),
                               "states_per_cpu_s": round(n / cpu),
                               "workers_cpu_s": round(cpu - main, 4)}
    print(json.dumps(out, indent=1))


def _children_cpu() -> float:
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return kids.ru_utime + kids.ru_stime


if __name__ == "__main__":
    main()
