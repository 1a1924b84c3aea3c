"""The examples run and say what they should."""

import runpy
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_quickstart_reaches_the_optimum_on_the_custom_map(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["quickstart.py"])
    runpy.run_path(str(EXAMPLES / "quickstart.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    optimum = float(out[0].rsplit(" ", 1)[1])
    shaped = [float(x) for x in out[1].split(":")[1].split()]
    assert len(shaped) == 5 and max(shaped) <= 1.05 * optimum
