"""The recipes of docs/design.md for ``abshape env``, done from outside the package.

"Adding an env family" and "Adding a learner" each say which files they touch: here, this one
file holds the family's module (its loader) and the learner's (its runner), and registers them;
no file of abshape is edited. Then ``abshape env`` (the CLI's ``main``, in-process) runs each end
to end, and the results are checked against closed forms computed here.

The toy family: a chain of 5 cells; action 0 moves right with probability 1/2 (else stays),
action 1 stays; entering the last cell is the goal (reward 1, terminated). Within T = 8 steps the
best policy (always right) succeeds iff at least 4 of 8 coin flips land: P = 163/256. A policy
uniform over the two actions moves with probability 1/4 per step: P = P(Bin(8, 1/4) >= 4).
"""

from __future__ import annotations

import json
from math import comb
from typing import Any

import numpy as np
import pytest

from abshape.agents import engine
from abshape.agents.registry import LEARNERS, LearnerSpec, register_learner
from abshape.cli import main
from abshape.core import AbshapeError
from abshape.envs.families import ENV_FAMILIES, EnvFamily, EnvRequest, register_env_family
from abshape.envs.families.model import EnvModel, entered, goal_transitions
from abshape.mdp import TabularMDP

N, T = 5, 8
OPTIMAL = sum(comb(T, k) for k in range(N - 1, T + 1)) / 2**T  # 163/256
UNIFORM = sum(comb(T, k) * 0.25**k * 0.75**(T - k) for k in range(N - 1, T + 1))


# ----------------------------------------------------------------------------- the family module
def chain_mdp(gamma: float) -> TabularMDP:
    """The toy chain: right (p 1/2) or stay; the last cell is the goal (absorbing)."""
    rows = []
    for s in range(N - 1):
        nxt = s + 1
        rows += [(s, 0, nxt, 0.5, 1.0 if nxt == N - 1 else 0.0, nxt == N - 1),
                 (s, 0, s, 0.5, 0.0, False), (s, 1, s, 1.0, 0.0, False)]
    rows += [(N - 1, a, N - 1, 1.0, 0.0, True) for a in (0, 1)]
    return TabularMDP.from_transitions(N, 2, rows, initial=[1.0] + [0.0] * (N - 1), gamma=gamma)


def _no_live_env() -> Any:
    raise AbshapeError("the toy chain has no live env")


def load_chain(request: EnvRequest) -> EnvModel:
    """The toy family's loader: the chain's exact model, its cells in a row."""
    mdp = chain_mdp(request.gamma)
    goal = goal_transitions(mdp)
    positions = np.stack([np.arange(N), np.zeros(N, dtype=np.int64)], axis=1)
    return EnvModel(request.env_id, "toy-chain", request.env_kwargs, None, mdp, goal,
                    entered(mdp, goal), T if request.time_limit is None else request.time_limit,
                    positions, None, None, _no_live_env)


TOY_FAMILY = EnvFamily("toy-chain", "the toy chain (ToyChain-v0)", load_chain,
                       prefixes=("ToyChain-",), gymnasium=False)


# ----------------------------------------------------------------------------- the learner module
CALLS: list[tuple[int, int]] = []


def toy_runner(model: Any, mdp: TabularMDP, config: Any, seed: int,
               potential: np.ndarray) -> tuple[np.ndarray, ...]:
    """The toy learner's compiled run: Q-learning's rule under another name (and counted)."""
    CALLS.append((seed, mdp.n_states))
    return engine.run_q(model, mdp, config.replace(algorithm="q_learning"), seed, potential)


TOY_LEARNER = LearnerSpec(
    name="toy_q", label="toy Q-learning", config_fields=LEARNERS["q_learning"].config_fields,
    runner=f"{__name__}:toy_runner", kernel="abshape.agents.engine:run_q_kernel",
    generic="abshape.agents.learners:QLearner", two_tables=False, takes_potential=True,
    end_semantics=LEARNERS["q_learning"].end_semantics,
    describe=LEARNERS["q_learning"].describe)


@pytest.fixture
def registered():
    """The toy family and learner registered for one test, then taken out again."""
    register_env_family(TOY_FAMILY)
    register_learner(TOY_LEARNER)
    CALLS.clear()
    yield
    ENV_FAMILIES.pop(TOY_FAMILY.name)
    LEARNERS.pop(TOY_LEARNER.name)


def _env_json(capsys: Any, *args: str) -> dict[str, Any]:
    capsys.readouterr()
    assert main(["env", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


# ----------------------------------------------------------------------------- the tests
def test_the_toy_chain_closed_forms():
    from abshape.experiments.env_success import optimal_success_probability, policy_success

    m = chain_mdp(1.0)
    assert optimal_success_probability(m, T) == pytest.approx(OPTIMAL)
    assert policy_success(m, np.full((N, 2), 0.5), T) == pytest.approx(UNIFORM)


@pytest.mark.parametrize("learner", ["q_learning", "ours"])
def test_a_registered_env_family_runs_abshape_env_end_to_end(registered, capsys, learner):
    out = _env_json(capsys, "ToyChain-v0", "--learner", learner, "--abstraction", "quadrants",
                    "--steps", "6000", "--seeds", "2", "--eval-every", "1000")
    assert out["n_states"] == N and out["time_limit"] == T
    assert out["abstraction"] == "quadrants" and out["abstract_states"] == 3  # x < 2, >= 2, goal
    # solved exactly: the best success within T is the closed form, and the learner reaches it
    assert out["optimal_success_rate"] == pytest.approx(OPTIMAL, abs=1e-12)
    assert out["success_rate_per_seed"] == pytest.approx([OPTIMAL, OPTIMAL], abs=1e-12)
    # before any step Q is all ties: the greedy policy (ties uniform) is the uniform policy
    assert [c[0] for c in out["success_curves"]] == pytest.approx([UNIFORM, UNIFORM], abs=1e-12)


def test_a_registered_family_refuses_options_it_does_not_take(registered, capsys):
    refusing = EnvFamily("toy-refusing", "a refusing toy", load_chain, prefixes=("ToyRefuse-",),
                         gymnasium=False, refusals={"layout_seed": "{id} has one layout"})
    register_env_family(refusing)
    try:
        assert main(["env", "ToyRefuse-v0", "--layout-seed", "3"]) == 2
        assert capsys.readouterr().err == "abshape env: error: ToyRefuse-v0 has one layout\n"
    finally:
        ENV_FAMILIES.pop(refusing.name)


def test_a_registered_learner_is_an_abshape_env_learner(registered, capsys):
    args = ("ToyChain-v0", "--steps", "3000", "--seeds", "2", "--seed", "4", "--eval-every",
            "500")
    toy = _env_json(capsys, *args, "--learner", "toy_q")
    # its runner, once per seed, on the family's model (the seeds run on threads: any order)
    assert sorted(CALLS) == [(4, N), (5, N)]
    # its rule is Q-learning's, so its curve is exactly Q-learning's, seed for seed
    plain = _env_json(capsys, *args, "--learner", "q_learning")
    assert toy["success_curves"] == plain["success_curves"]
    assert toy["learner"] == "toy_q" and toy["end_mode"] == "none"  # unshaped, as q_learning
    assert toy["success_curves"][0][0] == pytest.approx(UNIFORM, abs=1e-12)
    assert toy["success_rate"] == pytest.approx(OPTIMAL, abs=1e-12)


def test_a_learner_taken_out_of_the_registry_is_refused(capsys):
    assert "toy_q" not in LEARNERS
    assert main(["env", "FrozenLake-v1", "--learner", "toy_q"]) == 2
    assert "invalid choice: 'toy_q'" in capsys.readouterr().err


def test_the_memory_estimate_counts_a_learners_tables_from_its_registry_entry(registered):
    from abshape.agents.memory import estimate_training_bytes

    S, A = 100, 4

    def per_run(algorithm: str) -> int:
        return estimate_training_bytes(S, A, 400, 1000, 100, 100, 1, 1, algorithm=algorithm,
                                       exact_eval=False).per_run

    table = S * A * 8  # one float64 (S, A) table
    assert per_run("toy_q") == per_run("q_learning")  # one table: two_tables False
    assert per_run("active_passive") - per_run("toy_q") == table
    assert per_run("delayed_q") - per_run("toy_q") == 5 * table
