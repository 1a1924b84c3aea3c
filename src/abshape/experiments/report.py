"""The report: ``OUT/report.md`` and ``OUT/report.html`` (images embedded).

The report is rendered from the figures' ``summary.json`` and ``analysis.json`` only (and fig6's
``summary.json``), so what it says is exactly what those files (and, through them, the run
files) say. It reads them as typed records, never as string-keyed dicts: :func:`load_figure`
turns a figure's files into :class:`~abshape.experiments.summary.CurveSummary` per curve and a
:class:`FigureAnalysis` (its :class:`ClaimResult` and :class:`Comparison` rows), and
:func:`load_deep_summary` turns fig6's into a :class:`DeepSummary`
(:class:`~abshape.experiments.summary.SuccessCurveSummary` per curve, a
:class:`~abshape.experiments.summary.SuccessVerdict`),
so a misspelt field is a type error, and a file of another shape an
:class:`~abshape.core.AbshapeError` naming its keys, before any line is written.

The built-in experiments make the paper's reproduction report, with its verdict table; a
config of your own (``--config FILE``, anything that differs from the built-in config of its
name beyond ``runs``) makes a report of its own, titled from the config, without the paper's
verdicts. Experiments with their own driver (:data:`EXTRA_SECTIONS`) add the markdown they
write to ``OUT/NAME/section.md``. Every report ends with its provenance
(:mod:`abshape.experiments.provenance`).

The HTML is converted from the markdown by :func:`abshape.experiments.report_html.markdown_to_html`
(re-exported here), with every PNG inlined as base64.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from abshape.agents.config import TabularConfig
from abshape.agents.registry import learner_spec
from abshape.core import PAPER_AUTHORS, PAPER_TITLE
from abshape.experiments import provenance as prov
from abshape.experiments import stats
from abshape.experiments.experiment_config import FIGURES, ExperimentConfig, load_config
from abshape.experiments.protocol import ReportPart
from abshape.experiments.report_html import markdown_to_html
from abshape.experiments.report_parts import (
    VERDICT_MARK,
    ClaimResult,
    Comparison,
    FigureAnalysis,
    FigureResults,
    Interval,
    MeanStd,
    check_fields,
    extra_section,
    fmt_iqm,
    fmt_num,
    load_figure,
    mean_std_text,
    section_file,
)
from abshape.experiments.report_success import (
    DEEP_CURVES,
    DEEP_FIGURES,
    DEEP_TITLES,
    DeepSection,
    DeepSummary,
    deep_sections,
    deep_table,
    load_deep_summary,
)
from abshape.experiments.results import atomic_write_json, atomic_write_text
from abshape.experiments.summary import CurveSummary

EXTRA_SECTIONS = ("scaling", "envs", "minigrid")
"""The built-in experiments whose own ``section.md`` the report includes last
(:mod:`abshape.experiments.catalog` is the table; this is its view, kept for old imports)."""

__all__ = [
    "DEEP_CURVES",
    "DEEP_FIGURES",
    "DEEP_TITLES",
    "EXTRA_SECTIONS",
    "PAPER_TITLE",
    "VERDICT_MARK",
    "ClaimResult",
    "Comparison",
    "DeepSection",
    "DeepSummary",
    "FigureAnalysis",
    "FigureResults",
    "Interval",
    "MeanStd",
    "ReportPart",
    "check_fields",
    "curve_table",
    "deep_sections",
    "deep_table",
    "extra_section",
    "figure_section",
    "fmt_iqm",
    "fmt_num",
    "is_builtin",
    "load_deep_summary",
    "load_figure",
    "markdown_to_html",
    "mean_std_text",
    "render_markdown",
    "report_parts",
    "section_file",
    "write_report",
]

def is_builtin(config: ExperimentConfig) -> bool:
    """Whether ``config`` is a built-in experiment (its number of runs aside).

    A copy of a built-in config edited in anything but ``runs`` is a user experiment, even under
    the built-in name: its results are not the paper's reproduction.

    Example:
        >>> from abshape.experiments.experiment_config import from_dict
        >>> c = load_config("fig3a")
        >>> is_builtin(c), is_builtin(c.with_runs(3))
        (True, True)
        >>> is_builtin(from_dict({**c.to_dict(), "seed": 7}))
        False
    """
    if config.name not in FIGURES:
        return False
    mine, ref = config.to_dict(), load_config(config.name).to_dict()
    mine.pop("runs", None)
    ref.pop("runs", None)
    return mine == ref


def curve_table(config: ExperimentConfig, summary: Mapping[str, CurveSummary]) -> list[str]:
    """Markdown table of episodes-to-optimum per curve."""
    head = ["curve", "runs at optimum", "episodes to optimum: IQM [95% CI]",
            "episodes: mean ± std (reached runs)", "env steps to optimum: IQM [95% CI]",
            "final E[length]: mean ± std", "optimum", "mean E[length] over training (AUC)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in config.curve_names:
        s = summary[name]
        lines.append("| " + " | ".join([
            f"`{name}`", f"{s.n_reached}/{s.runs}", fmt_iqm(s.episodes_to_optimum_iqm),
            mean_std_text(s.episodes_to_optimum_mean_std), fmt_iqm(s.steps_to_optimum_iqm),
            mean_std_text(s.final_expected_length_mean_std, 2),
            f"{s.optimal_expected_length:.2f}",
            mean_std_text(s.auc_expected_length_mean_std, 1),
        ]) + " |")
    return lines


def semantics_table(config: ExperimentConfig, summary: Mapping[str, CurveSummary]) -> list[str]:
    """Markdown table: each curve's learner and episode-end semantics."""
    lines = ["| curve | label | learner | episode ends |", "|---|---|---|---|"]
    for name in config.curve_names:
        s = summary[name]
        learner = learner_spec(s.algorithm).describe(s.agent)  # the learner's registered wording
        if s.shaped:
            edges = ", ".join(s.extra_edges) or "none"
            learner += f"; shaped from `{s.abstraction}` (extra edges: {edges})"
            if s.middle_blocks:
                learner += " through " + ", then ".join(
                    f"{b}x{b} blocks" for b in s.middle_blocks)
        lines.append(f"| `{name}` | {s.label} | {learner} | {s.episode_end_semantics} |")
    return lines


def claims_table(analysis: FigureAnalysis, user: bool = False) -> list[str]:
    """Markdown table: claim | measured | verdict (the config's claims for a user experiment)."""
    if not analysis.claims:
        if user:
            return ["(The config states no claim.)"]
        return ["(No claim of the paper: this experiment is not in the paper.)"]
    who = "the config's claim" if user else "the paper's claim"
    lines = [f"| {who} | measured here | verdict |", "|---|---|---|"]
    for c in analysis.claims:
        lines.append(f"| {c.text} | {c.measured} | {c.mark} |")
    return lines


def comparisons_table(analysis: FigureAnalysis) -> list[str]:
    """Markdown table of probabilities of improvement."""
    lines = ["| A | B | P(A reaches the optimum in fewer episodes than B) [95% CI] |",
             "|---|---|---|"]
    for r in analysis.comparisons:
        lines.append(f"| `{r.a}` | `{r.b}` | {r.p_a_faster:.2f} "
                     f"[{r.ci_low:.2f}, {r.ci_high:.2f}] |")
    return lines


DEFINITIONS = """\
## Definitions

- **Runs**: run *i* of every curve uses seed `seed + i` (`seed` is 0 in the built-in configs;
  the abstract level of a shaped run gets a
  seed derived from it), so curves are compared on the same seeds; the per-run files are
  `FIG/runs/CURVE/seed-000i.npz`.
- **Evaluation**: every `eval_every` env steps (and at the end) the evaluated table (the passive
  one for our method, the only one otherwise) is run greedily (ties broken at random) for 10
  episodes on the *unshaped* ground MDP with its time limit: the left panels (the paper's
  quantity). The same greedy policy, uniform among tied actions, is also evaluated exactly: the
  expected episode length E[min(τ, T)] from the start (T steps of the absorbing chain), the right
  panels. All metrics below use the exact length, which has no rollout noise.
- **Optimum**: E[min(τ, T)] of the ground MDP's optimal policy (value iteration, uniform among
  tied best actions, same time limit T).
- **Episodes (steps) to optimum**: the number of training episodes completed (env steps) at the
  first evaluation from which the exact expected length stays within 5% of the optimum until the
  end of training; `never` when the last evaluation is not within 5%.
- **IQM**: the interquartile mean over runs (25% trimmed at each end); `never` counts as worse
  than any number, so an IQM is `never` when more than a quarter of the runs never reach the
  optimum. **95% CI**: percentile bootstrap over runs (`scipy.stats.bootstrap`, 2000 resamples,
  seeded). **Probability of improvement** P(A < B): the chance that a random run of A reaches the
  optimum in fewer episodes than a random run of B, ties (including never/never) counted ½
  (Mann-Whitney), with a bootstrap CI.
- **AUC**: the mean exact expected length over training (trapezoid over env steps); lower is
  better, the optimum is its floor.
- **Episode ends**: `terminated` (the goal) never bootstraps. At `truncated` (time limit) the
  passive table and the plain baselines bootstrap (the ground MDP has no time limit). The
  active (shaped) learner, by default, does not bootstrap at truncation, and the last potential
  is either kept (the paper's biased shaping) or zeroed (return-invariant); each figure's table
  says which curve uses what.
- **Plots**: mean across runs with ± one standard deviation shaded (the paper's style), the
  band clipped to the length's range [0, T]. On the episode axis each run is a step function of
  its training episodes, averaged while at least half the runs have reached that many episodes;
  where the fast curves converge within a small part of that axis, a second row zooms on the
  first episodes (with the episode bound of a claim, such as Fig. 3b's 500, dotted).
"""


def _image(fig_dir: Path, out: Path, png: str) -> str | None:
    p = fig_dir / png
    return f"![{png}]({p.relative_to(out).as_posix()})" if p.exists() else None


def figure_section(config: ExperimentConfig, summary: Mapping[str, CurveSummary],
                   analysis: FigureAnalysis, out: Path, user: bool = False) -> list[str]:
    """The markdown of one figure (``user``: a user experiment, not the paper's)."""
    fig_dir = out / config.name
    lines = [f"## {config.title}", ""]
    if user:
        where = f" (config `{config.source}`)" if config.source else ""
        lines += [f"*A user experiment{where}, named `{config.name}`: not one of the paper's "
                  "figures, so no verdict of the paper applies to it.*", ""]
    lines += [config.description, ""]
    for png in (f"{config.name}_returns.png", f"{config.name}_episodes.png"):
        img = _image(fig_dir, out, png)
        if img:
            lines += [img, ""]
    lines += ["**Claims of the config**" if user else "**Claims**", "",
              *claims_table(analysis, user), "",
              "**Episodes to optimum** (optimum E[min(τ, T)] = "
              f"{analysis.optimal_expected_length:.2f} steps)", "",
              *curve_table(config, summary), "",
              "**Curves and episode-end semantics**", "", *semantics_table(config, summary), "",
              "**Probability of improvement**", "", *comparisons_table(analysis), ""]
    img = _image(fig_dir, out, f"{config.name}_steps.png")
    if img:
        lines += ["The same curves against env steps:", "", img, ""]
    notes = figure_notes(config, summary)
    if notes:
        lines += ["**Notes**", "", *notes, ""]
    return lines


def figure_notes(config: ExperimentConfig, summary: Mapping[str, CurveSummary]) -> list[str]:
    """Data-driven notes on a figure (Delayed Q, Fig. 4b's constant, truncation, hierarchies)."""
    notes: list[str] = []
    if "delayed_q" in summary and "delayed_q_unmasked" in summary:
        notes.append(delayed_q_note(summary["delayed_q"], summary["delayed_q_unmasked"]))
    for name, s in summary.items():
        gaps = s.final_relative_gap
        if 0 < s.n_reached < s.runs and max(gaps) < 0.25:
            notes.append(
                f"- `{name}`: {s.runs - s.n_reached} of {s.runs} runs end outside the "
                f"5% band, at {', '.join(f'{100 * g:+.1f}%' for g in gaps if g > 0.05)} from "
                "the optimum: their final greedy policies take a slightly longer route, so the "
                "verdict counts them as not converged (the 5% band is this report's, the paper "
                "gives no criterion).")
    if config.plot == "returns_before_goal":
        for name, s in summary.items():
            if s.end_mode == "zeroed":
                notes.append(
                    f"- In `{name}` (zeroed potential) every episode that misses the goal has "
                    "shaped return G + 0 − Φ(s₀) = −Φ(s₀) by Eq. 4: a constant per run (the "
                    "start potential, learnt by that run's abstract level), not exactly 0 as "
                    "the paper's text says, but constant, which is the point of the claim; the "
                    "span in the claim row is the max − min of these returns within each run.")
        notes.append("- Fig. 4 is trained with ε 0.9 → 0.1 as the appendix states; the figure "
                     "caption says 1 → 0.")
    if "shaped" in summary and "shaped_bootstrap" in summary:
        notes.append(truncation_note(summary["shaped"], summary["shaped_bootstrap"]))
    if any(s.middle for s in summary.values()):
        notes.append(hierarchy_note(summary))
    return notes


def hierarchy_note(summary: Mapping[str, CurveSummary]) -> str:
    """What the middle levels passed down: how many runs got a potential that is 0 everywhere."""
    parts = []
    for name, s in summary.items():
        chain = " → ".join(["rooms", *(f"{b}x{b}" for b in s.middle_blocks)])
        if not s.shaped:
            continue
        zero = sum(m is not None and m == 0.0 for m in s.potential_max)
        iqm = Interval.of_iqm(s.episodes_to_optimum_iqm)
        speed = f", IQM {fmt_iqm(iqm)} episodes" if iqm.value is not None else ""
        parts.append(f"`{name}` ({chain} → cells): {s.n_reached}/{s.runs} runs at the "
                     f"optimum{speed}, {zero}/{s.runs} runs shaped by a potential that is 0 "
                     "everywhere")
    return ("- **Deeper hierarchies.** Each middle level is a \"go to block j\" MDP, one action "
            "per block, most of which stay put, learnt for a fixed budget and shaped by the "
            "level above; the ground is shaped by the lowest level. A level that never reaches "
            "its goal keeps Q = 0 and passes a zero potential down: the ground below it then "
            "learns unshaped. Measured: " + "; ".join(parts) + ".")


_ANALYSES: dict[str, dict[str, tuple[str, Any]]] = {}
_ANALYSES_LOCK = threading.Lock()


def fig7_analyses(fig7: ExperimentConfig) -> dict[str, tuple[str, Any]]:
    """Each abstraction curve of Fig. 7: its label and :func:`abshape.analysis.analyze_map`.

    They depend on the config alone (its map, abstractions, discounts, failure probabilities,
    time limit and end modes), not on any run, so they are kept per config in this process:
    :func:`warm_report` makes them while a sweep trains, and the report reuses them.
    """
    from abshape.analysis import analyze_map

    key = json.dumps(fig7.to_dict(), sort_keys=True, default=str)
    with _ANALYSES_LOCK:  # one thread makes them; another waits for them
        if key not in _ANALYSES:
            made: dict[str, tuple[str, Any]] = {}
            for c in fig7.curves:
                if c.abstraction is None:
                    continue
                edges = list(fig7.abstractions[c.abstraction])
                label = f"{c.abstraction}" + (f" (+{', '.join(edges)})" if edges else "")
                made[c.name] = label, analyze_map(
                    fig7.map, extra_edges=edges, gamma=fig7.ground.gamma,
                    fail_prob=fig7.ground.fail_prob, abstract_gamma=fig7.abstract.gamma,
                    abstract_fail_prob=fig7.abstract.fail_prob,
                    time_limit=fig7.ground.time_limit,
                    end_mode=fig7.curve_config(c.name).end_mode)
            _ANALYSES[key] = made
        return _ANALYSES[key]


def warm_report(configs: Sequence[ExperimentConfig]) -> None:
    """Make now what the report needs that no run changes, for :func:`write_report` to reuse.

    That is Fig. 7's analyses (:func:`fig7_analyses`) and the modules of the report's parts.
    Called on :class:`abshape.experiments.reproduce.EarlySummaries`' thread while the sweep
    trains; errors are left for the report to raise.
    """
    from abshape.experiments.catalog import experiments_beyond_all

    experiments_beyond_all()
    fig7 = next((c for c in configs if c.name == "fig7"), None)
    if fig7 is not None:
        fig7_analyses(fig7)


def analysis_section(configs: Sequence[ExperimentConfig],
                     summaries: Mapping[str, Mapping[str, CurveSummary]]) -> str | None:
    """Theorem 1's quantities of Fig. 7's abstractions beside its measured slowdown.

    Uses :func:`abshape.analysis.analyze_map` and :func:`abshape.analysis.report_section`; None
    when there is no Fig. 7 in the sweep or the analysis package lacks them.
    """
    try:
        from abshape.analysis import report_section
    except ImportError:
        return None
    fig7 = next((c for c in configs if c.name == "fig7"), None)
    if fig7 is None or "fig7" not in summaries:
        return None
    summary = summaries["fig7"]
    base = None
    reports: dict[str, Any] = {}
    measured: dict[str, dict[str, Any]] = {}
    analyses = fig7_analyses(fig7)
    for c in fig7.curves:
        if c.abstraction is None:
            continue
        label, report = analyses[c.name]
        reports[label] = report
        s = summary[c.name]
        iqm = Interval.of_iqm(s.episodes_to_optimum_iqm).value
        if base is None:
            base = iqm
        measured[label] = {
            "runs at optimum": f"{s.n_reached}/{s.runs}",
            "IQM episodes to optimum": iqm,
            "slowdown vs first": (None if iqm is None or not base else iqm / base),
        }
    if not reports:
        return None
    text: str = report_section(reports, measured,
                               title="Fig. 7: abstraction quality beside the measured slowdown")
    return text


def truncation_note(kept: CurveSummary, boot: CurveSummary) -> str:
    """What the truncation experiment says, decided by the probability of improvement."""
    p, lo, hi = Interval.of_poi(stats.probability_of_improvement_ci(kept.episodes_to_optimum,
                                                                    boot.episodes_to_optimum))
    assert p is not None and lo is not None and hi is not None
    measured = (f"P(`shaped` faster than `shaped_bootstrap`) = {p:.2f} "
                f"[{lo:.2f}, {hi:.2f}]; IQM episodes to optimum "
                f"{fmt_iqm(kept.episodes_to_optimum_iqm)} vs "
                f"{fmt_iqm(boot.episodes_to_optimum_iqm)}.")
    if lo > 0.5:
        verdict = ("Ending the biased episode at the time limit is faster: part of the speed-up "
                   "comes from the bias the kept potential adds at truncation.")
    elif hi < 0.5:
        verdict = ("Bootstrapping at truncation is faster: the bias at the time limit costs "
                   "speed here.")
    else:
        verdict = ("No detectable difference: the speed-up survives bootstrapping at "
                   "truncation, where shaping amounts to a Q-table initialisation with Φ, so on "
                   "this task it comes from the potential itself rather than from the biased "
                   "treatment of the time limit. Fig. 4a's gap between kept and zeroed "
                   "potentials then comes from the zeroed variant's end-of-episode term "
                   "−Φ(s_{n-1}), which cancels the potential gained along a truncated episode "
                   "(every episode that misses the goal gets the same shaped return −Φ(s₀), "
                   "Fig. 4b): ending a truncated episode near the goal earns nothing.")
    return (
        "- **Where the biased shaping's effect comes from.** With bootstrapping at truncation "
        "the active learner's target telescopes into the original MDP's plus Φ, so shaping "
        "amounts to initialising the table with Φ (Wiewiora 2003) and the biased MDP's optimum "
        "equals the original one. Without it (the default) a truncated episode ends on the kept "
        "potential γΦ(s_T) with no bootstrap. Measured: " + measured + " " + verdict)


def delayed_q_note(masked: CurveSummary, unmasked: CurveSummary) -> str:
    """The masked/unmasked Delayed Q paragraph, with a budget estimate from the config."""
    gamma = float(masked.gamma)
    agent = TabularConfig.from_dict(dict(masked.agent))
    m = int(agent.delayed_m)
    pairs = int(masked.n_states) * int(masked.n_actions)
    budget = int(agent.total_steps)
    # Optimistic values fall by about a factor γ per round of m visits to every pair (one
    # synchronous backup), from 1/(1-γ) down to the goal reward 1 before the greedy policy stops
    # preferring unexplored optimism over the goal.
    rounds = math.log(1.0 / (1.0 - gamma)) / math.log(1.0 / gamma)
    need = rounds * m * pairs
    goals_m = sum(masked.goal_episodes) / max(1, masked.runs)
    goals_u = sum(unmasked.goal_episodes) / max(1, unmasked.runs)
    return (
        "- **Delayed Q, masked vs unmasked.** `delayed_q` is Strehl et al.'s algorithm on a Goal "
        "MDP: the goal is terminal, so entering it backs up r = 1 and nothing more, while every "
        "untried pair keeps its optimistic 1/(1-γ) = "
        f"{1 / (1 - gamma):.0f}. The greedy policy therefore prefers any optimistic pair to the "
        "goal until the optimism has been driven below 1; each attempted update needs m = "
        f"{m} visits of a pair and lowers its value by about a factor γ, so this takes roughly "
        f"ln(1/(1-γ))/ln(1/γ) ≈ {rounds:.0f} rounds of m visits to all {pairs} pairs ≈ "
        f"{need / 1e6:.2f}M steps, against a budget of {budget / 1e6:.2f}M (a rough estimate, "
        "not a bound). Measured: "
        f"{masked.n_reached}/{masked.runs} runs at the optimum, final E[length] "
        f"{mean_std_text(masked.final_expected_length_mean_std, 1)}, {goals_m:.0f} training "
        "episodes per run reached the goal. The authors' code never masks terminal states: the "
        "goal's actions keep 1/(1-γ), so a pair entering the goal backs up 1 + γ/(1-γ) = 1/(1-γ), "
        "the optimistic maximum, and stays there while the optimism of every other pair decays: "
        "the greedy policy is drawn to the goal "
        f"(`delayed_q_unmasked`): {unmasked.n_reached}/{unmasked.runs} runs at the "
        f"optimum, final E[length] {mean_std_text(unmasked.final_expected_length_mean_std, 1)}, "
        f"{goals_u:.0f} goal episodes per run. The paper's Delayed Q curve matches the "
        "unmasked variant; the verdict table gives both.")


@dataclass(frozen=True)
class Timing:
    """What the introduction quotes of ``timing.json`` (missing keys take these defaults)."""

    command: str = "abshape reproduce"
    runs_trained: int = 0
    runs_skipped: int = 0
    runs_shared: int = 0
    env_steps_trained: int = 0
    train_wall_s: float = 0.0
    workers: int | None = None
    backend: str | None = None
    total_wall_s: float = 0.0

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Timing:
        """Read ``timing.json``'s object (keys the report does not quote are ignored)."""
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


def _timing_line(timing: Timing) -> list[str]:
    return [f"Produced by `{timing.command}`: "
            f"{timing.runs_trained} runs trained, "
            + (f"{timing.runs_shared} of them the same run as another figure's (trained once), "
               if timing.runs_shared else "")
            + f"{timing.runs_skipped} resumed from disk, "
            f"{int(timing.env_steps_trained):,} env steps trained, training wall "
            f"time {timing.train_wall_s:.1f} s on {timing.workers} workers "
            f"({timing.backend} backend); total wall time "
            f"{timing.total_wall_s:.1f} s (`timing.json`).", ""]


def report_parts(out: Path) -> list[ReportPart]:
    """The parts of the experiments beyond ``all`` present under ``out``, in table order.

    Each experiment renders its own (:meth:`~abshape.experiments.protocol.Experiment.report_part`):
    fig6's from its ``summary.json``, ``scaling``'s and ``envs``' from their ``section.md``.
    """
    from abshape.experiments.catalog import experiments_beyond_all

    return [p for e in experiments_beyond_all() if (p := e.report_part(out)) is not None]


def report_title(configs: Sequence[ExperimentConfig], out: Path,
                 parts: Sequence[ReportPart] | None = None) -> str:
    """The report's title: the paper's reproduction, or the user experiments' own titles.

    Example:
        >>> report_title([load_config("fig3a")], Path("/nonexistent"))
        'abshape: reproduction of the tabular validation'
    """
    user = [c for c in configs if not is_builtin(c)]
    if not user or len(user) < len(configs):
        return "abshape: reproduction of the tabular validation"
    if any(p.paper for p in (report_parts(out) if parts is None else parts)):
        return "abshape: reproduction of the tabular validation"
    if len(user) == 1:
        return f"abshape experiment: {user[0].title}"
    return "abshape experiments: " + "; ".join(c.title for c in user)


Loaded = tuple[ExperimentConfig, dict[str, CurveSummary], FigureAnalysis]


def _introduction(paper: Sequence[Loaded], user: Sequence[Loaded], any_paper_part: bool
                  ) -> list[str]:
    citation = f"{PAPER_AUTHORS}, *{PAPER_TITLE}*"
    if paper or any_paper_part or not user:
        lines = [f"{citation}: Fig. 3a, 3b, 4a, 4b, 7 (and 6, once `abshape reproduce fig6` "
                 "has written into this folder), and experiments the paper lacks "
                 "(bootstrapping the active learner at truncation; hierarchies of more than "
                 "two levels). Every number below is computed "
                 "from the run files under this folder (`FIG/runs/CURVE/seed-*.npz`) through "
                 "`FIG/summary.json` and `FIG/analysis.json`; the verdicts follow fixed rules "
                 "(`abshape.experiments.verdicts`), not the results.", ""]
        if user:
            lines += ["Also here: user experiments (" + ", ".join(f"`{c.name}`" for c, _, _
                                                                in user)
                      + "), from configs of their own; the paper's verdicts do not cover them.",
                      ""]
        return lines
    return ["A user experiment: " + ", ".join(f"`{c.name}`" + (f" (config `{c.source}`)"
                                                             if c.source else "")
                                            for c, _, _ in user)
            + f", not one of the paper's figures. It uses the method of {citation}. "
            "Every number below is computed from the run files under this folder "
            "(`FIG/runs/CURVE/seed-*.npz`) through `FIG/summary.json` and "
            "`FIG/analysis.json`.", ""]


def _verdict_table(paper: Sequence[Loaded], parts: Sequence[ReportPart]) -> list[str]:
    lines = ["## Verdicts", "", "| figure | the paper's claim | measured here | verdict |",
             "|---|---|---|---|"]
    for c, _, a in paper:
        for cl in a.claims:
            lines.append(f"| {c.name} | {cl.text} | {cl.measured} | {cl.mark} |")
    for part in parts:
        for claim, measured, mark in part.verdicts:
            lines.append(f"| {part.name} | {claim} | {measured} | {mark} |")
    return [*lines, ""]


def render_markdown(configs: Sequence[ExperimentConfig], out: Path,
                    timing: dict[str, Any] | None = None, extra_sections: Sequence[str] = (),
                    provenance: dict[str, Any] | None = None) -> str:
    """The whole report as markdown (figures without a summary are skipped).

    The built-in experiments (:func:`is_builtin`) and fig6 make the paper's reproduction, with
    the verdict table; a user experiment gets its own section, marked as such, and a report of
    only user experiments is titled from them and has no verdict table. The experiments
    beyond ``all`` give their own parts (:func:`report_parts`): those of the paper after the
    figures, the others last. ``provenance`` (a :func:`abshape.experiments.provenance.collect`
    dict) ends the report.
    """
    loaded = [(c, *ld) for c in configs if (ld := load_figure(out / c.name)) is not None]
    paper = [(c, s, a) for c, s, a in loaded if is_builtin(c)]
    user = [(c, s, a) for c, s, a in loaded if not is_builtin(c)]
    parts = report_parts(out)
    paper_parts = [p for p in parts if p.paper]
    lines = [f"# {report_title([c for c, _, _ in loaded] or list(configs), out, parts)}", "",
             *_introduction(paper, user, bool(paper_parts))]
    if timing:
        lines += _timing_line(Timing.from_dict(timing))
    if paper or paper_parts:
        lines += _verdict_table(paper, paper_parts)
    lines += [DEFINITIONS]
    for c, s, a in paper:
        lines += figure_section(c, s, a, out)
    section = analysis_section([c for c, _, _ in paper], {c.name: s for c, s, _ in paper})
    if section:
        lines += [section, ""]
    for part in paper_parts:
        lines += part.lines
    for c, s, a in user:
        lines += figure_section(c, s, a, out, user=True)
    for part in parts:
        if not part.paper:
            lines += [*part.lines, ""]
    for sec in extra_sections:
        lines += [sec, ""]
    if provenance is not None:
        lines += prov.markdown(provenance)
    return "\n".join(lines).rstrip() + "\n"


def write_report(configs: Sequence[ExperimentConfig], out: str | Path,
                 timing: dict[str, Any] | None = None, extra_sections: Sequence[str] = (),
                 provenance: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``OUT/report.md``, ``OUT/report.html`` and ``OUT/provenance.json``.

    Args:
        configs: the experiments to report (those without a summary under ``out`` are
            skipped).
        out: the result folder.
        timing: ``timing.json``'s content, quoted in the introduction.
        extra_sections: markdown appended before the provenance.
        provenance: a :func:`abshape.experiments.provenance.collect` dict; by default collected
            now, with this process's command line (``abshape reproduce fig6`` adding its
            section to an earlier sweep's report records itself, not the sweep).

    Returns:
        The paths of the markdown and HTML reports.
    """
    out = Path(out)
    if provenance is None:
        provenance = prov.collect()
    md = render_markdown(configs, out, timing, extra_sections, provenance)
    md_path, html_path = out / "report.md", out / "report.html"
    title = md.splitlines()[0].lstrip("# ").strip() if md.startswith("# ") else "abshape report"
    atomic_write_json(out / "provenance.json", provenance)
    atomic_write_text(md_path, md)
    atomic_write_text(html_path, markdown_to_html(md, out, title=title))
    return md_path, html_path
