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
"""

from __future__ import annotations

import itertools
from typing import Any

from abshape.experiments import stats
from abshape.experiments.config import ClaimSpec, ExperimentConfig

FLAT_TOL = 1e-6
REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT = "not reproduced"
INCONCLUSIVE = "inconclusive"


def _reach(summary: dict[str, Any], c: str) -> str:
    s = summary[c]
    gap = max(s["final_relative_gap"])
    return (f"{c}: {s['n_reached']}/{s['runs']} runs reach the optimum (worst final E[length] "
            f"{100 * gap:+.1f}% from it)")


def _iqm_text(summary: dict[str, Any], c: str) -> str:
    r = summary[c]["episodes_to_optimum_iqm"]
    if r["iqm"] is None:
        return f"{c}: IQM episodes-to-optimum not reached"
    hi = "never" if r["ci_high"] is None else f"{r['ci_high']:.0f}"
    return f"{c}: IQM {r['iqm']:.0f} episodes (95% CI {r['ci_low']:.0f}-{hi})"


def _poi(summary: dict[str, Any], a: str, b: str, seed: int = 0) -> dict[str, float]:
    return stats.probability_of_improvement_ci(summary[a]["episodes_to_optimum"],
                                               summary[b]["episodes_to_optimum"], seed=seed)


def evaluate_claim(claim: ClaimSpec, summary: dict[str, Any]) -> dict[str, Any]:
    """Decide one claim; returns the claim's dict with ``verdict`` and ``measured`` text."""
    cs = claim.curves
    out: dict[str, Any] = claim.to_dict()
    if claim.check == "all_converge":
        fracs = [summary[c]["n_reached"] / summary[c]["runs"] for c in cs]
        verdict = REPRODUCED if min(fracs) == 1.0 else PARTLY if min(fracs) >= 0.5 else NOT
        measured = "; ".join(_reach(summary, c) for c in cs)
    elif claim.check == "never_converges":
        fracs = [summary[c]["n_reached"] / summary[c]["runs"] for c in cs]
        verdict = REPRODUCED if max(fracs) == 0.0 else PARTLY if max(fracs) <= 0.5 else NOT
        measured = "; ".join(_reach(summary, c) for c in cs)
    elif claim.check == "converges_within":
        bound = claim.episodes or 0
        c = cs[0]
        e2o = summary[c]["episodes_to_optimum"]
        within = sum(v is not None and v <= bound for v in e2o)
        iqm = summary[c]["episodes_to_optimum_iqm"]["iqm"]
        verdict = (REPRODUCED if within == len(e2o)
                   else PARTLY if iqm is not None and iqm <= bound else NOT)
        measured = f"{within}/{len(e2o)} runs within {bound} episodes; {_iqm_text(summary, c)}"
    elif claim.check in ("faster", "ordered"):
        pairs = list(itertools.pairwise(cs))
        pois = [_poi(summary, a, b) for a, b in pairs]
        texts = [f"P({a} faster than {b}) = {p['p']:.2f} (95% CI {p['ci_low']:.2f}-"
                 f"{p['ci_high']:.2f})" for (a, b), p in zip(pairs, pois, strict=True)]
        if all(p["ci_low"] > 0.5 for p in pois):
            verdict = REPRODUCED
        elif claim.check == "faster":
            verdict = NOT if pois[0]["ci_high"] < 0.5 else INCONCLUSIVE
        else:
            verdict = PARTLY if all(p["p"] >= 0.5 for p in pois) else NOT
        measured = "; ".join(texts + [_iqm_text(summary, c) for c in cs])
    elif claim.check in ("flat_before_goal", "varies_before_goal"):
        parts = []
        ok_all = True
        testable = 0
        for c in cs:
            spans = summary[c]["returns_before_first_goal_range"]
            firsts = summary[c]["first_goal_episode"]
            for span, k in zip(spans, firsts, strict=True):
                if span is None or (k is not None and k < 2):
                    continue
                testable += 1
                ok = span < FLAT_TOL if claim.check == "flat_before_goal" else span > FLAT_TOL
                ok_all &= ok
            finite = [s for s in spans if s is not None]
            span_txt = f"max span {max(finite):.3g}" if finite else "no episodes"
            parts.append(f"{c}: first goal at episodes {firsts}; span of the returns before "
                         f"it per run: {span_txt}")
        verdict = INCONCLUSIVE if testable == 0 else REPRODUCED if ok_all else NOT
        measured = "; ".join(parts)
    else:  # pragma: no cover - validated in the config
        raise AssertionError(claim.check)
    out["verdict"] = verdict
    out["measured"] = measured
    return out


def evaluate_claims(config: ExperimentConfig, summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Every claim of a figure, decided."""
    return [evaluate_claim(c, summary) for c in config.claims]


def comparisons(summary: dict[str, Any], seed: int = 0) -> list[dict[str, Any]]:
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
