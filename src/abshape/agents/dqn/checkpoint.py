"""Checkpoint files (a ``torch.save`` of tensors plus a JSON file) and TensorBoard logging.

These two touch the disk from the agents layer because they are the torch-specific I/O
(``torch.save``/``torch.load`` and TensorBoard's writer), and torch is imported only inside
``abshape.agents.dqn``. Loading uses ``weights_only=True``: no pickle of arbitrary objects.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

from abshape.agents.dqn.train import Logger
from abshape.core import AbshapeError, atomic_path


def _atomic(path: Path, write: Any) -> None:
    """``write(tmp)``, then ``tmp`` moved over ``path`` (:func:`abshape.core.atomic_path`)."""
    with atomic_path(path) as tmp:
        write(str(tmp))


def save_checkpoint(path: str | os.PathLike[str], tensors: dict[str, Any],
                    meta: dict[str, Any]) -> None:
    """Write ``PATH.pt`` (tensors, via ``torch.save``) and ``PATH.json`` (meta), atomically.

    ``path`` is given without suffix. The JSON is written last, so a checkpoint whose JSON
    exists is complete.
    """
    base = Path(path)
    _atomic(base.with_suffix(".pt"), lambda tmp: torch.save(tensors, tmp))

    def write_json(tmp: str) -> None:
        Path(tmp).write_text(json.dumps(meta, indent=1))

    _atomic(base.with_suffix(".json"), write_json)


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint` (``weights_only=True``)."""
    base = Path(path)
    pt, js = base.with_suffix(".pt"), base.with_suffix(".json")
    if not js.exists() or not pt.exists():
        raise AbshapeError(f"no complete checkpoint at {base} (need {pt.name} and {js.name})")
    tensors = torch.load(pt, weights_only=True)
    meta = json.loads(js.read_text())
    return tensors, meta


def tensorboard_logger(log_dir: str | os.PathLike[str]) -> Logger:
    """A ``logger(tag, value, step)`` writing TensorBoard scalars (needs ``abshape[tb]``)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as err:
        raise AbshapeError("TensorBoard logging needs the tensorboard package: "
                           "pip install 'abshape[tb]'") from err
    writer = SummaryWriter(log_dir=str(log_dir))

    def log(tag: str, value: float, step: int) -> None:
        writer.add_scalar(tag, value, step)

    log.writer = writer  # type: ignore[attr-defined]
    return log
