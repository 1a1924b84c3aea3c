"""State mappings φ_i : S_i → S_{i+1} between levels of the hierarchy, and potentials Φ = V ∘ φ.

A tabular mapping is an int array (``phi[s]`` is the abstract state of ground state ``s``). A
continuous level uses any callable from observations to abstract state indices. Both compose.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from abshape.core import AbshapeError, FloatArray, IntArray, check_finite


class TabularMapping:
    """φ as an int array from ``n_ground`` states onto ``n_abstract`` states.

    Args:
        phi: ``phi[s]`` is the abstract state of ground state ``s``.
        n_abstract: number of abstract states.
        require_surjective: if True, every abstract state must have a ground state.

    Example:
        >>> phi = TabularMapping([0, 0, 1], 2)
        >>> phi(2), phi.block(0).tolist()
        (1, [0, 1])
        >>> (TabularMapping([1, 0], 2) @ phi).phi.tolist()   # first phi, then [1, 0]
        [1, 1, 0]
    """

    __slots__ = ("n_abstract", "phi")

    def __init__(self, phi: Sequence[int] | np.ndarray, n_abstract: int,
                 require_surjective: bool = False) -> None:
        arr = np.asarray(phi)
        if arr.ndim != 1 or arr.size == 0:
            raise AbshapeError(f"phi must be a non-empty 1-D int array, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise AbshapeError(f"phi must hold integer abstract states, got dtype {arr.dtype}")
        if arr.min() < 0 or arr.max() >= n_abstract:
            s = int(np.argmax((arr < 0) | (arr >= n_abstract)))
            raise AbshapeError(
                f"phi[{s}] = {arr[s]} is not an abstract state: the level above has "
                f"{n_abstract} states (0..{n_abstract - 1})"
            )
        if require_surjective:
            missing = np.setdiff1d(np.arange(n_abstract), arr)
            if missing.size:
                raise AbshapeError(
                    f"abstract state {int(missing[0])} has no ground state mapped to it"
                )
        self.phi: IntArray = np.ascontiguousarray(arr.astype(np.int64))
        self.phi.setflags(write=False)
        self.n_abstract = int(n_abstract)

    @property
    def n_ground(self) -> int:
        """Number of ground states."""
        return int(self.phi.shape[0])

    def __call__(self, state: int) -> int:
        """φ(s)."""
        return int(self.phi[state])

    def block(self, abstract_state: int) -> IntArray:
        """φ⁻¹(s_φ): the ground states in one block of the partition."""
        return np.flatnonzero(self.phi == abstract_state)

    def __matmul__(self, inner: TabularMapping) -> TabularMapping:
        """Composition ``self ∘ inner`` (apply ``inner`` first)."""
        if inner.n_abstract != self.n_ground:
            raise AbshapeError(
                f"cannot compose: the inner mapping reaches {inner.n_abstract} states but the "
                f"outer one is defined on {self.n_ground}"
            )
        return TabularMapping(self.phi[inner.phi], self.n_abstract)

    def potential(self, abstract_values: Sequence[float] | np.ndarray) -> FloatArray:
        """Φ(s) = V_{i+1}(φ_i(s)) (Eq. 3), as an array over ground states.

        Raises:
            AbshapeError: if the values do not have one entry per abstract state, or hold NaN.
        """
        v = np.asarray(abstract_values, dtype=np.float64)
        if v.shape != (self.n_abstract,):
            raise AbshapeError(
                f"abstract values have shape {v.shape}, but the mapping targets "
                f"{self.n_abstract} abstract states"
            )
        check_finite("abstract values", v)
        return np.ascontiguousarray(v[self.phi])


class FunctionMapping:
    """φ as a callable from observations (any type) to abstract state indices.

    Example:
        >>> phi = FunctionMapping(lambda obs: int(obs[0] > 0.5), 2)
        >>> phi(np.array([0.7, 0.0]))
        1
    """

    __slots__ = ("fn", "n_abstract")

    def __init__(self, fn: Callable[[Any], int], n_abstract: int) -> None:
        self.fn = fn
        self.n_abstract = int(n_abstract)

    def __call__(self, obs: Any) -> int:
        """φ(obs), checked to be an abstract state."""
        s = int(self.fn(obs))
        if not 0 <= s < self.n_abstract:
            raise AbshapeError(
                f"the mapping sent an observation to {s}, outside [0, {self.n_abstract})"
            )
        return s

    def then(self, outer: TabularMapping) -> FunctionMapping:
        """``outer ∘ self``: map observations two levels up."""
        if outer.n_ground != self.n_abstract:
            raise AbshapeError(
                f"cannot compose: this mapping reaches {self.n_abstract} states but the outer "
                f"one is defined on {outer.n_ground}"
            )
        return FunctionMapping(lambda obs: outer(self(obs)), outer.n_abstract)

    def potential(self, values: Any) -> Callable[[Any], float]:
        """Φ(obs) = V(φ(obs)) (Eq. 3): the abstract level's values as a potential on observations.

        Args:
            values: one value per abstract state (e.g. max_a Q_passive of the level above).

        Raises:
            AbshapeError: if there is not one value per abstract state.

        Example:
            >>> phi = FunctionMapping(lambda obs: int(obs[0] > 0.5), 2)
            >>> potential = phi.potential(np.array([0.25, 0.75]))
            >>> potential(np.array([0.7])), potential(np.array([0.1]))
            (0.75, 0.25)
        """
        table_values = np.asarray(values, dtype=np.float64)
        if table_values.shape != (self.n_abstract,):
            raise AbshapeError(f"the values have shape {table_values.shape}; the mapping reaches "
                               f"{self.n_abstract} abstract states, so give one value each")
        table = table_values.tolist()  # Python floats: the lookup of a step is a list index
        return lambda obs: table[self(obs)]


Mapping = TabularMapping | FunctionMapping


class GoalConsistency:
    """Result of :func:`goal_consistency` (Assumption 4, Eq. 9-11).

    Attributes:
        ok: whether G = ∪_{s_φ ∈ G_φ} φ⁻¹(s_φ) holds.
        goals_outside: ground goal states whose block is not an abstract goal.
        non_goals_inside: ground non-goal states mapped into an abstract goal block.
    """

    __slots__ = ("goals_outside", "non_goals_inside", "ok")

    def __init__(self, goals_outside: IntArray, non_goals_inside: IntArray) -> None:
        self.goals_outside = goals_outside
        self.non_goals_inside = non_goals_inside
        self.ok = goals_outside.size == 0 and non_goals_inside.size == 0

    def message(self, names: Sequence[str] | None = None) -> str:
        """A readable description of the violations (empty when consistent)."""
        if self.ok:
            return ""

        def fmt(states: IntArray) -> str:
            shown = [names[s] if names is not None else str(int(s)) for s in states[:8]]
            more = f" and {states.size - 8} more" if states.size > 8 else ""
            return ", ".join(shown) + more

        parts = []
        if self.goals_outside.size:
            parts.append(f"ground goal states mapped to non-goal abstract states: "
                         f"{fmt(self.goals_outside)}")
        if self.non_goals_inside.size:
            parts.append(f"non-goal ground states mapped to abstract goal states: "
                         f"{fmt(self.non_goals_inside)}")
        return "Assumption 4 (Eq. 9-11) fails: " + "; ".join(parts)


def goal_consistency(mapping: TabularMapping, ground_goals: Sequence[bool] | np.ndarray,
                     abstract_goals: Sequence[bool] | np.ndarray) -> GoalConsistency:
    """Check Assumption 4: ground goals are exactly the union of the abstract goal blocks.

    Args:
        mapping: φ from ground to abstract states.
        ground_goals: boolean mask of the ground goal states G.
        abstract_goals: boolean mask of the abstract goal states G_φ.

    Example:
        >>> phi = TabularMapping([0, 0, 1], 2)
        >>> goal_consistency(phi, [False, False, True], [False, True]).ok
        True
        >>> bad = goal_consistency(phi, [False, True, True], [False, True])
        >>> bad.ok, bad.goals_outside.tolist()
        (False, [1])
    """
    g = np.asarray(ground_goals, dtype=bool)
    ga = np.asarray(abstract_goals, dtype=bool)
    if g.shape != (mapping.n_ground,):
        raise AbshapeError(f"ground_goals has shape {g.shape}, expected ({mapping.n_ground},)")
    if ga.shape != (mapping.n_abstract,):
        raise AbshapeError(
            f"abstract_goals has shape {ga.shape}, expected ({mapping.n_abstract},)"
        )
    in_goal_block = ga[mapping.phi]
    return GoalConsistency(np.flatnonzero(g & ~in_goal_block),
                           np.flatnonzero(~g & in_goal_block))
