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
