"""The DFA type: hand-traced runs of the interaction task, validation errors, files."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from abshape.core import AbshapeError
from abshape.envs.automata import DFA, eval_guard, find_difference, load_task

# Hand-traced runs of the interaction task (SPEC §1.5), each with the state after every letter.
OFFICE_RUNS = [
    ([], []),
    ([set(), {"out1", "closed"}], ["W1", "W2"]),
    ([{"out1"}], ["E1"]),
    ([{"out1"}, {"bip"}, {"in1"}], ["E1", "E1", "N1"]),          # bip before entering: ignored
    ([{"out1"}, {"in1"}, set()], ["E1", "N1", "W2"]),
    ([{"out1"}, {"in1"}, {"bip"}], ["E1", "N1", "sink"]),
    ([{"out1"}, {"in1", "person"}, {"bip"}], ["E1", "P1", "W2"]),
    ([{"out1"}, {"in1", "person"}, {"in1", "person"}], ["E1", "P1", "sink"]),
    # Room 2 first does nothing in W1, nor does a person or a closed door elsewhere.
    ([{"out2", "closed"}, {"in2", "person"}, {"bip"}, {"in1", "person"}], ["W1"] * 4),
    ([{"out1", "closed"}, {"out2", "closed"}], ["W2", "accept"]),
    ([{"out1", "closed"}, {"out2"}, {"in2"}, {"in2"}], ["W2", "E2", "N2", "accept"]),
    ([{"out1", "closed"}, {"out2"}, {"in2", "person"}, {"bip"}], ["W2", "E2", "P2", "accept"]),
    ([{"out1", "closed"}, {"out2"}, {"in2", "person"}, set()], ["W2", "E2", "P2", "sink"]),
    ([{"out1", "closed"}, {"out2"}, {"in2"}, {"bip"}], ["W2", "E2", "N2", "sink"]),
    # The step right after N1 is consumed by N1: an entrance there does not count for room 2.
    ([{"out1"}, {"in1"}, {"out2", "closed"}, {"out2", "closed"}], ["E1", "N1", "W2", "accept"]),
    ([{"out1"}, {"in1"}, {"bip"}, {"out1", "closed"}, {"out2", "closed"}],
     ["E1", "N1", "sink", "sink", "sink"]),
]


@pytest.fixture(scope="module")
def office():
    return load_task("office")


@pytest.mark.parametrize(("trace", "expected"), OFFICE_RUNS)
def test_office_runs_match_hand_traces(office, trace, expected):
    q = office.initial
    assert office.state_names[q] == "W1"
    for letter, name in zip(trace, expected, strict=True):
        q = office.step(q, letter)
        assert office.state_names[q] == name
    assert office.accepts(trace) == (expected[-1:] == ["accept"])


def test_office_structure(office):
    assert office.n_states == 10
    assert office.propositions == ("out1", "in1", "out2", "in2", "closed", "person", "bip")
    assert office.reachable().all()
    # Only the sink is dead; accept is absorbing; the sink is declared rejecting.
    assert [office.state_names[q] for q in np.flatnonzero(office.is_dead)] == ["sink"]
    assert office.rejecting[office.state_index("sink")]
    acc = office.state_index("accept")
    assert (office.table[acc] == acc).all()


def test_guard_precedence_truth_table():
    props = ("a", "b", "c")
    letters = np.arange(8)
    got = eval_guard("a | b & !c", props, letters)
    want = [bool(x & 1) or (bool(x & 2) and not x & 4) for x in range(8)]
    assert got.tolist() == want
    assert eval_guard("(a | b) & ~c", props, letters).tolist() == [
        (bool(x & 1) or bool(x & 2)) and not x & 4 for x in range(8)]
    assert eval_guard("not a and true", props, letters).tolist() == [not x & 1 for x in range(8)]


def _two_state(transitions, **kw):
    return DFA(["q", "ok"], ["a", "b"], "q", transitions, ["ok"], **kw)


def test_nondeterminism_is_an_error_naming_state_and_letter():
    with pytest.raises(AbshapeError, match=r"not deterministic.*'q'.*\{a, b\}"):
        _two_state([("q", "a", "ok"), ("q", "b", "q"), ("q", "!a & !b", "q"), ("ok", "true", "ok")])


def test_overlapping_guards_with_the_same_target_are_fine():
    d = _two_state([("q", "a", "ok"), ("q", "a & b", "ok"), ("q", "!a", "q"), ("ok", "true", "ok")])
    assert d.accepts([{"a"}]) and not d.accepts([{"b"}])


def test_incompleteness_is_an_error_suggesting_else():
    with pytest.raises(AbshapeError, match=r"not complete.*'q'.*\{\}.*else"):
        _two_state([("q", "a", "ok"), ("ok", "true", "ok")])
    with pytest.raises(AbshapeError, match=r"not complete.*'ok'"):
        _two_state([("q", "a", "ok"), ("q", "else", "q")])


def test_else_covers_the_rest():
    d = _two_state([("q", "a & b", "ok"), ("q", "else", "q"), ("ok", "true", "ok")])
    for letter in range(4):
        assert d.step(d.initial, letter) == (1 if letter == 3 else 0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"transitions": [("q", "c", "ok"), ("q", "else", "q"), ("ok", "true", "ok")]},
     "names 'c', which is not a proposition"),
    ({"transitions": [("q", "a &", "ok"), ("q", "else", "q"), ("ok", "true", "ok")]},
     "ends too early"),
    ({"transitions": [("q", "a b", "ok"), ("q", "else", "q"), ("ok", "true", "ok")]},
     "unexpected 'b'"),
    ({"transitions": [("q", "a % b", "ok"), ("q", "else", "q"), ("ok", "true", "ok")]},
     "unexpected character '%'"),
    ({"transitions": [("q", "a", "nowhere"), ("q", "else", "q"), ("ok", "true", "ok")]},
     "'nowhere' is not a state"),
    ({"transitions": [("q", "else", "q"), ("q", "else", "ok"), ("ok", "true", "ok")]},
     "2 'else' transitions"),
    ({"transitions": [("q", "", "ok"), ("ok", "true", "ok")]}, "guard is empty"),
])
def test_bad_transitions_are_errors(kwargs, message):
    with pytest.raises(AbshapeError, match=message):
        _two_state(**kwargs)


def test_other_validation_errors():
    t = [("q", "a", "ok"), ("q", "!a", "q"), ("ok", "true", "ok")]
    with pytest.raises(AbshapeError, match="'q' is listed twice"):
        DFA(["q", "q"], ["a"], "q", t, [])
    with pytest.raises(AbshapeError, match="initial state 'x' is not a state"):
        DFA(["q", "ok"], ["a"], "x", t, ["ok"])
    with pytest.raises(AbshapeError, match="both accepting and rejecting"):
        DFA(["q", "ok"], ["a"], "q", t, ["ok"], rejecting=["ok"])
    with pytest.raises(AbshapeError, match="rejecting state 'q' can reach an accepting"):
        DFA(["q", "ok"], ["a"], "q", t, ["ok"], rejecting=["q"])
    with pytest.raises(AbshapeError, match="proposition 'else' is not a valid name"):
        DFA(["q"], ["else"], "q", [("q", "true", "q")], [])
    with pytest.raises(AbshapeError, match="fluent 'z' is not a proposition"):
        DFA(["q", "ok"], ["a"], "q", t, ["ok"]).letter({"z"})


def test_json_round_trip_and_file_loading(office, tmp_path):
    again = DFA.from_json(office.to_json())
    assert find_difference(office, again) is None
    assert np.array_equal(office.table, again.table)
    assert again.state_names == office.state_names
    path = tmp_path / "copy.json"
    path.write_text(office.to_json())
    assert np.array_equal(load_task(path).table, office.table)
    data = json.loads(office.to_json())
    data["colour"] = "red"
    with pytest.raises(AbshapeError, match=r"unknown key.*'colour'"):
        DFA.from_dict(data)
    del data["colour"]
    data["transitions"][0] = {"from": "W1", "to": "W2"}
    with pytest.raises(AbshapeError, match="transition 0"):
        DFA.from_dict(data)
    with pytest.raises(AbshapeError, match="invalid JSON"):
        DFA.from_json("{")
    bad = tmp_path / "task.yaml"
    bad.write_text("x")
    with pytest.raises(AbshapeError, match=r"use \.json or \.toml"):
        load_task(bad)
    with pytest.raises(AbshapeError, match="neither a built-in task"):
        load_task("no-such-task")


TOML_TASK = """
name = "see_a_then_b"
propositions = ["a", "b"]
states = ["start", "saw_a", "done"]
initial = "start"
accepting = ["done"]

[[transitions]]
from = "start"
guard = "a"
to = "saw_a"

[[transitions]]
from = "start"
guard = "!a"
to = "start"

[[transitions]]
from = "saw_a"
guard = "b"
to = "done"

[[transitions]]
from = "saw_a"
guard = "else"
to = "saw_a"

[[transitions]]
from = "done"
guard = "true"
to = "done"
"""


def test_toml_file(tmp_path):
    path = tmp_path / "task.toml"
    path.write_text(TOML_TASK)
    d = load_task(path)
    assert d.name == "see_a_then_b"
    # Accepted iff some a is followed (later) by some b: enumerate all traces up to length 4.
    for n in range(5):
        for trace in itertools.product(range(4), repeat=n):
            first_a = next((i for i, x in enumerate(trace) if x & 1), None)
            want = first_a is not None and any(x & 2 for x in trace[first_a + 1:])
            assert d.accepts(trace) == want, trace


def test_find_difference_returns_a_shortest_distinguishing_trace(office):
    # A variant that forgives a bip in N1: the shortest difference is out1, in1, bip, then the
    # quickest way to acceptance from W2 (one letter out2 & closed).
    data = office.to_dict()
    data["transitions"] = [
        t if not (t["from"] == "N1" and t["guard"] == "bip") else {**t, "to": "W2"}
        for t in data["transitions"]]
    variant = DFA.from_dict(data)
    diff = find_difference(office, variant)
    assert diff is not None and len(diff) == 4
    assert office.accepts(diff) != variant.accepts(diff)
    assert find_difference(office, office) is None


def test_guard_parser_lives_in_guards_and_is_re_exported():
    from abshape.envs import automata, guards

    assert automata.eval_guard is guards.eval_guard
    assert automata.letter_text is guards.letter_text
    # x | y & !z over (x, y, z): & binds tighter than |, ! tighter than &
    letters = np.arange(8)
    expected = [bool(x or (y and not z)) for x, y, z in
                ((v & 1, v >> 1 & 1, v >> 2 & 1) for v in letters)]
    assert guards.eval_guard("x | y & !z", ("x", "y", "z"), letters).tolist() == expected
    with pytest.raises(AbshapeError, match="not a proposition"):
        guards.eval_guard("w", ("x",), letters)
