"""One state's successors through the env's own ``step``: the search's inner loop, in one place.

:class:`Stepper` restores a state into the env, calls the env's own ``step`` for each of the 7
actions and codes what each step left (:meth:`MiniGridIndex.coders
<abshape.envs.minigrid.index.MiniGridIndex.coders>`). The sequential search
(:func:`~abshape.envs.minigrid.search.minigrid_model`) and the parallel one
(:mod:`~abshape.envs.minigrid.frontier`) both expand states with it and only number the
successors themselves, in the same breadth-first order, so their models are the same.

What it saves against a plain restore before every action (the same steps, the same codes):
the agent's position is set again only where a step replaced it (a turn, a pickup, a toggle
leave the position object as it was: checked by identity), and the coder is told the cell of
the position it sets (``seen``), so the position is not converted back; doors and objects are
restored only where a step changed them (their part of the code differs); the
:class:`Watch` is scheduled by a countdown.
"""

from __future__ import annotations

from typing import Any

from abshape.core import AbshapeError
from abshape.envs.minigrid.codes import OFFSET
from abshape.envs.minigrid.index import MiniGridIndex
from abshape.envs.minigrid.layout import ACTION_NAMES, END_TYPES, N_ACTIONS, Layout, env_name

_TRACKED = frozenset({"agent_pos", "agent_dir", "carrying", "step_count", "gen_obs"})
"""The env's attributes that are the state (or reset by the search): the rest must not change."""

WATCH_ALL = 512
"""The first steps that are all watched (:class:`Watch`)."""
WATCH_EVERY = 61
"""After them, one step in this many is."""

_MISSING: Any = object()


class Watch:
    """Refuses an env whose ``step`` changes what the state does not hold, or draws at random.

    Every attribute of the env outside the state keeps its value (the same object) across a
    step, and the env's random generator its state: checked on the first :data:`WATCH_ALL`
    steps of the search and on one step in :data:`WATCH_EVERY` after them (a change shows at
    once: the same code runs at every step).
    """

    def __init__(self, base: Any) -> None:
        self.base = base
        self.fixed = [(k, v) for k, v in vars(base).items() if k not in _TRACKED]

    def rng(self) -> Any:
        """The state of the env's random generator (None where it has none yet)."""
        rng = getattr(self.base, "_np_random", None)
        return None if rng is None else rng.bit_generator.state

    def step(self, action: int) -> Any:
        """The env's ``step(action)``, checked (:meth:`check`)."""
        before = self.rng()
        result = self.base.step(action)
        self.check(before)
        return result

    def check(self, before: Any) -> None:
        """Refuses the env if a step changed an attribute outside the state or drew at random."""
        names = vars(self.base)
        for k, v in self.fixed:
            if names.get(k, _MISSING) is not v:
                self._refuse(f"changes its attribute {k!r}")
        if len(names) - len(_TRACKED & names.keys()) != len(self.fixed):
            new = sorted(set(names) - _TRACKED - {k for k, _ in self.fixed})
            self._refuse(f"adds the attribute {new[0]!r}")
        if self.rng() != before:
            self._refuse("draws random numbers (np_random), so its dynamics are random")

    def _refuse(self, what: str) -> None:
        raise AbshapeError(f"{env_name(self.base)}: its step {what}, which this model's state "
                           "does not hold; it cannot be modelled exactly")


class Stepper:
    """Expands states of one layout through the env's own ``step`` (see the module docstring).

    Args:
        base: the unwrapped env, reset to the layout (its state now is the search's start).
        index: the layout's index (of no state yet: what the codes are made by).
        layout: the layout (:func:`~abshape.envs.minigrid.layout.scan`).
        name: the env and layout seed, for refusals.

    Attributes:
        start: the code of the env's state when the stepper was made.
    """

    def __init__(self, base: Any, index: MiniGridIndex, layout: Layout, name: str) -> None:
        self.base = base
        self.index = index
        self.name = name
        self.codec = index.codec
        self.rest_of = self.codec.rest
        self.width = index.width
        self.radix = self.codec.radix
        self.code_of, self.seen = index.coders(base)
        self.end_tile = [s is not None and s[0] in END_TYPES for s in layout.static]
        self.watch = Watch(base)
        self.watched = 0  # steps so far, up to WATCH_ALL
        self.countdown = 1  # steps until the next watched one
        self.start = self.code_of()
        # the doors' and objects' part of the env's state now (None: not known)
        self.cur_rest: int | None = self.start % self.rest_of if self.start >= 0 else None

    def expand(self, code: int) -> list[int]:
        """Each action's successor code and end kind, flat: 14 integers, action 0 first.

        The end kind is 0 (none), 1 (a goal: terminated with a positive reward) or 2 (another
        end); a successor that is an end off the goal and lava tiles is coded
        ``~(2 * code + (kind == 2))`` (:mod:`~abshape.envs.minigrid.codes`).

        Raises:
            AbshapeError: if a step pays a reward without ending the episode, enters a goal or
                lava tile without ending it, or ends it with a negative reward; or changes what
                the state does not hold (:class:`Watch`).
        """
        base = self.base
        code_of = self.code_of
        rest_of = self.rest_of
        end_tile = self.end_tile
        agent, rest = divmod(code, rest_of)
        cell4 = agent - agent % 4
        d = agent % 4
        w = self.width
        pos = (agent // 4 % w, agent // 4 // w)
        cur_rest = self.cur_rest
        step = base.step
        countdown = self.countdown
        out: list[int] = []
        for a in range(N_ACTIONS):
            if cur_rest != rest:  # a door or an object differs: restore them
                self._restore(code, cur_rest)
            if base.agent_pos is not pos:
                base.agent_pos = pos
                self.seen(pos, cell4)
            base.agent_dir = d
            base.step_count = 0
            countdown -= 1
            if countdown:
                _, reward, terminated, _, _ = step(a)
            else:
                _, reward, terminated, _, _ = self.watch.step(a)
                self.watched += 1
                countdown = 1 if self.watched < WATCH_ALL else WATCH_EVERY
            c2 = code_of()
            agent2, now = divmod(c2, rest_of)
            cur_rest = now if c2 >= 0 else None  # (-1: not a state; restored in full)
            k = 0
            if terminated:
                k = 1 if float(reward) > 0 else 2
                if k == 2 and float(reward) < 0:
                    self._negative_end(code, a, float(reward))
                if not end_tile[agent2 // 4]:
                    c2 = ~(2 * c2 + (k == 2))
            elif reward != 0 or end_tile[agent2 // 4]:
                self._unmodelled(code, a, float(reward))
            out.append(c2)
            out.append(k)
        self.cur_rest = cur_rest
        self.countdown = countdown
        return out

    def _restore(self, code: int, cur_rest: int | None) -> None:
        """The state ``code`` into the env, whose doors' and objects' part is ``cur_rest`` now.

        The objects are lifted off the grid from their codes in ``cur_rest`` (where known).
        """
        lift = None
        if cur_rest is not None:
            lift = []
            radix = self.radix
            for _ in range(self.codec.n_objects):
                cur_rest, c = divmod(cur_rest, radix)
                lift.append(c - OFFSET)
        self.index._restore(self.base, self.codec.decode(code), lift)

    def _unmodelled(self, code: int, a: int, reward: float) -> None:
        raise AbshapeError(
            f"{self.name}: action {ACTION_NAMES[a]} from "
            f"{self.index._describe_key(self.codec.decode(code))} pays {reward:g} without ending "
            "the episode or enters a goal or lava tile without ending it, which this model "
            "does not cover"
        )

    def _negative_end(self, code: int, a: int, reward: float) -> None:
        raise AbshapeError(
            f"{self.name}: action {ACTION_NAMES[a]} from "
            f"{self.index._describe_key(self.codec.decode(code))} pays {reward:g}; this model "
            "covers ends with a positive reward or none")
