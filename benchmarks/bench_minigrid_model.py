"""Model building speed of :func:`abshape.envs.minigrid.minigrid_model`: states per second.

Prints JSON: per env id (layout seed 0) the state count, the search's wall seconds and the
whole call's CPU seconds (best of ``--repeat`` each), and states per CPU-second (the CPU time
is steadier than the wall time on a shared machine). Run before and after a change to the
search, e.g. ``PYTHONPATH=src python benchmarks/bench_minigrid_model.py``; timings depend on the
machine and its load, so compare runs made side by side.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import minigrid

from abshape.envs.minigrid import minigrid_model

IDS = ("MiniGrid-DoorKey-8x8-v0", "MiniGrid-MultiRoom-N6-v0", "MiniGrid-FourRooms-v0")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ids", nargs="*", default=list(IDS))
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    out: dict[str, object] = {"minigrid": minigrid.__version__,
                              "python": platform.python_version(), "envs": {}}
    for env_id in args.ids:
        best = cpu = float("inf")
        n = 0
        for _ in range(args.repeat):
            t0 = time.process_time()
            m = minigrid_model(env_id, layout_seed=0, gamma=0.99)
            cpu = min(cpu, time.process_time() - t0)
            best = min(best, m.enumerate_s)
            n = m.mdp.n_states
        out["envs"][env_id] = {"n_states": n, "enumerate_s": round(best, 4),  # type: ignore[index]
                               "states_per_s": round(n / best), "cpu_s": round(cpu, 4),
                               "states_per_cpu_s": round(n / cpu)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
