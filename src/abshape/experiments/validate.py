"""The validation helper of the experiment layers (moved to :mod:`abshape.validation`).

Re-exported here, its import path before the move: every config layer, the learners' included,
now checks its fields through the one helper in :mod:`abshape.validation`.
"""

from __future__ import annotations

from abshape.validation import (
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_name,
    check_number,
)

__all__ = ["check_bool", "check_choice", "check_int", "check_keys", "check_name",
           "check_number"]
