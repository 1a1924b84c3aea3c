"""The one wall around third-party envs: their errors and hangs become one line.

Gymnasium and MiniGrid check their keyword arguments with ``assert`` and plain Python errors
(``KeyError: '9x9'`` for FrozenLake's ``map_name``, a bare ``AssertionError`` for MiniGrid's
``size=2``, ``ZeroDivisionError`` for ``max_steps=0``), and some of MiniGrid's layout
generators loop for ever on arguments they cannot satisfy (MultiRoom with
``minNumRooms=maxNumRooms=100`` retries room placements without end). Everything abshape does
to a third-party env before the work starts (``gym.make``, the layout's ``reset``, the steps of
the model's enumeration) runs inside :func:`env_wall`: any exception there becomes one
:class:`~abshape.core.AbshapeError` naming the env, its kwargs and the error, and a call that
does not return within ``timeout_s`` seconds is stopped (by a ``SIGALRM`` timer, the one
portable way to interrupt pure-Python code) and reported the same way.

:func:`check_minigrid_args` bounds a MiniGrid layout from its arguments alone (the grid's
width and height, from ``env_kwargs``, the registered kwargs and the class's defaults), so that
a grid too large for an exact model is refused before ``gym.make`` builds it.
"""

from __future__ import annotations

import contextlib
import inspect
import json
import math
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from abshape.core import AbshapeError

GENERATOR_TIMEOUT_S = 3.0
"""Seconds a make or reset of a third-party env may take before it is stopped (MiniGrid's
generators take milliseconds: 0.06 s for a 548 x 548 empty room)."""

_T = TypeVar("_T")


class _Timeout(BaseException):
    """Raised by the watchdog: a BaseException, so the env's ``except Exception`` misses it."""


def describe_env(env_id: str, env_kwargs: dict[str, Any] | None) -> str:
    """``ENV with --env-kwargs {...}`` (or just ``ENV``), as the wall's messages name an env.

    Example:
        >>> describe_env("FrozenLake-v1", {"map_name": "9x9"})
        'FrozenLake-v1 with --env-kwargs {"map_name": "9x9"}'
    """
    if not env_kwargs:
        return env_id
    try:
        text = json.dumps(env_kwargs, sort_keys=False)
    except (TypeError, ValueError):
        text = repr(env_kwargs)
    return f"{env_id} with --env-kwargs {text}"


def error_text(err: BaseException) -> str:
    """``Type: message`` of an exception (``Type`` alone when it has no message).

    Example:
        >>> error_text(KeyError("9x9")), error_text(AssertionError())
        ("KeyError: '9x9'", 'AssertionError (no message)')
    """
    msg = str(err).strip().splitlines()
    name = type(err).__name__
    return f"{name}: {msg[0]}" if msg and msg[0] else f"{name} (no message)"


@contextlib.contextmanager
def _watchdog(timeout_s: float | None) -> Iterator[None]:
    """Raise :class:`_Timeout` in this thread after ``timeout_s`` seconds (main thread only)."""
    usable = (timeout_s is not None and hasattr(signal, "setitimer")
              and threading.current_thread() is threading.main_thread())
    if not usable:
        yield
        return

    def fire(signum: int, frame: Any) -> None:
        raise _Timeout

    previous = signal.signal(signal.SIGALRM, fire)
    old_delay, old_interval = signal.setitimer(signal.ITIMER_REAL, float(timeout_s or 0.0))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        if old_delay:  # an outer timer keeps running
            signal.setitimer(signal.ITIMER_REAL, old_delay, old_interval)


def env_wall(what: str, env_id: str, env_kwargs: dict[str, Any] | None,
             call: Callable[[], _T], timeout_s: float | None = GENERATOR_TIMEOUT_S,
             where: str = "") -> _T:
    """``call()``, with any error or hang of the third-party env turned into one line.

    Args:
        what: what ``call`` does to the env, a verb for the message (``"make"``, ``"reset"``).
        env_id: the env's id.
        env_kwargs: its ``gym.make`` keyword arguments.
        call: the work.
        timeout_s: stop ``call`` after this many seconds (None: no bound; the bound holds in the
            main thread of POSIX systems, elsewhere ``call`` runs unbounded).
        where: appended to the env's name in the message (``" (layout seed 0)"``).

    Raises:
        AbshapeError: ``cannot WHAT ENV with --env-kwargs {...}: Type: message`` for any
            exception but ``AbshapeError`` (passed on as it is) and ``KeyboardInterrupt``, or
            ``...: it did not return within T s`` for a hang.

    Example:
        >>> env_wall("make", "FrozenLake-v1", {"map_name": "9x9"}, lambda: {}["9x9"])
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: cannot make FrozenLake-v1 with --env-kwargs {"map_name": \
"9x9"}: KeyError: '9x9'; check the env's own arguments
    """
    head = f"cannot {what} {describe_env(env_id, env_kwargs)}{where}"
    try:
        with _watchdog(timeout_s):
            return call()
    except AbshapeError:
        raise
    except _Timeout:
        raise AbshapeError(
            f"{head}: it did not return within {timeout_s:g} s (the env's generator cannot "
            "satisfy its arguments, or the layout is too large); change the kwargs") from None
    except Exception as err:  # the env's own checks: assert, KeyError, ZeroDivisionError ...
        raise AbshapeError(f"{head}: {error_text(err)}; check the env's own arguments"
                           ) from None


_DIM_KEYS = ("size", "grid_size", "width", "height")


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(min(v, 1e300))  # ints beyond a float's range are huge, not an error
    return None if math.isnan(f) else f


def _class_defaults(entry_point: Any) -> dict[str, Any]:
    """The keyword defaults of a registered env's class (without building it)."""
    try:
        from gymnasium.envs.registration import load_env_creator

        creator = entry_point if callable(entry_point) else load_env_creator(entry_point)
        params = inspect.signature(creator).parameters.values()
    except Exception:  # an entry point we cannot inspect: no defaults, the make will tell
        return {}
    return {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}


def minigrid_grid_shape(env_id: str, env_kwargs: dict[str, Any] | None
                        ) -> tuple[float | None, float | None]:
    """The (width, height) of a MiniGrid layout from its arguments alone (None where unknown).

    From ``env_kwargs``, the id's registered kwargs and its class's defaults: ``width`` and
    ``height``, else ``size`` or ``grid_size``; BabyAI's ``room_size``, ``num_rows`` and
    ``num_cols`` give ``(room_size - 1) num_cols + 1`` by ``(room_size - 1) num_rows + 1``.
    Nothing is built.

    Example:
        >>> import pytest; _ = pytest.importorskip("minigrid")
        >>> minigrid_grid_shape("MiniGrid-Empty-5x5-v0", {"size": 10000})
        (10000.0, 10000.0)
        >>> minigrid_grid_shape("MiniGrid-MultiRoom-N6-v0", {})
        (25.0, 25.0)
    """
    import gymnasium as gym

    spec = gym.spec(env_id)
    kw = {**_class_defaults(spec.entry_point), **spec.kwargs, **(env_kwargs or {})}
    num = {k: _number(kw.get(k)) for k in (*_DIM_KEYS, "room_size", "num_rows", "num_cols")}
    room, rows, cols = num["room_size"], num["num_rows"], num["num_cols"]
    if room is not None and rows is not None and cols is not None:
        return (room - 1) * cols + 1, (room - 1) * rows + 1
    side = num["size"] if num["size"] is not None else num["grid_size"]
    w = num["width"] if num["width"] is not None else side
    h = num["height"] if num["height"] is not None else side
    return w, h


def check_minigrid_args(env_id: str, env_kwargs: dict[str, Any] | None, max_cells: int) -> None:
    """Refuse, before ``gym.make``, a MiniGrid grid of more than ``max_cells`` cells.

    A layout's states grow with its cells (4 directions on each the agent may reach), and
    building and scanning the grid costs memory and time in its cells, so a grid above the
    model's state budget is refused from its arguments alone. An unknown width or height (an
    entry point without size arguments) counts as 1: the state bound after the reset still
    holds. Sizes that are not positive integers are left to the env's own checks (the wall).

    Raises:
        AbshapeError: naming the grid, its cells and the budget.

    Example:
        >>> import pytest; _ = pytest.importorskip("minigrid")
        >>> check_minigrid_args("MiniGrid-Empty-5x5-v0", {"size": 10000}, 300_000)
        Traceback (most recent call last):
        ...
        abshape.core.AbshapeError: MiniGrid-Empty-5x5-v0 with --env-kwargs {"size": 10000}: a \
10000 x 10000 grid (100,000,000 cells) is above the exact model's budget of 300,000 cells \
(max_states); pick a smaller size
    """
    w, h = minigrid_grid_shape(env_id, env_kwargs)
    cells = max(w or 1.0, 1.0) * max(h or 1.0, 1.0)
    if cells > max_cells:
        shown = "?" if w is None else f"{w:.0f}", "?" if h is None else f"{h:.0f}"
        count = f" ({cells:,.0f} cells)" if math.isfinite(cells) and cells < 1e18 else ""
        raise AbshapeError(
            f"{describe_env(env_id, env_kwargs)}: a {shown[0]} x {shown[1]} grid{count} is "
            f"above the exact model's budget of {max_cells:,} cells (max_states); pick a "
            "smaller size")
