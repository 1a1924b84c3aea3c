"""Heatmaps of an analysed grid abstraction: V*, Φ, V* − Φ, both greedy policies, where they differ.

The function returns a matplotlib Figure (Agg canvas, no pyplot state); saving it is the caller's
business (the CLI), so this layer never touches the disk.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from abshape.analysis.quality import AbstractionReport
from abshape.core import AbshapeError, FloatArray
from abshape.envs import MOVES, GridMap

if TYPE_CHECKING:  # matplotlib is imported lazily: the analysis works without drawing
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def cell_image(grid: GridMap, per_cell: np.ndarray) -> FloatArray:
    """A (height, width) image of per-cell values, NaN on walls.

    Example:
        >>> from abshape.envs import load_map
        >>> g = load_map("rooms4")
        >>> img = cell_image(g, np.arange(g.n_cells, dtype=float))
        >>> img.shape, float(img[1, 1]), bool(np.isnan(img[0, 0]))
        ((11, 11), 0.0, True)
    """
    values = np.asarray(per_cell, dtype=np.float64)
    if values.shape != (grid.n_cells,):
        raise AbshapeError(f"per-cell values have shape {values.shape}, expected "
                           f"({grid.n_cells},) for map {grid.name!r}")
    img = np.full((grid.height, grid.width), np.nan)
    img[grid.cells[:, 1], grid.cells[:, 0]] = values
    return img


def _draw_regions(ax: Axes, grid: GridMap) -> None:
    """Thin lines on the borders between regions, so blocks of φ stay visible."""
    idx = grid.cell_index
    reg = np.full(idx.shape, -1)
    free = idx >= 0
    reg[free] = grid.cell_region[idx[free]]
    segs = []
    for y in range(grid.height):
        for x in range(grid.width - 1):
            if free[y, x] and free[y, x + 1] and reg[y, x] != reg[y, x + 1]:
                segs.append([(x + 0.5, y - 0.5), (x + 0.5, y + 0.5)])
    for y in range(grid.height - 1):
        for x in range(grid.width):
            if free[y, x] and free[y + 1, x] and reg[y, x] != reg[y + 1, x]:
                segs.append([(x - 0.5, y + 0.5), (x + 0.5, y + 0.5)])
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segs, colors="black", linewidths=1.5, linestyles="dashed"))


def _frame(ax: Axes, grid: GridMap, title: str) -> None:
    walls = np.where(grid.cell_index < 0, 1.0, np.nan)
    ax.imshow(walls, cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
    _draw_regions(ax, grid)
    sx, sy = grid.start
    ax.plot([sx], [sy], marker="o", markersize=7, markerfacecolor="none",
            markeredgecolor="black", markeredgewidth=1.5)
    gc = grid.cells[grid.goal_cells]
    ax.plot(gc[:, 0], gc[:, 1], linestyle="none", marker="*", markersize=8, color="gold",
            markeredgecolor="black", markeredgewidth=0.5)
    ax.set_title(title, fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])


def _heat(fig: Figure, ax: Axes, grid: GridMap, values: np.ndarray, title: str,
          cmap: str, symmetric: bool = False, vmin: float | None = None,
          vmax: float | None = None, colorbar: bool = True) -> None:
    img = cell_image(grid, values)
    if symmetric:
        lim = float(np.nanmax(np.abs(img))) or 1.0
        vmin, vmax = -lim, lim
    im = ax.imshow(img, cmap=cmap, interpolation="nearest", vmin=vmin, vmax=vmax)
    if colorbar:
        fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02)
    _frame(ax, grid, title)


def _arrows(ax: Axes, grid: GridMap, policy: np.ndarray, color: str, mask: np.ndarray,
            from_centre: bool = False) -> None:
    moves = np.asarray(MOVES, dtype=float)
    cells = np.flatnonzero(mask & ~grid.is_goal_cell)
    d = moves[policy[cells]] * (0.45 if from_centre else 0.6)
    xy = grid.cells[cells]
    # From the centre, two arrows of one cell never overlap where the policies differ.
    ax.quiver(xy[:, 0], xy[:, 1], d[:, 0], d[:, 1], color=color, angles="xy",
              scale_units="xy", scale=1, pivot="tail" if from_centre else "middle",
              width=0.006, headwidth=4)


def abstraction_figure(grid: GridMap, report: AbstractionReport) -> Figure:
    """Six panels over the map: V*, Φ, V* − Φ, ρ*, ρ^{b*}, and where ρ* ≠ ρ^{b*}.

    The last panel colours each cell by its value loss V*(s) − V^{ρ^{b*}}(s) (Def. 4) and
    draws both policies' arrows where they differ (black ρ*, blue ρ^{b*}). Dashed lines are the
    borders of φ's blocks; ○ is the start, ★ the goal cells.

    Args:
        grid: the map the report was computed on (states = cells).
        report: from :func:`abshape.analysis.analyze_map` (its arrays are needed).

    Raises:
        AbshapeError: if the report's states are not the map's cells.
    """
    if report.values.shape != (grid.n_cells,):
        raise AbshapeError(
            f"the report has {report.values.shape[0]} ground states but map {grid.name!r} has "
            f"{grid.n_cells} cells; analyse this map (analyze_map) to draw it"
        )
    from matplotlib.figure import Figure

    aspect = grid.width / grid.height
    rows, cols = (3, 2) if aspect > 1.5 else (2, 3)
    panel_h = 2.6
    fig = Figure(figsize=(cols * (panel_h * aspect + 0.9), rows * panel_h + 0.7),
                 layout="constrained")
    axes = list(np.asarray(fig.subplots(rows, cols)).ravel())
    _heat(fig, axes[0], grid, report.values, r"$V^*$ (ground)", "viridis")
    _heat(fig, axes[1], grid, report.potential, r"$\Phi = V^*_\phi \circ \phi$ (Eq. 3)",
          "viridis")
    _heat(fig, axes[2], grid, report.values - report.potential, r"$V^* - \Phi$", "RdBu_r",
          symmetric=True)
    everywhere = np.ones(grid.n_cells, dtype=bool)
    for ax, pol, title in ((axes[3], report.policy_optimal, r"$\rho^*$ (optimal for M)"),
                           (axes[4], report.policy_biased,
                            r"$\rho^{b*}$ (optimal for $M^b$)")):
        # Light shading (V* up to mid-grey) keeps the arrows readable on high values.
        _heat(fig, ax, grid, report.values, title + r", shade $V^*$", "Greys", vmin=0.0,
              vmax=2.0 * max(float(report.values.max()), 1e-12), colorbar=False)
        _arrows(ax, grid, pol, "tab:blue", everywhere)
    differ = report.policy_optimal != report.policy_biased
    gaps = np.where(np.abs(report.gaps) < 1e-12, 0.0, report.gaps)
    _heat(fig, axes[5], grid, gaps,
          rf"$\rho^* \neq \rho^{{b*}}$ in {int(differ.sum())} cells (black $\rho^*$, blue "
          r"$\rho^{b*}$); shade $V^* - V^{\rho^{b*}}$", "Reds", vmin=0.0,
          vmax=max(float(gaps.max()), 1e-12) if gaps.max() > 0 else 1.0)
    _arrows(axes[5], grid, report.policy_optimal, "black", differ, from_centre=True)
    _arrows(axes[5], grid, report.policy_biased, "tab:blue", differ, from_centre=True)
    fig.suptitle(
        f"{report.name}: δ = {report.delta:.3g}, ε = {report.epsilon:.3g}, "
        f"bound = {report.bound:.3g}, loss = {report.value_loss:.3g} "
        f"(γ = {report.gamma:g}, T = {report.time_limit}, {report.end_mode} potential)",
        fontsize=11)
    return fig
