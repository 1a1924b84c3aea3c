"""The Dueling DQN configuration: a typed, frozen, validated record (no torch needed).

Defaults follow SPEC §2.5 and the authors' reference configs (three dense ReLU layers of 64,
batch 64, Adam, γ 0.99) except where the spec measured something better: one gradient step
per 4 env steps (as good per env step as one per step, 4x faster).
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from typing import Any

from abshape.core import AbshapeError
from abshape.history import later_defaults, without_later_defaults
from abshape.validation import check_choice, check_int, check_number

_END_MODES = ("kept", "zeroed")

LATER_FIELDS: dict[str, Any] = later_defaults("DQNConfig")
"""Fields added after the first release (:data:`abshape.history.LATER_KEYS`), with their
defaults: :meth:`DQNConfig.to_dict` leaves them out at these values, so the dict (and every
hash of it: fig6's task keys, checkpoints' meta) of a config that does not use them stays what
it was."""


@dataclass(frozen=True)
class DQNConfig:
    """Every setting of one Dueling DQN run (Wang et al. 2016; SPEC §2.5).

    Attributes:
        total_steps: env steps of training.
        gamma: discount γ of the learner (and of the shaping bonus, Eq. 1).
        hidden: sizes of the dense ReLU layers (the paper: three).
        lr: Adam learning rate.
        adam_eps: Adam's ε.
        batch_size: transitions per gradient step.
        buffer_size: replay capacity (oldest transitions are overwritten).
        learning_starts: env steps collected before the first gradient step.
        train_freq: env steps between gradient phases (4: one phase per 4 env steps).
        gradient_steps: gradient steps per phase (1; ``train_freq=1, gradient_steps=1`` is one
            gradient step per env step, the benchmark's setting).
        target_update_interval: gradient steps between hard target-network copies.
        huber_delta: the Huber loss threshold (1 = smooth L1).
        max_grad_norm: clip the global gradient norm (None: no clipping).
        epsilon_start: ε of the ε-greedy exploration at step 0.
        epsilon_end: ε after the decay.
        epsilon_decay_fraction: fraction of ``total_steps`` over which ε decays linearly.
        double_q: double-DQN targets (the online net picks a', the target net values it).
        dueling: the dueling aggregation Q = V + A − mean A; False gives a plain Q head.
        head_in_input: also feed the automaton state, one-hot, to the first layer (the paper
            passes it to the final layer only, which is the default ``False``).
        normalize_obs: map each bounded feature of the observation to [-1, 1] (SPEC §2.5:
            with raw map units nothing was learned).
        passive: also train a passive network on raw rewards from the same samples
            (active-passive, SPEC §2.3 and §2.5). The active network drives exploration.
        passive_cql_alpha: weight of a conservative (CQL(H), Kumar et al. 2020) penalty
            ``logsumexp_a Q(s, a) − Q(s, a_data)`` on the passive network, a fix for the
            over-estimation of actions the active network never takes (0 disables it).
        evaluate: which network the greedy evaluation uses: ``"active"`` (default, SPEC §2.5)
            or ``"passive"`` (needs ``passive=True``).
        end_mode: the potential at goal ends, ``"kept"`` (the paper's) or ``"zeroed"``: at
            every termination not told apart as a failure (and at truncations, unless
            ``truncation_end_mode`` is set).
        active_bootstrap_on_truncation: whether the active (shaped) target bootstraps at a
            time-limit truncation (SPEC §2.2: no, by default).
        passive_bootstrap_on_truncation: whether the passive and plain (unshaped) targets do
            (SPEC §2.2: yes).
        eval_every: env steps between greedy evaluations (0: only at the end).
        eval_episodes: greedy episodes per evaluation, on the unshaped env.
        num_threads: torch intra-op threads for this learner.
        log_every: env steps between logged training metrics (loss, ε, Q) when a logger is given.
        failure_end_mode: the potential at failure ends (a hole, lava): ``"zeroed"`` (the
            default) or ``"kept"``. Only where :func:`~abshape.agents.dqn.train_dqn` is told
            which terminations fail (its ``is_failure``); without that every termination
            takes ``end_mode``.
        truncation_end_mode: the potential at truncations (the time limit reached without
            terminating): ``"kept"``, ``"zeroed"`` or None (the default: ``end_mode``).
    """

    total_steps: int = 200_000
    gamma: float = 0.99
    hidden: tuple[int, ...] = (64, 64, 64)
    lr: float = 5e-4
    adam_eps: float = 1e-8
    batch_size: int = 64
    buffer_size: int = 100_000
    learning_starts: int = 5_000
    train_freq: int = 4
    gradient_steps: int = 1
    target_update_interval: int = 500
    huber_delta: float = 1.0
    max_grad_norm: float | None = None
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_decay_fraction: float = 0.5
    double_q: bool = True
    dueling: bool = True
    normalize_obs: bool = True
    head_in_input: bool = False
    passive: bool = False
    passive_cql_alpha: float = 0.0
    evaluate: str = "active"
    end_mode: str = "kept"
    active_bootstrap_on_truncation: bool = False
    passive_bootstrap_on_truncation: bool = True
    eval_every: int = 10_000
    eval_episodes: int = 10
    num_threads: int = 1
    log_every: int = 1_000
    failure_end_mode: str = "zeroed"
    truncation_end_mode: str | None = None

    def __post_init__(self) -> None:
        hidden = self.hidden
        iterable = hasattr(hidden, "__iter__") and not isinstance(hidden, str | bytes)
        sizes = tuple(hidden) if iterable else ()
        if not sizes or not all(isinstance(h, numbers.Integral) and not isinstance(h, bool)
                                for h in sizes):
            raise AbshapeError(
                f"DQNConfig.hidden is {hidden!r}; give the layer sizes as a list of integers, "
                "e.g. [64, 64, 64]")
        object.__setattr__(self, "hidden", tuple(int(h) for h in sizes))
        positive = ("total_steps", "batch_size", "buffer_size", "train_freq", "gradient_steps",
                    "target_update_interval", "eval_episodes", "num_threads", "log_every")
        for name in positive:
            check_int(f"DQNConfig.{name}", getattr(self, name), 1, compact=True)
        for name in ("learning_starts", "eval_every"):
            check_int(f"DQNConfig.{name}", getattr(self, name), 0, compact=True)
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise AbshapeError(f"DQNConfig.hidden is {self.hidden}; give one or more sizes >= 1")
        check_number("DQNConfig.gamma", self.gamma, 0, 1, verb="be in")
        for name in ("lr", "adam_eps", "huber_delta"):
            check_number(f"DQNConfig.{name}", getattr(self, name), 0, lo_open=True)
        if self.max_grad_norm is not None and not self.max_grad_norm > 0.0:
            raise AbshapeError(f"DQNConfig.max_grad_norm is {self.max_grad_norm}; use > 0 or None")
        for name in ("epsilon_start", "epsilon_end", "epsilon_decay_fraction"):
            check_number(f"DQNConfig.{name}", getattr(self, name), 0, 1, verb="be in")
        check_number("DQNConfig.passive_cql_alpha", self.passive_cql_alpha, 0)
        check_choice("DQNConfig.evaluate", self.evaluate, ("active", "passive"))
        if self.evaluate == "passive" and not self.passive:
            raise AbshapeError("DQNConfig.evaluate is 'passive' but passive is False; "
                               "set passive=True to train a passive network")
        check_choice("DQNConfig.end_mode", self.end_mode, _END_MODES)
        check_choice("DQNConfig.failure_end_mode", self.failure_end_mode, _END_MODES)
        if self.truncation_end_mode is not None:
            check_choice("DQNConfig.truncation_end_mode", self.truncation_end_mode, _END_MODES)

    @property
    def n_networks(self) -> int:
        """How many networks are trained side by side: 1, or 2 with a passive one."""
        return 2 if self.passive else 1

    @property
    def epsilon_decay_steps(self) -> int:
        """Env steps over which ε decays (at least 1)."""
        return max(1, round(self.epsilon_decay_fraction * self.total_steps))

    def epsilon(self, step: int) -> float:
        """ε at env step ``step``: linear from ``epsilon_start`` to ``epsilon_end``.

        Example:
            >>> cfg = DQNConfig(total_steps=100, epsilon_decay_fraction=0.5, epsilon_end=0.0)
            >>> cfg.epsilon(0), cfg.epsilon(25), cfg.epsilon(80)
            (1.0, 0.5, 0.0)
        """
        frac = min(1.0, step / self.epsilon_decay_steps)
        return self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict; ``DQNConfig.from_dict(cfg.to_dict()) == cfg``.

        Fields of :data:`LATER_FIELDS` appear only where they differ from their defaults.

        Example:
            >>> DQNConfig.from_dict(DQNConfig(lr=1e-3).to_dict()).lr
            0.001
            >>> "truncation_end_mode" in DQNConfig().to_dict()
            False
            >>> DQNConfig(truncation_end_mode="zeroed").to_dict()["truncation_end_mode"]
            'zeroed'
        """
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["hidden"] = list(self.hidden)
        return without_later_defaults("DQNConfig", out)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DQNConfig:
        """Build from a dict; unknown keys are errors naming them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise AbshapeError(f"unknown DQNConfig keys {unknown}; known keys: {sorted(known)}")
        values = dict(data)
        if "hidden" in values:
            values["hidden"] = tuple(values["hidden"])
        return cls(**values)
