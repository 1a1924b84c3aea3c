"""The model as the compiled engine takes it: the model's own arrays, their ranks, sorted copies.

:class:`EngineArrays` is what the whole-run kernels of :mod:`abshape.agents.engine` sample
(the model's own arrays through one byte per entry, :func:`engine_arrays`); :class:`Model` the
sorted copies the exact evaluation reads (:func:`model_arrays`). Both are kept while the model
lives (:func:`cached_engine_arrays`, :func:`cached_model_arrays`) and reused by every seed,
level and call on it. Re-exported by :mod:`abshape.agents.engine`, their documented home.
"""

from __future__ import annotations

import math
import threading
import weakref
from typing import NamedTuple

import numpy as np
from numba import njit

from abshape.agents.ends import NO_FAILURES
from abshape.core import AbshapeError
from abshape.mdp.tabular import TabularMDP

__all__ = ["EngineArrays", "Model", "as_engine_arrays", "cached_engine_arrays",
           "cached_model_arrays", "engine_arrays", "index_dtype", "model_arrays",
           "own_model_arrays", "rank_dtype", "sampling_arrays", "start_sums"]


class Model(NamedTuple):
    """A :class:`~abshape.mdp.TabularMDP`'s entries sorted for sampling (a record for numba).

    The exact evaluation reads these sorted copies (:attr:`EngineArrays.exact`), as do the C
    reference benchmark and :func:`~abshape.agents.loops.train_generic`; the whole-run kernels
    sample through :class:`EngineArrays`, which draws the same entries from the model's own
    arrays (a :class:`Model` passed to a kernel runs as one).

    Attributes:
        ptr: (S·A + 1,) the entries of pair ``s * A + a`` are ``ptr[sa]:ptr[sa + 1]``.
        cum: per entry, the running sum of its pair's probabilities (last entry exactly 1).
        nxt: per entry, the successor (int32 where the states fit: :func:`index_dtype`).
        prob: per entry, its probability (sorted decreasing within a pair).
        rew: per entry, the reward.
        term: per entry, whether it terminates.
        init_cum: the running sums of the start distribution (last exactly 1).
        initial: the start distribution.
    """

    ptr: np.ndarray
    cum: np.ndarray
    nxt: np.ndarray
    prob: np.ndarray
    rew: np.ndarray
    term: np.ndarray
    init_cum: np.ndarray
    initial: np.ndarray


class EngineArrays(NamedTuple):
    """A model as the whole-run kernels take it (a record numba takes whole).

    Sampling reads the model's own arrays through ``rank`` (one byte per entry where every pair
    has at most 256 entries): :func:`~abshape.agents.kernels.sample_ranked_entry` picks, for
    each uniform number, the entry that sampling the sorted copies of :class:`Model` picks, so
    a run samples exactly what it sampled from the copies without writing them.

    Attributes:
        ptr: (S·A + 1,) the model's ``ptr``.
        rank: per entry, ``rank[ptr[sa] + j]`` is the offset in pair ``sa`` of its entry of
            rank ``j`` (decreasing probability, equal ones in their order).
        nxt: the model's ``next_state``.
        prob: the model's ``prob``.
        rew: the model's ``reward``.
        term: the model's ``terminated``.
        init_cum: the running sums of the start distribution (last exactly 1), which the
            kernels sample starts from (the exact evaluation reads ``exact.initial``).
        exact: the sorted copies the exact evaluation reads (:func:`model_arrays`), or a
            :class:`Model` of empty entry arrays for a run without exact evaluation; for a
            separate evaluation model (:func:`train_tabular`'s ``eval_mdp``, e.g. the
            success model of ``abshape env``: reward 1 on goal entries, γ 1), that model's
            own arrays (:func:`own_model_arrays`).
        exact_gamma: the evaluation model's γ (NaN: the learner's γ, the trained model's).
        exact_starts: empty, or an (evaluations, start states) buffer that each evaluation
            fills with the exact values at the start distribution's support (in state
            order): :func:`train_tabular` weighs them by the start distribution with numpy,
            for an evaluation model (module docstring of :func:`own_model_arrays`).
        fail: empty (no failures), or per entry whether it is a failure (a termination in a
            hole or lava: :func:`abshape.agents.ends.failure_entries`): its end takes the
            config's ``failure_end_mode`` instead of ``end_mode``.
    """

    ptr: np.ndarray
    rank: np.ndarray
    nxt: np.ndarray
    prob: np.ndarray
    rew: np.ndarray
    term: np.ndarray
    init_cum: np.ndarray
    exact: Model
    exact_gamma: float = math.nan
    exact_starts: np.ndarray = np.empty((0, 0))
    fail: np.ndarray = NO_FAILURES



@njit(cache=True, nogil=True, inline="always")
def sampling_arrays(model):  # type: ignore[no-untyped-def]
    """What a kernel samples of an :class:`EngineArrays`, as locals.

    ``(ptr, rank, prob, nxt, rew, term, init_cum)``: one definition for the whole-run kernels
    and the rollouts (inlined, read once before their loops).
    """
    return model.ptr, model.rank, model.prob, model.nxt, model.rew, model.term, model.init_cum


def model_arrays(mdp: TabularMDP, exact: bool = True) -> Model:
    """The :class:`Model` (``ptr, cum, nxt, prob, rew, term, init_cum, initial``): sorted copies.

    The entries of each pair are reordered by decreasing probability and ``cum`` holds their
    running sums, so sampling is a scan that usually stops at the first entry: a predictable
    branch (unsorted, the scan length is random and mispredictions tripled the step time).
    The order changes nothing but which uniform number picks which entry. The kernels sample
    in this order without the copies (:class:`EngineArrays`: ranks over the model's own
    arrays); a run reads the copies only for its exact evaluation.

    ``ptr`` and ``initial`` are the model's own (read-only) arrays, not copies; the sorted
    entries and ``cum`` are allocated by numpy and filled by one compiled pass
    (:func:`_sort_entries_into`): numpy's large allocations get transparent huge pages where
    the system offers them on request, numba's do not, and the first touch of 4 kB pages was
    most of the conversion's cost (1e6 cells, 16M entries: 0.44 s before, see
    ``benchmarks/bench_scale.py``).

    ``exact`` False leaves the sorted ``prob`` out (an empty array): only the exact
    evaluation reads it, sampling these copies reads ``cum`` (:func:`cached_model_arrays` adds
    it when a later call asks for it).

    The sorted successors are int32 where the states fit (:func:`index_dtype`; the same
    numbers, so the same results): 4 bytes less per entry to write. Most of a first
    conversion is the first touch of its fresh pages, not the pass (1e6 cells, 15.8M entries:
    the pass 0.105 s on touched pages; the first touch of its ~300 MB adds 0.05-0.35 s,
    varying with what the machine did before, e.g. more after value iteration), so what it
    writes is what it costs.
    """
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    nxt_s, prob_s, rew_s, term_s, cum = _entry_buffers(nxt, prob, rew, term, exact,
                                                       index_dtype(mdp.n_states))
    _sort_entries_into(ptr, nxt, prob, rew, term, nxt_s, prob_s, rew_s, term_s, cum, exact)
    init_cum = np.cumsum(mdp.initial)
    init_cum[-1] = 1.0
    return Model(ptr, cum, nxt_s, prob_s, rew_s, term_s, init_cum,
                 np.ascontiguousarray(mdp.initial))


def index_dtype(n_states: int) -> type[np.signedinteger]:
    """The dtype of the engine's successor indices: int32 if every state fits, else int64.

    Example:
        >>> index_dtype(1_000_000).__name__, index_dtype(2**31).__name__
        ('int32', 'int64')
    """
    return np.int32 if int(n_states) <= np.iinfo(np.int32).max else np.int64


def rank_dtype(ptr: np.ndarray) -> type[np.integer]:
    """The dtype of :attr:`EngineArrays.rank`: uint8 if every pair has at most 256 entries.

    Example:
        >>> rank_dtype(np.array([0, 3, 259])).__name__, rank_dtype(np.array([0, 257])).__name__
        ('uint8', 'int64')
    """
    widest = int(np.max(np.diff(ptr))) if ptr.shape[0] > 1 else 0
    return np.uint8 if widest <= 256 else np.int64


@njit(cache=True, nogil=True)
def _rank_entries_into(ptr, prob, rank):  # type: ignore[no-untyped-def]
    """Each pair's offsets by decreasing probability into ``rank``, equal ones in their order.

    The insertion sort of :func:`_sort_entries_into` (the same comparisons, so the same stable
    order) moving one offset instead of four values: only ``rank`` is written.
    """
    for sa in range(ptr.shape[0] - 1):
        lo = ptr[sa]
        for k in range(lo, ptr[sa + 1]):
            p = prob[k]
            j = k
            while j > lo and prob[lo + rank[j - 1]] < p:  # strict: equal ones keep their order
                rank[j] = rank[j - 1]
                j -= 1
            rank[j] = k - lo


def _entry_ranks(ptr: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """:attr:`EngineArrays.rank` of the entries ``ptr``, ``prob`` (numpy-allocated, read-only)."""
    rank = np.empty(prob.shape[0], rank_dtype(ptr))
    _rank_entries_into(ptr, prob, rank)
    rank.setflags(write=False)
    return rank


def start_sums(initial: np.ndarray) -> np.ndarray:
    """The running sums of a start distribution, the last set to exactly 1."""
    init_cum = np.cumsum(initial)
    init_cum[-1] = 1.0
    return init_cum


def _no_exact(ptr: np.ndarray, n_states: int, init_cum: np.ndarray,
              initial: np.ndarray) -> Model:
    """The :attr:`EngineArrays.exact` of a run without exact evaluation.

    Empty entry arrays of the dtypes :func:`model_arrays` gives, so both kinds of run are one
    compiled kernel.
    """
    return Model(ptr, np.empty(0), np.empty(0, index_dtype(n_states)), np.empty(0),
                 np.empty(0), np.empty(0, np.bool_), init_cum, initial)


def engine_arrays(mdp: TabularMDP, exact: bool = True) -> EngineArrays:
    """The :class:`EngineArrays` of ``mdp``: its own arrays, their ranks, the sorted copies.

    The sorted copies (:func:`model_arrays`) only if ``exact``, else empty.

    What a run without exact evaluation writes is one byte per entry (``rank``, one compiled
    pass over ``prob``) and the start distribution's running sums: most of a conversion's
    cost was the first touch of the fresh pages of the sorted copies and their running sums
    (21 bytes per entry, 332 MB at 1e6 cells; see ``benchmarks/bench_scale.py``).

    Example:
        >>> from abshape.envs import grid_mdp
        >>> m = grid_mdp("rooms4")
        >>> e = engine_arrays(m, exact=False)
        >>> e.nxt is m.next_state, e.rank.dtype.name, e.rank.nbytes == m.nnz, e.exact.prob.size
        (True, 'uint8', True, 0)
    """
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    if exact:
        full = model_arrays(mdp)
        init_cum = full.init_cum
    else:
        init_cum = start_sums(mdp.initial)
        full = _no_exact(ptr, mdp.n_states, init_cum, np.ascontiguousarray(mdp.initial))
    return EngineArrays(ptr, _entry_ranks(ptr, prob), nxt, prob, rew, term, init_cum, full)


def own_model_arrays(mdp: TabularMDP) -> Model:
    """``mdp``'s own arrays as a :class:`Model`: what an evaluation model's evaluation reads.

    No copies, in the model's order (:func:`train_tabular`'s ``eval_mdp``): the exact
    evaluation then sums in the order :func:`abshape.mdp.finite_horizon_evaluation` does, so
    its value is that function's, bit for bit where the chains agree (``abshape env``'s success
    curves, as the former replays computed them), not the sorted copies' (:func:`model_arrays`
    rounds differently in the last bit). Nothing samples it: its ``cum`` is empty.

    Example:
        >>> from abshape.envs import grid_mdp
        >>> m = grid_mdp("rooms4")
        >>> own_model_arrays(m).nxt is m.next_state, own_model_arrays(m).cum.size
        (True, 0)
    """
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    return Model(ptr, np.empty(0), nxt, prob, rew, term, start_sums(mdp.initial),
                 np.ascontiguousarray(mdp.initial))


def as_engine_arrays(model: EngineArrays | Model) -> EngineArrays:
    """``model`` itself, or the :class:`EngineArrays` that sample a :class:`Model` exactly.

    A :class:`Model`'s entries are sorted already, so its ranks are the identity; its
    successors are taken as int64 and its arrays as read-only views, the types of a
    model's own arrays, so either kind of argument runs the same compiled kernel.

    Raises:
        AbshapeError: for a :class:`Model` without its sorted ``prob``
            (``model_arrays(mdp, exact=False)``): sampling by rank needs the probabilities.
    """
    if isinstance(model, EngineArrays):
        return model
    if model.prob.shape[0] != model.nxt.shape[0]:
        raise AbshapeError("this Model has no sorted prob (model_arrays(mdp, exact=False)); "
                           "pass engine_arrays(mdp) or model_arrays(mdp)")

    def frozen(a: np.ndarray) -> np.ndarray:
        v = a.view()
        v.setflags(write=False)
        return v

    nxt = np.asarray(model.nxt, np.int64)
    return EngineArrays(frozen(model.ptr), _entry_ranks(model.ptr, model.prob), frozen(nxt),
                        frozen(model.prob), frozen(model.rew), frozen(model.term),
                        model.init_cum, model)


def _entry_buffers(nxt: np.ndarray, prob: np.ndarray, rew: np.ndarray, term: np.ndarray,
                   exact: bool = True, nxt_dtype: type | None = None) -> tuple[np.ndarray, ...]:
    """Empty (numpy-allocated) arrays for the sorted entries and their running sums.

    ``exact`` False: an empty ``prob`` (see :func:`model_arrays`); ``nxt_dtype``: the
    successors' dtype (None: that of ``nxt``).
    """
    n = prob.shape[0]
    return (np.empty(n, nxt.dtype if nxt_dtype is None else nxt_dtype),
            np.empty(n if exact else 0, prob.dtype),
            np.empty(n, rew.dtype), np.empty(n, term.dtype), np.empty(n, np.float64))


def _sorted_entries(ptr: np.ndarray, nxt: np.ndarray, prob: np.ndarray, rew: np.ndarray,
                    term: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each pair's entries by decreasing probability, ties in their order: copies of the arrays.

    The order of ``np.lexsort((-prob, pair))`` (stable): :func:`_sort_entries_into` into new
    arrays.
    """
    nxt_s, prob_s, rew_s, term_s, cum = _entry_buffers(nxt, prob, rew, term)
    _sort_entries_into(ptr, nxt, prob, rew, term, nxt_s, prob_s, rew_s, term_s, cum, True)
    return nxt_s, prob_s, rew_s, term_s


@njit(cache=True, nogil=True)
def _sort_entries_into(ptr, nxt, prob, rew, term, nxt_s, prob_s, rew_s, term_s, cum, exact):  # type: ignore[no-untyped-def]
    """Sort each pair's entries by decreasing probability into the ``*_s`` arrays, and ``cum``.

    An insertion sort per pair (pairs hold a few entries, so this is one pass; the lexsort and
    the gathers took 1.5 s at 16M entries), stable: equal probabilities keep their order. The
    sorted probabilities are sorted into ``cum`` first, copied to ``prob_s`` if ``exact``
    (else ``prob_s`` is not touched), then ``cum`` is turned in place into their running sums,
    the last of each pair set to exactly 1: :func:`abshape.agents.kernels.cumulative_probs`
    of the sorted ``prob``, the same additions in the same order, in the same pass.
    """
    for sa in range(ptr.shape[0] - 1):
        lo = ptr[sa]
        hi = ptr[sa + 1]
        for k in range(lo, hi):
            p = prob[k]
            j = k
            while j > lo and cum[j - 1] < p:  # strict: equal ones keep their order
                cum[j] = cum[j - 1]
                nxt_s[j] = nxt_s[j - 1]
                rew_s[j] = rew_s[j - 1]
                term_s[j] = term_s[j - 1]
                j -= 1
            cum[j] = p
            nxt_s[j] = nxt[k]
            rew_s[j] = rew[k]
            term_s[j] = term[k]
        acc = 0.0
        for k in range(lo, hi):
            p = cum[k]
            if exact:
                prob_s[k] = p
            acc += p
            cum[k] = acc
        if hi > lo:
            cum[hi - 1] = 1.0


@njit(cache=True, nogil=True)
def _sort_probs_into(ptr, prob, prob_s):  # type: ignore[no-untyped-def]
    """The sorted ``prob`` of :func:`_sort_entries_into` alone (the same stable order)."""
    for sa in range(ptr.shape[0] - 1):
        lo = ptr[sa]
        for k in range(lo, ptr[sa + 1]):
            p = prob[k]
            j = k
            while j > lo and prob_s[j - 1] < p:
                prob_s[j] = prob_s[j - 1]
                j -= 1
            prob_s[j] = p


class _Cached:
    """What the cache keeps of one model: its conversions, each made when first asked for."""

    __slots__ = ("init_cum", "model", "rank")

    def __init__(self) -> None:
        self.model: Model | None = None
        self.rank: np.ndarray | None = None
        self.init_cum: np.ndarray | None = None


_MODEL_CACHE: dict[tuple[int, ...], tuple[tuple[weakref.ref[np.ndarray], ...], _Cached]] = {}
_MODEL_CACHE_LOCK = threading.Lock()


def _evict(key: tuple[int, ...], refs: tuple[weakref.ref[np.ndarray], ...]) -> None:
    """Drop the cache entry ``key`` if it is still the one made with ``refs``.

    No lock: a finalizer may run inside the locked section of the same thread.
    """
    entry = _MODEL_CACHE.get(key)
    if entry is not None and entry[0] is refs:
        _MODEL_CACHE.pop(key, None)


def _cache_entry(mdp: TabularMDP) -> _Cached | None:
    """The cache's entry of ``mdp`` (made empty if missing); None for writeable arrays.

    Call with ``_MODEL_CACHE_LOCK`` held.
    """
    src = (*mdp.kernel_arrays(), mdp.initial)
    if any(a.flags.writeable for a in src):
        return None
    key = tuple(id(a) for a in src)
    entry = _MODEL_CACHE.get(key)
    if entry is not None and all(r() is a for r, a in zip(entry[0], src, strict=True)):
        return entry[1]
    cached = _Cached()
    refs = tuple(weakref.ref(a) for a in src)
    _MODEL_CACHE[key] = (refs, cached)
    weakref.finalize(src[2], _evict, key, refs)
    return cached


def cached_model_arrays(mdp: TabularMDP, exact: bool = True) -> Model:
    """:func:`model_arrays` of ``mdp``, computed once while the model's arrays live.

    Keyed by the identity of the model's arrays (``ptr, next_state, prob, reward, terminated,
    initial``), which :class:`~abshape.mdp.TabularMDP` makes read-only, so the conversion is
    the same whenever it is asked again: every seed, level and call on the model reuses it. An
    entry goes when the model's ``prob`` array is garbage-collected (the entry keeps only
    copies of it), so the cache holds nothing of models that are gone. A model whose arrays
    are writeable is converted at each call. The same entry keeps :func:`cached_engine_arrays`.

    ``exact`` False may return the conversion without the sorted ``prob``
    (:func:`model_arrays`); a later ``exact`` call adds it to the entry (the sorted
    probabilities alone, the other arrays kept).

    Example:
        >>> from abshape.envs import grid_mdp
        >>> m = grid_mdp("rooms4")
        >>> cached_model_arrays(m) is cached_model_arrays(m)
        True
        >>> lean = grid_mdp("rooms4")
        >>> cached_model_arrays(lean, exact=False).prob.size, lean.nnz > 0
        (0, True)
        >>> full = cached_model_arrays(lean)
        >>> full.nxt is cached_model_arrays(lean, exact=False).nxt, full.prob.size == lean.nnz
        (True, True)
        >>> all(np.array_equal(a, b) for a, b in zip(cached_model_arrays(m), model_arrays(m)))
        True
    """
    with _MODEL_CACHE_LOCK:
        cached = _cache_entry(mdp)
        if cached is None:
            return model_arrays(mdp, exact)
        model = cached.model
        if model is None:
            model = cached.model = model_arrays(mdp, exact)
        elif exact and model.prob.shape[0] != model.nxt.shape[0]:
            prob_s = np.empty(mdp.prob.shape[0], mdp.prob.dtype)
            _sort_probs_into(mdp.ptr, mdp.prob, prob_s)
            model = cached.model = model._replace(prob=prob_s)
        return model


def cached_engine_arrays(mdp: TabularMDP, exact: bool = True) -> EngineArrays:
    """:func:`engine_arrays` of ``mdp``, its parts computed once while the model's arrays live.

    The ranks and the start's running sums are kept in the entry of
    :func:`cached_model_arrays` (the same keys and lifetime); ``exact`` adds that function's
    sorted copies (:attr:`EngineArrays.exact`), made at the first call that evaluates exactly.
    A model whose arrays are writeable is converted at each call.

    Example:
        >>> from abshape.envs import grid_mdp
        >>> m = grid_mdp("rooms4")
        >>> a, b = cached_engine_arrays(m, exact=False), cached_engine_arrays(m)
        >>> a.rank is b.rank, a.exact.prob.size, b.exact is cached_model_arrays(m)
        (True, 0, True)
    """
    with _MODEL_CACHE_LOCK:
        cached = _cache_entry(mdp)
        if cached is None:
            return engine_arrays(mdp, exact)
        if cached.rank is None:
            cached.rank = _entry_ranks(mdp.ptr, mdp.prob)
        if cached.init_cum is None:
            cached.init_cum = start_sums(mdp.initial)
        rank, init_cum = cached.rank, cached.init_cum
    ptr, nxt, prob, rew, term = mdp.kernel_arrays()
    full = (cached_model_arrays(mdp) if exact
            else _no_exact(ptr, mdp.n_states, init_cum, np.ascontiguousarray(mdp.initial)))
    return EngineArrays(ptr, rank, nxt, prob, rew, term, init_cum, full)


