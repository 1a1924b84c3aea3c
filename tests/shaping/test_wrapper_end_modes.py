"""PotentialShaping with an end mode per kind of end: goal, failure (a hole) and truncation.

Hand-computed bonuses at each kind of end for every combination of the three modes, Eq. 4 on
recorded episodes, the default (no failure information) bit for bit as before, and the failure
states agreeing with the upstream rule (Φ = 0 at ``abshape.mdp.failure_states``).
"""

from __future__ import annotations

import itertools
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.mdp import TabularMDP, failure_states
from abshape.shaping import (
    KEPT,
    EndModes,
    PotentialShaping,
    end_mode_code,
    failure_by_reward,
    shaping_bonus,
)

GAMMA = 0.9
PHI = np.array([0.5, 0.8, 0.3, 0.4])  # start, corridor, goal, hole
MODES = ("kept", "zeroed")
COMBOS = list(itertools.product(MODES, MODES, (None, *MODES)))  # end, failure, truncation


class GoalHole(gym.Env[int, int]):
    """0 -a0-> 1 -a0-> goal 2 (reward 1); 0 -a1-> hole 3 (reward 0); 1 -a1-> 0; time limit T.

    ``info["lava"]`` is set at the hole, for an ``is_failure`` that reads ``info``.
    """

    NEXT: ClassVar[dict[tuple[int, int], int]] = {(0, 0): 1, (0, 1): 3, (1, 0): 2, (1, 1): 0}

    def __init__(self, time_limit: int = 3) -> None:
        self.observation_space = gym.spaces.Discrete(4)  # type: ignore[assignment]
        self.action_space = gym.spaces.Discrete(2)  # type: ignore[assignment]
        self.time_limit = time_limit
        self._s = self._t = 0

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._s = self._t = 0
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self._s = self.NEXT[(self._s, int(action))]
        self._t += 1
        terminated = self._s in (2, 3)
        truncated = not terminated and self._t >= self.time_limit
        return self._s, float(self._s == 2), terminated, truncated, {"lava": self._s == 3}


# F by hand (γ 0.9, Φ above): kept γ Φ(s') − Φ(s), zeroed −Φ(s)
HAND = {
    # kind: (actions from the start, F kept, F zeroed)
    "goal": ((0, 0), 0.9 * 0.3 - 0.8, -0.8),          # 1 -> 2: -0.53 or -0.8
    "failure": ((1,), 0.9 * 0.4 - 0.5, -0.5),          # 0 -> 3: -0.14 or -0.5
    "truncation": ((0, 1), 0.9 * 0.5 - 0.8, -0.8),     # 1 -> 0 at T = 2: -0.35 or -0.8
}
FAILURE_INFO: dict[str, dict[str, Any]] = {
    "none": {},
    "mask": {"failure_states": np.array([False, False, False, True])},
    "indices": {"failure_states": [3]},
    "reward": {"is_failure": failure_by_reward},
    "info": {"is_failure": lambda obs, reward, info: info["lava"]},
}


def _shape(env: gym.Env[Any, Any], modes: tuple[str, str, str | None], info: str,
           potential: Any = PHI) -> PotentialShaping:
    end, failure, truncation = modes
    return PotentialShaping(env, potential, GAMMA, end, failure_end_mode=failure,
                            truncation_end_mode=truncation, **FAILURE_INFO[info])


@pytest.mark.parametrize("info", sorted(FAILURE_INFO))
@pytest.mark.parametrize("modes", COMBOS, ids=lambda m: "-".join(map(str, m)))
@pytest.mark.parametrize("kind", sorted(HAND))
def test_the_bonus_at_each_kind_of_end_is_the_hand_computed_one(
        kind: str, modes: tuple[str, str, str | None], info: str) -> None:
    end, failure, truncation = modes
    actions, f_kept, f_zeroed = HAND[kind]
    env = _shape(GoalHole(time_limit=2), modes, info)
    env.reset(seed=0)
    for a in actions:
        _, r, terminated, truncated, step_info = env.step(a)
    assert (terminated, truncated) == {"goal": (True, False), "failure": (True, False),
                                       "truncation": (False, True)}[kind]
    told_apart = info != "none"
    mode = {"goal": end, "failure": failure if told_apart else end,
            "truncation": end if truncation is None else truncation}[kind]
    want = f_kept if mode == "kept" else f_zeroed
    assert step_info["shaping_bonus"] == pytest.approx(want, abs=1e-12)
    assert r == step_info["raw_reward"] + step_info["shaping_bonus"]
    assert step_info["raw_reward"] == float(kind == "goal")


def test_the_hand_values() -> None:
    """HAND written out: the numbers the test above checks."""
    assert [round(HAND[k][1], 12) for k in ("goal", "failure", "truncation")] == \
        [-0.53, -0.14, -0.35]


def _episodes(env: PotentialShaping, n: int, seed: int) -> list[dict[str, Any]]:
    """n episodes of uniformly random actions: their discounted sums, kind and ends."""
    rng = np.random.default_rng(seed)
    out = []
    for ep in range(n):
        obs, _ = env.reset(seed=ep)
        first, g, g_shaped, t = obs, 0.0, 0.0, 0
        while True:
            obs, r, terminated, truncated, info = env.step(int(rng.integers(2)))
            g += GAMMA**t * info["raw_reward"]
            g_shaped += GAMMA**t * float(r)
            t += 1
            if terminated or truncated:
                break
        kind = "truncation" if not terminated else "goal" if obs == 2 else "failure"
        out.append({"first": first, "last": obs, "g": g, "shaped": g_shaped, "t": t,
                    "kind": kind})
    return out


@pytest.mark.parametrize("info", ["none", "mask", "reward"])
@pytest.mark.parametrize("modes", COMBOS, ids=lambda m: "-".join(map(str, m)))
def test_recorded_shaped_returns_obey_eq4_per_kind_of_end(modes: tuple[str, str, str | None],
                                                          info: str) -> None:
    """G(shaped) = G + γ^n Φ(s_n)·[this kind of end kept] − Φ(s_0) (Eq. 4)."""
    end, failure, truncation = modes
    kind_mode = {"goal": end, "failure": failure if info != "none" else end,
                 "truncation": end if truncation is None else truncation}
    episodes = _episodes(_shape(GoalHole(time_limit=3), modes, info), 60, seed=4)
    assert {e["kind"] for e in episodes} == {"goal", "failure", "truncation"}
    for e in episodes:
        last = PHI[e["last"]] if kind_mode[e["kind"]] == "kept" else 0.0
        assert e["shaped"] == pytest.approx(e["g"] + GAMMA**e["t"] * last - PHI[e["first"]],
                                            abs=1e-12)


@pytest.mark.parametrize("changed", ["failure", "truncation"])
def test_changing_one_kind_moves_only_its_episodes(changed: str) -> None:
    """Same actions; only that kind's episodes move, by γ^n Φ(s_n); the others bit for bit."""
    base = ("kept", "zeroed", None)
    other = ("kept", "kept", None) if changed == "failure" else ("kept", "zeroed", "zeroed")
    a, b = (_episodes(_shape(GoalHole(time_limit=3), m, "mask"), 60, seed=2)
            for m in (base, other))
    assert any(e["kind"] == changed for e in a)
    for x, y in zip(a, b, strict=True):
        assert (x["kind"], x["t"], x["g"]) == (y["kind"], y["t"], y["g"])
        if x["kind"] != changed:
            assert x["shaped"] == y["shaped"]
        else:  # failure: kept in b, zeroed in a; truncation: kept in a, zeroed in b
            sign = 1.0 if changed == "failure" else -1.0
            assert y["shaped"] - x["shaped"] == pytest.approx(
                sign * GAMMA**x["t"] * PHI[x["last"]], abs=1e-12)


def test_without_failure_information_every_step_is_the_old_bonus_bit_for_bit() -> None:
    """No failure info: F is shaping_bonus(Φ(s), Φ(s'), γ, ended, end_mode), the old call."""
    lake = gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=12)
    potential = np.random.default_rng(0).random(16)
    for mode in MODES:
        env = PotentialShaping(lake, potential, GAMMA, mode)
        rng = np.random.default_rng(3)
        for ep in range(20):
            obs, _ = env.reset(seed=ep)
            while True:
                prev = obs
                obs, r, terminated, truncated, info = env.step(int(rng.integers(4)))
                old = shaping_bonus(potential[prev], potential[obs], GAMMA,
                                    bool(terminated or truncated), end_mode_code(mode))
                assert info["shaping_bonus"] == old and r == info["raw_reward"] + old
                if terminated or truncated:
                    break


def test_failure_states_match_zeroing_phi_there_upstream() -> None:
    """Kept ends, holes as failure states (zeroed by default) = Φ := 0 at the holes, kept.

    The tabular paths' rule (``Level.failure_states``, the env command's SB3 potential); the
    rewards agree bit for bit, and the holes :func:`failure_states` finds are FrozenLake's H.
    """
    lake = gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=20)
    holes = failure_states(TabularMDP.from_gymnasium(lake, GAMMA))
    desc = np.asarray(lake.unwrapped.desc).reshape(-1)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(holes, desc == b"H")
    potential = np.random.default_rng(5).random(16) + 0.1
    zeroed_upstream = np.where(holes, 0.0, potential)
    def lake_env() -> gym.Env[Any, Any]:
        return gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=20)

    a = PotentialShaping(lake_env(), potential, GAMMA, failure_states=holes)
    b = PotentialShaping(lake_env(), zeroed_upstream, GAMMA)
    c = PotentialShaping(lake_env(), potential, GAMMA, is_failure=failure_by_reward)
    rng = np.random.default_rng(6)
    seen_hole = False
    for ep in range(40):
        for env in (a, b, c):
            env.reset(seed=ep)
        while True:
            action = int(rng.integers(4))
            (obs, ra, ta, ua, _), (ob, rb, *_), (oc, rc, *_) = (e.step(action)
                                                                for e in (a, b, c))
            assert obs == ob == oc and ra == rb == rc
            if ta or ua:
                seen_hole |= bool(ta and holes[obs])
                break
    assert seen_hole


def test_bad_failure_information_is_refused() -> None:
    env = GoalHole()
    with pytest.raises(AbshapeError, match="failure_end_mode is 'lost'; use 'kept'"):
        PotentialShaping(env, PHI, GAMMA, failure_end_mode="lost")
    with pytest.raises(AbshapeError, match=r"truncation_end_mode is 'cut'; use 'kept'.*None"):
        PotentialShaping(env, PHI, GAMMA, truncation_end_mode="cut")
    with pytest.raises(AbshapeError, match="not both"):
        PotentialShaping(env, PHI, GAMMA, failure_states=[3], is_failure=failure_by_reward)
    with pytest.raises(AbshapeError, match=r"mask has shape \(3,\).*4 observations"):
        PotentialShaping(env, PHI, GAMMA, failure_states=np.zeros(3, dtype=bool))
    with pytest.raises(AbshapeError, match=r"give observations in \[0, 4\)"):
        PotentialShaping(env, PHI, GAMMA, failure_states=[4])
    with pytest.raises(AbshapeError, match="callable"):
        PotentialShaping(env, PHI, GAMMA, is_failure="holes")  # type: ignore[arg-type]
    with pytest.raises(AbshapeError, match=r"Discrete observation space.*is_failure"):
        PotentialShaping(gym.make("CartPole-v1"), lambda obs: 0.0, GAMMA, failure_states=[1])


def test_end_modes_resolve_each_kind() -> None:
    m = EndModes.of("zeroed", "kept", None)
    assert m == (1, KEPT, 1)
    assert [m.at(False, False), m.at(True, False), m.at(True, False, True), m.at(False, True),
            m.at(True, True)] == [1, 1, 0, 1, 1]   # terminated at the last step: terminated
