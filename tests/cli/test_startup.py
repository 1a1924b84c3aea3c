"""The CLI starts without the heavy dependencies: counted in sys.modules, not timed.

Each check runs in a fresh interpreter (the test process has long imported everything).
``abshape --help`` and ``abshape maps`` are the commands users run first; neither needs scipy,
numba, torch, Gymnasium, MiniGrid or matplotlib, which cost 0.2-0.4 s each to import.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

HEAVY = ("scipy", "numba", "torch", "gymnasium", "minigrid", "matplotlib")


def _loaded_after(code: str) -> list[str]:
    """The heavy top-level modules in sys.modules after running ``code`` in a fresh python."""
    probe = (f"{code}\nimport json, sys\nloaded = {{m.split('.')[0] for m in sys.modules}}\n"
             f"print(json.dumps(sorted(loaded & {set(HEAVY)!r})))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_probe_sees_a_heavy_import():
    """The check can fail: importing an env module does load Gymnasium and scipy."""
    assert {"gymnasium", "scipy"} <= set(_loaded_after("import abshape.envs.grid"))


@pytest.mark.parametrize("code", [
    "import abshape",
    "import abshape.cli",
    "import abshape.core, abshape.envs, abshape.envs.maps, abshape.experiments.experiment_config",
    "import runpy, sys\nsys.argv = ['abshape', '--version']\n"
    "try:\n    runpy.run_module('abshape.cli', run_name='__main__')\nexcept SystemExit:\n    pass",
    "from abshape.cli import build_parser\nbuild_parser().parse_args(['maps', '--json'])",
    "from abshape.cli import build_parser\n"
    "try:\n    build_parser().parse_args(['--help'])\nexcept SystemExit:\n    pass",
    "from abshape.cli import main\nmain(['maps'])",
    "from abshape.cli import main\nmain(['maps', '--json'])",
    "from abshape.cli import main\nmain(['config', 'list'])",
])
def test_cli_start_imports_nothing_heavy(code):
    assert _loaded_after(code) == []


def test_import_abshape_still_registers_the_ids_when_gymnasium_loads():
    """The ids come with Gymnasium's import, in either order of the two imports."""
    for code in ("import abshape\nimport gymnasium as gym",
                 "import gymnasium as gym\nimport abshape",
                 "import abshape\nfrom gymnasium.spaces import Discrete\nimport gymnasium as gym"):
        probe = (f"{code}\nprint('abshape/Rooms8-v0' in gym.registry, "
                 "gym.make('abshape/Rooms8-v0').spec.max_episode_steps)")
        done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                              timeout=120, check=False)
        assert done.returncode == 0, done.stderr
        assert done.stdout.split() == ["True", "100"], code


@pytest.mark.parametrize("package", ["abshape.envs", "abshape.agents"])
def test_every_public_name_of_a_lazy_package_resolves(package):
    """The package imports its names on first use: each of ``__all__`` is its module's."""
    pkg = importlib.import_module(package)
    table = {name: module for module, names in pkg._MODULES.items() for name in names}
    assert sorted(table) == sorted(pkg.__all__)
    for name, module in table.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(module), name)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = pkg.nope
