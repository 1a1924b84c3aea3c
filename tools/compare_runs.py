"""Compare two results folders run for run: the before/after check of a refactor.

Usage::

    python tools/compare_runs.py BASE NEW

Every ``*.npz`` run file and ``summary.json`` under ``BASE`` must have its twin under ``NEW``:

- a run file: every array of the baseline's, with the same dtype, shape and values (NaN equal
  to NaN), and every key of its ``experiment_meta`` with the same value; arrays and metadata
  keys only the new file has (at any depth of the metadata's dicts) are additions, listed at
  the end;
- a ``summary.json``: equal as JSON, in the same top-level key order.

Timing is left out: ``wall_s`` and ``steps_per_s`` (a RunResult's ``meta`` array, a DQN run's
arrays, a curve summary's lists), the scaling runs' ``level_wall_s``, ``run_wall_s`` and
``setup_s``, the envs and minigrid runs' ``eval_s``, ``train_s`` and ``potential_s`` (also
inside a run file's metadata, its ``result``), the scaling summary's ``run_wall_s_total``,
``train_wall_s`` and load averages, envs' ``total_wall_s``, a summary's ``timing``, and its
``plot`` (``plots``) paths (they name the folder). Paths inside a run file's metadata that
name its folder (a DQN run's checkpoint, ``BASE/fig6/runs/dqn_seed0_ckpt``) compare relative to
it: ``BASE`` in the baseline's metadata reads as ``NEW``.
Prints ``N of M equal`` and exits 1 unless all are.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

TIMING = {"wall_s", "steps_per_s", "level_wall_s", "run_wall_s", "setup_s", "eval_s", "train_s",
          "potential_s",
          "run_wall_s_total", "train_wall_s", "total_wall_s", "load_before", "load_after"}
META = "experiment_meta"


def _load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _strip(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TIMING}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _covers(base: Any, new: Any, where: str, added: set[str]) -> bool:
    """Whether ``new`` holds ``base``: equal, but for dict keys only ``new`` has (additions)."""
    if isinstance(base, dict) and isinstance(new, dict):
        added.update(f"{where}.{k}" for k in set(new) - set(base))
        return all(k in new and _covers(v, new[k], f"{where}.{k}", added)
                   for k, v in base.items())
    return bool(base == new)


def compare_run(a: dict[str, np.ndarray], b: dict[str, np.ndarray], added: set[str],
                folders: tuple[str, str] = ("", "")) -> list[str]:
    """What differs between run files ``a`` (baseline) and ``b``; additions go to ``added``.

    ``folders``: the baseline's and the new results folder; the first, in ``a``'s metadata,
    reads as the second (paths under the folder compare relative to it).
    """
    problems = []
    text_a = str(a.pop(META, "{}"))
    if folders[0]:
        text_a = text_a.replace(folders[0], folders[1])
    meta_a = json.loads(text_a)
    meta_b = json.loads(str(b.pop(META, "{}")))
    problems += [f"metadata {k}: {v!r} vs {meta_b.get(k)!r}" for k, v in meta_a.items()
                 if not _covers(_strip(v), _strip(meta_b.get(k)), f"metadata {k}", added)]
    if set(a) - set(b):
        problems.append(f"arrays missing {sorted(set(a) - set(b))}")
    added.update(f"array {k}" for k in set(b) - set(a))
    added.update(f"metadata {k}" for k in set(meta_b) - set(meta_a))
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        if k == "meta" and x.dtype.kind == "U":  # a RunResult's JSON metadata, with timing
            if _strip(json.loads(str(x))) != _strip(json.loads(str(y))):
                problems.append("meta array")
        elif x.dtype != y.dtype or x.shape != y.shape:
            problems.append(f"array {k}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
        elif k not in TIMING and not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            problems.append(f"array {k}: values")
    return problems


def compare_summary(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """What differs between two ``summary.json`` objects, timing and plot paths apart."""
    for d in (a, b):
        d.pop("timing", None)
        d.pop("plot", None)
        d.pop("plots", None)  # envs' plot paths: they name the folder too
    if _strip(a) != _strip(b):
        keys = [k for k in a if _strip(a.get(k)) != _strip(b.get(k))]
        return [f"summary keys differ: {keys}"]
    return [] if list(a) == list(b) else [f"key order {list(a)} vs {list(b)}"]


def main(base: str, new: str) -> int:
    """Compare the folders; print each difference and ``N of M equal``."""
    root_a, root_b = Path(base), Path(new)
    files = [p.relative_to(root_a) for p in sorted(root_a.rglob("*.npz"))]
    files += [p.relative_to(root_a) for p in sorted(root_a.rglob("summary.json"))]
    added: set[str] = set()
    equal = 0
    for rel in files:
        if not (root_b / rel).exists():
            print(f"MISSING {rel}")
            continue
        if rel.suffix == ".npz":
            problems = compare_run(_load(root_a / rel), _load(root_b / rel), added,
                                   (str(root_a.resolve()), str(root_b.resolve())))
        else:
            problems = compare_summary(json.loads((root_a / rel).read_text()),
                                       json.loads((root_b / rel).read_text()))
        if problems:
            print(f"DIFF {rel}: {'; '.join(problems)}")
        else:
            equal += 1
    extra = f" (only in the new files: {', '.join(sorted(added))})" if added else ""
    print(f"{equal} of {len(files)} equal{extra}")
    return 0 if equal == len(files) else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
