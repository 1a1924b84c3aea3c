"""tools/compare_runs.py: the before/after check of a refactor, on hand-made run files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

TOOL = Path(__file__).resolve().parents[1] / "tools" / "compare_runs.py"


def _run_file(folder: Path, result: dict, curve: list[float]) -> None:
    folder.mkdir(parents=True)
    meta = json.dumps({"key": "k", "result": result})
    np.savez(folder / "seed-0000.npz", curve=np.asarray(curve), experiment_meta=np.asarray(meta))


def _compare(base: Path, new: Path) -> tuple[int, str]:
    p = subprocess.run([sys.executable, str(TOOL), str(base), str(new)], capture_output=True,
                       text=True, check=False)
    return p.returncode, p.stdout.strip().splitlines()[-1]


def test_added_nested_keys_are_additions_and_changed_values_are_not(tmp_path):
    base = {"success": [0.5, 1.0], "wall_s": 1.0}
    _run_file(tmp_path / "a" / "r", base, [0.5, 1.0])
    _run_file(tmp_path / "b" / "r", {**base, "wall_s": 2.0, "checks": {"learnt": [True]}},
              [0.5, 1.0])
    _run_file(tmp_path / "c" / "r", {**base, "success": [0.5, 0.9]}, [0.5, 1.0])
    _run_file(tmp_path / "d" / "r", {"wall_s": 1.0}, [0.5, 1.0])
    rc, line = _compare(tmp_path / "a", tmp_path / "b")
    assert rc == 0 and line == "1 of 1 equal (only in the new files: metadata result.checks)"
    assert _compare(tmp_path / "a", tmp_path / "c") == (1, "0 of 1 equal")
    assert _compare(tmp_path / "a", tmp_path / "d") == (1, "0 of 1 equal")  # a key went missing


def test_paths_under_the_compared_folder_compare_relative_to_it(tmp_path):
    def spec(root: Path, name: str) -> str:  # a DQN run's spec names its checkpoint's path
        return json.dumps({"run": {"checkpoint": str(root.resolve() / "r" / name)}})

    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    _run_file(a / "r", {"spec": spec(a, "seed0_ckpt")}, [1.0])
    _run_file(b / "r", {"spec": spec(b, "seed0_ckpt")}, [1.0])
    _run_file(c / "r", {"spec": spec(c, "seed1_ckpt")}, [1.0])
    assert _compare(a, b) == (0, "1 of 1 equal")
    assert _compare(a, c) == (1, "0 of 1 equal")  # another file under the folder
