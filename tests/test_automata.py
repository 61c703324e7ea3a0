"""DFA validation, labelling partitions and the exact neighbourhoods Q'_ε."""

import numpy as np
import pytest

from repro.errors import SpecError
from repro.spec.automata import Interval, Labelling, Spec

PSI3 = dict(
    name="psi3", problem="satisfaction", horizon=40, states=["q0", "q1", "q2", "q3", "q4", "q5"],
    initial="q0", accepting=["q4"],
    labels={"p1": "[-0.1, 0.1]", "p2": ["[-0.45, -0.1)", "(0.1, 0.45]"],
            "p3": ["[-0.8, -0.45)", "(0.45, 0.8]"], "p4": "else"},
    sink_letter="p4",
    transitions={"q0": {"p1": "q3", "p2": "q1", "p3": "q0", "p4": "q5"},
                 "q1": {"p1": "q3", "p2": "q2", "p3": "q0", "p4": "q5"},
                 "q2": {"p1": "q3", "p2": "q3", "p3": "q0", "p4": "q5"},
                 "q3": {"p1": "q4", "p2": "q4", "p3": "q0", "p4": "q5"},
                 "q4": "q4", "q5": "q5"})


def test_interval_parsing_and_ends():
    iv = Interval.parse("(0.1, 0.45]")
    assert (iv.lo, iv.hi, iv.lo_closed, iv.hi_closed) == (0.1, 0.45, False, True)
    assert iv.contains(np.array([0.1, 0.45, 0.2])).tolist() == [False, True, True]
    assert Interval.parse("(-inf, 2)").contains(np.array([-1e9, 2.0])).tolist() == [True, False]
    with pytest.raises(SpecError, match="cannot read interval"):
        Interval.parse("0.1 .. 0.2")


def test_labelling_partitions_exactly():
    spec = Spec.from_config(PSI3)
    lab = spec.labelling
    y = np.array([-0.8, -0.45, -0.1, 0.0, 0.1, 0.45, 0.8, 0.80001, -5.0])
    names = [lab.letters[i] for i in lab.label(y)]
    assert names == ["p3", "p2", "p1", "p1", "p1", "p2", "p3", "p4", "p4"]


def test_overlapping_or_missing_labels_are_refused():
    with pytest.raises(SpecError, match="overlap"):
        Labelling.from_config({"a": "[0, 1]", "b": "[1, 2]", "c": "else"})
    with pytest.raises(SpecError, match="no letter labels"):
        Labelling.from_config({"a": "(-inf, 0)", "b": "(0, inf)"})
    # open/closed ends make it a partition
    lab = Labelling.from_config({"a": "(-inf, 0)", "b": "[0, inf)"})
    assert lab.label(np.array([0.0]))[0] == 1


def test_boxes_in_two_dimensions():
    lab = Labelling.from_config({"in": [["[0, 1]", "[0, 1]"]], "out": "else"}, q=2)
    assert lab.label(np.array([[0.5, 0.5], [1.5, 0.5], [1.0, 1.0]])).tolist() == [0, 1, 0]
    assert lab.letters_near(np.array([1.3, 1.4]), 0.5).tolist() == [True, True]   # dist 0.5: tie, closed box
    assert lab.letters_near(np.array([1.3, 1.41]), 0.5).tolist() == [False, True]
    with pytest.raises(SpecError, match="overlap"):
        Labelling.from_config({"a": [["[0, 1]", "[0, 1]"]], "b": [["[0.5, 2]", "[0.5, 2]"]], "c": "else"}, q=2)


def test_dfa_must_be_total_and_deterministic():
    cfg = dict(PSI3)
    cfg["transitions"] = dict(PSI3["transitions"], q1={"p1": "q3", "p2": "q2"})
    with pytest.raises(SpecError, match="not total"):
        Spec.from_config(cfg)
    cfg["transitions"] = dict(PSI3["transitions"], q1={"p1": ["q3", "q2"], "*": "q0"})
    with pytest.raises(SpecError, match="not deterministic"):
        Spec.from_config(cfg)
    cfg["transitions"] = dict(PSI3["transitions"], q1={"p9": "q3", "*": "q0"})
    with pytest.raises(SpecError, match="unknown letter"):
        Spec.from_config(cfg)
    with pytest.raises(SpecError, match="unknown state"):
        Spec.from_config(dict(PSI3, accepting=["q9"]))


def test_dead_states_and_reachability():
    dfa = Spec.from_config(PSI3).dfa
    assert dfa.can_reach_accepting().tolist() == [True, True, True, True, True, False]


def brute_neighbourhood(lab: Labelling, y: float, eps: float) -> set[int]:
    """Letters met by the exact interval [y − ε, y + ε] of the floats y and ε, from its endpoints,
    the letter ends inside it and the midpoints between them, each labelled in rational arithmetic."""
    from fractions import Fraction

    lo, hi = Fraction(y) - Fraction(eps), Fraction(y) + Fraction(eps)
    cuts = {Fraction(v) for rs in lab.regions for r in rs for s in r.sides for v in (s.lo, s.hi)
            if np.isfinite(v) and lo <= Fraction(v) <= hi}
    grid = sorted({lo, hi} | cuts)
    pts = grid + [(a + b) / 2 for a, b in zip(grid[:-1], grid[1:])]

    def holds(side, t) -> bool:
        above = (not np.isfinite(side.lo)) or (t >= Fraction(side.lo) if side.lo_closed else t > Fraction(side.lo))
        below = (not np.isfinite(side.hi)) or (t <= Fraction(side.hi) if side.hi_closed else t < Fraction(side.hi))
        return above and below

    return {a for t in pts for a, rs in enumerate(lab.regions) if any(holds(r.sides[0], t) for r in rs)}


def test_neighbourhood_is_exact_interval_geometry():
    spec = Spec.from_config(PSI3)
    lab = spec.labelling
    rng = np.random.default_rng(1)
    ys = np.concatenate([rng.uniform(-1.2, 1.2, 300), [0.0, 0.45 - 0.2911, 0.1 + 0.05, -0.8 - 0.05]])
    for y in ys:
        for eps in (0.0, 0.05, 0.2911):
            got = set(np.flatnonzero(lab.letters_near(np.array([y]), eps)).tolist())
            assert got == brute_neighbourhood(lab, float(y), eps), (y, eps)


def test_neighbourhood_ties_respect_open_ends():
    lab = Labelling.from_config({"a": "[0, 1]", "b": "(1, 2]", "c": "else"})
    assert lab.letters_near(np.array([0.6]), 0.4).tolist() == [True, False, False]  # reaches 1, b is open at 1
    assert lab.letters_near(np.array([0.6]), 0.40001).tolist() == [True, True, False]
    assert lab.letters_near(np.array([0.6]), 0.6).tolist() == [True, True, False]   # reaches 0, c is open at 0
    mask = Spec.from_config(dict(PSI3)).neighbourhood(np.array([[0.0], [0.6]]), 0.2)
    assert mask.shape == (2, 6, 6)
    # from q0 at y = 0 ± 0.2: letters p1, p2 → {q3, q1}
    assert np.flatnonzero(mask[0, 0]).tolist() == [1, 3]


def test_box_syntax_is_unambiguous():
    """A box is one string with ' x '; a flat list is always a union; the dimension comes from C."""
    lab = Labelling.from_config({"in": "[0, 1] x [0, 1]", "out": "else"}, q=2)
    assert lab.label(np.array([[0.5, 0.5], [1.5, 0.5], [1.0, 1.0]])).tolist() == [0, 1, 0]
    same = Labelling.from_config({"in": "[0, 1] × [0, 1]", "out": "else"}, q=2)
    assert same.regions == lab.regions
    # two boxes in a list: their union
    two = Labelling.from_config({"in": ["[0, 1] x [0, 1]", "[2, 3] x (0, 1)"], "out": "else"}, q=2)
    assert two.label(np.array([[2.5, 0.5], [2.5, 1.0], [1.5, 0.5]])).tolist() == [0, 1, 1]
    # a flat list of intervals with a 2-D output is a union of 1-D regions: refused, with the hint
    with pytest.raises(SpecError, match=r"has 1 side\(s\) but the output y = C x has 2.*x \[c, d\]"):
        Labelling.from_config({"in": ["[19.5, 20.5]", "[19.5, 20.5]"], "out": "else"}, q=2)
    # a box for a scalar output
    with pytest.raises(SpecError, match="has 2 side"):
        Labelling.from_config({"in": "[0, 1] x [0, 1]", "out": "else"}, q=1)


def test_spec_takes_its_output_dimension_from_the_model():
    cfg = dict(name="box", problem="satisfaction", horizon=3, states=["q0", "q1"], initial="q0",
               accepting=["q1"], labels={"goal": "[0, 1] x [0, 1]", "other": "else"},
               transitions={"q0": {"goal": "q1", "other": "q0"}, "q1": "q1"})
    assert Spec.from_config(cfg, output_dim=2).labelling.q == 2
    with pytest.raises(SpecError, match="has 2 side"):
        Spec.from_config(cfg, output_dim=1)
    with pytest.raises(SpecError, match="output_dim"):
        Spec.from_config(dict(cfg, output_dim=3), output_dim=2)


@pytest.mark.parametrize("text,match", [("[nan, 0.1]", "NaN"), ("[0.1, -0.1]", "empty"),
                                        ("(0.2, 0.2]", "empty"), ("[0.1, abc]", "not a number")])
def test_empty_or_nan_intervals_are_refused(text, match):
    with pytest.raises(SpecError, match=match) as err:
        Labelling.from_config({"a": text, "b": "else"})
    assert err.value.key == "spec.labels.a"


def test_gaps_absorbed_by_else_are_named():
    lab = Labelling.from_config({"a": "[0, 0.5]", "b": "[0.6, 1]", "c": "else"})
    assert lab.gaps(np.array([-2.0]), np.array([2.0])) == ["(0.5, 0.6)"]
    assert lab.gaps(np.array([0.7]), np.array([2.0])) == []          # the gap is outside the outputs
    tight = Labelling.from_config({"a": "[0, 0.5]", "b": "(0.5, 1]", "c": "else"})
    assert tight.gaps(np.array([-2.0]), np.array([2.0])) == []
    point = Labelling.from_config({"a": "[0, 0.5)", "b": "(0.5, 1]", "c": "else"})
    assert point.gaps(np.array([-2.0]), np.array([2.0])) == ["[0.5, 0.5]"]
