"""The wall around third-party envs: one line for their errors and hangs, bounds before make.

Each case is a real env call that fails inside Gymnasium or MiniGrid (checked: the raw call
raises the third-party error), and the expectation is that abshape's command prints one
``AbshapeError`` line naming the env, the kwargs and the error.
"""

from __future__ import annotations

import json
import signal
import time

import gymnasium as gym
import pytest

from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs.wall import GENERATOR_TIMEOUT_S, check_minigrid_args, env_wall, error_text

TOY_TEXT = [  # (id, kwargs, the third-party error)
    ("FrozenLake-v1", {"map_name": "9x9"}, KeyError),
    ("Taxi-v4", {"render_mode": 3}, AttributeError),
]
MINIGRID = [
    ("MiniGrid-DoorKey-8x8-v0", {"size": 2}, AssertionError),
    ("MiniGrid-Empty-5x5-v0", {"size": -1}, AssertionError),
    ("MiniGrid-Empty-5x5-v0", {"size": 0}, AssertionError),
    ("MiniGrid-Empty-5x5-v0", {"size": 8.5}, AssertionError),
    # the goal's reward 1 - 0.9 t / max_steps divides on the step that enters the goal
    ("MiniGrid-Empty-5x5-v0", {"max_steps": 0}, ZeroDivisionError),
    ("MiniGrid-Empty-5x5-v0", {"agent_start_dir": 7}, AssertionError),
    ("MiniGrid-DoorKey-8x8-v0", {"size": 3}, ValueError),
]


def _raw(env_id: str, kwargs: dict) -> None:
    """What the env does without the wall: make, reset, one step."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.step(0)


def _one_line(capsys: pytest.CaptureFixture[str], env_id: str, kwargs: dict) -> str:
    assert main(["env", env_id, "--env-kwargs", json.dumps(kwargs), "--analyze-only"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


@pytest.mark.parametrize(("env_id", "kwargs", "raw"), TOY_TEXT)
def test_toy_text_errors_are_one_line(capsys, env_id, kwargs, raw):
    with pytest.raises(raw):
        _raw(env_id, kwargs)
    line = _one_line(capsys, env_id, kwargs)
    assert line.startswith(f"abshape env: error: cannot make {env_id} with --env-kwargs ")
    assert json.dumps(kwargs) in line and raw.__name__ in line


@pytest.mark.parametrize(("env_id", "kwargs", "raw"), MINIGRID)
def test_minigrid_errors_are_one_line(capsys, env_id, kwargs, raw):
    pytest.importorskip("minigrid")
    if raw is ZeroDivisionError:
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        env.unwrapped.agent_pos = (2, 3)  # facing right, next to the goal at (3, 3)
        with pytest.raises(raw):
            env.step(2)
    else:
        with pytest.raises(raw):
            _raw(env_id, kwargs)
    line = _one_line(capsys, env_id, kwargs)
    assert f"{env_id} with --env-kwargs {json.dumps(kwargs)}" in line and raw.__name__ in line


def test_an_id_gymnasium_registers_but_cannot_make_is_one_line(capsys):
    env_id = "tabular/CliffWalking-v0"  # registered by Gymnasium, needs jax
    if env_id not in gym.registry:
        pytest.skip("this Gymnasium does not register it")
    try:
        gym.make(env_id)
    except ImportError:
        pass
    else:
        pytest.skip("jax is installed here: the id makes")
    assert main(["env", env_id, "--analyze-only"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"abshape env: error: cannot make {env_id}: ModuleNotFoundError")


def test_a_binary_partition_file_is_one_line(capsys, tmp_path):
    path = tmp_path / "labels.bin"
    path.write_bytes(bytes(range(128, 256)) * 4)
    assert main(["env", "FrozenLake-v1", "--abstraction", str(path), "--analyze-only"]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and "not UTF-8 text" in err and str(path) in err


def test_a_generator_that_does_not_return_is_stopped(capsys):
    """MultiRoom with 100 rooms on a 25 x 25 grid retries room placements for ever."""
    pytest.importorskip("minigrid")
    kwargs = {"minNumRooms": 100, "maxNumRooms": 100}
    t0 = time.monotonic()
    line = _one_line(capsys, "MiniGrid-MultiRoom-N6-v0", kwargs)
    assert time.monotonic() - t0 < 10 * GENERATOR_TIMEOUT_S  # not a timing test: a hang guard
    assert f"did not return within {GENERATOR_TIMEOUT_S:g} s" in line
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # the watchdog is gone


def test_the_watchdog_restores_the_handler_and_passes_results():
    before = signal.getsignal(signal.SIGALRM)
    assert env_wall("make", "X", {}, lambda: 7, timeout_s=1.0) == 7
    assert signal.getsignal(signal.SIGALRM) is before
    with pytest.raises(AbshapeError, match=r"^cannot reset X: it did not return within 0.05 s"):
        env_wall("reset", "X", {}, lambda: time.sleep(5), timeout_s=0.05)
    assert signal.getsignal(signal.SIGALRM) is before
    with pytest.raises(AbshapeError, match="as it was"):  # our own errors pass unchanged
        env_wall("make", "X", {}, lambda: (_ for _ in ()).throw(AbshapeError("as it was")))
    with pytest.raises(KeyboardInterrupt):
        env_wall("make", "X", {}, lambda: (_ for _ in ()).throw(KeyboardInterrupt()))


def test_error_text_names_the_type():
    assert error_text(ValueError("low >= high\nmore")) == "ValueError: low >= high"
    assert error_text(AssertionError()) == "AssertionError (no message)"


def test_a_huge_minigrid_grid_is_refused_from_its_arguments(monkeypatch):
    pytest.importorskip("minigrid")
    made = []
    monkeypatch.setattr(gym, "make", lambda *a, **k: made.append(a))  # must not be reached
    from abshape.experiments.envs import load_env_model

    with pytest.raises(AbshapeError, match=r"10000 x 10000 grid \(100,000,000 cells\)"):
        load_env_model("MiniGrid-Empty-5x5-v0", {"size": 10000})
    assert made == []
    for kwargs in ({"width": 600, "height": 600}, {"size": 10 ** 400}):
        with pytest.raises(AbshapeError, match="above the exact model's budget"):
            check_minigrid_args("MiniGrid-Empty-5x5-v0", kwargs, 300_000)
    check_minigrid_args("MiniGrid-Empty-5x5-v0", {"size": 500}, 300_000)  # 250,000 cells
    check_minigrid_args("MiniGrid-MultiRoom-N6-v0", {}, 300_000)  # 25 x 25 by the defaults
    with pytest.raises(AbshapeError, match="a 25 x 20001 grid"):
        check_minigrid_args("MiniGrid-MultiRoom-N6-v0", {"height": 20001}, 300_000)
