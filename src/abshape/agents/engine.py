"""The compiled engine: whole training runs over a :class:`~abshape.mdp.TabularMDP` in numba.

One kernel per family runs a complete training: sampling from the model, the schedules, the
updates of :mod:`abshape.agents.kernels`, the per-episode log and the periodic evaluation (greedy
rollouts on the unshaped MDP and an exact evaluation of the greedy policy from the model).
:func:`train_tabular` runs one kernel per seed, spread over threads (the kernels release the
GIL), so a 10-seed curve uses both cores.

Exact evaluation (:func:`exact_greedy_value`) runs the finite-horizon backup only on the
states reachable from the start, pruned by distance, and reuses the last result while the greedy
policy is unchanged on those states: bit-identical to evaluating the whole model, and free
whenever the policy did not move. The backup stops at a bitwise fixed point (no state's value
changed in a step: every later step repeats it), so a policy that reaches its goal costs about
its longest episode, not T steps; one that loops still costs S·T (:func:`exact_eval_cost`).

Randomness: each seed gets two xoshiro256** streams from ``SeedSequence(seed)``: stream 0 drives
training (exploration, ties, transitions, starts), stream 1 the evaluation rollouts. Evaluation
therefore never perturbs training, and a seed gives bit-identical results whatever ``workers``.

Cost that grows with the work: the kernels sample from the model's own arrays
(:class:`EngineArrays`) through one byte per entry, each pair's entries ranked by decreasing
probability (:func:`engine_arrays`), kept while the model lives (:func:`cached_engine_arrays`)
and reused by every seed, level and call on it; the sorted copies the exact evaluation reads
(:func:`model_arrays`, cached by :func:`cached_model_arrays`) are made only for a run that
evaluates exactly; a run without exact evaluation allocates no evaluation scratch, and the
scratch's buffers are not pre-filled; and
:func:`train_tabular` refuses, before any allocation, a call whose logs cannot fit in memory
(:func:`abshape.agents.memory.check_training_memory`, with the estimate).

Caveat for developers: numba's disk cache keys a kernel on its own source file only. These
kernels inline functions of :mod:`abshape.agents.kernels`, :mod:`abshape.mdp.kernels` and
:mod:`abshape.shaping.bonus`; after editing one of those, delete the ``*.nbi``/``*.nbc`` files
in ``src/abshape/agents/__pycache__`` or the old inlined code keeps running.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np
from numba import njit

from abshape.agents import engine_model, evaluation
from abshape.agents.config import TabularConfig
from abshape.agents.ends import (
    NO_FAILURES,
    check_failure_entries,
    config_end_modes,
    failure_mode,
    failure_mode_py,
    truncated_at,
)
from abshape.agents.engine_model import *  # noqa: F403  (re-exported: the engine is their home)
from abshape.agents.engine_model import (
    EngineArrays,
    Model,
    as_engine_arrays,
    cached_engine_arrays,
    own_model_arrays,
    sampling_arrays,
)
from abshape.agents.evaluation import *  # noqa: F403  (re-exported, as engine_model's)
from abshape.agents.evaluation import log_episode, log_evaluation, n_evaluations, new_logs
from abshape.agents.kernels import (
    QStepParams,
    delayed_q_update,
    epsilon_greedy,
    greedy_action,
    linear_value,
    masked_step_discount,
    q_step,
    q_step_params,
    sample_ranked_entry,
    sample_state,
    seed_state,
    stack_state,
    write_state,
)
from abshape.agents.memory import check_training_memory, estimate_training_bytes
from abshape.agents.registry import learner_spec
from abshape.agents.results import RunResult
from abshape.core import AbshapeError, available_cores, check_finite, check_seed
from abshape.history import moved_names
from abshape.mdp.tabular import TabularMDP

__all__ = ["DelayedParams", "RunSettings", "check_potential", "q_params", "run_delayed_q",
           "run_delayed_q_kernel", "run_q", "run_q_kernel", "train_tabular",
           *engine_model.__all__, *evaluation.__all__]
"""The engine's own names, then every name of :mod:`~abshape.agents.engine_model` and
:mod:`~abshape.agents.evaluation` (each module's ``__all__``, the one list of its names)."""

__getattr__ = moved_names(__name__)  # ModelArrays, the former name of Model


class RunSettings(NamedTuple):
    """What a whole-run kernel needs besides the model and the learner's rule.

    Attributes:
        total_steps: training steps.
        time_limit: episodes are truncated after this many steps.
        eval_every: steps between evaluations.
        eval_episodes: greedy rollouts per evaluation.
        exact_eval: also evaluate the greedy policy exactly.
    """

    total_steps: int
    time_limit: int
    eval_every: int
    eval_episodes: int
    exact_eval: bool

    @classmethod
    def of(cls, config: TabularConfig) -> RunSettings:
        """The settings of ``config``."""
        return cls(config.total_steps, config.time_limit, config.eval_every,
                   config.eval_episodes, config.exact_eval)


class DelayedParams(NamedTuple):
    """The constants of Delayed Q-learning (SPEC §2.4).

    Attributes:
        gamma: the level's γ.
        bootstrap: a truncated (not terminated) step bootstraps.
        mask_terminal: a terminated step uses 0 for max Q(s').
        m: samples per attempted update.
        epsilon1: the bonus ε1.
    """

    gamma: float
    bootstrap: bool
    mask_terminal: bool
    m: int
    epsilon1: float

    @classmethod
    def of(cls, config: TabularConfig, gamma: float) -> DelayedParams:
        """The constants of ``config`` at discount ``gamma``."""
        return cls(float(gamma), config.passive_bootstrap_on_truncation,
                   config.delayed_mask_terminal, config.delayed_m,
                   float(config.delayed_epsilon1))


def q_params(config: TabularConfig, gamma: float) -> QStepParams:
    """The :class:`~abshape.agents.kernels.QStepParams` of a Q-learning family ``config``.

    The behaviour table is the active one (active-passive) or the only one, which bootstraps
    at a time limit like a passive table (plain Q-learning learns the original MDP). The end
    modes are the config's :class:`~abshape.shaping.EndModes`
    (:func:`abshape.agents.ends.config_end_modes`): ``end_mode`` at goals,
    ``truncation_end_mode`` (None: ``end_mode``) at truncations, ``failure_end_mode`` at the
    terminations the model flags as failures.
    """
    two = learner_spec(config.algorithm).two_tables
    modes = config_end_modes(config)
    return q_step_params(
        gamma, modes.goal,
        config.active_bootstrap_on_truncation if two else config.passive_bootstrap_on_truncation,
        config.passive_bootstrap_on_truncation,
        (config.alpha_start, config.alpha_end, config.total_steps),
        (config.epsilon_start, config.epsilon_end, config.epsilon_steps),
        modes.truncation, modes.failure)



# --------------------------------------------------------------------------- Q / active-passive
def run_q_kernel(model: EngineArrays | Model, potential: np.ndarray, two_tables: bool,
                 q_init: float, rng: np.ndarray, eval_rng: np.ndarray, params: QStepParams,
                 run: RunSettings) -> tuple[np.ndarray, ...]:
    """A whole run of Q-learning (``two_tables`` False) or active-passive Q-learning (True).

    Runs the compiled kernel for the value of ``two_tables`` and of
    :func:`failures_told_apart` (:data:`_Q_KERNELS`: :func:`_run_q_two_tables`,
    :func:`_run_q_one_table` and their ``_failures`` twins): one body (:func:`_q_kernel`) with
    both compile-time constants, each compiled (or loaded from the cache) on first use, so the
    step has no branch on the learner (see :func:`~abshape.agents.kernels.q_step` for why that
    matters), and a run whose failures take the goal's mode steps without the flags.

    Each step is :func:`~abshape.agents.kernels.q_step` with ``params``
    (:class:`~abshape.agents.kernels.QStepParams`): the behaviour table (the active one, or the
    only one) learns r + F (F of Eq. 1 from ``potential``, ``params.end_mode`` at terminations,
    ``params.truncation_end_mode`` at truncations) and drives ε-greedy exploration; the passive
    table learns r from the same transitions with the same α. Terminated steps never
    bootstrap. The evaluated table is
    the passive one (for plain Q-learning, the only one); ``run.exact_eval`` False leaves the
    exact evaluation out (NaN in its columns). ``model``: the :class:`EngineArrays` (or a
    :class:`Model` from :func:`model_arrays`: the same run); ``run``: the :class:`RunSettings`;
    tables start at ``q_init``.

    With 4 actions (grids) the tables are allocated with a literal width, so the compiler
    unrolls every loop over actions (argmax, max, the greedy policy): the same numbers, 1.08x
    faster on 8-rooms (1.06x with evaluation).

    Returns:
        (q_passive, q_active, evaluation log (one row per evaluation, columns
        :data:`EVAL_COLUMNS`), episode log (columns :data:`EPISODE_COLUMNS`, over-allocated and
        valid up to ``n_episodes``), n_episodes).
    """
    arrays = as_engine_arrays(model)
    kernel = _Q_KERNELS[bool(two_tables), failures_told_apart(arrays, params)]
    out: tuple[np.ndarray, ...] = kernel(arrays, potential, q_init, rng, eval_rng, params, run)
    return out


def failures_told_apart(model: EngineArrays, params: QStepParams) -> bool:
    """Whether a run's failures end in a mode of their own (its kernel reads the flags).

    True where the model flags failures and ``params.failure_end_mode`` differs from
    ``params.end_mode`` (-1: the goal's); otherwise the run steps without the flags.
    """
    fail_mode = failure_mode_py(params.end_mode, params.failure_end_mode)
    return bool(model.fail.shape[0] > 0 and fail_mode != params.end_mode)


@njit(cache=True, nogil=True)
def _run_q_two_tables(model, potential, q_init, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """:func:`run_q_kernel` of active-passive Q-learning (``two_tables`` True, a constant)."""
    return _q_kernel(model, potential, True, False, q_init, rng, eval_rng, params, run)


@njit(cache=True, nogil=True)
def _run_q_one_table(model, potential, q_init, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """:func:`run_q_kernel` of Q-learning (``two_tables`` False, a constant)."""
    return _q_kernel(model, potential, False, False, q_init, rng, eval_rng, params, run)


@njit(cache=True, nogil=True)
def _run_q_two_tables_failures(model, potential, q_init, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """:func:`_run_q_two_tables` whose failures end in their own mode (a constant)."""
    return _q_kernel(model, potential, True, True, q_init, rng, eval_rng, params, run)


@njit(cache=True, nogil=True)
def _run_q_one_table_failures(model, potential, q_init, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """:func:`_run_q_one_table` whose failures end in their own mode (a constant)."""
    return _q_kernel(model, potential, False, True, q_init, rng, eval_rng, params, run)


_Q_KERNELS = {(True, False): _run_q_two_tables, (False, False): _run_q_one_table,
              (True, True): _run_q_two_tables_failures, (False, True): _run_q_one_table_failures}
"""The compiled kernel of each ``(two_tables, failures told apart)``: both compile-time
constants, so the common step (no failure mode of its own) compiles without the flags."""


@njit(cache=True, nogil=True, inline="always")
def _q_kernel(model, potential, two_tables, told_apart, q_init, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """The body of :func:`run_q_kernel`: the tables, then :func:`_q_run` on them."""
    n_states = potential.shape[0]
    n_actions = (model.ptr.shape[0] - 1) // n_states
    if n_actions == 4:  # two inlined copies of the body: one sees the literal width
        q4 = np.full((n_states, 4), q_init)
        return _q_run(q4, np.full((n_states, 4), q_init) if two_tables else q4, model,
                      potential, two_tables, told_apart, rng, eval_rng, params, run)
    q = np.full((n_states, n_actions), q_init)
    return _q_run(q, np.full((n_states, n_actions), q_init) if two_tables else q, model,
                  potential, two_tables, told_apart, rng, eval_rng, params, run)


@njit(cache=True, nogil=True, inline="always")
def _q_run(q_b, q_p, model, potential, two_tables, told_apart, rng, eval_rng, p, run):  # type: ignore[no-untyped-def]
    """The body of :func:`run_q_kernel` on its freshly allocated tables.

    ``told_apart`` (a constant: :func:`failures_told_apart`): whether the step reads the
    model's failure flags at terminations and ends a failure in ``p.failure_end_mode``.
    """
    n_states, n_actions = q_b.shape
    ptr, rank, prob, nxt, rew, term, init_cum = sampling_arrays(model)
    # the record's fields as locals, read once
    gamma = p.gamma
    end_mode = p.end_mode
    trunc_mode = p.truncation_end_mode if p.truncation_end_mode >= 0 else p.end_mode
    fail = model.fail
    fail_mode = failure_mode(p.end_mode, p.failure_end_mode)
    boot_b = p.boot_behaviour
    boot_p = p.boot_passive
    alpha_start = p.alpha_start
    alpha_slope = p.alpha_slope
    alpha_end = p.alpha_end
    alpha_steps = p.alpha_steps
    eps_start = p.epsilon_start
    eps_slope = p.epsilon_slope
    eps_end = p.epsilon_end
    eps_steps = p.epsilon_steps
    total_steps = run.total_steps
    time_limit = run.time_limit
    eval_every = run.eval_every
    # the scratch fits the evaluation model's entries (the trained model's by default)
    ev, ep, scratch = new_logs(total_steps, eval_every, n_states, n_actions,
                                model.exact.nxt.shape[0], run.exact_eval)
    n_ep = 0

    ei = log_evaluation(ev, 0, 0, 0, model, gamma, q_p, run, eval_rng, scratch)

    # Indices are unsigned (states, actions, entries): numba then skips the negative-index
    # wraparound on every read (a sign test, a mask and an add each); the generator runs on a
    # copy on the stack, kept in registers (kernels.stack_state). Same numbers, fewer
    # instructions: docs/design.md "The compiled engine".
    st = stack_state(rng)
    width = np.uint64(n_actions)
    t_ep = 0  # 0: the next step starts an episode
    s = s0 = np.uint64(0)
    potential_s = g_raw = g_shaped = 0.0
    disc = 1.0
    for block in range(0, total_steps, eval_every):  # the steps up to an evaluation
        stop = min(block + eval_every, total_steps)
        for t in range(block, stop):
            if t_ep == 0:  # an episode's start: its state, Φ and sums, in one place
                s = np.uint64(sample_state(init_cum, st))
                s0 = s
                potential_s = potential[s]
                g_raw = 0.0
                g_shaped = 0.0
                disc = 1.0
            eps = linear_value(eps_start, eps_slope, eps_end, t, eps_steps)
            a = np.uint64(epsilon_greedy(q_b, s, eps, st))
            k = np.uint64(sample_ranked_entry(ptr, rank, prob, s * width + a, st))
            s2 = np.uint64(nxt[k])
            r = rew[k]
            done = term[k]
            t_ep += 1
            trunc = truncated_at(done, False, t_ep, time_limit)
            potential_s2 = potential[s2]
            alpha = linear_value(alpha_start, alpha_slope, alpha_end, t, alpha_steps)
            if not (done or trunc):  # mid-episode (most steps): the step, its end rules folded
                f = q_step(q_b, q_p, two_tables, s, a, r, s2, potential_s, potential_s2, False,
                           False, alpha, gamma, end_mode, boot_b, boot_p, trunc_mode)
            elif told_apart and done and fail[k]:  # a failure's end: its own mode
                f = q_step(q_b, q_p, two_tables, s, a, r, s2, potential_s, potential_s2, done,
                           trunc, alpha, gamma, fail_mode, boot_b, boot_p, trunc_mode)
            else:  # any other end (every end without told_apart: the flags compiled out)
                f = q_step(q_b, q_p, two_tables, s, a, r, s2, potential_s, potential_s2, done,
                           trunc, alpha, gamma, end_mode, boot_b, boot_p, trunc_mode)
            g_raw += disc * r
            g_shaped += disc * (r + f)
            disc *= gamma
            if done or trunc:
                ep = log_episode(ep, n_ep, t_ep, g_raw, g_shaped, done, s0, s2)
                n_ep += 1
                t_ep = 0
            else:
                s = s2
                potential_s = potential_s2
        ei = log_evaluation(ev, ei, stop, n_ep, model, gamma, q_p, run, eval_rng, scratch)
    write_state(rng, st)  # the caller's stream advances as the run drew
    return q_p, q_b, ev, ep, n_ep


# --------------------------------------------------------------------------- Delayed Q
def run_delayed_q_kernel(model: EngineArrays | Model, n_states: int, rng: np.ndarray,
                         eval_rng: np.ndarray, params: DelayedParams, run: RunSettings
                         ) -> tuple[np.ndarray, ...]:
    """A whole run of Delayed Q-learning (Strehl et al. 2006; SPEC §2.4).

    Greedy actions (random ties) on Q initialised at 1/(1-γ). Each step's discount is
    :func:`~abshape.agents.kernels.masked_step_discount`: a terminated step uses 0 for max Q(s')
    iff ``params.mask_terminal``; a truncated step bootstraps iff ``params.bootstrap`` (the time
    limit lies outside the MDP). ``model``: the :class:`EngineArrays` (or a :class:`Model` from
    :func:`model_arrays`: the same run); ``params``: the :class:`DelayedParams`; ``run``: the
    :class:`RunSettings`. The compiled kernel is :func:`_run_delayed_q`.

    Returns:
        Like :func:`run_q_kernel` (q_active is the same table), then the counts of attempted and
        successful updates.
    """
    out: tuple[np.ndarray, ...] = _run_delayed_q(as_engine_arrays(model), n_states, rng,
                                                 eval_rng, params, run)
    return out


@njit(cache=True, nogil=True)
def _run_delayed_q(model, n_states, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """The compiled body of :func:`run_delayed_q_kernel`: the tables, then :func:`_delayed_q_run`.

    As :func:`_q_kernel`: with 4 actions (grids) the tables get a literal width, so the loops
    over actions unroll, and the update's arrays lose their reference counts (a loop between
    the count and its release kept them: 8 calls per step).
    """
    n_actions = (model.ptr.shape[0] - 1) // n_states
    if n_actions == 4:  # two inlined copies of the body: one sees the literal width
        return _delayed_q_run(_delayed_tables(n_states, 4, params.gamma), model, rng, eval_rng,
                              params, run)
    return _delayed_q_run(_delayed_tables(n_states, n_actions, params.gamma), model, rng,
                          eval_rng, params, run)


@njit(cache=True, nogil=True, inline="always")
def _delayed_tables(n_states, n_actions, gamma):  # type: ignore[no-untyped-def]
    """Delayed Q's fresh tables: (Q at 1/(1-γ), U, l, t, LEARN) (:func:`delayed_q_update`)."""
    return (np.full((n_states, n_actions), 1.0 / (1.0 - gamma)),
            np.zeros((n_states, n_actions)), np.zeros((n_states, n_actions), np.int64),
            np.zeros((n_states, n_actions), np.int64), np.ones((n_states, n_actions), np.bool_))


@njit(cache=True, nogil=True, inline="always")
def _delayed_q_run(tables, model, rng, eval_rng, params, run):  # type: ignore[no-untyped-def]
    """The body of :func:`run_delayed_q_kernel` on its fresh tables (:func:`_delayed_tables`)."""
    q, u, count, last_attempt, learn = tables
    n_states, n_actions = q.shape
    ptr, rank, prob, nxt, rew, term, init_cum = sampling_arrays(model)
    gamma = params.gamma
    mask_terminal = params.mask_terminal
    boot_truncated = params.bootstrap
    # m >= 1 (TabularConfig checks it); max says so to the compiler, which then drops the
    # update's zero-division check: its exception exit kept the update's four arrays
    # reference-counted, 8 calls per step (U/m itself is the same division)
    m = max(params.m, 1)
    epsilon1 = params.epsilon1
    total_steps = run.total_steps
    time_limit = run.time_limit
    eval_every = run.eval_every
    t_star = 0
    attempts = 0
    successes = 0

    # the scratch fits the evaluation model's entries (the trained model's by default)
    ev, ep, scratch = new_logs(total_steps, eval_every, n_states, n_actions,
                                model.exact.nxt.shape[0], run.exact_eval)
    n_ep = 0
    n_eval = ev.shape[0]

    ei = log_evaluation(ev, 0, 0, 0, model, gamma, q, run, eval_rng, scratch)
    next_eval = eval_every

    # Unsigned indices and the generator on a stack copy, as in _q_run (docs/design.md "The
    # compiled engine"). The episode start is written once, at the top of the step that starts
    # an episode (an inlined helper returning the start's tuple, called here and at each
    # episode end, made this kernel 25% slower: measured)
    st = stack_state(rng)
    width = np.uint64(n_actions)
    t_ep = 0
    s = s0 = np.uint64(0)
    g_raw = 0.0
    disc = 1.0
    for t in range(total_steps):  # one flat loop: the per-evaluation blocks of run_q_kernel
        # made this kernel 2-3% slower (measured)
        if t_ep == 0:
            s = np.uint64(sample_state(init_cum, st))
            s0 = s
            g_raw = 0.0
            disc = 1.0
        a = np.uint64(greedy_action(q, s, st))
        k = np.uint64(sample_ranked_entry(ptr, rank, prob, s * width + a, st))
        s2 = np.uint64(nxt[k])
        r = rew[k]
        done = term[k]
        t_ep += 1
        trunc = truncated_at(done, False, t_ep, time_limit)
        # one inlined copy of the update, not one per branch; mid-episode (most steps) the
        # discount is γ, the end rules folded
        discount = (gamma if not (done or trunc) else
                    masked_step_discount(done, trunc, mask_terminal, boot_truncated, gamma))
        outcome, t_star = delayed_q_update(q, u, count, last_attempt, learn, s, a, r, discount,
                                           s2, t + 1, t_star, m, epsilon1)
        if outcome >= 2 and outcome <= 4:
            attempts += 1
            if outcome == 2:
                successes += 1
        g_raw += disc * r
        disc *= gamma
        if done or trunc:
            ep = log_episode(ep, n_ep, t_ep, g_raw, g_raw, done, s0, s2)
            n_ep += 1
            t_ep = 0
        else:
            s = s2
        if t + 1 == next_eval:
            ei = log_evaluation(ev, ei, t + 1, n_ep, model, gamma, q, run, eval_rng, scratch)
            next_eval += eval_every
    if ei < n_eval:
        log_evaluation(ev, ei, total_steps, n_ep, model, gamma, q, run, eval_rng, scratch)
    write_state(rng, st)  # the caller's stream advances as the run drew
    return q, q, ev, ep, n_ep, attempts, successes


# --------------------------------------------------------------------------- Python front
def check_potential(potential: np.ndarray | Sequence[float] | None, n_states: int) -> np.ndarray:
    """Validate Φ over the states: shape (S,), finite; None gives zeros.

    Raises:
        AbshapeError: for a wrong shape or NaN/inf entries.

    Example:
        >>> check_potential(None, 3).tolist()
        [0.0, 0.0, 0.0]
        >>> check_potential([0.0, 1.0], 3)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: potential has shape (2,), expected (3,): one value per state
    """
    if potential is None:
        return np.zeros(n_states)
    try:
        values = np.ascontiguousarray(np.asarray(potential, dtype=np.float64))
    except (TypeError, ValueError) as err:
        raise AbshapeError(f"potential must be an array of numbers: {err}") from err
    if values.shape != (n_states,):
        raise AbshapeError(
            f"potential has shape {values.shape}, expected ({n_states},): one value per state"
        )
    check_finite("potential", values)
    return values


def _check_seeds(seeds: Iterable[int] | int) -> list[int]:
    if isinstance(seeds, int | np.integer):
        raise AbshapeError(f"seeds is {seeds!r}; give a list of seeds, e.g. range({int(seeds)})")
    out = []
    for s in seeds:
        out.append(check_seed(s))
    if not out:
        raise AbshapeError("seeds is empty; give at least one seed")
    return out


def _check_model(mdp: TabularMDP, config: TabularConfig, potential_given: bool) -> None:
    if not isinstance(mdp, TabularMDP):
        raise AbshapeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
    if not isinstance(config, TabularConfig):
        raise AbshapeError(
            f"config must be a TabularConfig, got {type(config).__name__}; "
            "use TabularConfig.from_dict for dicts"
        )
    spec = learner_spec(config.algorithm)
    if potential_given and not spec.takes_potential:
        raise AbshapeError(f"{spec.name} does not use a potential; pass potential=None")
    if spec.check_model is not None:
        spec.check_model(mdp)


def _check_eval_model(mdp: TabularMDP, config: TabularConfig,
                      eval_mdp: TabularMDP | None) -> None:
    """The evaluation model of :func:`train_tabular`: None, or one over ``mdp``'s pairs."""
    if eval_mdp is None:
        return
    if not isinstance(eval_mdp, TabularMDP):
        raise AbshapeError(f"eval_mdp must be a TabularMDP, got {type(eval_mdp).__name__}")
    if (eval_mdp.n_states, eval_mdp.n_actions) != (mdp.n_states, mdp.n_actions):
        raise AbshapeError(
            f"eval_mdp has {eval_mdp.n_states} states and {eval_mdp.n_actions} actions, the "
            f"trained model {mdp.n_states} and {mdp.n_actions}: the evaluated policy is one "
            "over the trained model's states and actions")
    if not config.exact_eval:
        raise AbshapeError("eval_mdp is the model of the exact evaluation, but "
                           "config.exact_eval is False; set exact_eval=True or drop eval_mdp")


def run_q(model: EngineArrays, mdp: TabularMDP, config: TabularConfig, seed: int,
          potential: np.ndarray) -> tuple[np.ndarray, ...]:
    """The compiled run of the Q-learning family (:func:`run_q_kernel`): a registry runner.

    Returns:
        ``(q_passive, q_behaviour, evaluation log, episode log, n_episodes)``.
    """
    return run_q_kernel(model, potential, learner_spec(config.algorithm).two_tables,
                        float(config.q_init), seed_state(seed, 0), seed_state(seed, 1),
                        q_params(config, mdp.gamma), RunSettings.of(config))[:5]


def run_delayed_q(model: EngineArrays, mdp: TabularMDP, config: TabularConfig, seed: int,
                  potential: np.ndarray) -> tuple[np.ndarray, ...]:
    """The compiled run of Delayed Q (:func:`run_delayed_q_kernel`; ``potential`` unused).

    Returns:
        Like :func:`run_q` (the behaviour table is the evaluated one).
    """
    return run_delayed_q_kernel(model, mdp.n_states, seed_state(seed, 0), seed_state(seed, 1),
                                DelayedParams.of(config, mdp.gamma), RunSettings.of(config))[:5]


def _run_one(model: EngineArrays, mdp: TabularMDP, config: TabularConfig, seed: int,
             potential: np.ndarray) -> RunResult:
    runner = learner_spec(config.algorithm).runner_function()
    t0 = time.perf_counter()
    q_p, q_b, ev, ep_log, n_ep = runner(model, mdp, config, seed, potential)
    wall = time.perf_counter() - t0
    return RunResult.from_logs(seed, config, q_p, q_b, ev, ep_log[:int(n_ep)], wall)


def _run_evaluated(model: EngineArrays, mdp: TabularMDP, config: TabularConfig, seed: int,
                   potential: np.ndarray, initial: np.ndarray) -> RunResult:
    """:func:`_run_one` with an evaluation model: its exact return is ``initial @ V_0``.

    The kernel records the exact values at the start states (``exact_starts``); numpy weighs
    them as ``initial @ finite_horizon_evaluation(...)[0]`` does, so a start distribution of
    several states gives that product's bits (the kernel's own sum runs in another order).
    """
    support = np.flatnonzero(initial > 0.0)
    starts = np.full((n_evaluations(config.total_steps, config.eval_every), support.size),
                     np.nan)
    run = _run_one(model._replace(exact_starts=starts), mdp, config, seed, potential)
    v = np.zeros(initial.shape[0])
    exact = np.empty(starts.shape[0])
    for k in range(starts.shape[0]):  # one dot product per evaluation, as policy_success's
        v[support] = starts[k]
        exact[k] = float(initial @ v)
    return dataclasses.replace(run, exact_return=exact)


def _thread_count(workers: int | None, n_seeds: int) -> int:
    """The threads of :func:`train_tabular`: ``workers`` checked (None: all cores), <= seeds."""
    if workers is None:
        workers = available_cores()
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise AbshapeError(f"workers is {workers!r}; it must be an integer >= 1")
    return min(int(workers), n_seeds)


def _run_arrays(mdp: TabularMDP, config: TabularConfig, eval_mdp: TabularMDP | None,
                fail: np.ndarray) -> EngineArrays:
    """The :class:`EngineArrays` of a call: the cached ones, the evaluation model's, the flags."""
    arrays = cached_engine_arrays(mdp, config.exact_eval and eval_mdp is None)
    if eval_mdp is not None:
        arrays = arrays._replace(exact=own_model_arrays(eval_mdp),
                                 exact_gamma=float(eval_mdp.gamma))
    if fail is not NO_FAILURES:
        arrays = arrays._replace(fail=fail)
    return arrays


def train_tabular(mdp: TabularMDP, config: TabularConfig, seeds: Iterable[int],
                  potential: np.ndarray | Sequence[float] | None = None,
                  workers: int | None = None, *,
                  eval_mdp: TabularMDP | None = None,
                  failures: np.ndarray | Sequence[bool] | None = None) -> list[RunResult]:
    """Train one learner on a tabular model, one compiled run per seed, seeds spread on threads.

    Args:
        mdp: the model to learn in (sampled by the kernel; γ is the model's).
        config: the learner (``config.algorithm``).
        seeds: one run per seed (non-negative integers).
        potential: Φ over the MDP's states, shape (S,) (None: zeros). Active-passive's active
            table learns r + F (Eq. 1); plain Q-learning with a potential is a single shaped
            table; Delayed Q takes none.
        workers: threads (default: all cores, at most ``len(seeds)``). Results do not depend on
            it: each seed's run is bit-identical whatever ``workers``.
        eval_mdp: the model of the exact evaluation (``config.exact_eval``), at its own γ:
            the same states and actions as ``mdp``, other rewards or terminations (e.g.
            ``abshape env``'s success model, whose value is the probability of reaching a
            goal). None: ``mdp`` itself. The rollouts (``config.eval_episodes``) always sample
            ``mdp``. Training is the same, bit for bit, whatever the evaluation model.
        failures: which entries of ``mdp`` are failures (a boolean per entry, terminated ones
            only; :func:`abshape.agents.ends.failure_entries` builds it from failure states):
            their ends take ``config.failure_end_mode``, every other termination
            ``config.end_mode``. None: no failures.

    Returns:
        One :class:`RunResult` per seed, in the order of ``seeds``.

    Raises:
        AbshapeError: for a bad model, evaluation model, potential, failure flags, seed list
            or worker count, or a call whose logs and tables cannot fit in memory (the
            estimate of :func:`abshape.agents.memory.estimate_training_bytes`, a lower bound,
            above 80% of the physical memory), before any allocation.

    Example:
        A two-state chain: the passive table learns Q(0, 0) = 1, whatever the potential.

        >>> m = TabularMDP.from_transitions(
        ...     2, 1, [(0, 0, 1, 1.0, 1.0, True), (1, 0, 1, 1.0, 0.0, True)], initial=[1, 0],
        ...     gamma=0.9)
        >>> cfg = TabularConfig("active_passive", total_steps=200, time_limit=5, alpha_end=0.1)
        >>> [run] = train_tabular(m, cfg, seeds=[0], potential=[5.0, 0.0])
        >>> round(float(run.q_passive[0, 0]), 6), run.n_episodes, float(run.exact_length[-1])
        (1.0, 200, 1.0)

        Evaluated on a model that pays 2 at the goal instead: the same run, another return.

        >>> pays2 = TabularMDP.from_transitions(
        ...     2, 1, [(0, 0, 1, 1.0, 2.0, True), (1, 0, 1, 1.0, 0.0, True)], initial=[1, 0],
        ...     gamma=1.0)
        >>> [other] = train_tabular(m, cfg, seeds=[0], potential=[5.0, 0.0], eval_mdp=pays2)
        >>> float(other.exact_return[-1]), bool((other.q_passive == run.q_passive).all())
        (2.0, True)
    """
    _check_model(mdp, config, potential is not None)
    _check_eval_model(mdp, config, eval_mdp)
    seed_list = _check_seeds(seeds)
    potential = check_potential(potential, mdp.n_states)
    fail = check_failure_entries(mdp, failures)
    workers = _thread_count(workers, len(seed_list))
    check_training_memory(estimate_training_bytes(
        mdp.n_states, mdp.n_actions, mdp.nnz if eval_mdp is None else max(mdp.nnz, eval_mdp.nnz),
        config.total_steps, config.time_limit,
        config.eval_every, len(seed_list), workers, config.algorithm, config.exact_eval))
    arrays = _run_arrays(mdp, config, eval_mdp, fail)

    def one(seed: int) -> RunResult:
        if eval_mdp is None:
            return _run_one(arrays, mdp, config, seed, potential)
        return _run_evaluated(arrays, mdp, config, seed, potential, eval_mdp.initial)

    if workers == 1:
        return [one(s) for s in seed_list]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, seed_list))

