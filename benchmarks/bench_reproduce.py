"""``abshape reproduce all`` on a fresh folder, and its summaries-and-plots stage alone (issue 24).

Two measurements, in alternating rounds (the machine is shared: report the best and the median):

- ``stage``: the runs of a finished sweep (``--source``) are copied into a new folder, then the
  summaries and plots of every figure are made there (``reproduce._summarize_and_plot``) with
  each plot worker count of ``--workers`` (1 is the serial loop). Its wall time and this
  process's CPU time (the pool's workers excluded) are reported.
- ``fresh`` (with ``--fresh``): the whole command, ``abshape reproduce all --out NEW``, trains
  all 220 runs, writes every summary, plot and the report; its wall time and ``timing.json``.

The abshape imported is the one on ``sys.path`` (``PYTHONPATH=CHECKOUT/src``).

    python benchmarks/bench_reproduce.py --source results --workers 1 2 --rounds 2 --json
    python benchmarks/bench_reproduce.py --source results --fresh --rounds 2 --json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FIGURES = ("fig3a", "fig3b", "fig4a", "fig4b", "fig7", "hierarchy", "truncation")


def stage(source: Path, workers: int) -> dict[str, float]:
    """Summaries and plots of every figure in a new folder holding ``source``'s runs."""
    from abshape.experiments import reproduce
    from abshape.experiments.experiment_config import load_config

    configs = [load_config(name) for name in FIGURES]
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(tmp)
        for name in FIGURES:
            shutil.copytree(source / name / "runs", out / name / "runs")
            shutil.copy2(source / name / "config.json", out / name / "config.json")
        wall, cpu = time.perf_counter(), time.process_time()
        reproduce._summarize_and_plot(configs, out, None, {"summaries": 0, "plots": 0},
                                      workers)
        return {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}


def fresh() -> dict[str, object]:
    """``abshape reproduce all`` into a new folder: wall time and ``timing.json``."""
    exe = shutil.which("abshape", path=str(Path(sys.executable).parent))
    cmd = [exe] if exe else [sys.executable, "-m", "abshape.cli"]
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(tmp) / "all"
        t0 = time.perf_counter()
        subprocess.run([*cmd, "reproduce", "all", "--out", str(out)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "timing_json": json.loads((out / "timing.json").read_text())}


def _stats(values: list[float]) -> dict[str, float]:
    return {"best": round(min(values), 3), "median": round(statistics.median(values), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", required=True, help="a finished `reproduce all` folder")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--fresh", action="store_true", help="also time the whole command")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import abshape

    source = Path(args.source)
    rows: dict[str, list[dict[str, float]]] = {str(w): [] for w in args.workers}
    fresh_rows: list[dict[str, object]] = []
    load_before = os.getloadavg()[0]
    for _ in range(args.rounds):
        for w in args.workers:
            rows[str(w)].append(stage(source, w))
        if args.fresh:
            fresh_rows.append(fresh())
    out: dict[str, object] = {
        "abshape": abshape.__file__, "load_before": load_before,
        "stage": {w: {"wall_s": _stats([r["wall_s"] for r in rs]),
                      "cpu_s_this_process": _stats([r["cpu_s"] for r in rs])}
                  for w, rs in rows.items()},
        "load_after": os.getloadavg()[0]}
    if fresh_rows:
        out["fresh"] = {"wall_s": _stats([float(r["wall_s"]) for r in fresh_rows]),  # type: ignore[arg-type]
                        "timing_json": fresh_rows}
    if args.json:
        print(json.dumps(out))
    else:
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
