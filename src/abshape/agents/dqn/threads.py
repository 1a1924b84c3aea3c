"""torch's thread count, for callers outside :mod:`abshape.agents.dqn`.

torch is imported only inside this package (and the SB3 module), an import-linter contract
(``pyproject.toml``): a run that wants torch on one thread (one run per core, the runner's
pool) asks here instead of importing torch itself.
"""

from __future__ import annotations


def set_torch_threads(n: int) -> None:
    """``torch.set_num_threads(n)``: intra-op threads of this process (needs ``abshape[deep]``).

    Example:
        >>> set_torch_threads(1)  # doctest: +SKIP
    """
    import torch

    torch.set_num_threads(int(n))
