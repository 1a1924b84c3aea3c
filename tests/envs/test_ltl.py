"""LTLf front end: the compiled interaction task equals the hand-built one (needs mona)."""

from __future__ import annotations

import shutil
import sys

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.envs import ltl
from abshape.envs.automata import find_difference
from abshape.envs.office import office_ltlf, office_task

needs_mona = pytest.mark.skipif(not ltl.mona_available(),
                                reason="needs ltlf2dfa and the mona binary (apt-get install mona)")

# The letters the office can emit: one location (or none), its perception, bip or not.
_LOCATION_LETTERS = [set(), {"out1"}, {"out1", "closed"}, {"in1"}, {"in1", "person"},
                     {"out2"}, {"out2", "closed"}, {"in2"}, {"in2", "person"}]
EMITTABLE = [loc | extra for loc in _LOCATION_LETTERS for extra in (set(), {"bip"})]


def _accepts_all(dfa, letters, length):
    """Acceptance of every trace of exactly ``length`` letters from ``letters`` (vectorised)."""
    masks = np.array([dfa.letter(x) for x in letters])
    q = np.full(1, dfa.initial)
    for _ in range(length):
        q = dfa.table[q[:, None], masks[None, :]].ravel()
    return dfa.accepting[q]


@needs_mona
def test_ltlf_interaction_task_equals_the_hand_built_automaton():
    hand = office_task()
    compiled = ltl.ltlf_to_dfa(office_ltlf(), hand.propositions, name="office-ltlf")
    # Exact language equivalence over all 2^7 letters and all lengths (product BFS) ...
    assert find_difference(hand, compiled) is None
    # ... and, independently, trace by trace over the letters the office can emit.
    for length in range(6):
        assert np.array_equal(_accepts_all(hand, EMITTABLE, length),
                              _accepts_all(compiled, EMITTABLE, length)), length
    # MONA minimises: the task needs exactly the 10 states of the paper's automaton.
    assert compiled.n_states == 10
    assert compiled.is_dead.sum() == 1 and compiled.accepting.sum() == 1


@needs_mona
def test_a_different_formula_is_told_apart():
    hand = office_task()
    # Swap the interaction rule of room 2 (bip iff no person): must not be equivalent.
    wrong = office_ltlf().replace("(!person & X(!bip & true)) | (person & X(bip & true))",
                                  "(!person & X(bip & true)) | (person & X(!bip & true))")
    assert wrong != office_ltlf()
    diff = find_difference(hand, ltl.ltlf_to_dfa(wrong, hand.propositions))
    assert diff is not None and hand.accepts(diff) != ltl.ltlf_to_dfa(
        wrong, hand.propositions).accepts(diff)


@needs_mona
def test_small_formulas_by_hand():
    eventually = ltl.ltlf_to_dfa("F(a & X b)")
    assert eventually.propositions == ("a", "b")
    assert eventually.accepts([{"a"}, {"b"}]) and eventually.accepts([set(), {"a"}, {"a", "b"}])
    assert not eventually.accepts([{"b"}, {"a"}]) and not eventually.accepts([{"a"}])
    until = ltl.ltlf_to_dfa("a U b", ["a", "b", "c"])
    assert until.accepts([{"a", "c"}, {"a"}, {"b"}]) and not until.accepts([{"a"}, {"c"}, {"b"}])


@needs_mona
def test_bad_formulas_are_errors():
    with pytest.raises(AbshapeError, match="unsatisfiable"):
        ltl.ltlf_to_dfa("a & !a")
    with pytest.raises(AbshapeError, match="does not parse"):
        ltl.ltlf_to_dfa("a &")
    with pytest.raises(AbshapeError, match="not among the propositions"):
        ltl.ltlf_to_dfa("F a", ["b"])


def test_missing_mona_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda _name: None)
    with pytest.raises(AbshapeError, match=r"mona.*not found.*apt-get install mona"):
        ltl.find_mona()
    assert not ltl.mona_available()


def test_missing_ltlf2dfa_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ltlf2dfa.base", None)
    with pytest.raises(AbshapeError, match=r"abshape\[ltl\]"):
        ltl.ltlf_to_dfa("F a")


GOOD_OUTPUT = """DFA for formula with free variables: A
Initial state: 0
Accepting states: 2
Rejecting states: 0 1

Automaton has 3 states and 2 BDD-nodes
Transitions:
State 0: X -> state 1
State 1: 0 -> state 1
State 1: 1 -> state 2
State 2: X -> state 2
A satisfying example of least length (1) is:
"""


def test_mona_output_parsing_refuses_anything_unexpected():
    d = ltl.parse_mona_output(GOOD_OUTPUT, ["a"], ["a"])
    assert d.n_states == 2 and d.accepts([set(), {"a"}]) and not d.accepts([set()])
    broken = [
        GOOD_OUTPUT.replace("State 1: 1 -> state 2\n", ""),                      # incomplete
        GOOD_OUTPUT.replace("State 1: 1 -> state 2", "State 1: X -> state 2"),    # nondeterministic
        GOOD_OUTPUT.replace("free variables: A", "free variables: B"),            # unknown atom
        GOOD_OUTPUT.replace("State 0: X -> state 1",
                            "State 0: 0 -> state 1\nState 0: 1 -> state 2"),
        GOOD_OUTPUT.replace("Initial state: 0\n", ""),
        GOOD_OUTPUT.replace("State 1: 0 -> state 1", "State 1: 0 => state 1"),
        GOOD_OUTPUT.replace("State 2: X -> state 2", "State 2: X -> state 7"),
    ]
    for text in broken:
        with pytest.raises(AbshapeError, match="unexpected MONA output"):
            ltl.parse_mona_output(text, ["a"], ["a"])
