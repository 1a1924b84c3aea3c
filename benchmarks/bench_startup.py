"""Where users wait: CLI start-up and a warm ``abshape reproduce all`` (issue 24).

For each command: the best and median wall time of ``--repeat`` fresh processes, and, a measure
the machine's load cannot move, the heavy modules (scipy, numba, torch, gymnasium, minigrid,
matplotlib) the command has imported when it returns. ``--reproduce-out DIR`` also times
``abshape reproduce all --out DIR`` (DIR must hold a finished sweep: all runs trained, so the
command trains nothing) and reports its ``timing.json``.

The abshape imported is the one on ``sys.path``: run it with ``PYTHONPATH=OTHER/src`` to
measure another checkout on the same machine, in alternating rounds (``--rounds``).

    python benchmarks/bench_startup.py --json
    python benchmarks/bench_startup.py --reproduce-out results --repeat 3 --json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HEAVY = ("scipy", "numba", "torch", "gymnasium", "minigrid", "matplotlib")
COMMANDS = (["--help"], ["maps"], ["maps", "--json"], ["solve", "rooms8", "--json"])

PROBE = """
import contextlib, io, json, sys
from abshape.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main({argv!r})
    except SystemExit:
        pass
print(json.dumps([len(sys.modules),
                  sorted({{m.split('.')[0] for m in sys.modules}} & {heavy!r})]))
"""


def abshape_command() -> list[str]:
    exe = shutil.which("abshape", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "abshape.cli"]


def wall(cmd: list[str], repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - t0)
    return times


def imported(argv: list[str]) -> dict:
    """The modules a command has imported when it returns: how many, and which heavy ones."""
    code = PROBE.format(argv=argv, heavy=set(HEAVY))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    count, heavy = json.loads(done.stdout.strip().splitlines()[-1])
    return {"modules_imported": count, "heavy_modules": heavy}


def stats(times: list[float]) -> dict:
    return {"best_s": round(min(times), 4), "median_s": round(statistics.median(times), 4),
            "all_s": [round(t, 4) for t in times]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10, help="processes per command and round")
    ap.add_argument("--rounds", type=int, default=1, help="rounds (alternate checkouts here)")
    ap.add_argument("--reproduce-out", default=None, help="a finished sweep's folder")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import abshape

    base = abshape_command()
    out: dict = {"abshape": abshape.__file__, "load_before": os.getloadavg()[0],
                 "commands": {}}
    for argv in COMMANDS:
        times = [t for _ in range(args.rounds) for t in wall(base + argv, args.repeat)]
        out["commands"][" ".join(argv)] = {**stats(times), **imported(argv)}
    if args.reproduce_out:
        folder = Path(args.reproduce_out)
        cmd = [*base, "reproduce", "all", "--out", str(folder)]
        times = wall(cmd, args.repeat * args.rounds)
        timing = json.loads((folder / "timing.json").read_text())
        out["reproduce_all_warm"] = {**stats(times), "timing_json": timing}
    out["load_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(out))
    else:
        for name, row in out["commands"].items():
            print(f"abshape {name:22s} best {row['best_s']:.3f} s  median {row['median_s']:.3f} s"
                  f"  modules {row['modules_imported']:4d}, heavy: "
                  f"{', '.join(row['heavy_modules']) or 'none'}")
        if "reproduce_all_warm" in out:
            row = out["reproduce_all_warm"]
            print(f"reproduce all (warm)        best {row['best_s']:.3f} s  median "
                  f"{row['median_s']:.3f} s")
        print(f"load average {out['load_before']:.1f} -> {out['load_after']:.1f}")


if __name__ == "__main__":
    main()
