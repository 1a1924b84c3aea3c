"""Success-rate curves (moved to :mod:`abshape.experiments.summary`).

The record of fig6's and fig6-grid's curves, :class:`SuccessCurveSummary`, and its builder live
with the other summary records; they are re-exported here, their import path before the move.
"""

from __future__ import annotations

from abshape.experiments.summary import (
    SUCCESS_LEVEL,
    SuccessCurveSummary,
    steps_to_success,
    success_summary,
)

__all__ = ["SUCCESS_LEVEL", "SuccessCurveSummary", "steps_to_success", "success_summary"]
