"""Every registered id passes Gymnasium's checker, is reproducible and carries its time limit."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import abshape.envs  # noqa: F401  (registers the ids)
from abshape.envs.maps import ABSTRACT_TIME_LIMIT, TIME_LIMITS
from abshape.envs.office import OFFICE_TIME_LIMITS
from abshape.envs.registration import ENV_SPECS, register_envs

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "guide.md"

IDS = sorted(ENV_SPECS)
LIMITS = {"abshape/Rooms4-v0": 50, "abshape/Rooms8-v0": 100, "abshape/Rooms4Abstract-v0": 30,
          "abshape/Rooms8Abstract-v0": 30, "abshape/Rooms8AbstractB-v0": 30,
          "abshape/Rooms8AbstractC-v0": 30, "abshape/OfficeRooms-v0": 30,
          "abshape/OfficeGrid-v0": 70, "abshape/OfficeRobot-v0": 200}


def test_ids_and_limits():
    assert set(IDS) == set(LIMITS)
    for env_id, limit in LIMITS.items():
        assert gym.spec(env_id).max_episode_steps == limit
    assert register_envs() == tuple(ENV_SPECS)  # idempotent


def test_limits_agree_with_the_domain_modules():
    """The registration table writes its limits out (so as not to import scipy): same values."""
    for name, limit in TIME_LIMITS.items():
        assert gym.spec(f"abshape/{name.capitalize()}-v0").max_episode_steps == limit
        assert gym.spec(f"abshape/{name.capitalize()}Abstract-v0").max_episode_steps == (
            ABSTRACT_TIME_LIMIT)
    for level, limit in OFFICE_TIME_LIMITS.items():
        assert gym.spec(f"abshape/Office{level.capitalize()}-v0").max_episode_steps == limit


def _python(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_import_abshape_registers_cheaply():
    """A fresh interpreter: `import abshape` alone makes the ids available to gym.make, and
    imports none of the env modules nor numba, scipy or matplotlib (until an env is made)."""
    out = _python(
        "import sys, abshape, gymnasium as gym\n"
        "heavy = [m for m in ('numba', 'scipy', 'matplotlib', 'abshape.envs')\n"
        "         if m in sys.modules]\n"
        "env = gym.make('abshape/Rooms8-v0')\n"
        "print(heavy, env.spec.max_episode_steps, env.unwrapped.grid.n_cells)\n"
    )
    assert out.split() == ["[]", "100", "144"]


def test_module_colon_id_form_needs_no_import():
    out = _python("import gymnasium as gym\n"
                  "print(gym.make('abshape:abshape/Rooms4Abstract-v0').spec.max_episode_steps)")
    assert out.strip() == "30"


def _fmt_kwargs(kwargs: dict) -> str:
    return f"`{', '.join(f'{k}={v!r}' for k, v in kwargs.items())}`" if kwargs else ""


def test_guide_table_equals_the_registry():
    """docs/guide.md lists every abshape id with its entry point, defaults and time limit."""
    text = GUIDE.read_text(encoding="utf-8")
    table = text.split("<!-- env-table: begin -->")[1].split("<!-- env-table: end -->")[0]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in table.strip().splitlines()[2:]]
    assert all(len(r) == 5 for r in rows), rows
    listed = {re.fullmatch(r"`(.+)`", r[0]).group(1): r for r in rows}  # type: ignore[union-attr]
    registered = sorted(i for i in gym.registry if i.startswith("abshape/"))
    assert sorted(listed) == registered == IDS
    for env_id, (_, entry, defaults, limit, what) in listed.items():
        spec = gym.spec(env_id)
        assert entry == f"`{spec.entry_point}`"
        assert defaults == _fmt_kwargs(spec.kwargs)
        assert int(limit) == spec.max_episode_steps
        assert what


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    """Gymnasium's checker on the raw env (as it recommends), with its warnings as errors."""
    for mode in (None, *gym.spec(env_id).make().metadata["render_modes"]):
        env = gym.make(env_id, render_mode=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id):
    def rollout(seed: int) -> list:
        env = gym.make(env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [("reset", np.asarray(obs).tolist())]
        for _ in range(400):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append((np.asarray(obs).tolist(), r, term, trunc))
            if term or trunc:
                out.append(("reset", np.asarray(env.reset()[0]).tolist()))
        return out

    a, b = rollout(42), rollout(42)
    assert a == b
    assert a != rollout(43)


@pytest.mark.parametrize("env_id", IDS)
def test_time_limit_truncates(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    # action 0 / "go region 0" never reaches the goal from the start of these maps quickly;
    # whatever happens, an episode ends by the limit and truncation is reported apart.
    t = 0
    for t in range(1, LIMITS[env_id] + 1):  # noqa: B007
        _, _, term, trunc, _ = env.step(0)
        if term:
            assert not trunc
            return
    assert trunc and t == LIMITS[env_id]


@pytest.mark.parametrize("env_id", IDS)
def test_render_modes(env_id):
    kinds = {"ansi": str, "rgb_array": np.ndarray}
    modes = gym.spec(env_id).make().metadata["render_modes"]
    assert modes and set(modes) <= set(kinds)
    for mode in modes:
        kind = kinds[mode]
        env = gym.make(env_id, render_mode=mode)
        env.reset(seed=0)
        assert isinstance(env.render(), kind)
