"""Small experiment configs for fast tests: the built-in figures with tiny step budgets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from abshape.experiments.experiment_config import ExperimentConfig, builtin_path, from_dict


def tiny_dict(name: str, steps: int = 4000, abstract_steps: int = 1000, eval_every: int = 500,
              runs: int = 2) -> dict[str, Any]:
    d = json.loads(Path(builtin_path(name)).read_text())
    d["defaults"] = {**d["defaults"], "total_steps": steps, "eval_every": eval_every}
    d["abstract_agent"] = {**d["abstract_agent"], "total_steps": abstract_steps,
                           "eval_every": abstract_steps}
    d["runs"] = runs
    return d


def tiny(name: str, **kw: Any) -> ExperimentConfig:
    return from_dict(tiny_dict(name, **kw))
