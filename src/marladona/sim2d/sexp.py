"""S-expressions of the RoboCup Soccer Simulation 2D protocol: parsing and formatting.

The protocol is ASCII: a datagram holds one message or, from clients, a list of commands written one after the
other, e.g. ``(dash 62.9)(turn_neck 9)(done)``. An expression is an atom (a run of characters other than
whitespace, parentheses, ``"`` and NUL), a double-quoted string, or a parenthesised list of expressions.

:func:`parse_list` turns a datagram into a list of expressions (lists of ``str`` / :class:`Quoted` / nested
lists) and raises :class:`SexpError` on any syntax error, so one bad byte rejects the whole datagram, as
rcssserver does. :func:`fmt` writes numbers the way rcssserver's C++ streams do (``%g``, 6 significant
digits).
"""

from __future__ import annotations

import math

MAX_DEPTH = 32
"""Deepest nesting accepted (the protocol needs 4); deeper input is a syntax error, not a recursion error."""


class SexpError(ValueError):
    """Malformed S-expression."""


class Quoted(str):
    """A double-quoted string atom (the quotes removed)."""

    __slots__ = ()


_DELIMS = frozenset(' \t\r\n\f\v()"\0')


def parse_list(text: str) -> list:
    """Parse a sequence of expressions (a command list) and return them as a Python list.

    Trailing NUL bytes and whitespace are ignored. Raises :class:`SexpError` if anything is malformed,
    including an unbalanced parenthesis, an unterminated string or a NUL inside the message.
    """
    text = text.rstrip("\0 \t\r\n")
    out: list = []
    stack: list[list] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in " \t\r\n\f\v":
            i += 1
        elif c == "(":
            if len(stack) >= MAX_DEPTH:
                raise SexpError("nesting too deep")
            stack.append([])
            i += 1
        elif c == ")":
            if not stack:
                raise SexpError(f"unbalanced ')' at {i}")
            done = stack.pop()
            (stack[-1] if stack else out).append(done)
            i += 1
        elif c == '"':
            j = text.find('"', i + 1)
            if j < 0:
                raise SexpError("unterminated string")
            (stack[-1] if stack else out).append(Quoted(text[i + 1 : j]))
            i = j + 1
        elif c == "\0":
            raise SexpError("NUL inside message")
        else:
            j = i
            while j < n and text[j] not in _DELIMS:
                j += 1
            (stack[-1] if stack else out).append(text[i:j])
            i = j
    if stack:
        raise SexpError("unbalanced '('")
    return out


def parse(text: str):
    """Parse exactly one expression."""
    items = parse_list(text)
    if len(items) != 1:
        raise SexpError(f"expected one expression, got {len(items)}")
    return items[0]


def fmt(x: float) -> str:
    """Format a number like a default C++ ``std::ostream`` (``%g``; integers without a decimal point)."""
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, int):
        return str(x)
    if not math.isfinite(x):
        return "0"
    return f"{x:g}"


def dumps(expr) -> str:
    """Write an expression (nested lists of atoms / numbers / :class:`Quoted`) as text."""
    if isinstance(expr, list):
        return "(" + " ".join(dumps(e) for e in expr) + ")"
    if isinstance(expr, Quoted):
        return f'"{expr}"'
    if isinstance(expr, (int, float)):
        return fmt(expr)
    return str(expr)


def to_float(atom) -> float:
    """Parse a numeric atom (as rcssserver's lexer accepts: sign, digits, point, exponent). Raises
    SexpError."""
    if not isinstance(atom, str) or isinstance(atom, Quoted):
        raise SexpError(f"not a number: {atom!r}")
    try:
        v = float(atom)
    except ValueError:
        raise SexpError(f"not a number: {atom!r}") from None
    if not math.isfinite(v) or atom.lower().lstrip("+-") in ("inf", "infinity", "nan"):
        raise SexpError(f"not a finite number: {atom!r}")
    return v


def to_int(atom) -> int:
    """Parse an integer atom. Raises SexpError."""
    if not isinstance(atom, str) or isinstance(atom, Quoted):
        raise SexpError(f"not an integer: {atom!r}")
    s = atom[1:] if atom[:1] in "+-" else atom
    if not s.isdigit() or not s.isascii():
        raise SexpError(f"not an integer: {atom!r}")
    return int(atom)
