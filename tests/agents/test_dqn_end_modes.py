"""The DQN's shaped reward with an end mode per kind of end: goal, failure and truncation.

On a corridor with a hole left of the start (``CorridorEnv(hole=True)``), with ε = 1 and no
gradient step (so the actions do not depend on the rewards): the stored r + F of every
transition is the hand-computed one for its kind of end, for every combination of the three
modes; recorded episodes obey Eq. 4; changing one kind's mode moves only its episodes; and the
defaults change no bit, with or without failure information where failures are zeroed anyway.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from abshape.agents.dqn import CorridorEnv, DQNConfig, train_dqn  # noqa: E402
from abshape.agents.dqn.dqn_config import LATER_FIELDS  # noqa: E402
from abshape.core import AbshapeError  # noqa: E402
from abshape.shaping import failure_by_reward  # noqa: E402

pytestmark = pytest.mark.deep

GAMMA = 0.9
# Φ by position: hole -1, start 0, 1, goal 2
PHI = {-1: 0.4, 0: 0.5, 1: 0.8, 2: 0.3}
MODES = ("kept", "zeroed")
COMBOS = list(itertools.product(MODES, MODES, (None, *MODES)))  # end, failure, truncation
STEPS = 240


@pytest.fixture(autouse=True)
def _one_thread() -> Any:
    """One torch thread: tiny networks, and other tests share the cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def potential(obs: np.ndarray) -> float:
    return PHI[round(float(obs[0]))]


def by_position(obs: np.ndarray, reward: float, info: dict[str, Any]) -> bool:
    return bool(obs[0] < 0)


def _random_run(modes: tuple[str, str, str | None], is_failure: Any,
                gamma: float = GAMMA, **changes: Any) -> tuple[Any, np.ndarray]:
    """A run of random actions and no learning: (the run, its replay buffer in step order)."""
    end, failure, truncation = modes
    cfg = DQNConfig(total_steps=STEPS, learning_starts=STEPS, hidden=(4,), epsilon_start=1.0,
                    epsilon_end=1.0, eval_every=0, eval_episodes=1, gamma=gamma,
                    buffer_size=STEPS, end_mode=end, failure_end_mode=failure,
                    truncation_end_mode=truncation, **changes)
    saved: dict[str, np.ndarray] = {}

    def sink(tensors: dict[str, Any], meta: dict[str, Any]) -> None:
        saved["buffer"] = tensors["buffer"].numpy()[:meta["step"]]

    run = train_dqn(CorridorEnv(length=2, time_limit=3, hole=True), cfg, seed=5,
                    potential=potential, head_index=1, is_failure=is_failure,
                    on_checkpoint=sink, stop_at=STEPS - 20)
    return run, saved["buffer"]


def _kinds(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, next position, kind) per stored row; kind: none, goal, failure, truncation."""
    # layout: s, s', head, head', a, shaped, raw, terminated, truncated; the position is
    # normalised from [-1, 2] to [-1, 1]
    pos = np.rint(buf[:, 0] * 1.5 + 0.5).astype(int)
    nxt = np.rint(buf[:, 1] * 1.5 + 0.5).astype(int)
    term, trunc = buf[:, 7] > 0, buf[:, 8] > 0
    kind = np.where(term & (nxt == 2), "goal", np.where(term & (nxt == -1), "failure",
                    np.where(trunc, "truncation", "none")))
    return pos, nxt, kind


def _hand_bonus(s: int, s2: int, kind: str, modes: tuple[str, str, str | None],
                told_apart: bool) -> float:
    """F by hand: γ Φ(s') − Φ(s), or −Φ(s) where this kind of end is zeroed."""
    end, failure, truncation = modes
    mode = {"none": "kept", "goal": end, "failure": failure if told_apart else end,
            "truncation": end if truncation is None else truncation}[kind]
    return -PHI[s] if mode == "zeroed" else GAMMA * PHI[s2] - PHI[s]


def test_the_hand_bonuses() -> None:
    """Written out (γ 0.9): the goal from 1, the hole from 0, a time limit 1 -> 0."""
    kept, zeroed = ("kept", "kept", "kept"), ("zeroed", "zeroed", "zeroed")
    assert _hand_bonus(1, 2, "goal", kept, True) == pytest.approx(0.27 - 0.8)
    assert _hand_bonus(0, -1, "failure", kept, True) == pytest.approx(0.36 - 0.5)
    assert _hand_bonus(0, -1, "failure", zeroed, True) == -0.5
    assert _hand_bonus(0, -1, "failure", ("kept", "zeroed", None), False) == \
        pytest.approx(0.36 - 0.5)   # not told apart: end_mode
    assert _hand_bonus(1, 0, "truncation", ("zeroed", "zeroed", "kept"), True) == \
        pytest.approx(0.45 - 0.8)


@pytest.mark.parametrize("modes", COMBOS, ids=lambda m: "-".join(map(str, m)))
def test_every_stored_shaped_reward_is_the_hand_computed_one(
        modes: tuple[str, str, str | None]) -> None:
    for is_failure in (None, failure_by_reward, by_position):
        _, buf = _random_run(modes, is_failure)
        pos, nxt, kind = _kinds(buf)
        assert {"goal", "failure", "truncation", "none"} <= set(kind.tolist())
        want = [_hand_bonus(s, s2, k, modes, is_failure is not None)
                for s, s2, k in zip(pos, nxt, kind, strict=True)]
        shaped, raw = buf[:, 5].astype(np.float64), buf[:, 6].astype(np.float64)
        np.testing.assert_array_equal(raw, (kind == "goal").astype(float))
        # stored as float32
        np.testing.assert_allclose(shaped - raw, want, rtol=0, atol=1e-6)


def _episodes(buf: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) row ranges of the complete episodes in the buffer."""
    ends = np.flatnonzero((buf[:, 7] > 0) | (buf[:, 8] > 0)) + 1
    return list(zip(np.concatenate([[0], ends[:-1]]), ends, strict=True))


@pytest.mark.parametrize("modes", COMBOS, ids=lambda m: "-".join(map(str, m)))
def test_recorded_episodes_obey_eq4(modes: tuple[str, str, str | None]) -> None:
    """Σ γ^t (r + F) = G + γ^n Φ(s_n)·[this kind kept] − Φ(s_0), per recorded episode.

    Discounted from the stored rows (float32); the run's own record, undiscounted, is
    G + Σ F with each F as by hand (float64, exact up to rounding).
    """
    end, failure, truncation = modes
    run, buf = _random_run(modes, failure_by_reward)
    pos, nxt, kind = _kinds(buf)
    kept = {"goal": end == "kept", "failure": failure == "kept",
            "truncation": (end if truncation is None else truncation) == "kept"}
    spans = _episodes(buf)
    assert len(spans) > 40
    for i, (a, b) in enumerate(spans):
        disc = GAMMA ** np.arange(b - a)
        g = float(disc @ buf[a:b, 6])
        g_shaped = float(disc @ buf[a:b, 5])
        n, last = b - a, int(nxt[b - 1])
        assert pos[a] == 0
        want = g + GAMMA**n * (PHI[last] if kept[str(kind[b - 1])] else 0.0) - PHI[0]
        assert g_shaped == pytest.approx(want, abs=1e-5)
        hand = sum(_hand_bonus(int(s), int(s2), str(k), modes, True)
                   for s, s2, k in zip(pos[a:b], nxt[a:b], kind[a:b], strict=True))
        assert run.episode_length[i] == n
        assert run.episode_shaped_return[i] == pytest.approx(run.episode_return[i] + hand,
                                                             abs=1e-12)


@pytest.mark.parametrize("changed", ["failure", "truncation"])
def test_changing_one_kind_moves_only_its_episodes(changed: str) -> None:
    """Only that kind's episodes move, by γ Φ(s_n) (the run's record is undiscounted)."""
    base = ("kept", "zeroed", None)
    other = ("kept", "kept", None) if changed == "failure" else ("kept", "zeroed", "zeroed")
    (a, buf), (b, _) = (_random_run(m, by_position) for m in (base, other))
    np.testing.assert_array_equal(a.episode_length, b.episode_length)
    np.testing.assert_array_equal(a.episode_return, b.episode_return)
    _, nxt, kind = _kinds(buf)
    last_kind = kind[[e - 1 for _, e in _episodes(buf)]]
    last_pos = nxt[[e - 1 for _, e in _episodes(buf)]]
    n = len(last_kind)
    moved = last_kind == changed
    assert moved.any() and (~moved).any()
    same = ~moved
    np.testing.assert_array_equal(a.episode_shaped_return[:n][same],
                                  b.episode_shaped_return[:n][same])
    sign = 1.0 if changed == "failure" else -1.0
    np.testing.assert_allclose(b.episode_shaped_return[:n][moved]
                               - a.episode_shaped_return[:n][moved],
                               sign * GAMMA * np.array([PHI[p] for p in last_pos[moved]]),
                               rtol=0, atol=1e-12)


def _learning_run(cfg: DQNConfig, is_failure: Any = None) -> dict[str, np.ndarray]:
    run = train_dqn(CorridorEnv(length=3, time_limit=8, hole=True), cfg, seed=2,
                    potential=potential_line, head_index=1, is_failure=is_failure)
    arrays = run.to_arrays()
    del arrays["meta"]
    return arrays


def potential_line(obs: np.ndarray) -> float:
    return 0.25 * float(obs[0]) + 0.5


def test_the_defaults_change_no_bit_and_no_key() -> None:
    """No failure info: every mode spelt out gives the same run; so does failure info where
    failures are zeroed anyway (end mode zeroed). The config dict keeps its old keys."""
    assert LATER_FIELDS == {"failure_end_mode": "zeroed", "truncation_end_mode": None}
    for end_mode in MODES:
        cfg = DQNConfig(total_steps=300, learning_starts=60, hidden=(8,), train_freq=2,
                        target_update_interval=40, eval_every=150, eval_episodes=2, gamma=0.9,
                        end_mode=end_mode)
        assert not set(LATER_FIELDS) & set(cfg.to_dict())
        spelt = DQNConfig.from_dict({**cfg.to_dict(), "failure_end_mode": "zeroed",
                                     "truncation_end_mode": end_mode})
        assert spelt.to_dict()["truncation_end_mode"] == end_mode
        assert DQNConfig.from_dict(spelt.to_dict()) == spelt
        other_failure = cfg.__class__(**{**cfg.__dict__, "failure_end_mode": "kept"})
        base = _learning_run(cfg)
        runs = [_learning_run(spelt), _learning_run(other_failure)]
        if end_mode == "zeroed":
            runs.append(_learning_run(cfg, failure_by_reward))
        for other in runs:
            for name, values in base.items():
                np.testing.assert_array_equal(values, other[name], err_msg=name)
    # with failure info, the default zeroes the failures of a kept run: the runs differ
    kept = DQNConfig(total_steps=300, learning_starts=60, hidden=(8,), train_freq=2,
                     eval_every=150, eval_episodes=2, gamma=0.9)
    a, b = _learning_run(kept), _learning_run(kept, failure_by_reward)
    assert not np.array_equal(a["episode_shaped_return"], b["episode_shaped_return"])


def test_bad_end_modes_are_refused_naming_the_field() -> None:
    with pytest.raises(AbshapeError, match=r"DQNConfig\.failure_end_mode is 'lost'; use 'kept'"):
        DQNConfig(failure_end_mode="lost")
    with pytest.raises(AbshapeError, match=r"DQNConfig\.truncation_end_mode is 'cut'"):
        DQNConfig(truncation_end_mode="cut")
    with pytest.raises(AbshapeError, match="is_failure must be a callable"):
        train_dqn(CorridorEnv(), DQNConfig(total_steps=10, hidden=(2,)), 0,
                  potential=potential_line, is_failure="holes")
