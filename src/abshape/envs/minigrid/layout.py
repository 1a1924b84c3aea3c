"""What a pinned MiniGrid layout is made of: its fixed cells, its doors and its movable objects.

:func:`scan` reads a freshly reset env once: the cells that never change (walls, floor, goals,
lava), the doors (whose state changes), and the movable objects (keys, balls, boxes and what the
boxes hold), grouped so that identical objects the env cannot tell apart share a group (their
cells are sorted in a state's key, so swapping them is the same state). An object the env holds
a reference to (``self.obj``, the object to fetch), a box, or an object inside a box is a group
of its own: the env's ``step`` may tell it apart (MiniGrid compares objects by identity).
:func:`check_minigrid` refuses envs whose dynamics are random, with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from abshape.core import AbshapeError

N_ACTIONS = 7
"""MiniGrid's actions: left, right, forward, pickup, drop, toggle, done."""

ACTION_NAMES: tuple[str, ...] = ("left", "right", "forward", "pickup", "drop", "toggle", "done")

END_KINDS: tuple[str, ...] = ("none", "goal", "failure")
"""Codes of :attr:`MiniGridIndex.entry_kind`: 0 no end, 1 a goal (a reward), 2 another end."""

DOOR_STATES: tuple[str, ...] = ("open", "closed", "locked")
"""Door states, coded as MiniGrid encodes them (0 open, 1 closed, 2 locked)."""

STATIC_TYPES = frozenset({"wall", "floor", "goal", "lava"})
MOVABLE_TYPES = frozenset({"key", "ball", "box"})
END_TYPES = frozenset({"goal", "lava"})

CARRIED = -1
"""An object's code in a state's key while the agent carries it."""
INSIDE = -2
"""An object's code while it lies inside its box (the box is on the grid or carried)."""
GONE = -3
"""An object's code once it has left the world (a box opened: MiniGrid replaces it by what it
held)."""

ENDED_GOAL = -11
"""The last element of the key of an end state off the goal tiles reached by a goal (a reward)."""
ENDED_FAILURE = -12
"""The same for an end without a reward (e.g. picking up the wrong object)."""

RANDOM_ENVS = {"DynamicObstaclesEnv": "its obstacles move at random at every step"}
"""MiniGrid envs refused by class, with the reason: their ``step`` draws random numbers."""


def minigrid_env_class() -> Any:
    """MiniGrid's base env class, importing minigrid (which registers its ids) on first use."""
    try:
        from minigrid.minigrid_env import MiniGridEnv
    except ImportError as err:
        raise AbshapeError(
            "MiniGrid is not installed; install the extra: pip install 'abshape[minigrid]' "
            "(minigrid==3.2.0)"
        ) from err
    return MiniGridEnv


def env_name(base: Any) -> str:
    """The env's registered id, or its class name."""
    spec = getattr(base, "spec", None)
    return str(getattr(spec, "id", None) or type(base).__name__)


def check_minigrid(env: Any) -> Any:
    """The unwrapped MiniGrid env of ``env``, or a one-line error saying why it is refused."""
    cls = minigrid_env_class()
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, cls):
        raise AbshapeError(
            f"{env_name(base)} is not a MiniGrid env (minigrid.minigrid_env.MiniGridEnv); "
            "MiniGrid layouts only: for toy-text envs use TabularMDP.from_gymnasium"
        )
    for klass in type(base).__mro__:
        reason = RANDOM_ENVS.get(klass.__name__)
        if reason is not None:
            raise AbshapeError(f"{env_name(base)}: {reason}, so its dynamics are random and "
                               "a layout has no deterministic exact model")
    return base


def reset_layout(env: Any, layout_seed: int) -> Any:
    """``env.reset(seed=layout_seed)``, with the WFC envs' missing pieces refused in one line.

    MiniGrid's Wave Function Collapse envs (``MiniGrid-WFC-*``) read a pattern image at every
    reset (``minigrid/envs/wfc/patterns/*.png``), with imageio, from minigrid's optional extra
    ``minigrid[wfc]``. The minigrid 3.2.0 wheel and sdist on PyPI do not ship those images, so
    installing the extra does not make them work: :func:`wfc_missing` says what is missing (the
    image, the extra, or both), before any work.

    Raises:
        AbshapeError: naming the missing pattern file, or the extra.
    """
    import gymnasium as gym

    base = getattr(env, "unwrapped", env)
    missing = wfc_missing(base)
    if missing is not None:
        raise AbshapeError(f"{env_name(base)} {missing}")
    try:
        return env.reset(seed=layout_seed)
    except gym.error.DependencyNotInstalled as err:
        raise AbshapeError(f"{env_name(base)} needs an optional dependency: {err}") from None


WFC_SOURCE = "https://github.com/Farama-Foundation/Minigrid"
"""Where minigrid's WFC pattern images are (its source tree; not its PyPI packages)."""


def wfc_missing(base: Any) -> str | None:
    """What a WFC env (one with a ``config.pattern_path``) lacks to reset, in words; else None.

    Its pattern image, if the file is not there (the installed minigrid does not ship it); else
    imageio, minigrid's extra ``minigrid[wfc]``, if it cannot be imported.

    Example:
        >>> wfc_missing(object()) is None   # not a WFC env
        True
    """
    import importlib.util
    from pathlib import Path

    pattern = getattr(getattr(base, "config", None), "pattern_path", None)
    if pattern is None:
        return None
    try:
        imageio = importlib.util.find_spec("imageio") is not None
    except ValueError:  # (a module of that name without a spec: treated as missing)
        imageio = False
    extra = "imageio (minigrid's extra: pip install 'minigrid[wfc]')"
    if not Path(pattern).is_file():
        from importlib.metadata import PackageNotFoundError, version

        import minigrid

        try:
            installed = f"minigrid {version('minigrid')}"
        except PackageNotFoundError:  # pragma: no cover - minigrid from a source tree
            installed = "minigrid"
        shown = Path(pattern)
        if shown.is_relative_to(Path(minigrid.__file__).parents[1]):  # (the package's own)
            shown = shown.relative_to(Path(minigrid.__file__).parents[1])
        return (f"reads the pattern image {shown.as_posix()}, which the installed {installed} "
                f"lacks (its wheel and sdist on PyPI ship no WFC patterns, so the extra "
                f"minigrid[wfc] alone does not help): install minigrid from its source tree "
                f"({WFC_SOURCE}){'' if imageio else ' and ' + extra}")
    if not imageio:
        return f"needs {extra}"
    return None


@dataclass(frozen=True)
class Layout:
    """The fixed part of a layout and its live mutable objects.

    Attributes:
        static: per cell, ``(type, color)`` of a wall, floor, goal, lava or door, or None.
        door_cells: the cell code ``x + width * y`` of each door.
        doors: the door objects, in that order.
        groups: ``(type, color)`` of each group of objects, in key order.
        group_sizes: the number of objects of each group.
        objs: the objects of each group.
        container: ``id(object) -> box`` for each object inside a box.
        boxes: whether the layout holds a box.
    """

    static: tuple[tuple[str, str] | None, ...]
    door_cells: tuple[int, ...]
    doors: list[Any]
    groups: tuple[tuple[str, str], ...]
    group_sizes: tuple[int, ...]
    objs: list[list[Any]]
    container: dict[int, Any]
    boxes: bool


def _referenced(base: Any) -> set[int]:
    """``id`` of each world object the env holds in an attribute (or a list, tuple, dict)."""
    from minigrid.core.world_object import WorldObj

    out: set[int] = set()
    for v in vars(base).values():
        items = (v.values() if isinstance(v, dict) else v if isinstance(v, list | tuple)
                 else (v,))
        for o in items:
            if isinstance(o, WorldObj):
                out.add(id(o))
    return out


def _movable(base: Any, o: Any, c: int, w: int) -> None:
    if o.type not in MOVABLE_TYPES:
        where = "carried" if c < 0 else f"at ({c % w}, {c // w})"
        raise AbshapeError(
            f"{env_name(base)}: MiniGrid object {o.type!r} {where} is not supported; "
            f"supported: {', '.join(sorted(STATIC_TYPES | MOVABLE_TYPES))}, door"
        )


def scan(base: Any) -> Layout:
    """The layout of a reset env; refuses objects it cannot model (one line, naming the cell)."""
    cells = base.grid.grid
    w = base.grid.width
    static: list[tuple[str, str] | None] = []
    door_cells: list[int] = []
    doors: list[Any] = []
    plain: dict[tuple[str, str], list[Any]] = {}
    singles: list[Any] = []
    container: dict[int, Any] = {}
    referenced = _referenced(base)

    def add(o: Any, c: int, box: Any) -> None:
        _movable(base, o, c, w)
        if box is not None:
            container[id(o)] = box
        if o.type == "box" or box is not None or id(o) in referenced:
            singles.append(o)
        else:
            plain.setdefault((o.type, o.color), []).append(o)
        inner = getattr(o, "contains", None) if o.type == "box" else None
        if inner is not None:
            add(inner, c, o)

    for c, o in enumerate(cells):
        if o is None or o.type not in STATIC_TYPES | {"door"}:
            static.append(None)
            if o is not None:
                add(o, c, None)
            continue
        static.append((o.type, o.color))
        if o.type == "door":
            door_cells.append(c)
            doors.append(o)
    if base.carrying is not None:
        add(base.carrying, -1, None)
    names = sorted(plain)
    groups = [*names, *((o.type, o.color) for o in singles)]
    objs = [*(plain[g] for g in names), *([o] for o in singles)]
    return Layout(tuple(static), tuple(door_cells), doors, tuple(groups),
                  tuple(len(g) for g in objs), objs, container,
                  any(o.type == "box" for g in objs for o in g))


def _region(base: Any, layout: Layout) -> tuple[int, int]:
    """``(n_agent_cells, n_object_cells)``: cells the agent may reach, cells objects may lie on.

    Doors count as passable, goal and lava cells are entered but not left.
    """
    w, h = base.grid.width, base.grid.height
    start = int(base.agent_pos[0]) + w * int(base.agent_pos[1])
    seen = {start}
    todo = [start]
    free = 0
    while todo:
        c = todo.pop()
        s = layout.static[c]
        if s is None:
            free += 1
        if s is not None and s[0] in END_TYPES:
            continue
        x, y = c % w, c // w
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < w and 0 <= ny < h:
                n = nx + w * ny
                t = layout.static[n]
                if n not in seen and (t is None or t[0] != "wall"):
                    seen.add(n)
                    todo.append(n)
    return len(seen), free


def state_bound(base: Any, layout: Layout) -> int:
    """An upper bound on the reachable states of a layout, cheap to compute (an estimate only).

    Agent cells x 4 directions x door states (2, or 3 if locked) x the ways to place each group
    of identical objects on the free cells or in the agent's hands (a box or what it holds: also
    inside, or gone). The search itself stops at the states actually reachable, usually far
    fewer (each object moves only where the agent carries it).
    """
    n_agent, n_free = _region(base, layout)
    bound = n_agent * 4
    for d in layout.doors:
        bound *= 3 if d.is_locked else 2
    for objs, n in zip(layout.objs, layout.group_sizes, strict=True):
        extra = 2 if objs[0].type == "box" or id(objs[0]) in layout.container else 0
        bound *= math.comb(n_free + 1 + extra, n)
    return bound
