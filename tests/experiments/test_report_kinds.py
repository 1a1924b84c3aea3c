"""The report of a user experiment, of a mix, of fig6, and the paper's title in one spelling."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from exp_helpers import tiny_dict

import abshape
from abshape.core import PAPER_TITLE
from abshape.experiments.experiment_config import from_dict, load_config
from abshape.experiments.report import is_builtin, write_report
from abshape.experiments.reproduce import reproduce

ROOT = Path(__file__).resolve().parents[2]


def squash(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def section(md: str, heading: str) -> str:
    return md.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def mine_config(**changes):
    d = tiny_dict("fig3a", steps=3000, runs=2)
    d.update(name="mine", title="My corridor test", description="A user description.", **changes)
    return from_dict(d, "/somewhere/mine.json")


def test_the_paper_title_is_spelt_the_same_everywhere():
    assert PAPER_TITLE == ("Exploiting Multiple Levels of Abstractions in Episodic RL via "
                           "Reward Shaping")  # as printed on the paper
    assert PAPER_TITLE in squash(abshape.__doc__ or "")
    assert PAPER_TITLE in squash((ROOT / "README.md").read_text())


def test_is_builtin_ignores_runs_only():
    assert is_builtin(load_config("fig7")) and is_builtin(load_config("fig7").with_runs(2))
    assert not is_builtin(mine_config())
    edited = from_dict({**load_config("fig7").to_dict(), "description": "edited"})
    assert edited.name == "fig7" and not is_builtin(edited)


def test_a_user_config_gets_a_report_of_its_own(tmp_path):
    result = reproduce([mine_config()], tmp_path, progress=False, command="abshape reproduce "
                       "--config mine.json")
    md = (tmp_path / "report.md").read_text()
    assert md.startswith("# abshape experiment: My corridor test\n")
    assert "reproduction" not in md.splitlines()[0]
    assert "## Verdicts" not in md  # no paper verdict table
    intro = md.split("\n## ", 1)[0]
    assert "A user experiment: `mine` (config `/somewhere/mine.json`), not one of the paper's" \
        in intro and PAPER_TITLE in intro
    body = section(md, "My corridor test")
    assert "*A user experiment (config `/somewhere/mine.json`), named `mine`" in body
    assert "A user description." in body and "![mine_episodes.png](mine/mine_episodes.png)" in body
    assert "| the config's claim | measured here | verdict |" in body
    summary = json.loads((tmp_path / "mine" / "summary.json").read_text())
    for name, s in summary.items():
        assert re.search(rf"^\| `{name}` \| {s['n_reached']}/{s['runs']} \|", body, re.M)
    html = (tmp_path / "report.html").read_text()
    assert "<title>abshape experiment: My corridor test</title>" in html
    assert result["report"]["markdown"] == str(tmp_path / "report.md")


def test_a_mix_keeps_the_papers_verdicts_for_the_builtin_figure_only(tmp_path):
    reproduce([load_config("fig3a"), mine_config()], tmp_path, runs=2, progress=False)
    md = (tmp_path / "report.md").read_text()
    assert md.startswith("# abshape: reproduction of the tabular validation\n")
    verdicts = section(md, "Verdicts")
    rows = [ln for ln in verdicts.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert rows and all(ln.startswith("| fig3a |") for ln in rows)
    assert "user experiments (`mine`)" in md.split("\n## ", 1)[0]
    assert "**Claims**" in section(md, load_config("fig3a").title)
    assert "*A user experiment" in section(md, "My corridor test")


def fig6_summary(steps: list[int | None], success: list[float]) -> dict[str, object]:
    return {"runs": len(success), "final_success_rate": sum(success) / len(success),
            "final_success_rate_per_run": success, "steps_to_80pct_success": steps,
            "training_success_rate": 0.25, "final_cumulative_reward": [2.0, 4.0, 6.0]}


def test_fig6_and_fig6_grid_get_sections_with_their_numbers(tmp_path):
    (tmp_path / "fig6").mkdir()
    fig6 = {"dqn": fig6_summary([None, None, 150000], [0.0, 0.1, 0.14]),
            "dqn_shaped": fig6_summary([40000, None, 20000], [0.8, 0.9, 0.76]),
            "verdict": {"claim": "6: shaping speeds up Dueling DQN", "holds": True,
                        "verdict": "holds", "text": "shaped faster"},
            "settings": {"runs": 3, "steps": 200000, "grid_starts": "uniform"},
            "grid_level": {"final_eval_success": [1.0, 0.5, 0.0]}}
    (tmp_path / "fig6" / "summary.json").write_text(json.dumps(fig6))
    write_report([], tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert md.startswith("# abshape: reproduction of the tabular validation\n")
    assert "| fig6 | 6: shaping speeds up Dueling DQN | shaped faster | ✅ holds |" in md
    body = section(md, "Fig. 6: interaction task, continuous robot (Dueling DQN ± shaping)")
    # medians with "never" worse than any number: (never, never, 150000) -> never;
    # (40000, never, 20000) -> 40000; mean of (2, 4, 6) = 4.0, population std 1.63
    assert ("| Dueling DQN (`dqn`) | 3 | 0.08 (0.00, 0.10, 0.14) | never (never, never, 150000) "
            "| 0.25 | 4.0 ± 1.6 |") in body
    assert ("| Dueling DQN + shaping (ours) (`dqn_shaped`) | 3 | 0.82 (0.80, 0.90, 0.76) | "
            "40000 (40000, never, 20000) | 0.25 | 4.0 ± 1.6 |") in body
    assert "grid level (the potential): final greedy success 0.50 over 3 runs" in body
    assert "fig6-grid" not in md


@pytest.mark.filterwarnings("ignore")
def test_fig6_grid_section_quotes_its_summary(tmp_path):
    from abshape.experiments import fig6

    s = fig6.run_fig6_grid(tmp_path, runs=2, steps=6000, workers=2, progress=False)
    write_report([], tmp_path)
    md = (tmp_path / "report.md").read_text()
    body = section(md, "Interaction task at the grid level (tabular; not a figure of the paper)")
    assert "![fig6-grid](fig6-grid/fig6-grid.png)" in body
    for curve in ("q_learning", "delayed_q", "shaped"):
        c = s[curve]
        per_run = ", ".join(f"{v:.2f}" for v in c["final_success_rate_per_run"])
        assert f"(`{curve}`) | 2 | {c['final_success_rate']:.2f} ({per_run}) |" in body
    mark = "✅ holds" if s["verdict"]["verdict"] == "holds" else "❌ does not hold"
    assert f"| {mark} |" in md.split("\n## Verdicts\n", 1)[1]
