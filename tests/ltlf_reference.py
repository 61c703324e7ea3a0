"""A direct evaluator of LTLf on finite traces, written from the definitions, for the tests.

It shares only the syntax tree with :mod:`repro.spec.ltlf` (no negation normal form, no
progression, no automaton): a trace is a list of letters, each the set of atoms true at
that step, and ``holds(f, trace, i)`` follows De Giacomo and Vardi's semantics (IJCAI 2013)
with the bounded operators of the issue (``F[a,b]`` needs the step to exist, ``G[a,b]`` is
its dual).
"""

from __future__ import annotations

from repro.spec.ltlf import Always, And, Atom, Const, Eventually, Iff, Implies, Next, Not, Or, Release, Until, WeakNext


def holds(f, trace, i: int = 0) -> bool:
    """Whether the trace satisfies f at position i (0 ≤ i < len(trace))."""
    n = len(trace)
    assert 0 <= i < n
    if isinstance(f, Const):
        return f.value
    if isinstance(f, Atom):
        return f.name in trace[i]
    if isinstance(f, Not):
        return not holds(f.arg, trace, i)
    if isinstance(f, And):
        return holds(f.left, trace, i) and holds(f.right, trace, i)
    if isinstance(f, Or):
        return holds(f.left, trace, i) or holds(f.right, trace, i)
    if isinstance(f, Implies):
        return (not holds(f.left, trace, i)) or holds(f.right, trace, i)
    if isinstance(f, Iff):
        return holds(f.left, trace, i) == holds(f.right, trace, i)
    if isinstance(f, Next):
        return i + 1 < n and holds(f.arg, trace, i + 1)
    if isinstance(f, WeakNext):
        return i + 1 == n or holds(f.arg, trace, i + 1)
    if isinstance(f, Eventually):
        steps = range(i, n) if f.hi is None else range(i + f.lo, min(i + f.hi, n - 1) + 1)
        return any(holds(f.arg, trace, j) for j in steps)
    if isinstance(f, Always):
        steps = range(i, n) if f.hi is None else range(i + f.lo, min(i + f.hi, n - 1) + 1)
        return all(holds(f.arg, trace, j) for j in steps)
    if isinstance(f, Until):
        return any(holds(f.right, trace, j) and all(holds(f.left, trace, k) for k in range(i, j))
                   for j in range(i, n))
    if isinstance(f, Release):
        return all(holds(f.right, trace, j) or any(holds(f.left, trace, k) for k in range(i, j))
                   for j in range(i, n))
    raise TypeError(f"not a formula: {f!r}")


def accepts(dfa, word) -> bool:
    """Run a DFA on a word of letter indices."""
    q = dfa.initial
    for a in word:
        q = int(dfa.delta[q, a])
    return q in dfa.accepting
