"""The paper's claims, decided on the measured runs by fixed rules (never tuned per result).

Verdicts: ``reproduced``, ``partly reproduced``, ``not reproduced``, ``inconclusive``. The rules:

- ``all_converge``: every run of every named curve ends at the optimum (stays within tolerance
  from some evaluation to the end): reproduced; at least half the runs of each curve: partly.
- ``never_converges``: no run of the curves reaches the optimum: reproduced; at most half: partly.
- ``converges_within`` (E episodes): every run reaches it within E episodes: reproduced; the IQM
  of episodes-to-optimum is within E: partly.
- ``faster`` (a, b): the probability that a run of ``a`` reaches the optimum in fewer episodes
  than a run of ``b`` (ties and never-never count ½) has a 95% bootstrap CI above ½: reproduced;
  below ½: not reproduced (the opposite holds); else inconclusive.
- ``ordered`` (a, b, c, ...): ``faster`` for every consecutive pair: reproduced; every
  consecutive point estimate ≥ ½: partly; else not reproduced.
- ``flat_before_goal``: in every run the shaped returns before the first goal span less than
  1e-6: reproduced.
- ``varies_before_goal``: in every run with ≥ 2 such episodes they span more than 1e-6.

The success-rate experiments (fig6, fig6-grid; the curves are
:class:`~abshape.experiments.summary.SuccessCurveSummary`) have two more, whose verdict is
``holds`` or ``does not hold`` (never reaching 80% greedy success counts as twice the budget):

- ``faster_to_success`` (ours, baseline): fewer median steps to 80% greedy success (equal
  medians: more training reward), and at least the baseline's training reward (fig6).
- ``fastest_and_best`` (ours, baselines...): no more median steps than any baseline and at
  least the best baseline's final greedy success (fig6-grid).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments import stats
from abshape.experiments.experiment_config import ClaimSpec, ExperimentConfig
from abshape.experiments.summary_records import (
    CurveSummary,
    SuccessCurveSummary,
    SuccessVerdict,
    as_curve_summaries,
)

FLAT_TOL = 1e-6
REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT = "not reproduced"
INCONCLUSIVE = "inconclusive"

Curves = Mapping[str, CurveSummary]
Check = Callable[[ClaimSpec, Any], tuple[str, str]]
"""A check: (claim, the figure's curves) -> (verdict, measured text). The curves are
:class:`CurveSummary` records, or :class:`SuccessCurveSummary` ones for the success checks."""


def _reach(summary: Curves, c: str) -> str:
    s = summary[c]
    gap = max(s.final_relative_gap)
    return (f"{c}: {s.n_reached}/{s.runs} runs reach the optimum (worst final E[length] "
            f"{100 * gap:+.1f}% from it)")


def _iqm_text(summary: Curves, c: str) -> str:
    r = summary[c].episodes_to_optimum_iqm
    if r["iqm"] is None:
        return f"{c}: IQM episodes-to-optimum not reached"
    hi = "never" if r["ci_high"] is None else f"{r['ci_high']:.0f}"
    return f"{c}: IQM {r['iqm']:.0f} episodes (95% CI {r['ci_low']:.0f}-{hi})"


def _episodes(entry: CurveSummary | Mapping[str, Any]) -> list[int | None]:
    if isinstance(entry, CurveSummary):
        return entry.episodes_to_optimum
    return list(entry["episodes_to_optimum"])


def _poi(summary: Mapping[str, CurveSummary | Mapping[str, Any]], a: str, b: str,
         seed: int = 0) -> dict[str, float]:
    return stats.probability_of_improvement_ci(_episodes(summary[a]), _episodes(summary[b]),
                                               seed=seed)


def check_all_converge(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """Every run of every curve at the optimum: reproduced; at least half of each: partly."""
    worst = min(summary[c].reached_fraction for c in claim.curves)
    verdict = REPRODUCED if worst == 1.0 else PARTLY if worst >= 0.5 else NOT
    return verdict, "; ".join(_reach(summary, c) for c in claim.curves)


def check_never_converges(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """No run reaches the optimum: reproduced; at most half of each curve: partly."""
    best = max(summary[c].reached_fraction for c in claim.curves)
    verdict = REPRODUCED if best == 0.0 else PARTLY if best <= 0.5 else NOT
    return verdict, "; ".join(_reach(summary, c) for c in claim.curves)


def check_converges_within(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """Every run within E episodes: reproduced; the IQM within E: partly."""
    bound = claim.episodes or 0
    c = claim.curves[0]
    e2o = summary[c].episodes_to_optimum
    within = sum(v is not None and v <= bound for v in e2o)
    iqm = summary[c].episodes_to_optimum_iqm["iqm"]
    verdict = (REPRODUCED if within == len(e2o)
               else PARTLY if iqm is not None and iqm <= bound else NOT)
    return verdict, f"{within}/{len(e2o)} runs within {bound} episodes; {_iqm_text(summary, c)}"


def _pairwise(claim: ClaimSpec, summary: Curves
              ) -> tuple[list[dict[str, float]], str]:
    cs = claim.curves
    pairs = list(itertools.pairwise(cs))
    pois = [_poi(summary, a, b) for a, b in pairs]
    texts = [f"P({a} faster than {b}) = {p['p']:.2f} (95% CI {p['ci_low']:.2f}-"
             f"{p['ci_high']:.2f})" for (a, b), p in zip(pairs, pois, strict=True)]
    return pois, "; ".join(texts + [_iqm_text(summary, c) for c in cs])


def check_faster(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """P(a faster than b) with a 95% CI above ½: reproduced; below ½: not; else inconclusive."""
    pois, measured = _pairwise(claim, summary)
    if all(p["ci_low"] > 0.5 for p in pois):
        return REPRODUCED, measured
    return (NOT if pois[0]["ci_high"] < 0.5 else INCONCLUSIVE), measured


def check_ordered(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """``faster`` for every consecutive pair: reproduced; every estimate >= ½: partly."""
    pois, measured = _pairwise(claim, summary)
    if all(p["ci_low"] > 0.5 for p in pois):
        return REPRODUCED, measured
    return (PARTLY if all(p["p"] >= 0.5 for p in pois) else NOT), measured


def _before_goal(claim: ClaimSpec, summary: Curves, flat: bool) -> tuple[str, str]:
    parts = []
    ok_all = True
    testable = 0
    for c in claim.curves:
        spans = summary[c].returns_before_first_goal_range
        firsts = summary[c].first_goal_episode
        for span, k in zip(spans, firsts, strict=True):
            if span is None or (k is not None and k < 2):
                continue
            testable += 1
            ok_all &= span < FLAT_TOL if flat else span > FLAT_TOL
        finite = [s for s in spans if s is not None]
        span_txt = f"max span {max(finite):.3g}" if finite else "no episodes"
        parts.append(f"{c}: first goal at episodes {firsts}; span of the returns before "
                     f"it per run: {span_txt}")
    verdict = INCONCLUSIVE if testable == 0 else REPRODUCED if ok_all else NOT
    return verdict, "; ".join(parts)


def check_flat_before_goal(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """In every run the shaped returns before the first goal span less than :data:`FLAT_TOL`."""
    return _before_goal(claim, summary, flat=True)


def check_varies_before_goal(claim: ClaimSpec, summary: Curves) -> tuple[str, str]:
    """In every run with >= 2 such episodes they span more than :data:`FLAT_TOL`."""
    return _before_goal(claim, summary, flat=False)


def evaluate_claim(claim: ClaimSpec,
                   summary: Mapping[str, CurveSummary | Mapping[str, Any]]) -> dict[str, Any]:
    """Decide one claim; returns the claim's dict with ``verdict`` and ``measured`` text."""
    out: dict[str, Any] = claim.to_dict()
    check = CHECKS[claim.check]
    out["verdict"], out["measured"] = check(claim, as_curve_summaries(summary))
    return out


def evaluate_claims(config: ExperimentConfig,
                    summary: Mapping[str, CurveSummary | Mapping[str, Any]]
                    ) -> list[dict[str, Any]]:
    """Every claim of a figure, decided."""
    curves = as_curve_summaries(summary)
    return [evaluate_claim(c, curves) for c in config.claims]


def comparisons(summary: Mapping[str, CurveSummary | Mapping[str, Any]],
                seed: int = 0) -> list[dict[str, Any]]:
    """Probability of improvement (episodes-to-optimum) for every ordered pair of curves.

    Example:
        >>> s = {"a": {"episodes_to_optimum": [1, 2]}, "b": {"episodes_to_optimum": [3, None]}}
        >>> comparisons(s)[0]["p_a_faster"]
        1.0
    """
    names = list(summary)
    rows = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            p = _poi(summary, a, b, seed)
            rows.append({"a": a, "b": b, "p_a_faster": p["p"], "ci_low": p["ci_low"],
                         "ci_high": p["ci_high"]})
    return rows


# ------------------------------------------------------------------ success-rate figures (fig6)
class SuccessView(NamedTuple):
    """What the success-rate checks read of a curve (a :class:`SuccessCurveSummary` has it)."""

    steps_to_80pct_success: list[int | None]
    final_cumulative_reward: list[float]
    final_success_rate: float


SuccessCurves = Mapping[str, SuccessCurveSummary | SuccessView]
SuccessCheck = Callable[[SuccessCurves, Sequence[str], int], tuple[bool, str]]
"""A success-rate check: (curves, [ours, *baselines], step budget) -> (holds, measured text)."""


def median_steps(values: Sequence[int | None], never: float) -> float:
    """The median of steps-to-success, a run that never got there counting as ``never``.

    Example:
        >>> median_steps([100, None, 300], never=1000.0)
        300.0
    """
    return float(np.median([never if v is None else v for v in values]))


def _fmt_steps(t: float, never: float) -> str:
    return "never" if t >= never else f"{t:.0f}"


def check_faster_to_success(summary: SuccessCurves, curves: Sequence[str],
                            budget: int) -> tuple[bool, str]:
    """fig6's rule: ours (``curves[0]``) is faster to 80% greedy success than the baseline.

    Faster: fewer median steps (equal medians: more training reward); and ours collects at
    least the baseline's training reward. Never reaching 80% counts as twice the budget.
    """
    never = 2.0 * budget
    ours, base = summary[curves[0]], summary[curves[1]]
    t_base = median_steps(base.steps_to_80pct_success, never)
    t_ours = median_steps(ours.steps_to_80pct_success, never)
    c_base = float(np.mean(base.final_cumulative_reward))
    c_ours = float(np.mean(ours.final_cumulative_reward))
    faster = t_ours < t_base or (t_ours == t_base and c_ours > c_base)
    holds = bool(faster and c_ours >= c_base)
    text = (f"median steps to 80% greedy success: shaped {_fmt_steps(t_ours, never)} vs plain "
            f"{_fmt_steps(t_base, never)}; mean cumulative training reward: shaped "
            f"{c_ours:.1f} vs plain {c_base:.1f}; final greedy success: shaped "
            f"{ours.final_success_rate:.2f} vs plain {base.final_success_rate:.2f}")
    return holds, text


def check_fastest_and_best(summary: SuccessCurves, curves: Sequence[str],
                           budget: int) -> tuple[bool, str]:
    """fig6-grid's rule: ours (``curves[0]``) is the fastest and ends the best.

    Ours needs no more median steps to 80% greedy success than any baseline and ends with at
    least the best baseline's final greedy success.
    """
    never = 2.0 * budget
    med = {v: median_steps(summary[v].steps_to_80pct_success, never) for v in curves}
    ours, others = curves[0], curves[1:]
    holds = (med[ours] <= min(med[v] for v in others)
             and summary[ours].final_success_rate >= max(summary[v].final_success_rate
                                                         for v in others))
    order = (*others, ours)  # the text lists the baselines first
    text = ("median steps to 80% greedy success: "
            + ", ".join(f"{v} {_fmt_steps(med[v], never)}" for v in order)
            + "; final greedy success: "
            + ", ".join(f"{v} {summary[v].final_success_rate:.2f}" for v in order))
    return bool(holds), text


HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"


def _success_check(rule: SuccessCheck) -> Check:
    """The claim check (:data:`Check`) of a success-rate rule; the budget is ``claim.steps``."""

    def check(claim: ClaimSpec, summary: SuccessCurves) -> tuple[str, str]:
        if claim.steps is None:
            raise AbshapeError(f"claim {claim.text!r}: check {claim.check!r} needs the step "
                               "budget (ClaimSpec.steps)")
        holds, text = rule(summary, claim.curves, claim.steps)
        return (HOLDS if holds else DOES_NOT_HOLD), text

    check.__doc__ = rule.__doc__
    return check


SUCCESS_CHECKS: dict[str, SuccessCheck] = {
    "faster_to_success": check_faster_to_success,
    "fastest_and_best": check_fastest_and_best,
}
"""The rules of the success-rate figures as (curves, [ours, *baselines], budget) -> (holds,
text): fig6 ``faster_to_success``, fig6-grid ``fastest_and_best``. As claim checks they are in
:data:`CHECKS`."""

CHECKS: dict[str, Check] = {
    "all_converge": check_all_converge,
    "never_converges": check_never_converges,
    "converges_within": check_converges_within,
    "faster": check_faster,
    "ordered": check_ordered,
    "flat_before_goal": check_flat_before_goal,
    "varies_before_goal": check_varies_before_goal,
    **{name: _success_check(rule) for name, rule in SUCCESS_CHECKS.items()},
}
"""Every claim kind a config can state (``ClaimSpec.check``), with the function deciding it.
Adding a kind: a function here, its name in
:data:`abshape.experiments.experiment_config.CLAIM_CHECKS`
(tabular figures) or :data:`~abshape.experiments.experiment_config.SUCCESS_CLAIM_CHECKS`
(success-rate
experiments)."""


def success_curves(summary: Mapping[str, Any], curves: Sequence[str]
                   ) -> dict[str, SuccessCurveSummary | SuccessView]:
    """The named curves of a success-rate summary (records or ``summary.json`` dicts), typed."""
    return {v: summary[v] if isinstance(summary[v], SuccessCurveSummary | SuccessView)
            else SuccessView(*(summary[v][f] for f in SuccessView._fields)) for v in curves}


def decide_success_claim(claim: ClaimSpec, summary: Mapping[str, Any]) -> SuccessVerdict:
    """Decide a success-rate claim through :data:`CHECKS` (``claim.steps``: the budget)."""
    verdict, text = CHECKS[claim.check](claim, success_curves(summary, claim.curves))
    return SuccessVerdict(claim.text, verdict == HOLDS, verdict, text)


def success_verdict(check: str, claim: str, summary: Mapping[str, Any],
                    curves: Sequence[str], budget: int) -> dict[str, Any]:
    """Decide a success-rate claim: ``{"claim", "holds", "verdict", "text"}`` (fig6's shape).

    ``summary`` maps curve names to :class:`~abshape.experiments.summary.SuccessCurveSummary`
    or their ``summary.json`` dicts.
    """
    spec = ClaimSpec(claim, check, tuple(curves), steps=int(budget))
    return decide_success_claim(spec, summary).to_dict()
