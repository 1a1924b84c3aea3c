"""The reproduction report: ``OUT/report.md`` and ``OUT/report.html`` (images embedded).

The report is rendered from the figures' ``summary.json`` and ``analysis.json`` only, so what it
says is exactly what those files (and, through them, the run files) say. The HTML is converted
from the markdown by a small converter that knows the subset used here (headings, paragraphs,
bullet lists, pipe tables, images, ``**bold**`` and ``code``), with every PNG inlined as base64.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from abshape.experiments import stats
from abshape.experiments.config import ExperimentConfig
from abshape.experiments.results import atomic_write_text

VERDICT_MARK = {"reproduced": "✅ reproduced", "partly reproduced": "🟡 partly reproduced",
                "not reproduced": "❌ not reproduced", "inconclusive": "❔ inconclusive"}


def fmt_num(x: Any, digits: int = 0) -> str:
    """A number for a table; None is "never".

    Example:
        >>> fmt_num(12.345, 1), fmt_num(None)
        ('12.3', 'never')
    """
    if x is None:
        return "never"
    return f"{float(x):.{digits}f}"


def fmt_iqm(r: dict[str, Any]) -> str:
    """``IQM [low, high]``.

    Example:
        >>> fmt_iqm({"iqm": 310.0, "ci_low": 250.0, "ci_high": None})
        '310 [250, never]'
    """
    if r["iqm"] is None:
        return "never"
    return f"{fmt_num(r['iqm'])} [{fmt_num(r['ci_low'])}, {fmt_num(r['ci_high'])}]"


def _mean_std(r: dict[str, Any], digits: int = 0) -> str:
    if r["mean"] is None:
        return "-"
    return f"{r['mean']:.{digits}f} ± {r['std']:.{digits}f}"


def curve_table(config: ExperimentConfig, summary: dict[str, Any]) -> list[str]:
    """Markdown table of episodes-to-optimum per curve."""
    head = ["curve", "runs at optimum", "episodes to optimum: IQM [95% CI]",
            "episodes: mean ± std (reached runs)", "env steps to optimum: IQM [95% CI]",
            "final E[length]: mean ± std", "optimum", "mean E[length] over training (AUC)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in config.curve_names:
        s = summary[name]
        lines.append("| " + " | ".join([
            f"`{name}`", f"{s['n_reached']}/{s['runs']}", fmt_iqm(s["episodes_to_optimum_iqm"]),
            _mean_std(s["episodes_to_optimum_mean_std"]), fmt_iqm(s["steps_to_optimum_iqm"]),
            _mean_std(s["final_expected_length_mean_std"], 2),
            f"{s['optimal_expected_length']:.2f}",
            _mean_std(s["auc_expected_length_mean_std"], 1),
        ]) + " |")
    return lines


def semantics_table(config: ExperimentConfig, summary: dict[str, Any]) -> list[str]:
    """Markdown table: each curve's learner and episode-end semantics."""
    lines = ["| curve | label | learner | episode ends |", "|---|---|---|---|"]
    for name in config.curve_names:
        s = summary[name]
        a = s["agent"]
        learner = a["algorithm"]
        if a["algorithm"] == "delayed_q":
            learner += f" (m {a['delayed_m']}, ε1 {a['delayed_epsilon1']}, δ {a['delayed_delta']})"
        else:
            learner += (f" (α {a['alpha_start']}→{a['alpha_end']}, ε {a['epsilon_start']}→"
                        f"{a['epsilon_end']})")
        if s["shaped"]:
            edges = ", ".join(s["extra_edges"]) or "none"
            learner += f"; shaped from `{s['abstraction']}` (extra edges: {edges})"
            if s.get("middle_blocks"):
                learner += " through " + ", then ".join(
                    f"{b}x{b} blocks" for b in s["middle_blocks"])
        lines.append(f"| `{name}` | {s['label']} | {learner} | {s['episode_end_semantics']} |")
    return lines


def claims_table(analysis: dict[str, Any]) -> list[str]:
    """Markdown table: paper's claim | measured | verdict."""
    if not analysis["claims"]:
        return ["(No claim of the paper: this experiment is not in the paper.)"]
    lines = ["| the paper's claim | measured here | verdict |", "|---|---|---|"]
    for c in analysis["claims"]:
        lines.append(f"| {c['text']} | {c['measured']} | {VERDICT_MARK[c['verdict']]} |")
    return lines


def comparisons_table(analysis: dict[str, Any]) -> list[str]:
    """Markdown table of probabilities of improvement."""
    lines = ["| A | B | P(A reaches the optimum in fewer episodes than B) [95% CI] |",
             "|---|---|---|"]
    for r in analysis["comparisons"]:
        lines.append(f"| `{r['a']}` | `{r['b']}` | {r['p_a_faster']:.2f} "
                     f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}] |")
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
- **Plots**: mean across runs with ± one standard deviation shaded (the paper's style). On the
  episode axis each run is a step function of its training episodes, averaged while at least half
  the runs have reached that many episodes.
"""


def _image(fig_dir: Path, out: Path, png: str) -> str | None:
    p = fig_dir / png
    return f"![{png}]({p.relative_to(out).as_posix()})" if p.exists() else None


def figure_section(config: ExperimentConfig, summary: dict[str, Any], analysis: dict[str, Any],
                   out: Path) -> list[str]:
    """The markdown of one figure."""
    fig_dir = out / config.name
    lines = [f"## {config.title}", "", config.description, ""]
    for png in (f"{config.name}_returns.png", f"{config.name}_episodes.png"):
        img = _image(fig_dir, out, png)
        if img:
            lines += [img, ""]
    lines += ["**Claims**", "", *claims_table(analysis), "",
              "**Episodes to optimum** (optimum E[min(τ, T)] = "
              f"{analysis['optimal_expected_length']:.2f} steps)", "",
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


def figure_notes(config: ExperimentConfig, summary: dict[str, Any]) -> list[str]:
    """Data-driven notes on a figure (Delayed Q, Fig. 4b's constant, truncation, hierarchies)."""
    notes: list[str] = []
    if "delayed_q" in summary and "delayed_q_unmasked" in summary:
        notes.append(delayed_q_note(summary["delayed_q"], summary["delayed_q_unmasked"]))
    for name, s in summary.items():
        gaps = s["final_relative_gap"]
        if 0 < s["n_reached"] < s["runs"] and max(gaps) < 0.25:
            notes.append(
                f"- `{name}`: {s['runs'] - s['n_reached']} of {s['runs']} runs end outside the "
                f"5% band, at {', '.join(f'{100 * g:+.1f}%' for g in gaps if g > 0.05)} from "
                "the optimum: their final greedy policies take a slightly longer route, so the "
                "verdict counts them as not converged (the 5% band is this report's, the paper "
                "gives no criterion).")
    if config.plot == "returns_before_goal":
        for name, s in summary.items():
            if s["end_mode"] == "zeroed":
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
    if any(s.get("middle") for s in summary.values()):
        notes.append(hierarchy_note(summary))
    return notes


def hierarchy_note(summary: dict[str, Any]) -> str:
    """What the middle levels passed down: how many runs got a potential that is 0 everywhere."""
    parts = []
    for name, s in summary.items():
        chain = " → ".join(["rooms", *(f"{b}x{b}" for b in s.get("middle_blocks", []))])
        if not s.get("shaped"):
            continue
        zero = sum(m is not None and m == 0.0 for m in s["potential_max"])
        iqm = s["episodes_to_optimum_iqm"]
        speed = f", IQM {fmt_iqm(iqm)} episodes" if iqm["iqm"] is not None else ""
        parts.append(f"`{name}` ({chain} → cells): {s['n_reached']}/{s['runs']} runs at the "
                     f"optimum{speed}, {zero}/{s['runs']} runs shaped by a potential that is 0 "
                     "everywhere")
    return ("- **Deeper hierarchies.** Each middle level is a \"go to block j\" MDP, one action "
            "per block, most of which stay put, learnt for a fixed budget and shaped by the "
            "level above; the ground is shaped by the lowest level. A level that never reaches "
            "its goal keeps Q = 0 and passes a zero potential down: the ground below it then "
            "learns unshaped. Measured: " + "; ".join(parts) + ".")


DEEP_FIGURES = ("fig6", "fig6-grid")
"""Figures written by :mod:`abshape.experiments.fig6` (their own summary format)."""


def deep_sections(out: Path) -> list[tuple[str, dict[str, Any], list[str]]]:
    """(name, verdict dict, markdown lines) for each fig6 result present under ``out``."""
    found = []
    for name in DEEP_FIGURES:
        path = out / name / "summary.json"
        if not path.exists():
            continue
        summary = json.loads(path.read_text())
        verdict = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else {}
        lines = [f"## {name} (written by `abshape reproduce {name}`)", ""]
        if verdict:
            lines += [f"**Claim**: {verdict.get('claim', '')}", "",
                      f"**Measured**: {verdict.get('text', '')}", "",
                      f"**Verdict**: {verdict.get('verdict', '')}", ""]
        plots = summary.get("plot") or []
        for p in plots if isinstance(plots, list) else [plots]:
            pp = Path(str(p))
            if pp.suffix == ".png" and pp.exists():
                try:
                    rel = pp.resolve().relative_to(out.resolve()).as_posix()
                except ValueError:
                    continue
                lines += [f"![{name}]({rel})", ""]
        lines += [f"Details: `{name}/summary.json`.", ""]
        found.append((name, verdict, lines))
    return found


def analysis_section(configs: Sequence[ExperimentConfig], summaries: dict[str, dict[str, Any]],
                     ) -> str | None:
    """Theorem 1's quantities of Fig. 7's abstractions beside its measured slowdown.

    Uses :func:`abshape.analysis.analyze_map` and :func:`abshape.analysis.report_section`; None
    when there is no Fig. 7 in the sweep or the analysis package lacks them.
    """
    try:
        from abshape.analysis import analyze_map, report_section
    except ImportError:
        return None
    fig7 = next((c for c in configs if c.name == "fig7"), None)
    if fig7 is None or "fig7" not in summaries:
        return None
    summary = summaries["fig7"]
    base = None
    reports: dict[str, Any] = {}
    measured: dict[str, dict[str, Any]] = {}
    for c in fig7.curves:
        if c.abstraction is None:
            continue
        edges = list(fig7.abstractions[c.abstraction])
        label = f"{c.abstraction}" + (f" (+{', '.join(edges)})" if edges else "")
        reports[label] = analyze_map(
            fig7.map, extra_edges=edges, gamma=fig7.ground.gamma,
            fail_prob=fig7.ground.fail_prob, abstract_gamma=fig7.abstract.gamma,
            abstract_fail_prob=fig7.abstract.fail_prob, time_limit=fig7.ground.time_limit,
            end_mode=fig7.curve_config(c.name).end_mode)
        s = summary[c.name]
        iqm = s["episodes_to_optimum_iqm"]["iqm"]
        if base is None:
            base = iqm
        measured[label] = {
            "runs at optimum": f"{s['n_reached']}/{s['runs']}",
            "IQM episodes to optimum": iqm,
            "slowdown vs first": (None if iqm is None or not base else iqm / base),
        }
    if not reports:
        return None
    text: str = report_section(reports, measured,
                               title="Fig. 7: abstraction quality beside the measured slowdown")
    return text


def truncation_note(kept: dict[str, Any], boot: dict[str, Any]) -> str:
    """What the truncation experiment says, decided by the probability of improvement."""
    p = stats.probability_of_improvement_ci(kept["episodes_to_optimum"],
                                            boot["episodes_to_optimum"])
    measured = (f"P(`shaped` faster than `shaped_bootstrap`) = {p['p']:.2f} "
                f"[{p['ci_low']:.2f}, {p['ci_high']:.2f}]; IQM episodes to optimum "
                f"{fmt_iqm(kept['episodes_to_optimum_iqm'])} vs "
                f"{fmt_iqm(boot['episodes_to_optimum_iqm'])}.")
    if p["ci_low"] > 0.5:
        verdict = ("Ending the biased episode at the time limit is faster: part of the speed-up "
                   "comes from the bias the kept potential adds at truncation.")
    elif p["ci_high"] < 0.5:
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


def delayed_q_note(masked: dict[str, Any], unmasked: dict[str, Any]) -> str:
    """The masked/unmasked Delayed Q paragraph, with a budget estimate from the config."""
    gamma = float(masked["gamma"])
    m = int(masked["agent"]["delayed_m"])
    pairs = int(masked["n_states"]) * int(masked["n_actions"])
    budget = int(masked["agent"]["total_steps"])
    # Optimistic values fall by about a factor γ per round of m visits to every pair (one
    # synchronous backup), from 1/(1-γ) down to the goal reward 1 before the greedy policy stops
    # preferring unexplored optimism over the goal.
    rounds = math.log(1.0 / (1.0 - gamma)) / math.log(1.0 / gamma)
    need = rounds * m * pairs
    goals_m = sum(masked["goal_episodes"]) / max(1, masked["runs"])
    goals_u = sum(unmasked["goal_episodes"]) / max(1, unmasked["runs"])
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
        f"{masked['n_reached']}/{masked['runs']} runs at the optimum, final E[length] "
        f"{_mean_std(masked['final_expected_length_mean_std'], 1)}, {goals_m:.0f} training "
        "episodes per run reached the goal. The authors' code never masks terminal states: the "
        "goal's actions keep 1/(1-γ), so a pair entering the goal backs up 1 + γ/(1-γ) = 1/(1-γ), "
        "the optimistic maximum, and stays there while the optimism of every other pair decays: "
        "the greedy policy is drawn to the goal "
        f"(`delayed_q_unmasked`): {unmasked['n_reached']}/{unmasked['runs']} runs at the "
        f"optimum, final E[length] {_mean_std(unmasked['final_expected_length_mean_std'], 1)}, "
        f"{goals_u:.0f} goal episodes per run. The paper's Delayed Q curve matches the "
        "unmasked variant; the verdict table gives both.")


def _load(fig_dir: Path) -> tuple[dict[str, Any], dict[str, Any]] | None:
    s, a = fig_dir / "summary.json", fig_dir / "analysis.json"
    if not (s.exists() and a.exists()):
        return None
    return json.loads(s.read_text()), json.loads(a.read_text())


def render_markdown(configs: Sequence[ExperimentConfig], out: Path,
                    timing: dict[str, Any] | None = None, extra_sections: Sequence[str] = (),
                    ) -> str:
    """The whole report as markdown (figures without a summary are skipped)."""
    loaded = [(c, *ld) for c in configs if (ld := _load(out / c.name)) is not None]
    lines = ["# abshape: reproduction of the tabular validation", "",
             "Cipollone et al., *Exploiting Multiple Abstractions in Episodic RL via Reward "
             "Shaping*: Fig. 3a, 3b, 4a, 4b, 7, and two experiments the paper lacks "
             "(bootstrapping the active learner at truncation; hierarchies of more than two "
             "levels). Every number below is computed "
             "from the run files under this folder (`FIG/runs/CURVE/seed-*.npz`) through "
             "`FIG/summary.json` and `FIG/analysis.json`; the verdicts follow fixed rules "
             "(`abshape.experiments.verdicts`), not the results.", ""]
    if timing:
        lines += [f"Produced by `{timing.get('command', 'abshape reproduce')}`: "
                  f"{timing.get('runs_trained', 0)} runs trained, "
                  f"{timing.get('runs_skipped', 0)} resumed from disk, training wall time "
                  f"{timing.get('train_wall_s', 0.0):.1f} s on {timing.get('workers')} workers "
                  f"({timing.get('backend')} backend); total wall time "
                  f"{timing.get('total_wall_s', 0.0):.1f} s.", ""]
    lines += ["## Verdicts", "", "| figure | the paper's claim | measured here | verdict |",
              "|---|---|---|---|"]
    for c, _, a in loaded:
        for cl in a["claims"]:
            lines.append(f"| {c.name} | {cl['text']} | {cl['measured']} | "
                         f"{VERDICT_MARK[cl['verdict']]} |")
    deep = deep_sections(out)
    for name, verdict, _ in deep:
        lines.append(f"| {name} | {verdict.get('claim', '')} | {verdict.get('text', '')} | "
                     f"{verdict.get('verdict', '')} |")
    lines += ["", DEFINITIONS]
    for c, s, a in loaded:
        lines += figure_section(c, s, a, out)
    section = analysis_section(configs, {c.name: s for c, s, _ in loaded})
    if section:
        lines += [section, ""]
    for _, _, section_lines in deep:
        lines += section_lines
    for sec in extra_sections:
        lines += [sec, ""]
    return "\n".join(lines).rstrip() + "\n"


_INLINE = [
    (re.compile(r"\*\*(.+?)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
    (re.compile(r"(?<![\w*])\*([^*\s][^*]*?)\*(?![\w*])"), r"<em>\1</em>"),
]


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    for pat, rep in _INLINE:
        out = pat.sub(rep, out)
    return out


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_to_html(md: str, base: Path, title: str = "abshape report") -> str:
    r"""Convert the report's markdown subset to a standalone HTML page, PNGs inlined (base64).

    Example:
        >>> md = "# T\n\n| a | b |\n|---|---|\n| **1** | `x` |\n"
        >>> page = markdown_to_html(md, Path("."))
        >>> "<h1>T</h1>" in page, "<td><strong>1</strong></td><td><code>x</code></td>" in page
        (True, True)
    """
    body: list[str] = []
    lines = md.splitlines()
    i = 0
    para: list[str] = []

    def flush() -> None:
        if para:
            body.append(f"<p>{_inline(' '.join(para))}</p>")
            para.clear()

    while i < len(lines):
        line = lines[i]
        img = re.fullmatch(r"!\[(.*?)\]\((.+?)\)", line.strip())
        if not line.strip():
            flush()
        elif line.startswith("#"):
            flush()
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif img:
            flush()
            path = base / img.group(2)
            if path.exists() and path.suffix == ".png":
                data = base64.b64encode(path.read_bytes()).decode()
                body.append(f'<p><img alt="{html.escape(img.group(1))}" '
                            f'src="data:image/png;base64,{data}"></p>')
            else:
                body.append(f"<p>[missing image {html.escape(img.group(2))}]</p>")
        elif line.lstrip().startswith("|"):
            flush()
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(lines[i])
                i += 1
            head = _cells(rows[0])
            body.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head)
                        + "</tr></thead><tbody>")
            for r in rows[2:]:
                body.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in _cells(r))
                            + "</tr>")
            body.append("</tbody></table>")
            continue
        elif line.startswith("- "):
            flush()
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                item = [lines[i][2:].strip()]
                i += 1
                while i < len(lines) and lines[i].startswith("  ") and lines[i].strip():
                    item.append(lines[i].strip())
                    i += 1
                items.append(" ".join(item))
            body.append("<ul>" + "".join(f"<li>{_inline(t)}</li>" for t in items) + "</ul>")
            continue
        else:
            para.append(line.strip())
        i += 1
    flush()
    style = ("body{font-family:sans-serif;max-width:1150px;margin:2em auto;line-height:1.45}"
             "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #bbb;padding:4px 8px;vertical-align:top}"
             "th{background:#eee}img{max-width:100%}code{background:#f4f4f4;padding:0 3px}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body)
            + "\n</body></html>\n")


def write_report(configs: Sequence[ExperimentConfig], out: str | Path,
                 timing: dict[str, Any] | None = None, extra_sections: Sequence[str] = (),
                 ) -> tuple[Path, Path]:
    """Write ``OUT/report.md`` and ``OUT/report.html``; returns their paths."""
    out = Path(out)
    md = render_markdown(configs, out, timing, extra_sections)
    md_path, html_path = out / "report.md", out / "report.html"
    atomic_write_text(md_path, md)
    atomic_write_text(html_path, markdown_to_html(md, out))
    return md_path, html_path
