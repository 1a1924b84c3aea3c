"""``abshape reproduce envs``' summary, plots and report section, from its run files.

A :class:`RunRecord` per run file, an :class:`EnvCurveSummary` per curve, an
:class:`EnvComparison` per shaped curve against its baseline, an :class:`EnvSummary` per env
(:func:`summarize_runs`); one plot per env and ``section.md`` (:func:`section_markdown`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from abshape.core import AbshapeError
from abshape.experiments.envs_curves import (
    PER_KIND_TRUNCATION,
    SB3_MEASURED_STEPS_PER_S,
    Curve,
    curve_run_path,
    slug,
)
from abshape.experiments.protocol import RunTiming
from abshape.experiments.results import load_arrays, save_run
from abshape.experiments.stats import (
    curve_mean_std,
    iqm_ci,
    mean_std,
    probability_of_improvement_ci,
)


def _save(path: Path, key: str, spec: dict[str, Any], result: dict[str, Any]) -> None:
    arrays = {"eval_steps": np.asarray(result["eval_steps"], dtype=np.int64),
              "success": np.asarray(result["success_curves"][0], dtype=np.float64)}
    save_run(path, arrays, {"key": key, "spec": spec, "result": result})


@dataclass(frozen=True)
class RunRecord:
    """What the summary reads of one run file (its :class:`~abshape.experiments.envs.EnvResult`).

    Attributes:
        seed: the run's seed.
        eval_steps: the steps of the evaluations.
        success_curve: the greedy policy's exact success at each evaluation.
        success_rate: the final success.
        steps_to_90pct_success: the first evaluation from which success stays >= 0.9.
        steps_to_90pct_of_optimal: the same for 90% of the optimal success.
        steps_per_s: training steps per second.
        wall_s: training seconds.
        eval_s: evaluation seconds.
        potential_scale: the factor of Φ.
        warnings: the plan's checks that warned.
        optimal_success_rate: the best success within the time limit.
        n_states: the exact model's states.
        abstract_states: the abstract MDP's states.
        time_limit: the ground time limit.
        goal_reward_range: MiniGrid's own goal reward range, or None.
    """

    seed: int
    eval_steps: tuple[int, ...]
    success_curve: tuple[float, ...]
    success_rate: float
    steps_to_90pct_success: int | None
    steps_to_90pct_of_optimal: int | None
    steps_per_s: float
    wall_s: float
    eval_s: float
    potential_scale: Any
    warnings: tuple[str, ...]
    optimal_success_rate: float
    n_states: Any
    abstract_states: Any
    time_limit: Any
    goal_reward_range: Any

    @classmethod
    def from_result(cls, result: dict[str, Any]) -> RunRecord:
        """The record of a run file's ``result`` (:meth:`EnvResult.to_dict`, one seed)."""
        return cls(int(result["seeds"][0]), tuple(result["eval_steps"]),
                   tuple(result["success_curves"][0]), float(result["success_rate"]),
                   result["steps_to_90pct_success"][0], result["steps_to_90pct_of_optimal"][0],
                   float(result["steps_per_s"]), float(result["wall_s"]),
                   float(result["eval_s"]), result["potential_scale"],
                   tuple(result["warnings"]), float(result["optimal_success_rate"]),
                   result["n_states"], result["abstract_states"], result["time_limit"],
                   result.get("goal_reward_range"))

    def steps_to(self, metric: str) -> int | None:
        """``steps_to_90pct_success`` or ``steps_to_90pct_of_optimal`` (``metric``)."""
        if metric == "steps_to_90pct_success":
            return self.steps_to_90pct_success
        if metric == "steps_to_90pct_of_optimal":
            return self.steps_to_90pct_of_optimal
        raise AbshapeError(f"internal: unknown metric {metric!r}")


def _load(path: Path) -> RunRecord:
    from abshape.experiments.results import meta_from_arrays

    meta = meta_from_arrays(load_arrays(path), path)
    result = meta.get("result")
    if not isinstance(result, dict):
        raise AbshapeError(f"{path} holds no result; delete it to retrain")
    return RunRecord.from_result(result)


# ----------------------------------------------------------------------------- summary
Stat = dict[str, Any]
"""A statistic of :mod:`abshape.experiments.stats` (``mean_std``, ``iqm_ci``, ...), as it
returns it (and as summary.json holds it)."""


@dataclass(frozen=True)
class EnvCurveSummary:
    """One curve's statistics over its seeds (``summary.json``: ``envs.ENV.curves.NAME``)."""

    label: str
    learner: str
    steps: int
    options: tuple[tuple[str, Any], ...]
    baseline: str | None
    seeds: tuple[int, ...]
    final_success: Stat
    final_success_per_seed: tuple[float, ...]
    steps_to_threshold: tuple[int | None, ...]
    reached: int
    steps_to_threshold_iqm: Stat
    steps_per_s: Stat
    train_s: float
    eval_s: float
    potential_scale: Any
    warnings: tuple[str, ...]
    eval_steps: tuple[int, ...]
    success_mean: tuple[float, ...]
    success_std: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (the keys and order summary.json has always had)."""
        return {
            "label": self.label, "learner": self.learner, "steps": self.steps,
            "options": dict(self.options), "baseline": self.baseline,
            "seeds": list(self.seeds), "final_success": self.final_success,
            "final_success_per_seed": list(self.final_success_per_seed),
            "steps_to_threshold": list(self.steps_to_threshold), "reached": self.reached,
            "steps_to_threshold_iqm": self.steps_to_threshold_iqm,
            "steps_per_s": self.steps_per_s, "train_s": self.train_s, "eval_s": self.eval_s,
            "potential_scale": self.potential_scale, "warnings": list(self.warnings),
            "eval_steps": list(self.eval_steps), "success_mean": list(self.success_mean),
            "success_std": list(self.success_std)}


@dataclass(frozen=True)
class EnvComparison:
    """A shaped curve against its baseline (``summary.json``: ``envs.ENV.comparisons``)."""

    shaped: str
    baseline: str
    verdict: str
    probability_of_improvement: Stat
    text: str

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {"shaped": self.shaped, "baseline": self.baseline, "verdict": self.verdict,
                "probability_of_improvement": self.probability_of_improvement,
                "text": self.text}


@dataclass(frozen=True)
class EnvSummary:
    """One env's curves and comparisons (``summary.json``: ``envs.ENV``)."""

    env: str
    env_kwargs: tuple[tuple[str, Any], ...]
    n_states: Any
    abstract_states: Any
    time_limit: Any
    optimal_success_rate: float
    metric: str
    threshold: float
    goal_reward_range: Any
    curves: tuple[tuple[str, EnvCurveSummary], ...]
    comparisons: tuple[EnvComparison, ...]

    def curve(self, name: str) -> EnvCurveSummary | None:
        """The curve ``name``, or None."""
        return dict(self.curves).get(name)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {
            "env": self.env, "env_kwargs": dict(self.env_kwargs), "n_states": self.n_states,
            "abstract_states": self.abstract_states, "time_limit": self.time_limit,
            "optimal_success_rate": self.optimal_success_rate, "metric": self.metric,
            "threshold": self.threshold, "goal_reward_range": self.goal_reward_range,
            "curves": {name: c.to_dict() for name, c in self.curves},
            "comparisons": [c.to_dict() for c in self.comparisons]}


@dataclass(frozen=True)
class RunsSummary:
    """The summary of a set of curves' run files: per env, and the unfinished curves."""

    envs: tuple[EnvSummary, ...]
    missing: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (``envs`` by env id, ``missing``)."""
        return {"envs": {e.env: e.to_dict() for e in self.envs}, "missing": list(self.missing)}



@dataclass(frozen=True)
class EnvsSettings:
    """``summary.json``'s ``settings``: the options and budgets of the experiment's run.

    Attributes:
        runs: seeds per curve.
        tabular_steps: env steps of a tabular run.
        sb3_steps: env steps of an SB3 run.
        workers: parallel runs.
        sb3_measured_steps_per_s: the SB3 rates the runs were ordered by.
        per_kind_truncation: :data:`~.envs_curves.PER_KIND_TRUNCATION`.
        sb3_runs: the SB3 runs.
        sb3_estimate_s: their estimated seconds.
        envs: the env ids summarised.
    """

    runs: int
    tabular_steps: int
    sb3_steps: int
    workers: int
    sb3_measured_steps_per_s: Any
    per_kind_truncation: Any
    sb3_runs: int
    sb3_estimate_s: float
    envs: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (its fields in order)."""
        return {**{f: getattr(self, f) for f in self.__dataclass_fields__},
                "envs": list(self.envs)}


@dataclass(frozen=True)
class Sb3LongSummary:
    """``summary.json``'s ``sb3_long``: the optional long SB3 stage, summarised apart.

    Attributes:
        steps: env steps per run (``sb3_long_steps``).
        runs: seeds per curve.
        obs: what its SB3 learners observe.
        options: per learner, its SB3 options.
        runs_summary: its curves' summary (``envs``, ``missing``).
    """

    steps: int | None
    runs: int
    obs: str
    options: dict[str, dict[str, Any]]
    runs_summary: RunsSummary

    def to_dict(self) -> dict[str, Any]:
        """The JSON object."""
        return {"steps": self.steps, "runs": self.runs, "obs": self.obs,
                "options": self.options, **self.runs_summary.to_dict()}


@dataclass(frozen=True)
class EnvsResult:
    """The summary of a run of ``abshape reproduce envs`` (``OUT/envs/summary.json``).

    Attributes:
        runs: the curves' summary, per env (``envs``, ``missing``).
        settings: the options and budgets.
        timing: the invocation's timing.
        plots: per env, its plot files.
        sb3_long: the optional long SB3 stage, or None (no ``sb3_long`` key).
    """

    runs: RunsSummary
    settings: EnvsSettings
    timing: RunTiming
    plots: dict[str, list[str]]
    sb3_long: Sb3LongSummary | None = None

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s object."""
        d = {**self.runs.to_dict(), "settings": self.settings.to_dict(),
             "timing": self.timing.to_dict(), "plots": self.plots}
        if self.sb3_long is not None:
            d["sb3_long"] = self.sb3_long.to_dict()
        return d

    def section(self) -> str:
        """Its section of the report (``section.md``: :func:`section_markdown`)."""
        return section_markdown(self.to_dict())

def _curve_summary(curve: Curve, results: Sequence[RunRecord], metric: str) -> EnvCurveSummary:
    steps = results[0].eval_steps
    matrix = np.array([r.success_curve for r in results], dtype=np.float64)
    mean, std = curve_mean_std(matrix)
    finals = [r.success_rate for r in results]
    reach = [r.steps_to(metric) for r in results]
    return EnvCurveSummary(
        curve.label, curve.learner, curve.steps, curve.options, curve.baseline,
        tuple(r.seed for r in results), mean_std(finals), tuple(finals), tuple(reach),
        int(sum(x is not None for x in reach)), iqm_ci(reach),
        mean_std([r.steps_per_s for r in results]), float(sum(r.wall_s for r in results)),
        float(sum(r.eval_s for r in results)), results[0].potential_scale,
        tuple(sorted({w for r in results for w in r.warnings})), tuple(steps),
        tuple(mean.tolist()), tuple(std.tolist()))


def _compare(env: str, curves: dict[str, EnvCurveSummary], shaped: str, base: str) -> EnvComparison:
    a, b = curves[shaped], curves[base]
    fa, fb = a.final_success["mean"], b.final_success["mean"]
    n = len(a.steps_to_threshold)
    p: Stat
    if a.reached == 0 and b.reached == 0:
        verdict = "helps" if fa > fb + 0.05 else "does not help"
        why = "neither stays at the threshold"
        p = {"p": 0.5, "ci_low": 0.5, "ci_high": 0.5}
    else:
        p = probability_of_improvement_ci(list(a.steps_to_threshold),
                                          list(b.steps_to_threshold))
        verdict = ("helps" if p["ci_low"] > 0.5 else "hurts" if p["ci_high"] < 0.5
                   else "does not help")
        why = (f"P(faster) {p['p']:.2f} [{p['ci_low']:.2f}, {p['ci_high']:.2f}]")
    text = (f"{env}: {a.label} vs {b.label}: {verdict} ({why}; reached "
            f"{a.reached}/{n} vs {b.reached}/{n}; final success {fa:.3f} vs {fb:.3f})")
    return EnvComparison(shaped, base, verdict, p, text)


EXTRA_COMPARISONS: tuple[tuple[str, str], ...] = (
    ("ours", "ours_unscaled"), ("ours_scaled", "ours_unscaled"),  # the reward-scale fixes
    ("ours", "q_learning_eps_short"))  # against the stronger Q-learning baseline
"""Comparisons besides each curve's against its baseline: (shaped, baseline), where both are."""


def summarize_runs(fig_dir: Path, curves: Sequence[Curve], seeds: Sequence[int]
                   ) -> RunsSummary:
    """The summary of the run files on disk, as typed records (:func:`summarize`'s)."""
    missing = tuple(f"{c.env}/{c.name}" for c in curves
                    if not all(curve_run_path(fig_dir, c, s).exists() for s in seeds))
    envs: list[EnvSummary] = []
    for env in dict.fromkeys(c.env for c in curves):
        mine = [c for c in curves if c.env == env and f"{c.env}/{c.name}" not in missing]
        if not mine:
            continue
        results = {c.name: [_load(curve_run_path(fig_dir, c, s)) for s in seeds] for c in mine}
        first = results[mine[0].name][0]
        optimal = first.optimal_success_rate
        metric = "steps_to_90pct_success" if optimal >= 0.9 else "steps_to_90pct_of_optimal"
        by_name = {c.name: _curve_summary(c, results[c.name], metric) for c in mine}
        pairs = [(c.name, c.baseline) for c in mine
                 if c.baseline is not None and c.baseline in by_name]
        pairs += [(a, b) for a, b in EXTRA_COMPARISONS if a in by_name and b in by_name]
        envs.append(EnvSummary(
            env, mine[0].env_kwargs, first.n_states, first.abstract_states, first.time_limit,
            optimal, metric, 0.9 if optimal >= 0.9 else 0.9 * optimal, first.goal_reward_range,
            tuple(by_name.items()),
            tuple(_compare(env, by_name, a, b) for a, b in pairs if b is not None)))
    return RunsSummary(tuple(envs), missing)


def summarize(fig_dir: Path, curves: Sequence[Curve], seeds: Sequence[int]) -> dict[str, Any]:
    """The summary of the run files on disk (summary.json's ``envs`` and ``missing``).

    A curve with a run missing (an interrupted experiment) is left out and listed under
    ``missing``; rerunning the experiment trains only what is missing.
    """
    return summarize_runs(fig_dir, curves, seeds).to_dict()


# ----------------------------------------------------------------------------- plots
def _plot_env(entry: dict[str, Any], fig_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    from abshape.experiments.plots import save_figure

    curves = entry["curves"]
    tabular = [n for n, c in curves.items() if not c["learner"].startswith("sb3-")]
    sb3 = [n for n, c in curves.items() if c["learner"].startswith("sb3-")]
    groups = [g for g in (tabular, sb3) if g]
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4), squeeze=False)
    for ax, names in zip(axes[0], groups, strict=True):
        for name in names:
            c = curves[name]
            x = np.asarray(c["eval_steps"], dtype=float)
            m = np.asarray(c["success_mean"], dtype=float)
            s = np.asarray(c["success_std"], dtype=float)
            ax.plot(x, m, label=c["label"])
            ax.fill_between(x, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), alpha=0.2)
        ax.axhline(entry["optimal_success_rate"], color="k", ls=":", lw=1,
                   label="optimal within the time limit")
        ax.set_xlabel("env steps")
        ax.set_ylabel("greedy success (exact)")
        ax.set_ylim(-0.05, 1.05)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k"))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{entry['env']}: mean ± std over {len(next(iter(curves.values()))['seeds'])}"
                 " seeds", fontsize=10)
    fig.tight_layout()
    return [str(p) for p in save_figure(fig, fig_dir / slug(entry["env"]))]


# ----------------------------------------------------------------------------- section
def _fmt_steps(ci: dict[str, Any]) -> str:
    def one(v: float | None) -> str:
        return "never" if v is None else f"{v / 1000:.0f}k" if v >= 1000 else f"{v:.0f}"

    return f"{one(ci['iqm'])} [{one(ci['ci_low'])}, {one(ci['ci_high'])}]"


def _curve_rows(entry: dict[str, Any]) -> list[str]:
    rows = ["| curve | final success | stays ≥ threshold | IQM steps to threshold "
            "[95% CI] | steps/s |", "|---|---|---|---|---|"]
    for c in entry["curves"].values():
        f = c["final_success"]
        n = len(c["seeds"])
        rows.append(f"| {c['label']} | {f['mean']:.3f} ± {f['std']:.3f} | "
                    f"{c['reached']}/{n} | {_fmt_steps(c['steps_to_threshold_iqm'])} | "
                    f"{c['steps_per_s']['mean']:,.0f} |")
    return rows


def _sb3_long_markdown(long: dict[str, Any]) -> list[str]:
    """The optional SB3 stage's own tables (its budget and seeds differ from the main's)."""
    lines = [f"### SB3 at {long['steps']:,} steps ({long['runs']} seeds): a separate budget", "",
             f"Not the main table's budget: the SB3 curves of {', '.join(long['envs'])} at "
             f"{long['steps']:,} steps per run and {long['runs']} seeds (the main tables: 10 "
             "seeds), evaluated exactly as above; steps/s is training only, one process per "
             "run, wall clock (on a shared machine it is the load's as much as SB3's)."
             + "".join(f" {learner.upper()[4:]} steps {o['sb3_envs']} envs at once with the "
                       "main curves' updates per env step."
                       for learner, o in long.get("options", {}).items() if "sb3_envs" in o)
             + ("" if "obs" not in long else " SB3 observes "
                + ("the state index (one-hot, as the main curves)." if long["obs"] == "index"
                   else "the state's feature row (one-hot blocks of its parts).")),
             ""]
    for entry in long["envs"].values():
        lines += [f"#### {entry['env']}, SB3 at {long['steps']:,} steps", "",
                  *_curve_rows(entry), ""]
        lines += [f"- {c['text']}" for c in entry["comparisons"]] + [""]
    if long.get("missing"):
        lines += [f"**Incomplete**: {', '.join(long['missing'])} (rerun: it resumes).", ""]
    return lines


def section_markdown(summary: dict[str, Any]) -> str:
    """``OUT/envs/section.md``: the report's section (markdown, included verbatim)."""
    s = summary["settings"]
    lines = [
        "## Envs users bring: MiniGrid and toy-text (`abshape reproduce envs`)", "",
        f"{s['runs']} seeds per curve. Success is exact: the greedy policy's probability of "
        "reaching a goal within the time limit, computed on the env's exact model (never any "
        "termination). The steps to 90% are the first evaluation from which success stays at "
        "90% (or, where no policy reaches 0.9, at 90% of the optimum) to the end; the table "
        "gives their IQM with a bootstrap 95% CI (a seed that never gets there counts as worse "
        "than any that does; `never` where the IQM is such a seed). MiniGrid pays its own goal "
        "reward, 1 − 0.9·t/max_steps (layout seed 0; the tabular learners train on the live "
        "env). `ours` is active-passive Q-learning shaped by the abstract level's values "
        "(rooms in MiniGrid, quadrants in FrozenLake, taxi quadrant × passenger in Taxi).", "",
        f"Budgets: {s['tabular_steps'] // 1000}k steps per tabular run, "
        f"{s['sb3_steps']} per SB3 run. SB3 is slow here: measured "
        + ", ".join(f"{e.removeprefix('MiniGrid-')} {p}/{d}"
                    for e, (p, d) in SB3_MEASURED_STEPS_PER_S.items())
        + f" steps/s (PPO/DQN, one core), so the {s['sb3_runs']} SB3 runs of "
        f"{s['sb3_steps']} steps take about {s['sb3_estimate_s'] / 60:.0f} minutes of one "
        "core at those rates: the budget is "
        "what fits the whole experiment into ~35 minutes, not what SB3 needs to solve these "
        "envs (typically 10⁵–10⁶ steps). The SB3 rows say what shaping does in the first "
        f"{s['sb3_steps']} steps, nothing more.", ""]
    for entry in summary["envs"].values():
        kw = entry["env_kwargs"]
        name = entry["env"] + (f" {kw}" if kw else "")
        lines += [f"### {name}", "",
                  f"{entry['n_states']} states, {entry['abstract_states']} abstract states, "
                  f"time limit {entry['time_limit']}, optimal success "
                  f"{entry['optimal_success_rate']:.3f}; threshold "
                  f"{entry['threshold']:.3g}.", "", *_curve_rows(entry)]
        checks = [(c["label"], w) for c in entry["curves"].values() for w in c["warnings"]]
        if checks:
            lines += ["", "Checks warned about before training:", ""]
            lines += [f"- {label}: {w}" for label, w in checks]
        lines += ["", f"![{entry['env']}]({slug(entry['env'])}.png)", ""]
    if "sb3_long" in summary:
        lines += _sb3_long_markdown(summary["sb3_long"])
    comps = [c for e in summary["envs"].values() for c in e["comparisons"]]
    not_help = [c for c in comps if c["verdict"] != "helps"]
    helps = [c for c in comps if c["verdict"] == "helps"]
    lines += [f"Shaping helps in {len(helps)} of {len(comps)} comparisons (P(faster) with its "
              "95% CI above 0.5); in the others it does not help or hurts.", "",
              "### Where shaping does not help", ""]
    lines += [f"- {c['text']}" for c in not_help] or ["- nowhere in this experiment"]
    lines += ["", "### Where it helps", ""]
    lines += [f"- {c['text']}" for c in helps] or ["- nowhere in this experiment"]
    if summary.get("missing"):
        lines += ["", f"**Incomplete**: {len(summary['missing'])} curves are not finished and "
                  "are left out (rerun the command: it resumes): "
                  + ", ".join(summary["missing"]) + "."]
    t = summary["timing"]
    runs = [h for h in [*t.get("history", []), t] if h.get("runs_trained", 0) > 0]
    wall = sum(float(h.get("total_wall_s", 0.0)) for h in runs)
    lines += ["", f"Wall time {wall / 60:.1f} min with {s['workers']} workers, over "
              f"{len(runs)} invocation(s) that trained runs ({sum(h['runs_trained'] for h in runs)}"
              f" runs); the runs' own wall times (training and evaluation) sum to "
              f"{t['train_s'] / 60:.1f} minutes.", ""]
    if PER_KIND_TRUNCATION is None:
        lines += ["`per kind` keeps the potential at the goal and zeroes it at failures; a "
                  "truncation is treated as the goal's end.", ""]
    else:
        lines += [f"`per kind` keeps the potential at the goal, zeroes it at failures, and "
                  f"gives truncations their own end mode: {PER_KIND_TRUNCATION}.", ""]
    return "\n".join(lines)


