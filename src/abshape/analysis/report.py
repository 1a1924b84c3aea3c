"""A markdown section of the reproduction report: the Theorem 1 quantities of each abstraction."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from abshape.analysis.quality import AbstractionReport


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "∞"
        return f"{x:.3g}"
    return str(x)


def report_section(reports: Mapping[str, AbstractionReport],
                   measured: Mapping[str, Mapping[str, Any]] | None = None,
                   title: str = "Abstraction quality (Theorem 1)") -> str:
    """Markdown: one row per abstraction with δ, ε, the bound, the value loss and ρ* vs ρ^{b*}.

    Args:
        reports: label (e.g. ``"M2"``, ``"M2(b)"``) → report, in display order.
        measured: optional extra columns per label, e.g. ``{"M2": {"episodes to optimum": 310}}``
            (the experiments put Fig. 7's measured slowdown here); columns appear in first-seen
            order, missing cells as "-".
        title: the section heading (level 2).

    Example:
        >>> from abshape.analysis import analyze_map
        >>> text = report_section({"M2": analyze_map("rooms4")}, {"M2": {"episodes": 12}})
        >>> "| M2 | rooms4 | yes | 0 | 0 | 0 |" in text, "episodes" in text
        (True, True)
    """
    measured = measured or {}
    extra_cols: list[str] = []
    for row in measured.values():
        for col in row:
            if col not in extra_cols:
                extra_cols.append(col)
    head = ["abstraction", "map", "goal consistent", "δ", "ε", "bound (Eq. 17)",
            "value loss L", "cells ρ* ≠ ρ^{b*}", "V*(start) − V^{ρ^{b*}}(start)", *extra_cols]
    lines = [f"## {title}", ""]
    any_report = next(iter(reports.values()), None)
    if any_report is not None:
        limit = ("no time limit" if any_report.time_limit is None else
                 f"a memoryless time limit of mean T = {any_report.time_limit} "
                 f"(truncation w.p. 1/T per step)")
        lines += [
            f"Ground γ = {any_report.gamma:g}, room-level γ_φ = {any_report.abstract_gamma:g}. "
            f"The biased MDP M^b is the ground MDP with reward R + γΦ(s') − Φ(s), "
            f"Φ = V*_φ ∘ φ, and {limit}, the last potential {any_report.end_mode}; ρ^{{b*}} is "
            "its optimal policy, ρ* the ground MDP's. ε compares their exit distributions "
            "p(s'_φ, k | s, ·) exactly; the value loss is max_s |V*(s) − V^{ρ^{b*}}(s)| on the "
            "ground MDP (Def. 4). See docs/analysis.md for the definitions.",
            "",
        ]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, r in reports.items():
        start_gap = (None if r.start_value is None or r.start_value_biased_policy is None
                     else r.start_value - r.start_value_biased_policy)
        cells = [label, str(r.extra.get("map", r.name)), _fmt(r.goal_consistent),
                 _fmt(r.delta), _fmt(r.epsilon), _fmt(r.bound), _fmt(r.value_loss),
                 str(r.policies_differ), _fmt(start_gap)]
        row = measured.get(label, {})
        cells += [_fmt(row.get(col)) for col in extra_cols]
        lines.append("| " + " | ".join(cells) + " |")
    vacuous = [label for label, r in reports.items() if r.bound >= 1.0]
    if vacuous:
        lines += ["", "A bound of 1 or more says nothing in a Goal MDP (values lie in [0, 1]): "
                  f"vacuous for {', '.join(vacuous)}."]
    return "\n".join(lines) + "\n"
