"""Deprecated: this module is :mod:`abshape.agents.ppo.ppo_config` now (named for its role).

Its names still resolve here, with a :class:`DeprecationWarning`
(:data:`abshape.history.MOVED_MODULES`).
"""

from __future__ import annotations

from abshape.history import moved_names

__getattr__ = moved_names(__name__)
