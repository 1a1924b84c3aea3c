"""TabularConfig validation: every bad value names its field."""

from __future__ import annotations

import json

import pytest

from abshape.agents import TabularConfig
from abshape.core import AbshapeError

GOOD = dict(algorithm="active_passive", total_steps=100, time_limit=10)


@pytest.mark.parametrize(("changes", "field"), [
    (dict(algorithm="sarsa"), "algorithm"),
    (dict(alpha_start=-0.1), "alpha_start"),
    (dict(alpha_start=0.0), "alpha_start"),
    (dict(alpha_end=-1e-9), "alpha_end"),
    (dict(alpha_start=1.5), "alpha_start"),
    (dict(epsilon_start=1.01), "epsilon_start"),
    (dict(epsilon_end=-0.5), "epsilon_end"),
    (dict(epsilon_decay_steps=0), "epsilon_decay_steps"),
    (dict(total_steps=0), "total_steps"),
    (dict(total_steps=10.5), "total_steps"),
    (dict(time_limit=-3), "time_limit"),
    (dict(eval_every=0), "eval_every"),
    (dict(eval_episodes=-1), "eval_episodes"),
    (dict(end_mode="dropped"), "end_mode"),
    (dict(active_bootstrap_on_truncation="yes"), "active_bootstrap_on_truncation"),
    (dict(delayed_m=0), "delayed_m"),
    (dict(delayed_epsilon1=0.0), "delayed_epsilon1"),
    (dict(delayed_delta=1.0), "delayed_delta"),
    (dict(q_init=float("nan")), "q_init"),
    (dict(alpha_end=float("nan")), "alpha_end"),
])
def test_bad_values_name_the_field(changes: dict[str, object], field: str) -> None:
    with pytest.raises(AbshapeError, match=field):
        TabularConfig.from_dict({**GOOD, **changes})


def test_unknown_and_missing_keys() -> None:
    with pytest.raises(AbshapeError, match="epsilonstart"):
        TabularConfig.from_dict({**GOOD, "epsilonstart": 0.5})
    with pytest.raises(AbshapeError, match="time_limit"):
        TabularConfig.from_dict({"algorithm": "q_learning", "total_steps": 5})


def test_roundtrip_through_json_and_epsilon_steps() -> None:
    c = TabularConfig.from_dict({**GOOD, "epsilon_decay_steps": 40, "end_mode": "zeroed"})
    assert TabularConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    assert c.epsilon_steps == 40
    assert TabularConfig.from_dict(GOOD).epsilon_steps == 100


def test_numpy_scalars_become_plain_numbers() -> None:
    import numpy as np
    c = TabularConfig("q_learning", np.int64(50), np.int32(5), alpha_start=np.float64(0.5))
    assert type(c.total_steps) is int and type(c.alpha_start) is float
    json.dumps(c.to_dict())


def test_a_time_limit_beyond_the_kernels_int64_is_refused():
    assert TabularConfig("q_learning", total_steps=10, time_limit=10 ** 18).time_limit == 10 ** 18
    with pytest.raises(AbshapeError, match=r"time_limit is 10000000000000000000; give an integer "
                                           r"in \[1, 10\*\*18\]"):
        TabularConfig("q_learning", total_steps=10, time_limit=10 ** 19)
