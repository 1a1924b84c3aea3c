"""tools/minigrid_table.py --rows: rows saved by separate one-id runs merged into the doc's table.

Independent expectation: a table written by hand, two rows saved as ``--json`` writes them (one
built, one stopped at its CPU cap); after ``--rows ... --update NOTE`` the two rows are the
saved ones, the third is kept as it was, and the count of ids that build is recounted by hand.
"""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.util import find_spec
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(find_spec("minigrid") is None, reason="minigrid is not installed")

TOOL = Path(__file__).resolve().parents[2] / "tools" / "minigrid_table.py"

DOC = """# t

<!-- minigrid-table:start -->
1 of 3 MiniGrid ids build an exact model (old head).

| id | model | states | s | abstraction (blocks) | ours | Q |
|---|---|---:|---:|---|---:|---:|
| MiniGrid-A-v0 | no: more than 10 reachable states | | 20 | | | |
| MiniGrid-B-v0 | yes | 5 | 1.0 | rooms (1) | 1.0 | 1.0 |
| MiniGrid-C-v0 | no: more than 7 reachable states | | 20 | | | |
<!-- minigrid-table:end -->

after
"""


def test_rows_of_separate_runs_replace_only_their_ids(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(DOC, encoding="utf-8")
    built = {"env": "MiniGrid-A-v0", "model": True, "states": 602688, "seconds": 28.02,
             "abstraction": "objects", "blocks": 42}
    stopped = {"env": "MiniGrid-C-v0", "model": False, "seconds": 300,
               "reason": "more than 9,000 reachable states: not built within the table's 300 "
                         "CPU-seconds"}
    files = []
    for i, row in enumerate((built, stopped)):
        files.append(tmp_path / f"{i}.json")
        files[-1].write_text(json.dumps([row]), encoding="utf-8")
    done = subprocess.run([sys.executable, str(TOOL), "--cpu", "300", "--memory-gib", "8",
                           "--max-states", "1000", "--doc", str(doc), "--update", "Kept: old.",
                           "--rows", *map(str, files)],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    text = doc.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[3].startswith("2 of 3 MiniGrid ids build an exact model. The rows of the 2 ids "
                               "regenerated here (layout seed 0, at most 1,000 states, 300 "
                               "CPU-seconds and 8.0 GiB each")
    assert lines[3].endswith(" Kept: old.")
    rows = [x for x in lines if x.startswith("| MiniGrid-")]
    assert rows == [
        "| MiniGrid-A-v0 | yes | 602,688 | 28.02 | objects (42) | - | - |",
        "| MiniGrid-B-v0 | yes | 5 | 1.0 | rooms (1) | 1.0 | 1.0 |",
        "| MiniGrid-C-v0 | no: more than 9,000 reachable states: not built within the table's "
        "300 CPU-seconds | | 300 | | | |",
    ]
    assert text.endswith("<!-- minigrid-table:end -->\n\nafter\n")


def test_a_child_stopped_after_its_model_keeps_the_models_row(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A child stopped after the model (a model-only run here, then the row read back from the
    ``built`` line alone): the states are the model's (DoorKey-5x5, layout seed 0: 270)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("minigrid_table", TOOL)
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "rows.json"
    done = subprocess.run([sys.executable, str(TOOL), "--ids", "MiniGrid-DoorKey-5x5-v0",
                           "--model-only", "--workers", "2", "--cpu", "60", "--json", str(out),
                           "--doc", str(tmp_path / "none.md")],
                          capture_output=True, text=True, check=False)
    rows = json.loads(out.read_text(encoding="utf-8"))
    assert [(r["env"], r["model"], r["states"]) for r in rows] == [
        ("MiniGrid-DoorKey-5x5-v0", True, 270)]
    assert "abstraction" not in rows[0], done.stderr

    class Stopped:
        stdout = ""
        stderr = '{"progress": [1, 0, 0.0, 9, 9]}\n{"built": ' + json.dumps(rows[0]) + "}\n"
        returncode = -9

    import argparse

    args = argparse.Namespace(steps=0, seeds=1, max_states=9, memory_gib=1.0,
                              train_max_states=1, cpu=5, workers=1, model_only=False,
                              timeout=60)
    monkeypatch.setattr(tool.subprocess, "run", lambda *a, **k: Stopped())
    row = tool._child("MiniGrid-DoorKey-5x5-v0", args)
    assert row["model"] is True and row["states"] == 270
    assert row["abstraction_error"].startswith("stopped after the model (exit -9")
