"""LTLf formulas over output regions: syntax, semantics of the translation, letters, errors."""

from __future__ import annotations

import importlib.util
import itertools
import math
import re
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltlf_reference import accepts, holds
from repro.errors import SpecError
from repro.framework.build import spec_from_config
from repro.spec.automata import DFA, Interval, Region
from repro.spec.dfa_ops import (
    dfa_record,
    equivalence,
    extension_violations,
    is_minimal,
    minimise,
    refinement,
    region_text,
    to_dot,
)
from repro.spec.ltlf import (
    Always,
    And,
    Atom,
    Const,
    Eventually,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Release,
    Until,
    WeakNext,
    letters_of_atoms,
    merge_boxes,
    nnf,
    parse,
    parse_atoms,
    translate,
)

ATOMS = ("a", "b", "c")
VALUATIONS = [frozenset(s) for r in range(4) for s in itertools.combinations(ATOMS, r)]


# ---------------------------------------------------------------------------
# random formulas (depth ≤ 4) and words
# ---------------------------------------------------------------------------

LEAVES = st.sampled_from([Atom("a"), Atom("b"), Atom("c"), Const(True), Const(False)])
BOUND = st.tuples(st.integers(0, 3), st.integers(0, 3)).map(sorted)


def formulas(depth: int = 4):
    """Formulas of depth at most ``depth`` over the atoms a, b, c, with every operator."""
    if depth == 0:
        return LEAVES
    sub = formulas(depth - 1)
    unary = st.one_of(sub.map(Not), sub.map(Next), sub.map(WeakNext), sub.map(Eventually), sub.map(Always),
                      st.builds(lambda f, b: Eventually(f, *b), sub, BOUND),
                      st.builds(lambda f, b: Always(f, *b), sub, BOUND))
    binary = st.builds(lambda op, l, r: op(l, r), st.sampled_from([And, Or, Implies, Iff, Until, Release]),
                       sub, sub)
    return st.one_of(LEAVES, unary, binary)


ALPHABETS = st.lists(st.sampled_from(VALUATIONS), min_size=1, max_size=8, unique=True)


@settings(max_examples=300, deadline=None)
@given(formula=formulas(4), alphabet=ALPHABETS, data=st.data())
def test_dfa_verdict_equals_the_ltlf_semantics(formula, alphabet, data):
    """For random formulas and words, the minimal DFA accepts exactly the models."""
    dfa = translate(formula, alphabet)
    assert dfa.delta.shape == (dfa.n_states, len(alphabet))           # complete
    assert dfa.delta.min() >= 0 and dfa.delta.max() < dfa.n_states
    words = data.draw(st.lists(st.lists(st.integers(0, len(alphabet) - 1), min_size=1, max_size=9),
                               min_size=1, max_size=12))
    for word in words:
        trace = [alphabet[a] for a in word]
        assert accepts(dfa, word) == holds(formula, trace), (str(formula), [sorted(s) for s in trace])


@settings(max_examples=100, deadline=None)
@given(formula=formulas(4), alphabet=ALPHABETS)
def test_dfa_is_minimal_by_an_independent_implementation(formula, alphabet):
    """automata-lib's minimisation finds no smaller DFA (and its reachable part is all of ours)."""
    adfa = pytest.importorskip("automata.fa.dfa")
    dfa = translate(formula, alphabet)
    letters = [str(i) for i in range(len(alphabet))]
    theirs = adfa.DFA(states=set(range(dfa.n_states)), input_symbols=set(letters),
                      transitions={q: {a: int(dfa.delta[q, i]) for i, a in enumerate(letters)}
                                   for q in range(dfa.n_states)},
                      initial_state=dfa.initial, final_states=set(dfa.accepting))
    assert len(theirs.minify().states) == dfa.n_states


@settings(max_examples=200, deadline=None)
@given(formula=formulas(4))
def test_printed_formulas_parse_back(formula):
    assert parse(str(formula)) == formula


@settings(max_examples=100, deadline=None)
@given(formula=formulas(3), data=st.data())
def test_negation_normal_form_keeps_the_semantics(formula, data):
    word = data.draw(st.lists(st.sampled_from(VALUATIONS), min_size=1, max_size=7))
    for f in (formula, Not(formula)):
        assert holds(nnf(f), word) == holds(f, word)


# ---------------------------------------------------------------------------
# syntax
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("text,tree", [
    ("a | b & c", Or(Atom("a"), And(Atom("b"), Atom("c")))),
    ("a -> b -> c", Implies(Atom("a"), Implies(Atom("b"), Atom("c")))),
    ("a <-> b <-> c", Iff(Iff(Atom("a"), Atom("b")), Atom("c"))),
    ("a -> b <-> c", Iff(Implies(Atom("a"), Atom("b")), Atom("c"))),
    ("a U b U c", Until(Atom("a"), Until(Atom("b"), Atom("c")))),
    ("a U b R c", Until(Atom("a"), Release(Atom("b"), Atom("c")))),
    ("!a U b", Until(Not(Atom("a")), Atom("b"))),
    ("F a & b", And(Eventually(Atom("a")), Atom("b"))),
    ("X X a | N b", Or(Next(Next(Atom("a"))), WeakNext(Atom("b")))),
    ("a & b U c", And(Atom("a"), Until(Atom("b"), Atom("c")))),
    ("F[2, 5] a", Eventually(Atom("a"), 2, 5)),
    ("G[0,0](a|b)", Always(Or(Atom("a"), Atom("b")), 0, 0)),
    ("!(true & false)", Not(And(Const(True), Const(False)))),
    ("Fa", Atom("Fa")),                                 # an identifier, not F a
])
def test_precedence_and_associativity(text, tree):
    assert parse(text) == tree


@pytest.mark.parametrize("text,column", [("safe U )goal", 8), ("a & & b", 5), ("a b", 3), ("(a", 3),
                                         ("a $ b", 3), ("F[1, x] a", 6), ("safe U", 7)])
def test_parse_errors_name_the_column(text, column):
    with pytest.raises(SpecError, match=f"at column {column}") as err:
        parse(text)
    assert err.value.key == "spec.formula"


def test_unknown_atoms_and_empty_bounds_are_refused():
    with pytest.raises(SpecError, match=r"unknown atom 'gaol' at column 8") as err:
        parse("safe U gaol", atoms=["safe", "goal"])
    assert "goal" in err.value.fix
    with pytest.raises(SpecError, match=r"bound \[3,1\]"):
        parse("F[3,1] a")
    with pytest.raises(SpecError, match="empty"):
        parse("  ")


# ---------------------------------------------------------------------------
# letters from the atoms: exact geometry
# ---------------------------------------------------------------------------

def _grid_points(regions, q):
    """Every breakpoint, the midpoints between them and points beyond them, on each axis."""
    axes = []
    for k in range(q):
        b = sorted({v for r in regions for v in (r.sides[k].lo, r.sides[k].hi) if math.isfinite(v)})
        mids = [(x + y) / 2 for x, y in zip(b[:-1], b[1:])]
        axes.append(sorted(set(b + mids + [b[0] - 1, b[-1] + 1])))
    return np.array(list(itertools.product(*axes)))


@pytest.mark.parametrize("q,atoms", [
    (1, {"core": "[-0.1, 0.1]", "near": "[-0.45, 0.45]", "safe": "[-0.8, 0.8]"}),
    (1, {"a": "[0, 1)", "b": "(1, 2]", "c": ["[5, 6]", "(-inf, -3]"]}),
    (2, {"a": "[0, 1] x [0, 1]", "b": "[0.5, 2] x (0.5, 2]", "c": "(-1, 3) x [1, 1]"}),
])
def test_letters_are_the_occurring_valuations(q, atoms):
    parsed = parse_atoms(atoms, q)
    letters = letters_of_atoms(parsed, q)
    assert len(set(letters.valuations)) == len(letters.valuations)
    pts = _grid_points([r for rs in parsed.values() for r in rs], q)
    seen = set()
    for y in pts:
        truth = frozenset(a for a, rs in parsed.items() if any(bool(r.contains(y)) for r in rs))
        holders = [v for v, rs in zip(letters.valuations, letters.regions) if any(bool(r.contains(y)) for r in rs)]
        assert holders == [truth], (y, truth, holders)
        seen.add(truth)
    assert seen == set(letters.valuations)          # every letter occurs (and only those)


def test_letters_of_psi3_read_like_the_hand_written_labels():
    letters = letters_of_atoms(parse_atoms({"core": "[-0.1, 0.1]", "near": "[-0.45, 0.45]",
                                            "safe": "[-0.8, 0.8]"}, 1), 1)
    text = {n: [region_text(r) for r in rs] for n, rs in zip(letters.names, letters.regions)}
    assert text == {"{core,near,safe}": ["[-0.1, 0.1]"],
                    "{near,safe}": ["[-0.45, -0.1)", "(0.1, 0.45]"],
                    "{safe}": ["[-0.8, -0.45)", "(0.45, 0.8]"],
                    "{}": ["(-inf, -0.8)", "(0.8, inf)"]}


def test_merging_boxes_keeps_the_union():
    sq = [Region((Interval(0, 1), Interval(0, 1))), Region((Interval(1, 2, False, True), Interval(0, 1))),
          Region((Interval(0, 2), Interval(1, 3, False, False)))]
    merged = merge_boxes(sq)
    assert merged == (Region((Interval(0, 2), Interval(0, 3, True, False))),)
    gap = [Region((Interval(0, 1, True, False),)), Region((Interval(1, 2, False, True),))]
    assert merge_boxes(gap) == tuple(gap)           # 1 itself is missing: no merge


# ---------------------------------------------------------------------------
# specs from formulas
# ---------------------------------------------------------------------------

def _spec(formula, problem="satisfaction", atoms=None, q=1, **extra):
    cfg = dict(name="t", problem=problem, horizon=10, formula=formula,
               atoms=atoms if atoms is not None else {"goal": "[-0.3, 0.3]", "safe": "[-0.8, 0.8]"}, **extra)
    return spec_from_config(cfg, output_dim=q)


def test_reach_avoid_spec_of_the_issue():
    spec = _spec("safe U goal")
    assert spec.dfa.n_states == 3 and spec.formula == "safe U goal"
    assert spec.labelling.letters == ("{goal,safe}", "{safe}", "{}")
    assert spec.labelling.letters[spec.sink_letter] == "{}"
    y = np.array([0.0, 0.5, -0.8, 0.81, 5.0])
    assert [spec.labelling.letters[i] for i in spec.labelling.label(y)] == \
        ["{goal,safe}", "{safe}", "{safe}", "{}", "{}"]
    assert is_minimal(spec.dfa) and not extension_violations(spec.dfa)
    # Q'_eps on the formula's letters: around 0.3 ± 0.1 both {goal,safe} and {safe} are possible
    mask = spec.neighbourhood(np.array([[0.3]]), 0.1)[0]
    assert np.flatnonzero(mask[spec.dfa.initial]).tolist() == sorted(
        {int(spec.dfa.delta[0, 0]), int(spec.dfa.delta[0, 1])})


def test_omegaconf_blocks_are_read_like_plain_ones():
    from omegaconf import OmegaConf

    cfg = dict(name="t", problem="satisfaction", horizon=4, formula="F goal",
               atoms={"goal": ["[-0.3, -0.1]", "[0.1, 0.3]"]})
    spec = spec_from_config(OmegaConf.create(cfg), output_dim=1)
    assert spec.dfa.n_states == 2
    assert [region_text(r) for r in spec.labelling.regions[0]] == ["[-0.3, -0.1]", "[0.1, 0.3]"]


def test_boxes_for_two_outputs():
    spec = _spec("!obstacle U target", atoms={"target": "[1, 2] x [1, 2]", "obstacle": "[0, 0.5] x [-1, 3]"},
                 q=2)
    assert spec.labelling.q == 2 and spec.dfa.n_states == 3
    lab = spec.labelling
    names = [lab.letters[i] for i in lab.label(np.array([[1.5, 1.5], [0.25, 0.0], [5.0, 5.0]]))]
    assert names == ["{target}", "{obstacle}", "{}"]


def test_violation_uses_the_negated_formula():
    spec = _spec("G safe", problem="violation", atoms={"safe": "[-0.8, 0.8]"})
    assert spec.dfa.n_states == 2 and spec.labelling.letters == ("{safe}", "{}")
    words = {"{safe}": 0, "{}": 1}
    assert not accepts(spec.dfa, [words["{safe}"]] * 5)
    assert accepts(spec.dfa, [words["{safe}"], words["{}"], words["{safe}"]])   # a bad prefix, for good


@pytest.mark.parametrize("formula,problem,key,fits", [
    ("G safe", "satisfaction", "spec.problem", "fits problem: violation"),
    ("F goal", "violation", "spec.problem", "fits problem: satisfaction"),
    ("F G goal", "satisfaction", "spec.formula", "neither co-safe nor safe"),
    ("X X N false", "satisfaction", "spec.formula", "neither"),
])
def test_languages_not_closed_under_extension_are_refused(formula, problem, key, fits):
    with pytest.raises(SpecError, match="not closed under extension") as err:
        _spec(formula, problem)
    assert err.value.key == key and fits in err.value.fix


@pytest.mark.parametrize("formula,problem,what", [
    ("goal & !safe", "satisfaction", "unsatisfiable"),        # goal lies inside safe
    ("F (goal & !safe)", "violation", "unsatisfiable"),
    ("safe | !safe", "satisfaction", "valid"),
    ("G (goal -> safe)", "violation", "valid"),
])
def test_unsatisfiable_or_valid_formulas_are_refused(formula, problem, what):
    with pytest.raises(SpecError, match=f"is {what}") as err:
        _spec(formula, problem)
    assert err.value.key == "spec.formula"


@pytest.mark.parametrize("atoms,key,match", [
    ({"goal": "[0.5, 0.1]"}, "spec.atoms.goal", "empty"),
    ({"goal": "[0, 1] x [0, 1]"}, "spec.atoms.goal", "has 2 side"),
    ({"X": "[0, 1]", "goal": "[0, 1]"}, "spec.atoms.X", "cannot name an atom"),
    ({"goal": []}, "spec.atoms.goal", "no region"),
    ({}, "spec.atoms", "needs atoms"),
])
def test_bad_atoms_are_refused(atoms, key, match):
    with pytest.raises(SpecError, match=match) as err:
        _spec("F goal", atoms=atoms)
    assert err.value.key == key


def test_formula_and_explicit_dfa_do_not_mix():
    with pytest.raises(SpecError, match="also gives") as err:
        _spec("F goal", labels={"p1": "[0, 1]", "p2": "else"})
    assert err.value.key == "spec.formula"


def test_the_outside_needs_a_letter():
    with pytest.raises(SpecError, match="outside every atom") as err:
        _spec("F goal", atoms={"goal": "[0, 1]", "rest": ["(-inf, 0)", "(1, inf)"]})
    assert err.value.key == "spec.sink_letter"
    spec = _spec("F goal", atoms={"goal": "[0, 1]", "rest": ["(-inf, 0)", "(1, inf)"]}, sink_letter="{rest}")
    assert spec.labelling.letters[spec.sink_letter] == "{rest}"
    with pytest.warns(FutureWarning, match="Spec.phi_letter is deprecated"):
        assert spec.phi_letter == spec.sink_letter                  # the deprecated name, for one release
    with pytest.warns(FutureWarning, match="spec.phi_letter is deprecated"):
        old = _spec("F goal", atoms={"goal": "[0, 1]", "rest": ["(-inf, 0)", "(1, inf)"]}, phi_letter="{rest}")
    assert old.sink_letter == spec.sink_letter
    with pytest.raises(SpecError, match="not a letter"):
        _spec("F goal", sink_letter="{nope}")


# ---------------------------------------------------------------------------
# DFA operations
# ---------------------------------------------------------------------------

def test_minimise_merges_equal_residuals_and_drops_unreachable_states():
    # q0 -a-> q1, q0 -b-> q2; q1 and q2 both accept everything; q3 unreachable
    dfa = DFA(("q0", "q1", "q2", "q3"), 0, ("a", "b"), np.array([[1, 2], [1, 1], [2, 2], [0, 3]]),
              frozenset({1, 2}))
    m = minimise(dfa)
    assert m.n_states == 2 and m.delta.tolist() == [[1, 1], [1, 1]] and m.accepting == {1}


@settings(max_examples=50, deadline=None)
@given(formula=formulas(3), seed=st.integers(0, 2**16))
def test_minimise_is_canonical_under_renumbering(formula, seed):
    dfa = translate(formula, VALUATIONS)
    perm = np.random.default_rng(seed).permutation(dfa.n_states)
    inv = np.argsort(perm)
    shuffled = DFA(dfa.states, int(perm[dfa.initial]), dfa.letters, perm[dfa.delta[inv]],
                   frozenset(int(perm[q]) for q in dfa.accepting))
    again = minimise(shuffled)
    assert np.array_equal(again.delta, dfa.delta) and again.accepting == dfa.accepting


def test_equivalence_finds_a_shortest_counterexample():
    atoms = {"core": "[-0.1, 0.1]", "near": "[-0.45, 0.45]", "safe": "[-0.8, 0.8]"}
    three = _spec("safe U ((core & X near) | (near & X near & X X near))", atoms=atoms)
    four = _spec("safe U ((core & X near) | (near & X near & X X near & X X X near))", atoms=atoms)
    res = equivalence(three, four)
    assert not res.equivalent
    assert [a for a, _ in res.counterexample] == ["{near,safe}"] * 3     # 3 steps near: only one accepts
    assert equivalence(four, four).equivalent


def test_refinement_is_the_common_partition():
    a = _spec("safe U goal").labelling
    b = spec_from_config(dict(name="h", problem="satisfaction", horizon=3, states=["q0"], initial="q0",
                              accepting=[], labels={"lo": "(-inf, 0)", "hi": "[0, inf)"},
                              transitions={"q0": "q0"})).labelling
    pairs = {(a.letters[i], b.letters[j]) for i, j in refinement(a, b)}
    assert pairs == {(x, y) for x in a.letters for y in b.letters}


def test_dot_text():
    rec = dfa_record(_spec("safe U goal"))
    dot = to_dot(rec)
    assert dot.startswith('digraph "dfa" {') and '"q1" [shape=doublecircle]' in dot
    assert re.search(r'"q0" -> "q0" \[label="\{safe\}"\]', dot)
    assert rec["minimal"] and rec["formula"] == "safe U goal" and rec["accepts"] == "good prefixes"


# ---------------------------------------------------------------------------
# optional: ltlf2dfa (needs the MONA binary)
# ---------------------------------------------------------------------------

def _ltlf2dfa_text(f) -> str:
    """Our syntax tree in ltlf2dfa's syntax (no bounded operators; N is WX)."""
    match f:
        case Const(v):
            return "true" if v else "false"
        case Atom(name):
            return name
        case Not(g):
            return f"!({_ltlf2dfa_text(g)})"
        case Next(g):
            return f"X({_ltlf2dfa_text(g)})"
        case WeakNext(g):
            return f"WX({_ltlf2dfa_text(g)})"
        case Eventually(g):
            return f"F({_ltlf2dfa_text(g)})"
        case Always(g):
            return f"G({_ltlf2dfa_text(g)})"
    ops = {And: "&", Or: "|", Implies: "->", Iff: "<->", Until: "U", Release: "R"}
    return f"(({_ltlf2dfa_text(f.left)}) {ops[type(f)]} ({_ltlf2dfa_text(f.right)}))"


def _mona_dfa(dot: str, alphabet):
    """The DFA of ltlf2dfa's DOT output over our valuations (guards are DNFs of literals, like
    ``(a & ~b) | (b & ~a)``)."""
    accepting = set(re.search(r"node \[shape = doublecircle\];([^\n]*)", dot).group(1).replace(";", " ").split())
    edges = re.findall(r"^\s*(\d+) -> (\d+) \[label=\"([^\"]*)\"\];", dot, flags=re.M)

    def guard(text, letter):
        text = text.replace("(", "").replace(")", "")
        return any(all((lit[1:] not in letter) if lit.startswith("~") else (lit == "true" or lit in letter)
                       for lit in (t.strip() for t in conj.split("&"))) for conj in text.split("|"))

    states = sorted({int(s) for e in edges for s in e[:2]})
    table = {}
    for s in states:
        for i, letter in enumerate(alphabet):
            targets = {int(d) for src, d, g in edges if int(src) == s and guard(g, letter)}
            assert len(targets) == 1, (s, letter, targets)
            table[s, i] = targets.pop()
    return table, {int(s) for s in accepting}


NO_BOUNDS = st.deferred(lambda: formulas(3).filter(lambda f: "[" not in str(f) and any(a in str(f) for a in ATOMS)))


@pytest.mark.skipif(shutil.which("mona") is None, reason="MONA is not on PATH (ltlf2dfa needs it)")
@pytest.mark.skipif(importlib.util.find_spec("ltlf2dfa") is None, reason="ltlf2dfa is not installed")
@settings(max_examples=40, deadline=None)
@given(formula=NO_BOUNDS)
def test_agrees_with_ltlf2dfa(formula):
    """Our minimal DFA and MONA's (through ltlf2dfa) accept the same non-empty traces."""
    import ltlf2dfa.parser.ltlf as l2d
    atoms = sorted({a for a in ATOMS if re.search(rf"\b{a}\b", str(formula))})
    alphabet = [frozenset(s) for r in range(len(atoms) + 1) for s in itertools.combinations(atoms, r)]
    ours = translate(formula, alphabet)
    table, acc = _mona_dfa(l2d.LTLfParser()(_ltlf2dfa_text(formula)).to_dfa(), alphabet)
    # product over non-empty words (MONA's DFA also decides the empty trace)
    start = (ours.initial, 1)
    seen, todo = set(), [start]
    while todo:
        p, r = todo.pop()
        for i in range(len(alphabet)):
            nxt = (int(ours.delta[p, i]), table[r, i])
            if nxt not in seen:
                seen.add(nxt)
                assert (nxt[0] in ours.accepting) == (nxt[1] in acc), str(formula)
                todo.append(nxt)
