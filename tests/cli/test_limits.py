"""Time limits: beyond 64-bit integers refused at parse time, huge ones cheap (issue 25).

The huge-limit expectation is independent: the probability of ever reaching FrozenLake's goal
under the best policy (14/17), which the finite-horizon iteration must settle at.
"""

from __future__ import annotations

import numpy as np
import pytest

from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs import parse_map
from abshape.experiments import envs

HUGE = str(10 ** 20)


@pytest.mark.parametrize("args", [
    ["env", "FrozenLake-v1", "--analyze-only", "--time-limit", HUGE],
    ["analyze", "rooms8", "--time-limit", HUGE],
    ["abstract", "rooms4", "--time-limit", HUGE],
    ["maps", "generate", "--rooms", "2x2", "--room-size", "3", "--time-limit", HUGE],
])
def test_a_limit_beyond_int64_is_refused_at_parse_time(capsys, args):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"--time-limit is {HUGE}; give an integer in [1, 10**18]" in err
    assert "Traceback" not in err


def test_a_map_header_beyond_int64_is_refused(tmp_path, capsys):
    text = f"time_limit: {HUGE}\nstart: 1 1\ngoal: b\n\n#####\n#aab#\n#####\n"
    with pytest.raises(AbshapeError, match=r"time_limit is 10+; give an integer in \[1, 10\*\*"):
        parse_map(text)
    path = tmp_path / "huge.txt"
    path.write_text(text)
    for cmd in (["solve", str(path)], ["analyze", str(path)]):
        assert main(cmd) == 2
        assert "give an integer in [1, 10**18]" in capsys.readouterr().err
    assert parse_map(text.replace(HUGE, str(10 ** 18))).time_limit == 10 ** 18


def test_a_huge_time_limit_settles_at_the_infinite_horizon_success():
    model = envs.load_env_model("FrozenLake-v1", time_limit=10 ** 11)
    success = envs.success_mdp(model)
    p_huge = envs.optimal_success_probability(success, 10 ** 11)
    # reference: value iteration with a fixed count on a dense (S, A, S) tensor built here
    # from the sparse model, 20,000 steps, no early stop
    S, A = success.n_states, success.n_actions
    P = np.zeros((S, A, S))
    g = np.zeros((S, A))
    for e in range(success.next_state.size):
        sa = np.searchsorted(success.ptr, e, side="right") - 1
        s, a = divmod(int(sa), A)
        g[s, a] += success.prob[e] * success.reward[e]
        if not success.terminated[e]:
            P[s, a, success.next_state[e]] += success.prob[e]
    v = np.zeros(S)
    for _ in range(20_000):  # far past the settling (the error shrinks geometrically)
        v = (g + P @ v).max(axis=1)
    assert p_huge == pytest.approx(float(success.initial @ v), abs=1e-12)
    assert p_huge == pytest.approx(14 / 17, abs=1e-12)  # FrozenLake 4x4's known optimum
    assert envs.optimal_success_probability(success, 100) < p_huge  # 100 steps are not enough
