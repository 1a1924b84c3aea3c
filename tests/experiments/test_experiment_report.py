"""The summaries and the report agree with the per-run files (recomputed independently here)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from exp_helpers import tiny

from abshape.experiments.reproduce import reproduce


def own_episodes_to_optimum(z, optimum, tol=0.05):
    """An independent re-implementation: scan backwards while within tolerance."""
    lengths, episodes = z["exact_length"], z["eval_episode"]
    i = len(lengths)
    while i > 0 and abs(lengths[i - 1] - optimum) <= tol * optimum:
        i -= 1
    return None if i == len(lengths) else int(episodes[i])


def own_iqm(values):
    x = np.sort(np.array([np.inf if v is None else v for v in values], dtype=float))
    k = int(np.floor(0.25 * x.size))
    mid = x[k:x.size - k]
    return float(np.mean(mid)) if np.all(np.isfinite(mid)) else None


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    configs = [tiny("fig3a", steps=6000, runs=4), tiny("fig4b", steps=10_000, eval_every=1000,
                                                       runs=3)]
    result = reproduce(configs, out, progress=False)
    return out, configs, result


def test_summary_agrees_with_run_files(produced):
    out, configs, _ = produced
    for c in configs:
        summary = json.loads((out / c.name / "summary.json").read_text())
        assert list(summary) == list(c.curve_names)  # fixed top-level keys
        for s in summary.values():
            files = [out / c.name / f for f in s["run_files"]]
            assert len(files) == s["runs"]
            opt = s["optimal_expected_length"]
            e2o, final = [], []
            for f in files:
                with np.load(f, allow_pickle=False) as z:
                    e2o.append(own_episodes_to_optimum(z, opt))
                    final.append(float(z["exact_length"][-1]))
            assert s["episodes_to_optimum"] == e2o
            assert s["final_expected_length"] == final
            assert s["n_reached"] == sum(v is not None for v in e2o)
            assert s["episodes_to_optimum_iqm"]["iqm"] == pytest.approx(own_iqm(e2o)) \
                if own_iqm(e2o) is not None else s["episodes_to_optimum_iqm"]["iqm"] is None
            for key in ("runs", "episodes_to_optimum", "steps_to_optimum",
                        "final_expected_length", "optimal_expected_length"):
                assert key in s


def test_report_tables_agree_with_run_files(produced):
    out, configs, _ = produced
    md = (out / "report.md").read_text()
    for c in configs:
        summary = json.loads((out / c.name / "summary.json").read_text())
        section = md.split(f"## {c.title}\n", 1)[1].split("\n## ", 1)[0]
        for name, s in summary.items():
            rows = re.findall(rf"^\| `{name}` \| (\d+)/(\d+) \| ([^|]+) \|", section, re.M)
            assert rows, f"no table row for {name}"
            reached, runs, iqm_text = rows[0]
            assert int(runs) == s["runs"]
            assert int(reached) == sum(v is not None for v in s["episodes_to_optimum"])
            own = own_iqm(s["episodes_to_optimum"])
            if own is None:
                assert iqm_text.strip() == "never"
            else:
                assert iqm_text.strip().startswith(f"{own:.0f} [")
    # every claim of the configs appears with a verdict
    for c in configs:
        for claim in c.claims:
            assert claim.text in md


def test_fig4b_returns_match_run_files(produced):
    out, _, _ = produced
    summary = json.loads((out / "fig4b" / "summary.json").read_text())
    for s in summary.values():
        for f, series in zip(s["run_files"], s["returns_before_first_goal"], strict=True):
            with np.load(out / "fig4b" / f, allow_pickle=False) as z:
                term = z["episode_terminated"]
                k = int(np.argmax(term)) if term.any() else term.size
                assert series == pytest.approx(z["episode_shaped_return"][:k].tolist())


def test_html_embeds_images_and_plots_exist(produced):
    out, configs, _ = produced
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 5
    assert "<img" in html and 'src="fig' not in html
    for c in configs:
        for suffix in ("episodes", "steps"):
            for ext in ("png", "svg"):
                assert (out / c.name / f"{c.name}_{suffix}.{ext}").stat().st_size > 1000
    assert (out / "fig4b" / "fig4b_returns.png").exists()
    assert Path(out / "timing.json").exists()


# ------------------------------------------------------------------ typed records in the report
def test_report_reads_typed_records_that_round_trip_the_files(produced):
    from abshape.experiments.report import FigureAnalysis, load_figure
    from abshape.experiments.summary import CurveSummary

    out, configs, _ = produced
    for c in configs:
        loaded = load_figure(out / c.name)
        assert loaded is not None
        summary = json.loads((out / c.name / "summary.json").read_text())
        analysis = json.loads((out / c.name / "analysis.json").read_text())
        assert all(isinstance(s, CurveSummary) for s in loaded.curves.values())
        assert {k: v.to_dict() for k, v in loaded.curves.items()} == summary
        assert loaded.analysis.to_dict() == analysis  # same keys, same order, same values
        assert list(loaded.analysis.to_dict()) == list(analysis)
        assert [cl.text for cl in loaded.analysis.claims] == [cl.text for cl in c.claims]
        assert FigureAnalysis.from_dict(analysis) == loaded.analysis
    assert load_figure(out / "nothing-here") is None


def test_a_misspelt_key_is_refused_before_the_report_is_written(produced, tmp_path):
    import shutil

    from abshape.core import AbshapeError
    from abshape.experiments.report import write_report

    out, configs, _ = produced
    c = configs[0]
    shutil.copytree(out / c.name, tmp_path / c.name)
    path = tmp_path / c.name / "analysis.json"
    a = json.loads(path.read_text())
    a["comparisons"][0]["p_a_fastr"] = a["comparisons"][0].pop("p_a_faster")
    path.write_text(json.dumps(a))
    with pytest.raises(AbshapeError, match="p_a_fastr"):
        write_report([c], tmp_path, provenance={})
    a["comparisons"][0]["p_a_faster"] = a["comparisons"][0].pop("p_a_fastr")
    a["claims"][0]["verdict"] = "reprodcued"
    path.write_text(json.dumps(a))
    with pytest.raises(AbshapeError, match="reprodcued"):
        write_report([c], tmp_path, provenance={})
    a["claims"][0]["verdict"] = "reproduced"
    path.write_text(json.dumps(a))
    spath = tmp_path / c.name / "summary.json"
    s = json.loads(spath.read_text())
    first = next(iter(s))
    s[first]["n_reachd"] = s[first].pop("n_reached")
    spath.write_text(json.dumps(s))
    with pytest.raises(AbshapeError, match="n_reachd"):
        write_report([c], tmp_path, provenance={})
    assert not (tmp_path / "report.md").exists()


def test_extra_sections_follow_the_figures_with_images_relative_to_the_report(produced,
                                                                             tmp_path):
    import shutil

    from abshape.experiments.report import EXTRA_SECTIONS, render_markdown, write_report

    out, configs, _ = produced
    assert EXTRA_SECTIONS == ("scaling", "envs", "minigrid")
    for c in configs:
        shutil.copytree(out / c.name, tmp_path / c.name)
    before = render_markdown(configs, tmp_path, provenance={})
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "section.md").write_text(
        "## Your envs\n\nShaping does not help on Taxi.\n\n![taxi](plots/taxi.png)\n")
    (tmp_path / "envs" / "plots").mkdir()
    shutil.copy(tmp_path / "fig3a" / "fig3a_steps.png", tmp_path / "envs" / "plots" / "taxi.png")
    (tmp_path / "scaling").mkdir()
    (tmp_path / "scaling" / "section.md").write_text(
        "## Scaling\n\n![rooms](./rooms.png)\n\nSee ![t](rooms.png \"log-log\"), "
        "![web](https://example.org/a.png) and ![up](../fig3a/fig3a_steps.png).\n\n\n")
    shutil.copy(tmp_path / "fig3a" / "fig3a_steps.png", tmp_path / "scaling" / "rooms.png")
    md = render_markdown(configs, tmp_path, provenance={})
    # the figures' part is unchanged, the sections come after it, scaling then envs
    last_figure = "## " + configs[-1].title
    assert md.index(last_figure) < md.index("## Scaling") < md.index("## Your envs")
    assert md.startswith(before.rstrip("\n").rsplit("\n## Provenance", 1)[0])
    assert "![rooms](scaling/rooms.png)" in md and "![t](scaling/rooms.png \"log-log\")" in md
    assert "![web](https://example.org/a.png)" in md          # URLs untouched
    assert "![up](fig3a/fig3a_steps.png)" in md                # ../ resolved against OUT
    assert "![taxi](envs/plots/taxi.png)" in md
    assert "Shaping does not help on Taxi." in md
    write_report(configs, tmp_path, provenance={})
    html = (tmp_path / "report.html").read_text()
    # the two images on lines of their own are inlined (the report's markdown subset)
    assert html.count("data:image/png;base64,") == before.count("![") + 2
    # a folder without section.md adds nothing
    (tmp_path / "scaling" / "section.md").unlink()
    shutil.rmtree(tmp_path / "envs")
    assert render_markdown(configs, tmp_path, provenance={}) == before


def test_deep_summaries_are_read_as_typed_records(tmp_path):
    from abshape.core import AbshapeError
    from abshape.experiments.report import deep_sections, load_deep_summary
    from abshape.experiments.summary import SuccessCurveSummary, SuccessVerdict

    curve = {"runs": 2, "final_success_rate": 0.5, "final_success_rate_per_run": [0.0, 1.0],
             "steps_to_80pct_success": [None, 4000], "training_success_rate": 0.25,
             "final_cumulative_reward": [1.0, 3.0]}
    verdict = {"claim": "6: shaping speeds up Dueling DQN", "holds": False,
               "verdict": "does not hold", "text": "plain faster"}
    (tmp_path / "fig6").mkdir()
    path = tmp_path / "fig6" / "summary.json"
    path.write_text(json.dumps({"dqn": curve, "dqn_shaped": curve, "verdict": verdict,
                                "settings": {"runs": 2, "steps": 1000}}))
    deep = load_deep_summary(tmp_path, "fig6")
    assert deep is not None and set(deep.curves) == {"dqn", "dqn_shaped"}
    assert all(isinstance(c, SuccessCurveSummary) for c in deep.curves.values())
    assert deep.verdict == SuccessVerdict(**verdict)
    (section,) = deep_sections(tmp_path)
    assert section.name == "fig6" and "**Verdict**: ❌ does not hold" in section.lines
    assert "Settings: 2 runs per curve; 1000 env steps each." in section.lines
    misspelt = {k: v for k, v in verdict.items() if k != "text"} | {"txet": verdict["text"]}
    path.write_text(json.dumps({"dqn": curve, "verdict": misspelt}))
    with pytest.raises(AbshapeError, match=r"missing keys \['text'\]"):
        deep_sections(tmp_path)
    bad = dict(curve)
    del bad["steps_to_80pct_success"]
    path.write_text(json.dumps({"dqn": bad}))
    with pytest.raises(AbshapeError, match="steps_to_80pct_success"):
        deep_sections(tmp_path)
    assert load_deep_summary(tmp_path, "fig6-grid") is None


def test_fig7s_analyses_made_ahead_are_the_ones_the_report_would_make(monkeypatch):
    import abshape.analysis as analysis
    from abshape.experiments import report
    from abshape.experiments.experiment_config import load_config

    fig7 = load_config("fig7")
    made = []
    real = analysis.analyze_map

    def counted(*args, **kwargs):
        made.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(analysis, "analyze_map", counted)
    monkeypatch.setattr(report, "_ANALYSES", {})
    report.warm_report([load_config("fig3a"), fig7])
    n = len(made)
    assert n == sum(c.abstraction is not None for c in fig7.curves) > 0
    ahead = report.fig7_analyses(fig7)
    assert len(made) == n, "the report reuses what was made ahead"
    for c in fig7.curves:  # each equals its own analysis, made here from the config
        if c.abstraction is None:
            continue
        edges = list(fig7.abstractions[c.abstraction])
        assert ahead[c.name][1].to_dict() == real(
            fig7.map, extra_edges=edges, gamma=fig7.ground.gamma,
            fail_prob=fig7.ground.fail_prob, abstract_gamma=fig7.abstract.gamma,
            abstract_fail_prob=fig7.abstract.fail_prob, time_limit=fig7.ground.time_limit,
            end_mode=fig7.curve_config(c.name).end_mode).to_dict()
