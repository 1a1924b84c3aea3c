"""Count-based exploration on MiniGrid (MiniGrid's own ``PositionBonus``), and with shaping.

The baseline papers set beside shaping: a bonus ``scale / sqrt(n)`` on every step, n the number
of times the agent's cell has been visited after that step (MiniGrid's
``minigrid.wrappers.PositionBonus``, formerly ``StateBonus``). In ``minigrid==3.2.0`` the bonus
is scaled (``reward += bonus * scale``; earlier versions ignored ``scale``), the counts are keyed
by the cell alone (not the direction, not the layout), and they are *never reset*: they run
over all the episodes of one env object, across resets and layouts. Each env of a vectorised
learner keeps its own counts.

**With shaping** (:func:`explore_and_shape`), the wrappers are stacked as
``PositionBonus(PotentialShaping(env))``:

- ``PotentialShaping`` sees the env's own reward r; its ``info["raw_reward"]`` is r (success is
  read from it), ``info["shaping_bonus"]`` is F = γΦ(s') − Φ(s);
- ``PositionBonus`` sees r + F and adds b = scale / sqrt(n);
- the learner is paid **r + F + b**. The shaping potential never sees the count bonus, and the
  count bonus does not depend on Φ.

``scale`` defaults to :data:`COUNT_SCALE` (0.01, our choice, not tuned; MiniGrid's default of 1
pays up to 1 a step, as much as reaching the goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from abshape.core import AbshapeError

BONUSES: tuple[str, ...] = ("none", "count")
"""``--bonus``: no exploration bonus, or MiniGrid's count-based ``PositionBonus``."""

COUNT_SCALE = 0.01
"""The default scale of the count bonus (module docstring)."""


@dataclass(frozen=True)
class ExplorationBonus:
    """An exploration bonus to stack on the env a learner trains on.

    Attributes:
        kind: one of :data:`BONUSES` other than ``none``.
        scale: the bonus's scale (``PositionBonus(env, scale)``).
    """

    kind: str
    scale: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"kind": ..., "scale": ...}``."""
        return {"kind": self.kind, "scale": self.scale}


def check_bonus(kind: str, scale: float | None = None) -> ExplorationBonus | None:
    """``--bonus KIND --bonus-scale S`` checked: the bonus, or None for ``none``.

    Raises:
        AbshapeError: for an unknown kind, a scale that is not a finite number >= 0, or a
            scale without a bonus.

    Example:
        >>> check_bonus("count")
        ExplorationBonus(kind='count', scale=0.01)
        >>> check_bonus("none") is None
        True
    """
    if kind not in BONUSES:
        raise AbshapeError(f"--bonus {kind!r}: use {' or '.join(BONUSES)}")
    if kind == "none":
        if scale is not None:
            raise AbshapeError("--bonus-scale needs --bonus count")
        return None
    s = COUNT_SCALE if scale is None else scale
    if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s < 0:
        raise AbshapeError(f"--bonus-scale is {scale!r}; give a finite number >= 0")
    return ExplorationBonus(kind, float(s))


def count_bonus(env: Any, scale: float = COUNT_SCALE) -> Any:
    """``env`` paying MiniGrid's count bonus ``scale / sqrt(n)`` on every step (``PositionBonus``).

    Raises:
        AbshapeError: if minigrid is missing or ``env`` is not a MiniGrid env.

    Example:
        Turning in place revisits the start cell: counts 1, 2, 3.

        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> import gymnasium as gym
        >>> env = count_bonus(gym.make("MiniGrid-Empty-5x5-v0"), scale=0.5)
        >>> _ = env.reset(seed=0)
        >>> [round(float(env.step(1)[1]), 4) for _ in range(3)]     # 0.5 / sqrt(n)
        [0.5, 0.3536, 0.2887]
    """
    try:
        from minigrid.minigrid_env import MiniGridEnv
        from minigrid.wrappers import PositionBonus
    except ImportError as err:
        raise AbshapeError("the count bonus is MiniGrid's PositionBonus; install the extra: "
                           "pip install 'abshape[minigrid]'") from err
    if not isinstance(getattr(env, "unwrapped", env), MiniGridEnv):
        raise AbshapeError(f"the count bonus counts MiniGrid cells; {env} is not a MiniGrid env")
    checked = check_bonus("count", scale)
    assert checked is not None
    return PositionBonus(env, scale=checked.scale)


def with_bonus(env: Any, bonus: ExplorationBonus | None) -> Any:
    """``env`` with ``bonus`` stacked on it (None: ``env`` itself)."""
    if bonus is None:
        return env
    return count_bonus(env, bonus.scale)


def explore_and_shape(env: Any, gamma: float, *, potential: Any = None,
                      potential_factory: Any = None, scale: float = COUNT_SCALE,
                      **shaping: Any) -> Any:
    """``PositionBonus(PotentialShaping(env, ...), scale)``: reward r + F + b (module docstring).

    Args:
        env: a MiniGrid env.
        gamma: the learner's discount (for F).
        potential: Φ as for :class:`~abshape.shaping.PotentialShaping` (or None with
            ``potential_factory``, e.g.
            :func:`abshape.abstraction.minigrid_layout.layout_potential_factory`).
        potential_factory: Φ per episode, built after each reset.
        scale: the count bonus's scale.
        **shaping: further keyword arguments of ``PotentialShaping`` (``end_mode``, ...).

    Example:
        >>> import pytest; _ = pytest.importorskip("minigrid")  # needs abshape[minigrid]
        >>> import gymnasium as gym
        >>> env = explore_and_shape(gym.make("MiniGrid-Empty-5x5-v0"), 0.9,
        ...                         potential=lambda obs: 0.0, scale=0.5)
        >>> _ = env.reset(seed=0)
        >>> _, reward, *_, info = env.step(1)
        >>> reward, info["raw_reward"], info["shaping_bonus"]
        (0.5, 0.0, 0.0)
    """
    from abshape.shaping import PotentialShaping

    shaped = PotentialShaping(env, potential, gamma, potential_factory=potential_factory,
                              **shaping)
    return count_bonus(shaped, scale)
