"""Specifications as LTLf formulas over regions of the output space, translated to minimal DFAs.

A formula speaks about finite output traces y(0), y(1), …, y(n − 1) (n ≥ 1) through
*atoms*: named regions of the output space Y = R^q, written in the region grammar of
:mod:`repro.spec.automata` (``"[a, b]"``, boxes ``"[a, b] x [c, d]"``, or a list of them for a
union).  Syntax, from the loosest binding to the tightest::

    φ ::= φ <-> φ                      (left associative)
        | φ -> φ                       (right associative)
        | φ | φ                        (left associative)
        | φ & φ                        (left associative)
        | ψ U φ  |  ψ R φ              (right associative)
        | ψ
    ψ ::= ! ψ | X ψ | N ψ | F ψ | G ψ | F[a,b] ψ | G[a,b] ψ
        | true | false | atom | ( φ )

Semantics at a position i of a trace of length n (De Giacomo and Vardi's LTLf):

* ``p``: y(i) lies in the region of p;
* ``X φ`` (strong next): i + 1 < n and φ holds at i + 1; ``N φ`` (weak next): i + 1 = n or
  φ holds at i + 1;
* ``F φ``: φ holds at some j with i ≤ j < n; ``G φ``: φ holds at every such j;
* ``φ U ψ``: ψ holds at some j ≥ i and φ at every k with i ≤ k < j; ``φ R ψ`` = ¬(¬φ U ¬ψ);
* ``F[a,b] φ``: φ holds at some i + j with a ≤ j ≤ b and i + j < n (the step must exist);
  ``G[a,b] φ`` = ¬F[a,b]¬φ: φ holds at every such i + j that exists.

The letters of the resulting DFA are the valuations of the atoms that occur in Y (each a
union of boxes), so the result is an ordinary :class:`~repro.spec.automata.Spec`.  The
translation is formula progression: a state is the obligation that the rest of the trace
must meet, a Boolean function of "the rest is non-empty and satisfies ψ" (strong) and
"the rest is empty or satisfies ψ" (weak) for subformulas ψ, kept as a reduced ordered
binary decision diagram so that equal obligations are the same state; the reachable
states are then minimised (:func:`repro.spec.dfa_ops.minimise`).  Nothing from a config is ever
executed: the formula is parsed by a grammar (lark, LALR).
"""

from __future__ import annotations

import dataclasses
import functools
import re
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from repro.base.schemas import SpecSchema
from repro.errors import SpecError
from repro.spec.automata import (
    DFA,
    Interval,
    Labelling,
    Region,
    Spec,
    _elementary_pieces,
    _representative,
    sink_letter_given,
    whole_horizon,
)
from repro.spec.dfa_ops import extension_violations, is_empty, is_universal, minimise, shortest_words

# ---------------------------------------------------------------------------
# syntax
# ---------------------------------------------------------------------------


class Formula:
    """Base class of LTLf formulas (immutable, hashable, compared by structure)."""


def _formula(cls: type) -> type:
    """A frozen dataclass whose hash is computed once per object.

    The translation looks formulas up in dictionaries many times; a dataclass hash would walk the
    whole subformula each time.  The cached value stays in its process (it is not pickled).
    """
    cls = dataclass(frozen=True)(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))

    def __hash__(self) -> int:
        h = self.__dict__.get("_hash")
        if h is None:
            h = hash((cls.__name__, *(getattr(self, n) for n in names)))
            object.__setattr__(self, "_hash", h)
        return h

    def __getstate__(self) -> dict:
        return {n: getattr(self, n) for n in names}

    cls.__hash__ = __hash__
    cls.__getstate__ = __getstate__
    return cls


def _wrap(f: "Formula") -> str:
    return str(f) if isinstance(f, (Const, Atom, Not, Next, WeakNext, Eventually, Always)) else f"({f})"


@_formula
class Const(Formula):
    """``true`` or ``false``."""

    value: bool

    def __str__(self) -> str:
        return "true" if self.value else "false"


@_formula
class Atom(Formula):
    """An atomic proposition: the output lies in the atom's region."""

    name: str

    def __str__(self) -> str:
        return self.name


@_formula
class Not(Formula):
    """``! φ``."""

    arg: Formula

    def __str__(self) -> str:
        return f"!{_wrap(self.arg)}"


@_formula
class And(Formula):
    """``φ & ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} & {_wrap(self.right)}"


@_formula
class Or(Formula):
    """``φ | ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} | {_wrap(self.right)}"


@_formula
class Implies(Formula):
    """``φ -> ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} -> {_wrap(self.right)}"


@_formula
class Iff(Formula):
    """``φ <-> ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} <-> {_wrap(self.right)}"


@_formula
class Next(Formula):
    """``X φ``: there is a next step and φ holds there (strong next)."""

    arg: Formula

    def __str__(self) -> str:
        return f"X {_wrap(self.arg)}"


@_formula
class WeakNext(Formula):
    """``N φ``: the trace ends here, or φ holds at the next step (weak next)."""

    arg: Formula

    def __str__(self) -> str:
        return f"N {_wrap(self.arg)}"


@_formula
class Eventually(Formula):
    """``F φ`` (hi = None) or ``F[lo,hi] φ``: φ holds within lo..hi steps from now."""

    arg: Formula
    lo: int = 0
    hi: int | None = None

    def __str__(self) -> str:
        bound = "" if self.hi is None else f"[{self.lo},{self.hi}]"
        return f"F{bound} {_wrap(self.arg)}"


@_formula
class Always(Formula):
    """``G φ`` (hi = None) or ``G[lo,hi] φ``: φ holds at every existing step lo..hi from now."""

    arg: Formula
    lo: int = 0
    hi: int | None = None

    def __str__(self) -> str:
        bound = "" if self.hi is None else f"[{self.lo},{self.hi}]"
        return f"G{bound} {_wrap(self.arg)}"


@_formula
class Until(Formula):
    """``φ U ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} U {_wrap(self.right)}"


@_formula
class Release(Formula):
    """``φ R ψ``."""

    left: Formula
    right: Formula

    def __str__(self) -> str:
        return f"{_wrap(self.left)} R {_wrap(self.right)}"


#: Words of the syntax that cannot name an atom.
KEYWORDS = frozenset({"true", "false", "X", "N", "F", "G", "U", "R"})
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

_GRAMMAR = r"""
    start: iff
    ?iff: imp
        | iff "<->" imp                 -> iff
    ?imp: disj
        | disj "->" imp                 -> implies
    ?disj: conj
         | disj "|" conj                -> or_
    ?conj: temporal
         | conj "&" temporal            -> and_
    ?temporal: unary
             | unary "U" temporal       -> until
             | unary "R" temporal       -> release
    ?unary: primary
          | "!" unary                   -> not_
          | "X" unary                   -> next_
          | "N" unary                   -> weak_next
          | "F" unary                   -> eventually
          | "G" unary                   -> always
          | "F" bound unary             -> eventually_within
          | "G" bound unary             -> always_within
    bound: "[" INT "," INT "]"
    ?primary: "true"                    -> true_
            | "false"                   -> false_
            | NAME                      -> atom
            | "(" iff ")"
    NAME: /[A-Za-z_][A-Za-z0-9_]*/
    INT: /[0-9]+/
    %import common.WS
    %ignore WS
"""

#: The deepest nesting of operators a formula may have (``X X … X goal``: one level per ``X``; a chain
#: ``a & b & … & z``: one per ``&``).  The translation recurses along the nesting; deeper formulas are
#: refused, naming ``spec.formula``.
MAX_DEPTH = 100

#: How terminals are named in parse-error messages.
_READABLE = {"NAME": "an atom", "INT": "a whole number", "$END": "the end of the formula"}


@functools.cache
def _parser():
    from lark import Lark

    return Lark(_GRAMMAR, parser="lalr", propagate_positions=False, maybe_placeholders=False)


def _transformer(key: str):
    from lark import Transformer

    class ToFormula(Transformer):
        """Lark tree → :class:`Formula`, collecting atoms with their columns."""

        def __init__(self) -> None:
            super().__init__()
            self.atoms: list[tuple[str, int]] = []

        def start(self, items):
            return items[0]

        def true_(self, _):
            return Const(True)

        def false_(self, _):
            return Const(False)

        def atom(self, items):
            tok = items[0]
            self.atoms.append((str(tok), int(tok.column)))
            return Atom(str(tok))

        def bound(self, items):
            lo, hi = (int(t) for t in items)
            if lo > hi:
                raise SpecError(f"the bound [{lo},{hi}] at column {items[0].column} is empty", key=key,
                                fix="write F[a,b] / G[a,b] with whole numbers a <= b (steps from now)")
            return lo, hi

        def not_(self, items):
            return Not(items[0])

        def next_(self, items):
            return Next(items[0])

        def weak_next(self, items):
            return WeakNext(items[0])

        def eventually(self, items):
            return Eventually(items[0])

        def always(self, items):
            return Always(items[0])

        def eventually_within(self, items):
            (lo, hi), arg = items
            return Eventually(arg, lo, hi)

        def always_within(self, items):
            (lo, hi), arg = items
            return Always(arg, lo, hi)

        def until(self, items):
            return Until(*items)

        def release(self, items):
            return Release(*items)

        def and_(self, items):
            return And(*items)

        def or_(self, items):
            return Or(*items)

        def implies(self, items):
            return Implies(*items)

        def iff(self, items):
            return Iff(*items)

    return ToFormula()


def _expected(names: Iterable[str]) -> str:
    parser = _parser()
    out = set()
    for name in names:
        if name in _READABLE:
            out.add(_READABLE[name])
            continue
        try:
            pattern = parser.get_terminal(name).pattern
            out.add(f'"{pattern.value}"' if pattern.type == "str" else name)
        except KeyError:
            out.add(name)
    return ", ".join(sorted(out))


def _depth(tree) -> int:
    """The nesting depth of a lark parse tree, without recursion."""
    from lark import Tree

    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        stack += [(c, depth + 1) for c in node.children if isinstance(c, Tree)]
    return deepest


def parse(text: str, atoms: Iterable[str] | None = None, key: str = "spec.formula") -> Formula:
    """Parse an LTLf formula.

    Parameters
    ----------
    text
        The formula, e.g. ``"safe U goal"`` or ``"G[0,5] !bad"``.
    atoms
        The atom names that may occur; None accepts any name.
    key
        The config key named in errors.

    Raises
    ------
    SpecError
        On a syntax error (with its column), an empty bound, an unknown atom, or operators
        nested deeper than :data:`MAX_DEPTH`.
    """
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

    text = str(text)
    fix = ("write e.g. \"safe U goal\", \"G[0,5] !bad\" or \"F (a & X b)\"; operators: ! & | -> <-> "
           "X N F G U R F[a,b] G[a,b], true, false, parentheses")
    if not text.strip():
        raise SpecError("the formula is empty", key=key, fix=fix)
    try:
        tree = _parser().parse(text)
    except UnexpectedCharacters as err:
        raise SpecError(f"cannot parse the formula {text!r} at column {err.column}: unexpected "
                        f"{text[err.pos_in_stream]!r}; expected {_expected(err.allowed)}", key=key,
                        fix=fix) from None
    except (UnexpectedToken, UnexpectedEOF) as err:
        tok = getattr(err, "token", None)
        at_end = tok is None or tok.type == "$END"
        column = len(text) + 1 if at_end else int(err.column)
        got = "end of formula" if at_end else repr(str(tok))
        expected = getattr(err, "accepts", None) or getattr(err, "expected", None) or []
        raise SpecError(f"cannot parse the formula {text!r} at column {column}: unexpected {got}; "
                        f"expected {_expected(expected)}", key=key, fix=fix) from None
    except UnexpectedInput as err:  # pragma: no cover - other lark errors carry a column too
        raise SpecError(f"cannot parse the formula {text!r} at column {err.column}", key=key, fix=fix) from None
    depth = _depth(tree) - 1                       # the start node is no operator
    if depth > MAX_DEPTH:
        shown = text if len(text) <= 80 else text[:60] + " … " + text[-15:]
        raise SpecError(f"the formula {shown!r} nests {depth} operators deep, more than {MAX_DEPTH}", key=key,
                        fix="write long chains with bounded operators (X X … X goal as F[n,n] goal, "
                            "G (a & X a & …) as G[0,n] a) or shorter conjunctions (one atom per region)")
    transformer = _transformer(key)
    try:
        formula = transformer.transform(tree)
    except VisitError as err:
        if isinstance(err.orig_exc, SpecError):
            raise err.orig_exc from None
        raise
    if atoms is not None:
        known = list(atoms)
        for name, column in transformer.atoms:
            if name not in known:
                raise SpecError(f"unknown atom {name!r} at column {column} of the formula {text!r}", key=key,
                                fix=f"define it under spec.atoms, or use one of {known}")
    return formula


def atoms_of(formula: Formula) -> frozenset[str]:
    """The atom names that occur in a formula."""
    match formula:
        case Atom(name):
            return frozenset({name})
        case Const():
            return frozenset()
        case Not(arg) | Next(arg) | WeakNext(arg) | Eventually(arg) | Always(arg):
            return atoms_of(arg)
        case And(a, b) | Or(a, b) | Implies(a, b) | Iff(a, b) | Until(a, b) | Release(a, b):
            return atoms_of(a) | atoms_of(b)
    raise TypeError(f"not a formula: {formula!r}")


# ---------------------------------------------------------------------------
# negation normal form and progression
# ---------------------------------------------------------------------------

def nnf(formula: Formula, negate: bool = False) -> Formula:
    """Negation normal form: ``!`` only on atoms, no ``->`` or ``<->``.

    Uses the LTLf dualities ¬X = N¬, ¬F = G¬, ¬U = R with both sides negated, and
    ¬F[a,b] = G[a,b]¬, all valid on non-empty traces.
    """
    match formula:
        case Const(v):
            return Const(v != negate)
        case Atom():
            return Not(formula) if negate else formula
        case Not(arg):
            return nnf(arg, not negate)
        case And(a, b):
            return (Or if negate else And)(nnf(a, negate), nnf(b, negate))
        case Or(a, b):
            return (And if negate else Or)(nnf(a, negate), nnf(b, negate))
        case Implies(a, b):
            return nnf(Or(Not(a), b), negate)
        case Iff(a, b):
            return nnf(Or(And(a, b), And(Not(a), Not(b))), negate)
        case Next(arg):
            return (WeakNext if negate else Next)(nnf(arg, negate))
        case WeakNext(arg):
            return (Next if negate else WeakNext)(nnf(arg, negate))
        case Eventually(arg, lo, hi):
            return (Always if negate else Eventually)(nnf(arg, negate), lo, hi)
        case Always(arg, lo, hi):
            return (Eventually if negate else Always)(nnf(arg, negate), lo, hi)
        case Until(a, b):
            return (Release if negate else Until)(nnf(a, negate), nnf(b, negate))
        case Release(a, b):
            return (Until if negate else Release)(nnf(a, negate), nnf(b, negate))
    raise TypeError(f"not a formula: {formula!r}")


#: An obligation on the rest u of the trace: (True, ψ) "u is non-empty and satisfies ψ",
#: (False, ψ) "u is empty or satisfies ψ".
Obligation = tuple[bool, Formula]


class _OverBudget(Exception):
    """The translation needed more diagram operations than :data:`MAX_WORK`."""


class _Diagrams:
    """Reduced ordered binary decision diagrams over variables 0, 1, 2, … (0 nearest the root).

    Node 0 is false and node 1 is true; every other node is (variable, low, high), stored
    once, so that two diagrams of the same Boolean function are the same node.  At most
    ``budget`` if-then-else results are computed (:class:`_OverBudget` past it).
    """

    _LEAF = 1 << 62

    def __init__(self, budget: int | None = None) -> None:
        self.nodes: list[tuple[int, int, int]] = [(self._LEAF, 0, 0), (self._LEAF, 1, 1)]
        self._unique: dict[tuple[int, int, int], int] = {}
        self._ite: dict[tuple[int, int, int], int] = {}
        self.budget = budget
        self.work = 0

    def charge(self) -> None:
        """Count one operation against the budget."""
        self.work += 1
        if self.budget is not None and self.work > self.budget:
            raise _OverBudget()

    def node(self, var: int, low: int, high: int) -> int:
        """The node testing ``var`` with these children (reduced: equal children collapse)."""
        if low == high:
            return low
        key = (var, low, high)
        u = self._unique.get(key)
        if u is None:
            u = self._unique[key] = len(self.nodes)
            self.nodes.append(key)
        return u

    def ite(self, f: int, g: int, h: int) -> int:
        """if f then g else h."""
        if f == 1 or g == h:
            return g
        if f == 0:
            return h
        if g == 1 and h == 0:
            return f
        key = (f, g, h)
        r = self._ite.get(key)
        if r is None:
            self.charge()
            n = self.nodes
            v = min(n[f][0], n[g][0], n[h][0])
            (f0, f1), (g0, g1), (h0, h1) = ((n[u][1], n[u][2]) if n[u][0] == v else (u, u) for u in (f, g, h))
            r = self._ite[key] = self.node(v, self.ite(f0, g0, h0), self.ite(f1, g1, h1))
        return r

    def conj(self, f: int, g: int) -> int:
        """f ∧ g."""
        return self.ite(f, g, 0)

    def disj(self, f: int, g: int) -> int:
        """f ∨ g."""
        return self.ite(f, 1, g)


class _Progression:
    """Formula progression with states as decision diagrams over obligations.

    A state is a Boolean function of obligations on the rest of the trace; reading a letter
    replaces each obligation (s, ψ) by the progression of ψ through that letter (the rest is
    then non-empty, so strong and weak agree).  The trace may end in a state when the
    function holds with every strong obligation false and every weak one true.
    """

    def __init__(self, budget: int | None = None) -> None:
        self.bdd = _Diagrams(budget)
        self.obligations: list[Obligation] = []
        self._var: dict[Obligation, int] = {}
        self._progress: dict[tuple[Formula, frozenset[str]], int] = {}

    def oblige(self, strong: bool, psi: Formula) -> int:
        """The diagram of one obligation."""
        key = (strong, psi)
        if key not in self._var:
            self._var[key] = len(self.obligations)
            self.obligations.append(key)
        return self.bdd.node(self._var[key], 0, 1)

    def progress(self, f: Formula, letter: frozenset[str]) -> int:
        """What the rest u must satisfy so that σ·u ⊨ f (f in negation normal form, σ = letter)."""
        key = (f, letter)
        r = self._progress.get(key)
        if r is None:
            r = self._progress[key] = self._progress_uncached(f, letter)
        return r

    def _progress_uncached(self, f: Formula, letter: frozenset[str]) -> int:
        bdd, prog, oblige = self.bdd, self.progress, self.oblige
        match f:
            case Const(v):
                return int(v)
            case Atom(name):
                return int(name in letter)
            case Not(Atom(name)):
                return int(name not in letter)
            case And(a, b):
                return bdd.conj(prog(a, letter), prog(b, letter))
            case Or(a, b):
                return bdd.disj(prog(a, letter), prog(b, letter))
            case Next(arg):
                return oblige(True, arg)
            case WeakNext(arg):
                return oblige(False, arg)
            case Eventually(arg, _, None):
                return bdd.disj(prog(arg, letter), oblige(True, f))
            case Always(arg, _, None):
                return bdd.conj(prog(arg, letter), oblige(False, f))
            case Eventually(arg, lo, hi) if lo > 0:
                return oblige(True, Eventually(arg, lo - 1, hi - 1))
            case Eventually(arg, _, hi):
                return bdd.disj(prog(arg, letter), oblige(True, Eventually(arg, 0, hi - 1)) if hi > 0 else 0)
            case Always(arg, lo, hi) if lo > 0:
                return oblige(False, Always(arg, lo - 1, hi - 1))
            case Always(arg, _, hi):
                return bdd.conj(prog(arg, letter), oblige(False, Always(arg, 0, hi - 1)) if hi > 0 else 1)
            case Until(a, b):
                return bdd.disj(prog(b, letter), bdd.conj(prog(a, letter), oblige(True, f)))
            case Release(a, b):
                return bdd.conj(prog(b, letter), bdd.disj(prog(a, letter), oblige(False, f)))
        raise TypeError(f"not in negation normal form: {f!r}")

    def step(self, state: int, letter: frozenset[str]) -> int:
        """The state after reading ``letter``: every obligation replaced by its progression."""
        nodes, done = self.bdd.nodes, {0: 0, 1: 1}

        def substitute(u: int) -> int:
            if u not in done:
                self.bdd.charge()
                var, low, high = nodes[u]
                done[u] = self.bdd.ite(self.progress(self.obligations[var][1], letter),
                                       substitute(high), substitute(low))
            return done[u]

        return substitute(state)

    def may_end(self, state: int) -> bool:
        """Whether the trace may end here (strong obligations false, weak ones true)."""
        nodes = self.bdd.nodes
        while state > 1:
            var, low, high = nodes[state]
            state = low if self.obligations[var][0] else high
        return state == 1


#: A refusal threshold for the automaton before minimisation.
MAX_STATES = 20_000
#: The most decision-diagram operations (new if-then-else results and substitutions) a translation
#: makes, a few seconds here: it bounds the work of long X / N chains and of bounds nested in G,
#: whose automata grow fast.
MAX_WORK = 1_000_000
#: The largest negation normal form (in operators and atoms): each ``<->`` doubles its operands.
MAX_NNF_SIZE = 10_000


def nnf_size(formula: Formula) -> int:
    """The number of nodes of :func:`nnf` of a formula (computed without building it or recursing)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[Formula, bool]] = [(formula, False)]
    while stack:
        f, done = stack.pop()
        kids = [getattr(f, k) for k in ("arg", "left", "right") if isinstance(getattr(f, k, None), Formula)]
        if not done:
            stack.append((f, True))
            stack += [(k, False) for k in kids]
            continue
        inner = sum(sizes[id(k)] for k in kids)
        sizes[id(f)] = {Not: inner + 1, Implies: inner + 2, Iff: 2 * inner + 5}.get(type(f), inner + 1)
    return sizes[id(formula)]


def translate(formula: Formula, alphabet: Sequence[frozenset[str]], names: Sequence[str] | None = None,
              key: str = "spec.formula") -> DFA:
    """The minimal complete DFA of a formula's models over an alphabet of valuations.

    Parameters
    ----------
    formula
        The formula (any syntax; it is put in negation normal form here).
    alphabet
        The letters: each the set of atoms true in it.
    names
        Letter names (default: the valuations written as ``{a,b}``).
    key
        The config key named in errors.

    Returns
    -------
    DFA
        Accepting exactly the non-empty words over ``alphabet`` that satisfy ``formula``;
        complete, minimal, states ``q0, q1, …`` in breadth-first order.

    Raises
    ------
    SpecError
        When the automaton before minimisation exceeds :data:`MAX_STATES` states, the negation
        normal form :data:`MAX_NNF_SIZE` nodes, or the work :data:`MAX_WORK` diagram operations.
    """
    letters = [frozenset(a) for a in alphabet]
    size = nnf_size(formula)
    if size > MAX_NNF_SIZE:
        raise SpecError(f"the formula's negation normal form has {size} nodes, more than {MAX_NNF_SIZE} "
                        "(each <-> doubles its operands)", key=key,
                        fix="write fewer nested <-> (a <-> b is (a & b) | (!a & !b))")
    prog = _Progression(MAX_WORK)
    start = prog.oblige(True, nnf(formula))      # the empty trace is not a model
    index = {start: 0}
    order = [start]
    rows: list[list[int]] = []
    queue = deque(order)
    too_big = SpecError(f"the automaton of the formula has more than {MAX_STATES} states before "
                        "minimisation", key=key,
                        fix="simplify the formula (large bounds F[a,b] / G[a,b] nested in G multiply states)")
    too_deep = SpecError("the formula's obligations nest too deeply for the translation", key=key,
                         fix=f"simplify the formula (at most {MAX_DEPTH} nested operators; fewer nested bounds)")
    try:
        while queue:
            state = queue.popleft()
            row = []
            for a in letters:
                nxt = prog.step(state, a)
                if nxt not in index:
                    if len(order) >= MAX_STATES:
                        raise too_big
                    index[nxt] = len(order)
                    order.append(nxt)
                    queue.append(nxt)
                row.append(index[nxt])
            rows.append(row)
    except RecursionError:
        raise too_deep from None
    except _OverBudget:
        raise SpecError(f"translating the formula takes more than {MAX_WORK:,} decision-diagram operations "
                        f"({len(order)} states so far)", key=key,
                        fix="simplify the formula: long X / N chains and bounds F[a,b] / G[a,b] nested in G "
                            "make automata with very many states") from None
    names = list(names) if names is not None else [valuation_name(a, sorted(a)) for a in letters]
    raw = DFA(tuple(f"s{i}" for i in range(len(order))), 0, tuple(names),
              np.array(rows, dtype=np.int64).reshape(len(order), len(letters)),
              frozenset(i for i, s in enumerate(order) if prog.may_end(s)))
    return minimise(raw)


# ---------------------------------------------------------------------------
# atoms, letters and the Spec
# ---------------------------------------------------------------------------

def valuation_name(valuation: Iterable[str], order: Sequence[str]) -> str:
    """``{a,b}``: the atoms true in a letter, in the order the atoms were declared."""
    true = set(valuation)
    return "{" + ",".join(a for a in order if a in true) + "}"


def _adjacent(a: Interval, b: Interval) -> bool:
    """Whether a lies just left of b with no gap and no overlap (their union is an interval)."""
    return a.hi == b.lo and a.hi_closed != b.lo_closed


def merge_boxes(boxes: Sequence[Region]) -> tuple[Region, ...]:
    """Merge disjoint boxes that share all sides but one and touch along it.

    The union is unchanged; a letter's set then reads as few boxes as the axis sweeps find.
    """
    current = list(boxes)
    q = len(current[0].sides) if current else 0
    changed = True
    while changed:
        changed = False
        for k in range(q):
            groups: dict[tuple, list[Region]] = {}
            for r in current:
                groups.setdefault(r.sides[:k] + r.sides[k + 1:], []).append(r)
            merged = []
            for rs in groups.values():
                rs.sort(key=lambda r: (r.sides[k].lo, not r.sides[k].lo_closed))
                run = rs[0]
                for r in rs[1:]:
                    if _adjacent(run.sides[k], r.sides[k]):
                        side = Interval(run.sides[k].lo, r.sides[k].hi, run.sides[k].lo_closed, r.sides[k].hi_closed)
                        run = Region(run.sides[:k] + (side,) + run.sides[k + 1:])
                        changed = True
                    else:
                        merged.append(run)
                        run = r
                merged.append(run)
            current = merged
    return tuple(sorted(current, key=lambda r: tuple((s.lo, not s.lo_closed) for s in r.sides)))


@dataclass(frozen=True)
class Letters:
    """The letters of a formula spec: the valuations of the atoms that occur in Y.

    Attributes
    ----------
    atoms
        Atom names in declaration order.
    valuations
        Per letter, the atoms true in it.
    regions
        Per letter, the boxes whose union is its set.
    """

    atoms: tuple[str, ...]
    valuations: tuple[frozenset[str], ...]
    regions: tuple[tuple[Region, ...], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Letter names ``{a,b}``."""
        return tuple(valuation_name(v, self.atoms) for v in self.valuations)


def letters_of_atoms(atoms: Mapping[str, Sequence[Region]], q: int) -> Letters:
    """The valuations of the atoms that occur somewhere in Y = R^q, each as a union of boxes.

    Exact interval geometry: Y is cut into the elementary pieces of all the atoms' boxes,
    on which every atom is constant; pieces with the same valuation form one letter.
    """
    names = tuple(atoms)
    flat = [r for rs in atoms.values() for r in rs]
    pieces: dict[frozenset[str], list[Region]] = {}
    for piece in _elementary_pieces(flat, q):
        y = _representative(piece)
        val = frozenset(a for a in names if any(bool(r.contains(y)) for r in atoms[a]))
        pieces.setdefault(val, []).append(piece)

    def order(v: frozenset[str]) -> tuple:
        # letters with more atoms true first, then by declaration order; the empty valuation last
        return (-len(v), [names.index(a) for a in sorted(v, key=names.index)])

    vals = sorted(pieces, key=order)
    return Letters(names, tuple(vals), tuple(merge_boxes(pieces[v]) for v in vals))


def parse_atoms(cfg: Mapping, q: int) -> dict[str, tuple[Region, ...]]:
    """``{name: region | [region, …]}`` → the atoms' boxes; names are identifiers, not keywords."""
    if not cfg:
        raise SpecError("a formula needs atoms", key="spec.atoms",
                        fix="add spec.atoms: {name: \"[a, b]\", …} (boxes \"[a, b] x [c, d]\" for q > 1)")
    out: dict[str, tuple[Region, ...]] = {}
    for name, item in cfg.items():
        key = f"spec.atoms.{name}"
        name = str(name)
        if not _IDENT.match(name) or name in KEYWORDS:
            raise SpecError(f"{name!r} cannot name an atom", key=key,
                            fix=f"use a name of letters, digits and _ that is not one of {sorted(KEYWORDS)}")
        if isinstance(item, str):
            items = [item]
        elif isinstance(item, Sequence) and len(item) and not isinstance(item, str):
            items = [i if isinstance(i, str) else list(i) for i in item]
        else:
            raise SpecError(f"atom {name!r} has no region ({item!r})", key=key,
                            fix="give an interval \"[a, b]\", a box \"[a, b] x [c, d]\" or a list of them")
        out[name] = tuple(Region.parse(i, q, key) for i in items)
    return out


_EXPLICIT_KEYS = ("states", "labels", "transitions", "accepting")


def spec_from_formula(cfg: Mapping, q: int, problem: str) -> Spec:
    """A :class:`~repro.spec.automata.Spec` from a ``spec`` block with ``atoms`` and ``formula``.

    For ``problem: satisfaction`` the DFA accepts the formula's models (good prefixes); for
    ``problem: violation`` those of its negation (bad prefixes).  Either language must be
    closed under extension: the engine computes the probability that some prefix within
    the horizon is accepted, which is the probability of the property only then.

    Raises
    ------
    SpecError
        Explicit DFA keys beside a formula, a bad atom, a parse error, a formula that no
        trace or every trace satisfies, a language not closed under extension, or no
        letter for the outside of the region.
    """
    mixed = [k for k in _EXPLICIT_KEYS if cfg.get(k)]
    if mixed:
        raise SpecError(f"a spec with a formula takes its DFA from the formula, but it also gives {mixed}",
                        key="spec.formula", fix=f"remove {mixed}, or drop formula and atoms")
    horizon = whole_horizon(cfg["horizon"])
    atoms = parse_atoms(cfg.get("atoms") or {}, q)
    text = str(cfg["formula"])
    formula = parse(text, atoms)
    letters = letters_of_atoms(atoms, q)
    names = letters.names
    language = formula if problem == "satisfaction" else Not(formula)
    dfa = translate(language, letters.valuations, names)
    _check_nontrivial(dfa, text, problem, letters)
    _check_closed(dfa, text, problem, formula, letters)
    labelling = Labelling(names, letters.regions, q)
    return Spec(str(cfg.get("name", SpecSchema.name)), dfa, labelling, horizon, problem,
                _sink_letter(cfg, letters), str(cfg.get("description", SpecSchema.description)), formula=text)


def _describe(letters: Letters, i: int) -> str:
    boxes = " ∪ ".join(" × ".join(str(s) for s in r.sides) for r in letters.regions[i])
    return f"{letters.names[i]} (y in {boxes})"


def _check_nontrivial(dfa: DFA, text: str, problem: str, letters: Letters) -> None:
    sat = problem == "satisfaction"
    if is_empty(dfa):
        what = "unsatisfiable: no output trace satisfies it" if sat else \
            "valid: every output trace satisfies it, so nothing can violate it"
    elif is_universal(dfa):
        what = "valid: every output trace satisfies it" if sat else \
            "unsatisfiable: no output trace satisfies it"
    else:
        return
    raise SpecError(f"the formula {text!r} is {what}, given the atoms' regions (the letters that occur in Y "
                    f"are {', '.join(letters.names)})", key="spec.formula",
                    fix="check the formula and the atoms' regions (an atom inside another one makes some "
                        "combinations impossible)")


def _check_closed(dfa: DFA, text: str, problem: str, formula: Formula, letters: Letters) -> None:
    bad = extension_violations(dfa)
    if not bad:
        return
    q, a = bad[0]
    word = shortest_words(dfa)[q]
    trace = ", ".join(letters.names[i] for i in word)
    lang = "the formula" if problem == "satisfaction" else "the negated formula (the bad prefixes)"
    other = "violation" if problem == "satisfaction" else "satisfaction"
    flipped = Not(formula) if problem == "satisfaction" else formula
    works = not extension_violations(translate(flipped, letters.valuations, letters.names))
    fix = (f"this formula fits problem: {other}" if works else
           "the property is neither co-safe nor safe: rewrite it so that a good prefix "
           "(satisfaction) or a bad prefix (violation) stays decided whatever follows")
    raise SpecError(
        f"the language of {lang} {text!r} is not closed under extension: the trace {trace} is accepted but "
        f"one more step in {_describe(letters, a)} is not. The engine computes the probability that some "
        f"prefix within the horizon is accepted, which is the property's probability only when every "
        f"accepted prefix stays accepted.", key="spec.problem" if works else "spec.formula", fix=fix)


def _sink_letter(cfg: Mapping, letters: Letters) -> int:
    names = letters.names
    given = sink_letter_given(cfg)
    if given is not None:
        if str(given) not in names:
            raise SpecError(f"sink_letter {given!r} is not a letter of the formula", key="spec.sink_letter",
                            fix=f"use one of {list(names)} (the valuations of the atoms that occur)")
        return names.index(str(given))
    if frozenset() in letters.valuations:
        return letters.valuations.index(frozenset())
    raise SpecError("no output lies outside every atom, so the outside of the region (the absorbing "
                    "sink state) has no letter of its own", key="spec.sink_letter",
                    fix=f"bound the atoms, or set spec.sink_letter to one of {list(names)}")


__all__ = [
    "Formula", "Const", "Atom", "Not", "And", "Or", "Implies", "Iff", "Next", "WeakNext", "Eventually",
    "Always", "Until", "Release", "KEYWORDS", "parse", "atoms_of", "nnf", "translate",
    "valuation_name", "merge_boxes", "Letters", "letters_of_atoms", "parse_atoms", "spec_from_formula",
]
