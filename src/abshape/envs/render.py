"""Drawing grid maps: text (``ansi``), RGB arrays (``rgb_array``) and matplotlib figures.

Nothing here touches the disk: :func:`map_figure` returns a figure and the CLI saves it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from abshape.envs.maps import GridMap

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

# matplotlib's tab20 colours, so region colours match between arrays and figures.
_PALETTE = (
    "1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "7f7f7f", "bcbd22",
    "17becf", "aec7e8", "ffbb78", "98df8a", "ff9896", "c5b0d5", "c49c94", "f7b6d2", "c7c7c7",
    "dbdb8d", "9edae5",
)
WALL_RGB = (40, 40, 40)
AGENT_RGB = (0, 0, 0)
GOAL_RGB = (255, 215, 0)


def region_colors(n: int) -> npt.NDArray[np.uint8]:
    """(n, 3) uint8 RGB colours, one per region (cycling through 20 colours).

    Example:
        >>> region_colors(2).tolist()
        [[31, 119, 180], [255, 127, 14]]
    """
    rgb = [tuple(int(h[i:i + 2], 16) for i in (0, 2, 4)) for h in _PALETTE]
    return np.array([rgb[i % len(rgb)] for i in range(n)], dtype=np.uint8).reshape(n, 3)


def grid_ansi(grid: GridMap, agent_cell: int | None = None,
              highlight_region: int | None = None) -> str:
    """The map as text, the agent drawn as ``@`` and a highlighted region's cells as ``*``.

    Example:
        >>> from abshape.envs.maps import GridMap
        >>> print(grid_ansi(GridMap("t", ("####", "#ab#", "####"), (1, 1), ("b",)), 0))
        ####
        #@b#
        ####
    """
    rows = [list(r) for r in grid.rows]
    if highlight_region is not None:
        for x, y in grid.cells[grid.cell_region == highlight_region].tolist():
            rows[y][x] = "*"
    if agent_cell is not None:
        x, y = grid.cells[agent_cell].tolist()
        rows[y][x] = "@"
    return "\n".join("".join(r) for r in rows)


def grid_rgb(grid: GridMap, agent_cell: int | None = None, highlight_region: int | None = None,
             cell_px: int = 12, mark_goals: bool = True) -> npt.NDArray[np.uint8]:
    """The map as an RGB image: regions coloured, goal cells ringed gold, the agent a black dot.

    A highlighted region is drawn brighter. Returns an array of shape
    (height * cell_px, width * cell_px, 3), dtype uint8.

    Example:
        >>> from abshape.envs.maps import GridMap
        >>> img = grid_rgb(GridMap("t", ("####", "#ab#", "####"), (1, 1), ("b",)), 0, cell_px=4)
        >>> img.shape, img.dtype.name, img[0, 0].tolist()
        ((12, 16, 3), 'uint8', [40, 40, 40])
    """
    colors = region_colors(grid.n_regions).astype(np.int64)
    if highlight_region is not None:
        colors[highlight_region] = (colors[highlight_region] + 255) // 2
    img = np.empty((grid.height, grid.width, 3), dtype=np.uint8)
    img[...] = WALL_RGB
    xs, ys = grid.cells[:, 0], grid.cells[:, 1]
    img[ys, xs] = colors[grid.cell_region]
    big = np.repeat(np.repeat(img, cell_px, axis=0), cell_px, axis=1)
    edge = max(1, cell_px // 6)
    for x, y in grid.cells[grid.goal_cells].tolist() if mark_goals else ():
        tile = big[y * cell_px:(y + 1) * cell_px, x * cell_px:(x + 1) * cell_px]
        tile[:edge] = GOAL_RGB
        tile[-edge:] = GOAL_RGB
        tile[:, :edge] = GOAL_RGB
        tile[:, -edge:] = GOAL_RGB
    if agent_cell is not None:
        x, y = grid.cells[agent_cell].tolist()
        lo, hi = cell_px // 4, cell_px - cell_px // 4
        big[y * cell_px + lo:y * cell_px + hi, x * cell_px + lo:x * cell_px + hi] = AGENT_RGB
    return big


def render_frame(mode: str | None, grid: GridMap, agent_cell: int | None = None,
                 highlight_region: int | None = None) -> str | npt.NDArray[np.uint8] | None:
    """What an env's ``render()`` returns for its ``render_mode``: text, an RGB array or None.

    Example:
        >>> from abshape.envs.maps import GridMap
        >>> g = GridMap("t", ("####", "#ab#", "####"), (1, 1), ("b",))
        >>> render_frame("ansi", g, 1) == grid_ansi(g, 1), render_frame(None, g, 1)
        (True, None)
    """
    if mode == "ansi":
        return grid_ansi(grid, agent_cell, highlight_region)
    if mode == "rgb_array":
        return grid_rgb(grid, agent_cell, highlight_region)
    return None


def map_figure(grid: GridMap, title: str | None = None) -> Figure:
    """A matplotlib figure of the map: coloured regions with their letters, S and G marked.

    Uses :class:`matplotlib.figure.Figure` directly (no pyplot, Agg canvas), so it works without
    a display. Save it with ``fig.savefig(path)``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    scale = 0.45
    fig = Figure(figsize=(max(4.0, grid.width * scale), max(3.0, grid.height * scale + 1.0)))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    img = grid_rgb(grid, cell_px=1, mark_goals=False)
    ax.imshow(img, interpolation="nearest", extent=(-0.5, grid.width - 0.5, grid.height - 0.5,
                                                    -0.5))
    if grid.n_cells <= 5000:
        for (x, y), r in zip(grid.cells.tolist(), grid.cell_region.tolist(), strict=True):
            if (x, y) == grid.start:
                continue
            ax.text(x, y, grid.regions[r], ha="center", va="center", fontsize=7, color="white")
    for x, y in grid.cells[grid.goal_cells].tolist():
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor="gold", lw=1.5,
                               hatch="//"))
    sx, sy = grid.start
    ax.add_patch(Rectangle((sx - 0.5, sy - 0.5), 1, 1, fill=True, facecolor="black"))
    ax.text(sx, sy, "S", ha="center", va="center", fontsize=9, color="white", weight="bold")
    colors = region_colors(grid.n_regions) / 255.0
    handles = [Patch(facecolor=colors[i], label=r + (" (goal)" if grid.is_goal_region[i] else ""))
               for i, r in enumerate(grid.regions)]
    handles.append(Patch(facecolor="white", edgecolor="gold", hatch="//", label="goal cells"))
    handles.append(Patch(facecolor="black", label="S start"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02),
              ncol=min(len(handles), 6), fontsize=7, frameon=False)
    if grid.width <= 60 and grid.height <= 60:
        ax.set_xticks(range(grid.width))
        ax.set_yticks(range(grid.height))
        ax.tick_params(labelsize=6)
    ax.set_title(title or f"{grid.name}: {grid.n_cells} cells, {grid.n_regions} regions")
    fig.tight_layout()
    return fig
