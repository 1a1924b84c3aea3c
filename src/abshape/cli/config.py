"""``abshape config list`` and ``abshape config show PRESET|FIGURE``: the built-in configs to copy.

``show FIGURE`` prints the packaged JSON file of a figure (``fig3b``) as it ships; ``show PRESET``
prints its figure's config narrowed to the preset's curve (and the claims on that curve alone),
so that ``abshape config show rooms8-shaped > mine.json`` then ``abshape train mine.json`` trains
exactly what ``abshape train rooms8-shaped`` does. Edit the copy and pass it to ``abshape train``
or ``abshape reproduce --config``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from abshape.cli.common import add_command
from abshape.core import AbshapeError, did_you_mean


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``config`` command with its ``list`` and ``show`` subcommands."""
    p = add_command(subparsers, "config", None, "list the built-in experiment configs and "
                    "presets, or print one to copy", "Print the built-in experiment configs: "
                    "'abshape config list', 'abshape config show fig3b > mine.json' (a figure) "
                    "or 'abshape config show rooms8-shaped' (a preset: its figure narrowed to its "
                    "curve).")
    sub = p.add_subparsers(dest="config_command", required=True, metavar="ACTION")
    q = add_command(sub, "list", cmd_list, "the built-in figures and presets")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q = add_command(sub, "show", cmd_show, "print a built-in config as JSON (redirect it into a "
                    "file)")
    q.add_argument("name", metavar="PRESET|FIGURE",
                   help="a preset (rooms8-shaped) or a built-in experiment (fig3b)")


def preset_config(name: str) -> dict[str, Any]:
    """The JSON object of preset ``name``: its figure's config with only the preset's curve.

    Example:
        >>> d = preset_config("rooms8-q")
        >>> d["name"], list(d["curves"]), d["claims"][0]["check"]
        ('fig3b', ['q_learning'], 'never_converges')
    """
    from abshape.cli.train import PRESETS
    from abshape.experiments.experiment_config import load_config

    fig, curve = PRESETS[name]
    d = load_config(fig).to_dict()
    d["curves"] = {curve: d["curves"][curve]}
    d["claims"] = [c for c in d["claims"] if c["curves"] == [curve]]
    return d


def cmd_list(args: argparse.Namespace) -> int:
    """Print the figures (with their titles) and the presets (with their figure and curve)."""
    from abshape.cli.train import PRESETS
    from abshape.experiments.experiment_config import (
        EXTRA_CONFIGS,
        FIGURES,
        SUCCESS_CONFIGS,
        load_any_config,
        load_config,
    )

    figures = {n: load_config(n) for n in FIGURES}
    others = {n: load_any_config(n) for n in (*SUCCESS_CONFIGS, *EXTRA_CONFIGS)}
    if args.json:
        print(json.dumps({
            "figures": {n: {"title": c.title, "map": c.map, "curves": list(c.curve_names)}
                        for n, c in figures.items()},
            "presets": {n: {"figure": f, "curve": c} for n, (f, c) in PRESETS.items()},
            "experiments": {n: {"title": c.title, "kind": c.to_dict().get("kind", "tabular"),
                                "curves": list(c.curve_names)} for n, c in others.items()},
        }))
        return 0
    print("figures (abshape config show FIG; abshape reproduce FIG):")
    for n, config in figures.items():
        print(f"  {n:12s} {config.title} [curves: {', '.join(config.curve_names)}]")
    print("other experiments (abshape config show NAME; abshape reproduce NAME or --config):")
    for n, other in others.items():
        print(f"  {n:12s} {other.title} [curves: {', '.join(other.curve_names)}]")
    print("presets (abshape config show PRESET; abshape train PRESET):")
    for n, (fig, curve) in PRESETS.items():
        print(f"  {n:26s} {fig} / {curve}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    """Print one built-in config as JSON."""
    from abshape.cli.train import PRESETS
    from abshape.experiments.experiment_config import (
        EXTRA_CONFIGS,
        FIGURES,
        SUCCESS_CONFIGS,
        builtin_path,
    )

    name = args.name
    builtin = (*FIGURES, *SUCCESS_CONFIGS, *EXTRA_CONFIGS)
    if name in PRESETS:
        print(json.dumps(preset_config(name), indent=2))
        return 0
    if name in builtin:
        print(builtin_path(name).read_text(encoding="utf-8"), end="")
        return 0
    raise AbshapeError(f"{name!r} is neither a preset nor a built-in experiment; presets: "
                       f"{', '.join(PRESETS)}; experiments: {', '.join(builtin)}"
                       f"{did_you_mean(name, [*PRESETS, *builtin])}")
