"""Gymnasium ids of the built-in domains, registered by ``import abshape``.

Any import of abshape registers them (``import abshape`` runs :func:`register_envs`), so
``gym.make("abshape/Rooms8-v0")`` works after ``import abshape``; registering imports only
Gymnasium, the env modules load when :func:`gymnasium.make` builds an env. Gymnasium's own
``"module:id"`` form, ``gym.make("abshape:abshape/Rooms8-v0")``, needs no import at all. The
ids and their time limits are listed in the user guide (docs/guide.md, "Gymnasium envs").

Ground grids carry the paper's time limits (:data:`abshape.envs.maps.TIME_LIMITS`); abstract room
levels carry 30 steps [ref]. ``...AbstractB`` and ``...AbstractC`` are the modelling-error variants
M2(b) (extra edge p-G) and M2(c) (p-G and b-p) of Fig. 7.

Every id is registered with ``disable_env_checker=True``: :func:`gymnasium.make` adds no
:class:`~gymnasium.wrappers.PassiveEnvChecker` (the envs pass Gymnasium's ``check_env`` in the
test suite, and the wrapper costs a call per step). The ground grids
(``abshape/Rooms4-v0``, ``abshape/Rooms8-v0``, the hot loop of the generic learners) also use
``order_enforce=False``: no :class:`~gymnasium.wrappers.OrderEnforcing` (15% of the generic
learner's time on 8-rooms). A user-visible change: ``step`` before the first ``reset`` raises a
``TypeError`` from :class:`~gymnasium.wrappers.TimeLimit` instead of Gymnasium's
``ResetNeeded``, and ``render`` before ``reset`` draws the start cell instead of raising. Pass
``disable_env_checker=False`` to :func:`gymnasium.make` to get the checker back; wrap
:class:`~gymnasium.wrappers.OrderEnforcing` yourself to get the order check.
"""

from __future__ import annotations

from abshape._registration import ENV_SPECS, register_envs

__all__ = ["ENV_SPECS", "register_envs"]
