"""``abshape env ID --layouts random|K``: MiniGrid as papers run it, success on held-out layouts.

The fixed-layout path of ``abshape env`` trains on one layout (``--layout-seed``) whose exact
model it enumerates. Here, as in the published MiniGrid work:

- **training layouts**: ``random``, a new layout at every reset, or ``K``, a pool of K layout
  seeds fixed by the run's seed (:class:`abshape.envs.layouts.LayoutSplit`);
- **observation**: the agent's partial 7x7x3 view (MiniGrid's ``ImgObsWrapper``) read by the
  small CNN of MiniGrid's training docs (:class:`abshape.agents.ppo.MinigridCNN`);
- **learners**: abshape's lean PPO (``ppo``, :mod:`abshape.agents.ppo`) or SB3's PPO
  (``sb3-ppo``, :func:`abshape.experiments.envs_sb3.image_ppo`: ``CnnPolicy`` with the same
  CNN); both run :data:`MINIGRID_PPO`, the SB3 zoo's MiniGrid settings (``n_steps`` 128, 8 envs,
  learning rate 2.5e-4, the rest SB3's defaults);
- **reward**: MiniGrid's own (``1 - 0.9 t / max_steps`` at the goal); shaped, by default, with
  Φ built from each layout at reset (:class:`abshape.abstraction.minigrid_layout
  .LayoutPotential`), and optionally MiniGrid's count bonus outside it (``--bonus
  count``: r + F + b);
- **success**: the greedy policy's, on ``n_heldout`` (>= 50) held-out layouts whose seeds are
  disjoint from every training seed, at each evaluation. MiniGrid's dynamics and a greedy policy
  are deterministic, so one rollout per layout is that layout's exact success
  (``heldout_kind="exact"``); an env with stochastic dynamics gets the mean of 10 greedy
  rollouts per layout, labelled ``"rollouts"``.

**Privileged Φ.** Φ reads the env's full state (agent cell, carried object, door states), which
the policy does not see: shaping is a training-time signal; evaluation runs on the plain env.

**Tabular learners are refused** with ``--layouts`` (one line): their table is indexed by one
layout's exact model, whose state index means nothing on another layout, so no tabular policy
can be evaluated on held-out layouts. ``--layout-seed`` trains them on one layout.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from abshape.agents.ppo.ppo_config import PPOConfig
from abshape.core import AbshapeError
from abshape.envs.layouts import HELDOUT_BASE
from abshape.experiments.env_choices import LAYOUT_LEARNERS, LAYOUT_OBS

__all__ = ["DEFAULT_EVALUATIONS", "LAYOUT_LEARNERS", "MINIGRID_PPO", "N_ENVS", "LayoutsPlan",
           "LayoutsResult", "SeedRun", "heldout_envs", "plan_layouts_run", "refuse_tabular",
           "run_layouts_seed", "train_on_layouts", "training_env"]


MINIGRID_PPO = PPOConfig(n_steps=128, learning_rate=2.5e-4)
"""The SB3 zoo's MiniGrid PPO (rl_zoo3 ``hyperparams/ppo.yml``, ``minigrid-defaults``: 8 envs,
``n_steps`` 128, batch 64, 10 epochs, learning rate 2.5e-4, clip 0.2, GAE 0.95, γ 0.99, entropy
0), with the image view and MiniGrid's docs' CNN in place of the zoo's ``FlatObsWrapper`` MLP."""

N_ENVS = 8
"""Envs stepped side by side (the zoo's ``n_envs``)."""

DEFAULT_EVALUATIONS = 10
"""Evaluations on the held-out layouts in a run, where ``eval_every`` is not given."""


@dataclass(frozen=True)
class LayoutsPlan:
    """A checked ``--layouts`` run (module docstring).

    Attributes:
        env_id: a MiniGrid id; env_kwargs: its ``gym.make`` arguments.
        layouts: ``"random"`` or K.
        learner: one of :data:`LAYOUT_LEARNERS`.
        steps: env steps per seed (whole rollouts are trained, as SB3 does).
        seeds: one run each.
        shaped: whether Φ per layout shapes the reward.
        bonus: the count bonus or None.
        n_envs: envs side by side.
        eval_points: the steps at which the held-out success is measured (0 first).
        n_heldout: held-out layouts.
        end_mode: Φ at goal ends; truncation_end_mode: at time limits (None: ``end_mode``).
        ppo: the PPO settings (γ included).
    """

    env_id: str
    env_kwargs: dict[str, Any]
    layouts: str | int
    learner: str
    steps: int
    seeds: tuple[int, ...]
    shaped: bool
    bonus: Any
    n_envs: int
    eval_points: tuple[int, ...]
    n_heldout: int
    end_mode: str
    truncation_end_mode: str | None
    ppo: PPOConfig


def _eval_points(steps: int, every: int | None) -> tuple[int, ...]:
    """0, every, 2 every, ..., steps (``every`` default: steps / :data:`DEFAULT_EVALUATIONS`).

    Example:
        >>> _eval_points(100, None), _eval_points(100, 40)
        ((0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100), (0, 40, 80, 100))
    """
    every = max(1, steps // DEFAULT_EVALUATIONS) if every is None else int(every)
    points = list(range(0, steps, every))
    return tuple([*points, steps] if points[-1] != steps else points)


def refuse_tabular(learner: str) -> None:
    """The one line for a tabular learner with ``--layouts`` (module docstring)."""
    if learner not in LAYOUT_LEARNERS:
        raise AbshapeError(
            f"--layouts: {learner} learns a table over one layout's states, which cannot carry "
            "over to other layouts (nor be evaluated on held-out ones); use --learner "
            f"{' or '.join(LAYOUT_LEARNERS)} (the image view), or --layout-seed N to train "
            f"{learner} on one layout")


def plan_layouts_run(env_id: str, *, layouts: str | int, learner: str = "ppo",
                     steps: int = 200_000, seeds: Any = range(5), gamma: float = 0.99,
                     shaping: bool = True, bonus: str = "none", bonus_scale: float | None = None,
                     n_envs: int | None = None, eval_every: int | None = None,
                     n_heldout: int = 50, end_mode: str = "kept",
                     truncation_end_mode: str | None = None,
                     env_kwargs: dict[str, Any] | None = None,
                     obs: str = "image", ppo: PPOConfig | None = None) -> LayoutsPlan:
    """Check every argument of a ``--layouts`` run before any work (one line each).

    Raises:
        AbshapeError: for a non-MiniGrid id, a tabular learner, an observation other than
            ``image``, a layout spec that is not ``random`` or K >= 1, fewer than 50 held-out
            layouts, missing extras, or an env whose layouts the potential cannot read
            (shaped runs; the first layout is built now).
    """
    from abshape.envs.exploration import check_bonus
    from abshape.envs.layouts import MIN_HELDOUT, parse_layouts

    if not env_id.startswith(("MiniGrid-", "BabyAI-")):
        raise AbshapeError(f"--layouts is for MiniGrid ids (a new layout every episode); "
                           f"{env_id} has one layout")
    spec = parse_layouts(layouts)
    refuse_tabular(learner)
    if obs not in LAYOUT_OBS:
        raise AbshapeError(f"--layouts: --sb3-obs {obs} describes one layout's states; the "
                           f"learners see MiniGrid's own view: --sb3-obs {' or '.join(LAYOUT_OBS)}")
    if isinstance(n_heldout, bool) or int(n_heldout) < MIN_HELDOUT:
        raise AbshapeError(f"--heldout {n_heldout!r}: success is measured on at least "
                           f"{MIN_HELDOUT} held-out layouts")
    for name, v in (("--steps", steps), ("--sb3-envs", n_envs if n_envs is not None else 1)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise AbshapeError(f"{name} is {v!r}; give an integer >= 1")
    if eval_every is not None and (isinstance(eval_every, bool) or eval_every < 1):
        raise AbshapeError(f"--eval-every is {eval_every!r}; give an integer >= 1")
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise AbshapeError("give at least one seed")
    config = dataclasses.replace(ppo if ppo is not None else MINIGRID_PPO, gamma=float(gamma))
    record = check_bonus(bonus, bonus_scale)
    _check_extras(learner)
    plan = LayoutsPlan(env_id, dict(env_kwargs or {}), spec, learner, int(steps), seeds,
                       bool(shaping), record, int(n_envs or N_ENVS),
                       _eval_points(int(steps), eval_every), int(n_heldout), end_mode,
                       truncation_end_mode, config)
    env = training_env(plan, seeds[0], 0)  # the id, kwargs, wrappers and Φ, checked now
    env.reset(seed=seeds[0])
    env.close()
    return plan


def _check_extras(learner: str) -> None:
    from importlib.util import find_spec

    if find_spec("minigrid") is None or find_spec("torch") is None:
        raise AbshapeError("--layouts needs MiniGrid and torch: pip install "
                           "'abshape[minigrid,deep]'")
    if learner.startswith("sb3-") and find_spec("stable_baselines3") is None:
        raise AbshapeError(f"--learner {learner} needs Stable-Baselines3: pip install "
                           "'abshape[sb3]'")


def _make(plan: LayoutsPlan) -> Any:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)

    from abshape.envs.minigrid.wrappers import fast_view
    from abshape.envs.wall import env_wall

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # MultiRoom-N4-S5-v0's "out of date"
        env = env_wall("make", plan.env_id, plan.env_kwargs,
                       lambda: gym.make(plan.env_id, **plan.env_kwargs))
    return fast_view(env)  # MiniGrid's view, the same arrays, built in a third of the time


def training_env(plan: LayoutsPlan, seed: int, index: int) -> Any:
    """Env ``index`` of seed ``seed``'s run: training layouts, Φ per layout, bonus, image view.

    The stack is ``ImgObsWrapper(PositionBonus(PotentialShaping(TrainingLayouts(env))))``
    (the shaping and the bonus where the plan has them). The layout pool of K is the run
    seed's; the draws of env ``index`` follow its first reset's seed (``seed + index``).
    """
    return _training_env(plan, seed, index)[0]


def _training_env(plan: LayoutsPlan, seed: int, index: int) -> tuple[Any, Any]:
    """:func:`training_env` and its Φ (None unshaped).

    Φ is a :class:`~abshape.abstraction.minigrid_layout.LayoutPotential`, whose ``builds`` and
    ``build_s`` count the layouts it was built for.
    """
    from minigrid.wrappers import ImgObsWrapper

    from abshape.envs.exploration import with_bonus
    from abshape.envs.layouts import LayoutSplit, TrainingLayouts

    env: Any = TrainingLayouts(_make(plan), LayoutSplit(plan.layouts, int(seed), plan.n_heldout))
    potential = None
    if plan.shaped:
        from abshape.abstraction.minigrid_layout import LayoutPotential
        from abshape.shaping import PotentialShaping, failure_by_reward

        potential = LayoutPotential(env)  # rebuilt whenever a reset draws a new grid
        env = PotentialShaping(env, None, plan.ppo.gamma, plan.end_mode,
                               potential_factory=lambda _env: potential,
                               truncation_end_mode=plan.truncation_end_mode,
                               is_failure=failure_by_reward)
    return ImgObsWrapper(with_bonus(env, plan.bonus)), potential


def heldout_envs(plan: LayoutsPlan) -> tuple[list[Any], tuple[int, ...]]:
    """One plain env per held-out layout (no Φ, no bonus: the image view) and their seeds."""
    from minigrid.wrappers import ImgObsWrapper

    from abshape.envs.layouts import LayoutSplit

    seeds = LayoutSplit(plan.layouts, 0, plan.n_heldout).heldout()
    return [ImgObsWrapper(_make(plan)) for _ in seeds], seeds


@dataclass(frozen=True)
class SeedRun:
    """One seed's run: its held-out success at each evaluation and what it cost.

    Attributes:
        seed: the run's seed.
        curve: the held-out success at each of the plan's ``eval_points``.
        kind: ``"exact"`` or ``"rollouts"`` (:class:`abshape.envs.layouts.HeldoutSuccess`).
        steps_done: env steps trained (whole rollouts: at least the plan's steps).
        train_s: seconds of training (evaluations excluded); eval_s: of the evaluations.
        potential_builds: layouts whose Φ was built (shaped runs; 0 otherwise).
        potential_s: seconds of those builds (inside ``train_s``).
    """

    seed: int
    curve: tuple[float, ...]
    kind: str
    steps_done: int
    train_s: float
    eval_s: float
    potential_builds: int
    potential_s: float


def _learner(plan: LayoutsPlan, seed: int, envs: list[Any]
             ) -> tuple[Callable[[int, Callable[[int], None]], int],
                        Callable[[np.ndarray], np.ndarray]]:
    """(learn(total, callback) -> steps done, greedy act(obs batch)) of the plan's learner."""
    if plan.learner == "ppo":
        from abshape.agents.ppo import PPO, VecEnvs

        agent = PPO(VecEnvs(envs, seed=seed), plan.ppo, seed=seed)

        def learn(total: int, callback: Callable[[int], None]) -> int:
            return agent.learn(total, callback).num_timesteps

        return learn, agent.act
    from abshape.experiments.envs_sb3 import image_ppo

    return image_ppo(envs, plan.ppo, seed)


def run_layouts_seed(plan: LayoutsPlan, seed: int, bar: Any = None) -> SeedRun:
    """Train one seed and measure the held-out success at every evaluation point.

    ``bar`` (a tqdm bar over env steps, or None) is advanced as the run steps.
    """
    from abshape.agents.dqn import set_torch_threads
    from abshape.envs.layouts import heldout_success_batch

    set_torch_threads(1)
    made = [_training_env(plan, seed, i) for i in range(plan.n_envs)]
    envs = [env for env, _ in made]
    learn, act = _learner(plan, seed, envs)
    evals, held = heldout_envs(plan)
    curve: list[float] = []
    kinds: list[str] = []
    spent = [0.0]
    points = plan.eval_points

    def evaluate() -> None:
        t = time.perf_counter()
        r = heldout_success_batch(evals, act, held)
        curve.append(r.rate)
        kinds.append(r.kind)
        spent[0] += time.perf_counter() - t

    seen = [0]

    def callback(num_timesteps: int) -> None:
        while len(curve) < len(points) and num_timesteps >= points[len(curve)]:
            evaluate()
        if bar is not None:
            step = min(num_timesteps, plan.steps)
            bar.update(step - seen[0])
            seen[0] = step

    t0 = time.perf_counter()
    evaluate()
    done = learn(plan.steps, callback)
    while len(curve) < len(points):  # the last rollout ends at or after the last point
        evaluate()
    total = time.perf_counter() - t0
    pots = [p for _, p in made if p is not None]
    builds = sum(p.builds for p in pots)
    build_s = sum(p.build_s for p in pots)
    return SeedRun(int(seed), tuple(curve), kinds[-1], int(done), total - spent[0], spent[0],
                   int(builds), float(build_s))


@dataclass(frozen=True)
class LayoutsResult:
    """What :func:`train_on_layouts` returns; :meth:`to_dict` is ``abshape env --layouts --json``.

    The keys of ``abshape env --json`` that mean the same here keep their names
    (``success_rate`` is the held-out success); the new ones say what differs.

    Attributes:
        plan: the run's plan.
        runs: one :class:`SeedRun` per seed.
        wall_s: seconds of the whole run.
    """

    plan: LayoutsPlan
    runs: tuple[SeedRun, ...]
    wall_s: float

    @property
    def success_rate(self) -> float:
        """The final held-out success, mean over seeds."""
        return float(np.mean([r.curve[-1] for r in self.runs]))

    @property
    def steps_per_s(self) -> float:
        """Training env steps per second (evaluations excluded)."""
        return sum(r.steps_done for r in self.runs) / max(sum(r.train_s for r in self.runs),
                                                          1e-9)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (module docstring of :class:`LayoutsResult`)."""
        from abshape.experiments.env_success import steps_to_success

        p, runs = self.plan, self.runs
        points = list(p.eval_points)
        builds = sum(r.potential_builds for r in runs)
        return {
            "env": p.env_id, "env_kwargs": p.env_kwargs, "layout_seed": None,
            "learner": p.learner,
            "abstraction": "rooms (per layout, at reset)" if p.shaped else "none",
            "bonus": None if p.bonus is None else p.bonus.to_dict(),
            "seeds": list(p.seeds), "steps": p.steps, "gamma": p.ppo.gamma,
            "end_mode": p.end_mode, "n_states": None,
            "success_rate": self.success_rate,
            "success_rate_per_seed": [r.curve[-1] for r in runs],
            "steps_to_90pct_success": [steps_to_success(points, r.curve) for r in runs],
            "steps_per_s": self.steps_per_s, "wall_s": self.wall_s,
            "eval_s": sum(r.eval_s for r in runs), "warnings": [],
            "success_definition": "reaching the goal (a termination with a positive reward) "
                                  "within the env's max_steps, greedy policy, on held-out "
                                  "layouts",
            "eval_steps": points, "success_curves": [list(r.curve) for r in runs],
            "layouts": p.layouts, "shaped": p.shaped, "obs": "image", "n_envs": p.n_envs,
            "heldout_layouts": p.n_heldout, "heldout_kind": runs[-1].kind,
            "heldout_seed_range": [HELDOUT_BASE, HELDOUT_BASE + p.n_heldout - 1],
            "steps_done_per_seed": [r.steps_done for r in runs],
            "potential_builds": builds,
            "potential_build_s": sum(r.potential_s for r in runs),
            "ppo": dataclasses.asdict(p.ppo),
        }


def train_on_layouts(plan: LayoutsPlan, progress: bool = True) -> LayoutsResult:
    """Run every seed of ``plan`` (a progress bar over env steps on stderr)."""
    from abshape.core import progress_bar

    t0 = time.perf_counter()
    runs: list[SeedRun] = []
    for seed in plan.seeds:
        with progress_bar(plan.steps, f"{plan.learner} seed {seed}", "step", leave=False,
                          disable=not progress) as bar:
            runs.append(run_layouts_seed(plan, seed, bar))
    return LayoutsResult(plan, tuple(runs), time.perf_counter() - t0)
