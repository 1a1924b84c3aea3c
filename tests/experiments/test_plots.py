"""Plots a paper can use: bands inside [0, T], a zoomed row where the fast curves converge."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from abshape.experiments.experiment_config import from_dict, load_config
from abshape.experiments.plots import band, length_figure, nice_ceil, zoom_episodes


def fake_summary(config: Any, iqm: dict[str, float | None], x_max: int, limit: float,
                 ) -> dict[str, Any]:
    """A summary whose curves swing beyond [0, T]: mean ± std of 0.9T ± 0.5T and 0.05T ± T."""
    xs = np.linspace(0, x_max, 50).tolist()
    mean = [0.9 * limit] * 25 + [0.05 * limit] * 25
    std = [0.5 * limit] * 25 + [1.0 * limit] * 25
    out = {}
    for name in config.curve_names:
        curve = {"episode": xs, "mean": mean, "std": std}
        out[name] = {
            "runs": 3, "optimal_expected_length": 0.3 * limit,
            "episodes_to_optimum_iqm": {"iqm": iqm.get(name)},
            "curve_episodes": {"rollout_length": curve, "exact_length": curve},
            "curve_steps": {"eval_step": xs, "exact_length_mean": mean, "exact_length_std": std,
                            "rollout_length_mean": mean, "rollout_length_std": std},
        }
    return out


@pytest.mark.parametrize(("x", "want"), [(1, 1), (3, 3), (4, 5), (181, 200), (200, 200),
                                         (201, 300), (750, 1000), (2514, 3000),
                                         (9999, 10000)])
def test_nice_ceil(x, want):
    assert nice_ceil(x) == want


def test_band_is_clipped_to_the_range():
    lo, hi = band(np.array([5.0, 50.0, 95.0]), np.array([10.0, 10.0, 10.0]), 0.0, 100.0)
    assert lo.tolist() == [0.0, 40.0, 85.0] and hi.tolist() == [15.0, 60.0, 100.0]


def test_fig3b_zooms_on_the_claims_500_episodes():
    c = load_config("fig3b")
    # ours at 121 episodes, the authors' Delayed Q at 10k (too late to zoom on), the rest never
    s = fake_summary(c, {"shaped": 121.0, "delayed_q_unmasked": 10133.0}, 11636, 100.0)
    # 2 x max(500 (the claim), 121) = 1000; the axis is 11.6k wide
    assert zoom_episodes(c, s) == 1000


def test_no_zoom_when_nothing_converges_early_or_the_axis_is_already_limited():
    c = load_config("fig7")
    assert zoom_episodes(c, fake_summary(c, {}, 8000, 100.0)) is None  # nothing converges
    late = {n: 7000.0 for n in c.curve_names}
    assert zoom_episodes(c, fake_summary(c, late, 8000, 100.0)) is None  # converge late
    s = fake_summary(c, {"shaped_m2": 823.0, "shaped_m2b": 1013.0, "shaped_m2c": 1257.0}, 7900,
                     100.0)
    assert zoom_episodes(c, s) == 3000  # 2 x 1257 = 2514 -> 3000 <= 7900 / 2.5
    limited = from_dict({**c.to_dict(), "plot_max_episodes": 400})
    assert zoom_episodes(limited, s) is None


def _band_ys(ax: Any) -> np.ndarray:
    polys = [p for p in ax.collections if isinstance(p, PolyCollection)]
    assert polys
    return np.concatenate([path.vertices[:, 1] for p in polys for path in p.get_paths()])


@pytest.mark.parametrize("x", ["episodes", "steps"])
def test_length_figure_bands_stay_in_zero_to_T_and_zoom_row(x):
    c = load_config("fig3b")
    limit = float(c.ground.time_limit)
    s = fake_summary(c, {"shaped": 121.0}, 11636, limit)
    fig = length_figure(c, s, x)
    axes = fig.axes
    assert len(axes) == (4 if x == "episodes" else 2)
    for i, ax in enumerate(axes):
        ys = _band_ys(ax)
        assert ys.min() >= 0.0 and ys.max() <= limit
        # the band reaches the ends: it is clipped, not dropped (the zoomed row sees only the
        # first points, whose band 0.9T ± 0.5T is cut at T)
        assert ys.max() == limit and (i >= 2 or ys.min() == 0.0)
    if x == "episodes":
        assert axes[2].get_xlim() == (0.0, 1000.0) and axes[3].get_xlim() == (0.0, 1000.0)
        claim_lines = [ln for ln in axes[2].get_lines() if list(ln.get_xdata()) == [500, 500]]
        assert claim_lines, "the claim's 500 episodes are marked on the zoomed row"
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_saved_figures_are_the_same_bytes_on_every_save(tmp_path):
    """Two saves of one figure write identical PNG, SVG and PDF files (no date, fixed SVG ids).

    Without the fixed salt and the dropped date, matplotlib's SVG ids and its SVG/PDF dates
    differ between two saves of the same figure, so this fails on a plain ``fig.savefig``.
    """
    import matplotlib.pyplot as plt

    from abshape.experiments.plots import save_figure

    def draw() -> Any:
        fig, ax = plt.subplots()
        ax.fill_between([0, 1, 2], [0, 1, 0], [1, 2, 1], alpha=0.3)  # clip paths get SVG ids
        ax.plot([0, 1, 2], [1, 0, 2], label="a curve")
        ax.legend()
        return fig

    first = save_figure(draw(), tmp_path / "a" / "fig", formats=("png", "svg", "pdf"))
    second = save_figure(draw(), tmp_path / "b" / "fig", formats=("png", "svg", "pdf"))
    assert [p.suffix for p in first] == [".png", ".svg", ".pdf"]
    for p, q in zip(first, second, strict=True):
        assert p.read_bytes() == q.read_bytes(), p.name
    assert b"<dc:date>" not in first[1].read_bytes()
