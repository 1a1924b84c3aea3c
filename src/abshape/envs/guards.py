"""Guards: boolean formulas over a task's propositions, evaluated on letters (bit masks).

Syntax: proposition names (``[A-Za-z_][A-Za-z0-9_]*``), ``true``, ``false``, ``!`` or ``~`` or
``not`` (negation), ``&`` or ``and``, ``|`` or ``or``, and parentheses; ``!`` binds tighter than
``&``, which binds tighter than ``|``. Bit ``i`` of a letter is proposition
``propositions[i]``. The automaton (:mod:`abshape.envs.automata`, which re-exports these names)
compiles its guards with :func:`eval_guard`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from abshape.core import AbshapeError, BoolArray

RESERVED = frozenset({"true", "false", "else", "not", "and", "or"})
"""Words a proposition may not be named."""
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
"""A proposition's (or a state's) name."""
_TOKEN = re.compile(r"\s*(?:([A-Za-z_][A-Za-z0-9_]*)|(!|~|&|\||\(|\)))")


def _tokenize(guard: str) -> list[str]:
    tokens: list[str] = []
    pos = 0
    text = guard.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise AbshapeError(
                f"guard {guard!r}: unexpected character {text[pos:].lstrip()[:1]!r} at "
                f"position {pos}; use proposition names, true, false, !, &, |, ( and )"
            )
        tokens.append(m.group(1) or m.group(2))
        pos = m.end()
    return tokens


def eval_guard(guard: str, propositions: Sequence[str], letters: np.ndarray) -> BoolArray:
    """Evaluate a guard on an array of letters (bit masks): True where it holds.

    Raises:
        AbshapeError: for a syntax error or a name that is not a proposition.

    Example:
        >>> eval_guard("a & !b", ("a", "b"), np.arange(4)).tolist()   # letters {}, {a}, {b}, {a,b}
        [False, True, False, False]
    """
    tokens = _tokenize(guard)
    index = {p: i for i, p in enumerate(propositions)}
    letters = np.asarray(letters, dtype=np.int64)
    pos = 0

    def peek() -> str | None:
        return tokens[pos] if pos < len(tokens) else None

    def take() -> str:
        nonlocal pos
        tok = peek()
        if tok is None:
            raise AbshapeError(f"guard {guard!r} ends too early; complete the expression")
        pos += 1
        return tok

    def parse_or() -> BoolArray:
        out = parse_and()
        while peek() in ("|", "or"):
            take()
            out = out | parse_and()
        return out

    def parse_and() -> BoolArray:
        out = parse_not()
        while peek() in ("&", "and"):
            take()
            out = out & parse_not()
        return out

    def parse_not() -> BoolArray:
        if peek() in ("!", "~", "not"):
            take()
            return ~parse_not()
        return parse_atom()

    def parse_atom() -> BoolArray:
        tok = take()
        if tok == "(":
            out = parse_or()
            if take() != ")":
                raise AbshapeError(f"guard {guard!r}: missing ')'")
            return out
        if tok == "true":
            return np.ones(letters.shape, dtype=bool)
        if tok == "false":
            return np.zeros(letters.shape, dtype=bool)
        if tok in index:
            return ((letters >> index[tok]) & 1).astype(bool)
        if NAME.match(tok) and tok not in RESERVED:
            raise AbshapeError(
                f"guard {guard!r} names {tok!r}, which is not a proposition of the automaton "
                f"({', '.join(propositions) or 'none'}); add it to 'propositions' or fix the name"
            )
        raise AbshapeError(f"guard {guard!r}: unexpected {tok!r}")

    if not tokens:
        raise AbshapeError("a guard is empty; write 'true' for a transition taken on every letter")
    result = parse_or()
    if pos != len(tokens):
        raise AbshapeError(f"guard {guard!r}: unexpected {tokens[pos]!r} after a complete "
                           "expression; join terms with & or |")
    return result


def letter_text(letter: int, propositions: Sequence[str]) -> str:
    """A letter as ``{a, b}`` (for messages).

    Example:
        >>> letter_text(5, ("a", "b", "c"))
        '{a, c}'
    """
    return "{" + ", ".join(p for i, p in enumerate(propositions) if letter >> i & 1) + "}"
