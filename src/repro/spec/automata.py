"""Deterministic finite automata, labelling functions and the neighbourhoods Q'_ε.

A specification is a total, deterministic DFA (Q, q0, Π, τ, F) and a labelling
function L : Y → Π whose letters are unions of boxes (intervals for a scalar
output) with open or closed ends.  One letter may be ``else``: the complement
of all the others.  Everything here is exact interval geometry, never sampling.

Region syntax in configs (one grammar, no guessing from the output dimension):

* an interval: ``"[-0.7, 0.7]"``, ``"(0.1, 0.45]"``, ``"(-inf, -2)"``;
* a box in R^q: the product of q intervals joined by ``x`` (or ``×``):
  ``"[19.5, 20.5] x [19.5, 20.5]"``;
* a letter's set: one region, a *list* of regions (their union), or ``else``
  (the complement of all other letters).

Every region must have as many sides as the output y = C x has coordinates;
the dimension comes from the model's C, never from the shape of the YAML.
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping, Sequence

import numpy as np

from repro.base.immutable import frozen_array
from repro.base.schemas import SpecSchema
from repro.errors import SpecError

_INTERVAL = re.compile(r"^\s*([\[\(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\]\)])\s*$")
#: The product sign between the sides of a box: `x` or `×` between a closing and an opening bracket.
_PRODUCT = re.compile(r"(?<=[\]\)])\s*[x×]\s*(?=[\[\(])")


@dataclass(frozen=True)
class Interval:
    """An interval of the real line with open or closed ends."""

    lo: float
    hi: float
    lo_closed: bool = True
    hi_closed: bool = True

    def __post_init__(self) -> None:
        if math.isinf(self.lo):
            object.__setattr__(self, "lo_closed", False)
        if math.isinf(self.hi):
            object.__setattr__(self, "hi_closed", False)

    @classmethod
    def parse(cls, text: str, key: str = "spec.labels") -> "Interval":
        """Parse ``"[a, b)"``-style text; NaN ends and empty intervals are refused."""
        m = _INTERVAL.match(str(text))
        fix = "write intervals like \"[-0.7, 0.7]\" or \"(0.1, 0.45]\""
        if not m:
            raise SpecError(f"cannot read interval {text!r}", key=key, fix=fix)
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise SpecError(f"interval {text!r} has an end that is not a number", key=key,
                            fix=fix) from None
        if math.isnan(lo) or math.isnan(hi):
            raise SpecError(f"interval {text!r} has a NaN end", key=key, fix=fix)
        iv = cls(lo, hi, m.group(1) == "[", m.group(4) == "]")
        if iv.empty:
            raise SpecError(f"interval {text!r} is empty, so its letter would label nothing",
                            key=key, fix="give the lower end first, with lo < hi (or [a, a] for a point)")
        return iv

    @property
    def empty(self) -> bool:
        """True when the interval holds no point."""
        return self.lo > self.hi or (self.lo == self.hi and not (self.lo_closed and self.hi_closed))

    def contains(self, y: np.ndarray) -> np.ndarray:
        """Elementwise membership."""
        y = np.asarray(y, dtype=float)
        above = (y >= self.lo) if self.lo_closed else (y > self.lo)
        below = (y <= self.hi) if self.hi_closed else (y < self.hi)
        return above & below

    def meets_ball(self, c: float, r: float) -> bool:
        """Whether the interval meets the closed interval [c − r, c + r], decided exactly.

        c ± r are compared in rational arithmetic (a rounded c + r could fall below an end the
        exact one reaches, and drop a letter from Q'_ε: an unsound neighbourhood).
        """
        if self.empty:
            return False
        cq, rq = Fraction(float(c)), Fraction(float(r))
        if not math.isinf(self.lo):
            lo = Fraction(self.lo)
            if cq + rq < lo or (cq + rq == lo and not self.lo_closed):
                return False
        if not math.isinf(self.hi):
            hi = Fraction(self.hi)
            if cq - rq > hi or (cq - rq == hi and not self.hi_closed):
                return False
        return True

    def __str__(self) -> str:
        return f"{'[' if self.lo_closed else '('}{self.lo:g}, {self.hi:g}{']' if self.hi_closed else ')'}"


@dataclass(frozen=True)
class Region:
    """A box in R^q, the product of q intervals."""

    sides: tuple[Interval, ...]

    @property
    def empty(self) -> bool:
        """True when some side is empty."""
        return any(s.empty for s in self.sides)

    def contains(self, y: np.ndarray) -> np.ndarray:
        """Membership of points (last axis = output coordinates)."""
        y = np.atleast_1d(np.asarray(y, dtype=float))
        ok = np.ones(y.shape[:-1], dtype=bool)
        for k, side in enumerate(self.sides):
            ok &= side.contains(y[..., k])
        return ok

    def meets_ball(self, c: np.ndarray, r: float) -> bool:
        """Whether the box meets the closed Euclidean ball of radius r around c.

        The closest point of the box's closure is the clamp of c; the ball meets
        the box iff that distance is below r, or equals r and the closest point
        belongs to the box (open ends matter only on such ties).
        """
        if self.empty:
            return False
        c = np.atleast_1d(np.asarray(c, dtype=float))
        if len(self.sides) == 1:
            return self.sides[0].meets_ball(float(c[0]), r)
        lo = np.array([s.lo for s in self.sides])
        hi = np.array([s.hi for s in self.sides])
        closest = np.clip(c, lo, hi)             # exact: a clamp moves no bits
        dist2 = sum((Fraction(float(a)) - Fraction(float(b))) ** 2 for a, b in zip(c, closest))
        r2 = Fraction(float(r)) ** 2
        if dist2 < r2:                           # decided exactly, as for an interval
            return True
        return dist2 == r2 and bool(self.contains(closest))

    @classmethod
    def parse(cls, item, q: int, key: str = "spec.labels") -> "Region":
        """From ``"[a, b]"`` (q = 1) or ``"[a, b] x [c, d]"`` (a box), or a list of q interval strings.

        A nested list of q strings (``[["[a, b]", "[c, d]"]]`` in a letter's list) is the
        older spelling of a box and stays accepted; a flat list is always a union.
        """
        if isinstance(item, str):
            parts = [t for t in _PRODUCT.split(item)]
            sides = tuple(Interval.parse(t, key) for t in parts)
        elif isinstance(item, (list, tuple)) and item and all(isinstance(t, str) for t in item):
            sides = tuple(Interval.parse(t, key) for t in item)
        else:
            raise SpecError(f"cannot read the region {item!r}", key=key,
                            fix="write a region as an interval string like \"[-0.7, 0.7]\" or a box "
                                "\"[a, b] x [c, d]\" (quote it on the command line)")
        if len(sides) != q:
            hint = (" A list of intervals is a union; write a box as \"[a, b] x [c, d]\"."
                    if q > 1 and len(sides) == 1 else "")
            raise SpecError(f"region {item!r} has {len(sides)} side(s) but the output y = C x has {q} "
                            f"coordinate(s).{hint}", key=key,
                            fix=f"give every region {q} interval(s) joined by ' x '")
        return cls(sides)


def _elementary_pieces(regions: Sequence[Region], q: int) -> list[Region]:
    """Cut R^q into boxes on which membership in every region is constant.

    Per axis, the breakpoints b_1 < … < b_k of all regions give the pieces
    (−∞, b_1), {b_1}, (b_1, b_2), …, {b_k}, (b_k, ∞); their products are the
    pieces in R^q.
    """
    axes = []
    for k in range(q):
        pts = sorted({v for r in regions for v in (r.sides[k].lo, r.sides[k].hi) if math.isfinite(v)})
        pieces = []
        bounds = [-math.inf] + pts + [math.inf]
        for a, b in zip(bounds[:-1], bounds[1:]):
            pieces.append(Interval(a, b, False, False))
            if math.isfinite(b):
                pieces.append(Interval(b, b, True, True))
        axes.append([p for p in pieces if not p.empty])
    return [Region(tuple(combo)) for combo in itertools.product(*axes)]


def _representative(piece: Region) -> np.ndarray:
    pt = []
    for s in piece.sides:
        if s.lo == s.hi:
            pt.append(s.lo)
        elif math.isinf(s.lo) and math.isinf(s.hi):
            pt.append(0.0)
        elif math.isinf(s.lo):
            pt.append(s.hi - 1.0)
        elif math.isinf(s.hi):
            pt.append(s.lo + 1.0)
        else:
            pt.append(0.5 * (s.lo + s.hi))
    return np.array(pt)


@dataclass(frozen=True)
class Labelling:
    """A labelling function L : R^q → Π given by unions of boxes per letter.

    Parameters
    ----------
    letters
        Letter names in order.
    regions
        For each letter, the tuple of boxes whose union is its set.
    q
        Output dimension.
    rest
        Index of the ``else`` letter, if any.
    """

    letters: tuple[str, ...]
    regions: tuple[tuple[Region, ...], ...]
    q: int = 1
    rest: int | None = None

    def __post_init__(self) -> None:
        self._check_partition()

    def _check_partition(self) -> None:
        flat = [r for rs in self.regions for r in rs]
        for piece in _elementary_pieces(flat, self.q):
            y = _representative(piece)
            hits = [a for a, rs in zip(self.letters, self.regions) if any(r.contains(y) for r in rs)]
            if len(hits) != 1:
                where = " × ".join(str(s) for s in piece.sides)
                if not hits:
                    raise SpecError(f"no letter labels the outputs {where}", key="spec.labels",
                                    fix="extend a letter to cover them, or add a letter `else`")
                raise SpecError(f"letters {hits} overlap on {where}", key="spec.labels",
                                fix="make the letters' sets disjoint (mind open and closed ends)")

    def label(self, y: np.ndarray) -> np.ndarray:
        """Letter index of each output (last axis = coordinates when q > 1)."""
        y = np.asarray(y, dtype=float)
        pts = y[..., None] if self.q == 1 else y
        out = np.full(pts.shape[:-1], -1, dtype=np.int64)
        for i, rs in enumerate(self.regions):
            mask = np.zeros(pts.shape[:-1], dtype=bool)
            for r in rs:
                mask |= r.contains(pts)
            out[mask] = i
        return out

    def gaps(self, lo: np.ndarray, hi: np.ndarray) -> list[str]:
        """Bounded pieces of the ``else`` letter that meet the box [lo, hi] of outputs.

        ``else`` is meant for the outside of the other letters; a bounded piece of it
        inside the outputs the region can produce is usually a gap between letters
        that the user did not intend.  Returns the pieces as text (empty: none).
        """
        if self.rest is None:
            return []
        lo = np.atleast_1d(np.asarray(lo, float))
        hi = np.atleast_1d(np.asarray(hi, float))
        out = []
        for piece in self.regions[self.rest]:
            if not all(math.isfinite(sd.lo) and math.isfinite(sd.hi) for sd in piece.sides):
                continue
            if all(sd.hi >= a and sd.lo <= b for sd, a, b in zip(piece.sides, lo, hi)):
                out.append(" × ".join(str(sd) for sd in piece.sides))
        return out

    def letters_near(self, y_hat: np.ndarray, eps: float) -> np.ndarray:
        """Letters whose sets meet the closed ball N_ε(ŷ), as a boolean mask."""
        y_hat = np.atleast_1d(np.asarray(y_hat, dtype=float))
        return np.array([any(r.meets_ball(y_hat, eps) for r in rs) for rs in self.regions])

    @classmethod
    def from_config(cls, cfg: Mapping, q: int = 1) -> "Labelling":
        """From ``{letter: [region, …] | region | "else"}``."""
        letters = list(cfg.keys())
        regions: list[tuple[Region, ...] | None] = []
        rest = [a for a in letters if isinstance(cfg[a], str) and cfg[a].strip() == "else"]
        if len(rest) > 1:
            raise SpecError(f"only one letter may be `else`, got {rest}", key="spec.labels")
        for a in letters:
            item = cfg[a]
            if a in rest:
                regions.append(None)
                continue
            key = f"spec.labels.{a}"
            if isinstance(item, str):
                items = [item]
            elif isinstance(item, Sequence) and not isinstance(item, str) and len(item):
                items = [i if isinstance(i, str) else list(i) for i in item]
            else:
                raise SpecError(f"letter {a!r} has no region ({item!r})", key=key,
                                fix="give an interval, a box \"[a, b] x [c, d]\", a list of them, or else")
            regions.append(tuple(Region.parse(i, q, key) for i in items))
        if rest:
            given = [reg for rs in regions if rs is not None for reg in rs]
            complement = tuple(p for p in _elementary_pieces(given, q)
                               if not any(g.contains(_representative(p)) for g in given))
            regions[letters.index(rest[0])] = complement
        return cls(tuple(str(a) for a in letters), tuple(regions), q,  # type: ignore[arg-type]
                   letters.index(rest[0]) if rest else None)


@dataclass(frozen=True)
class DFA:
    """A total deterministic finite automaton (Q, q0, Π, τ, F).

    Parameters
    ----------
    states
        State names; the order fixes the first axis of value arrays.
    initial
        q0.
    letters
        The alphabet Π.
    delta
        τ as an integer table of shape (|Q|, |Π|).
    accepting
        Indices of F.
    """

    states: tuple[str, ...]
    initial: int
    letters: tuple[str, ...]
    delta: np.ndarray
    accepting: frozenset[int]

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta", frozen_array(self.delta, dtype=np.int64))   # τ cannot be edited

    @property
    def n_states(self) -> int:
        """|Q|."""
        return len(self.states)

    def step(self, q: np.ndarray | int, letter: np.ndarray | int) -> np.ndarray:
        """τ(q, letter), vectorised."""
        return self.delta[q, letter]

    def accepting_mask(self) -> np.ndarray:
        """Boolean mask of F over Q."""
        mask = np.zeros(self.n_states, dtype=bool)
        mask[list(self.accepting)] = True
        return mask

    def can_reach_accepting(self) -> np.ndarray:
        """Mask of states from which some word leads into F."""
        good = self.accepting_mask()
        while True:
            new = good | np.any(good[self.delta], axis=1)
            if np.array_equal(new, good):
                return good
            good = new

    @classmethod
    def from_config(cls, cfg: Mapping) -> "DFA":
        """From ``states``, ``initial``, ``accepting``, ``letters`` and ``transitions``.

        ``transitions`` maps each state to ``{letter: state}``; the key ``"*"``
        stands for every letter not listed, and a bare state name for all letters.
        """
        states = [str(s) for s in cfg["states"]]
        letters = [str(a) for a in cfg["letters"]]
        if len(set(states)) != len(states):
            raise SpecError(f"duplicate state names in {states}", key="spec.states")
        index = {s: i for i, s in enumerate(states)}

        def state(name, key) -> int:
            if str(name) not in index:
                raise SpecError(f"unknown state {name!r}", key=key, fix=f"use one of {states}")
            return index[str(name)]

        table = np.full((len(states), len(letters)), -1, dtype=np.int64)
        trans = cfg.get("transitions") or {}
        for src, edges in trans.items():
            i = state(src, f"spec.transitions.{src}")
            if isinstance(edges, str):
                edges = {"*": edges}
            for letter, dst in edges.items():
                if letter == "*":
                    continue
                key = f"spec.transitions.{src}.{letter}"
                if str(letter) not in letters:
                    raise SpecError(f"unknown letter {letter!r}", key=key, fix=f"use one of {letters}")
                j = letters.index(str(letter))
                if table[i, j] != -1:
                    raise SpecError(f"two transitions from {src} on {letter}: not deterministic", key=key)
                if isinstance(dst, (list, tuple)):
                    raise SpecError(f"{src} on {letter} goes to several states {list(dst)}: "
                                    "not deterministic", key=key, fix="give exactly one target")
                table[i, j] = state(dst, key)
            if "*" in edges:
                table[i][table[i] == -1] = state(edges["*"], f"spec.transitions.{src}.*")
        missing = [(states[i], letters[j]) for i, j in zip(*np.nonzero(table < 0))]
        if missing:
            raise SpecError(f"the DFA is not total: no transition for {missing}", key="spec.transitions",
                            fix="add the missing transitions (the key '*' covers all other letters)")
        accepting = frozenset(state(s, "spec.accepting") for s in cfg["accepting"])
        return cls(tuple(states), state(cfg["initial"], "spec.initial"), tuple(letters), table, accepting)


def check_problem(cfg: Mapping) -> str:
    """``spec.problem``: ``satisfaction`` or ``violation``."""
    problem = str(cfg.get("problem", SpecSchema.problem))
    if problem not in ("satisfaction", "violation"):
        raise SpecError(f"unknown problem {problem!r}", key="spec.problem",
                        fix="use 'satisfaction' or 'violation'")
    return problem


def output_dimension(cfg: Mapping, output_dim: int | None) -> int:
    """The output dimension q: the model's (``output_dim``), checked against a deprecated ``spec.output_dim``."""
    given = cfg.get("output_dim")
    if output_dim is not None and given is not None and int(given) != int(output_dim):
        raise SpecError(f"spec.output_dim = {given} but the model's C has {output_dim} rows",
                        key="spec.output_dim", fix="drop spec.output_dim: it is taken from C")
    return int(output_dim if output_dim is not None else (given if given is not None else 1))


def sink_letter_given(cfg: Mapping) -> object:
    """``spec.sink_letter`` of a mapping, or its deprecated spelling ``phi_letter`` (with a FutureWarning)."""
    if cfg.get("sink_letter") is not None:
        return cfg["sink_letter"]
    if cfg.get("phi_letter") is not None:
        warnings.warn("spec.phi_letter is deprecated: use spec.sink_letter", FutureWarning, stacklevel=3)
    return cfg.get("phi_letter")


def whole_horizon(value) -> int:
    """H as a whole number of steps ≥ 1: an int, or a float (or a numeral) with no fractional part.

    2.5, 6.9, ``True`` and ``"3 steps"`` are refused, not truncated to 2, 6, 1 or an error elsewhere.

    Raises
    ------
    SpecError
        Naming ``spec.horizon``.
    """
    fix = "give spec.horizon a whole number of steps ≥ 1 (or inf for an unbounded satisfaction)"
    number = value
    if isinstance(value, str):
        try:
            number = float(value.strip())
        except ValueError:
            number = None
    if (isinstance(number, bool) or not isinstance(number, (int, float, np.integer, np.floating))
            or not math.isfinite(float(number)) or not float(number).is_integer()):
        raise SpecError(f"horizon must be a whole number of steps, got {value!r}", key="spec.horizon", fix=fix)
    horizon = int(number)
    if horizon < 1:
        raise SpecError(f"horizon must be at least 1, got {horizon}", key="spec.horizon", fix=fix)
    return horizon


@dataclass(frozen=True)
class Spec:
    """A property (A, H): DFA, labelling, horizon, problem kind and φ's letter.

    Parameters
    ----------
    name
        Short name (``psi1``).
    dfa, labelling
        The automaton and the labelling of outputs.
    horizon
        H.
    problem
        ``"satisfaction"`` (F = good prefixes) or ``"violation"`` (F = bad prefixes).
    sink_letter
        Index of the letter that labels the absorbing *sink* state (the outside of the region;
        φ is the nonlinearity).  ``phi_letter`` is its deprecated alias.
    formula
        The LTLf formula the DFA was translated from (:mod:`repro.spec.ltlf`), if any.
    """

    name: str
    dfa: DFA
    labelling: Labelling
    horizon: int
    problem: str
    sink_letter: int
    description: str = ""
    formula: str | None = None

    @property
    def phi_letter(self) -> int:
        """Deprecated alias of :attr:`sink_letter` (one release)."""
        warnings.warn("Spec.phi_letter is deprecated: use Spec.sink_letter", FutureWarning, stacklevel=2)
        return self.sink_letter

    def neighbourhood(self, y_hat: np.ndarray, eps: float) -> np.ndarray:
        """Q'_ε as a mask of shape ``(n_points, |Q|, |Q|)``: [i, q, q'] = q' ∈ Q'_ε(x̂'_i, q).

        Parameters
        ----------
        y_hat
            Abstract outputs ĥ(x̂') of the grid cells, shape ``(n_points, q)`` or ``(n_points,)``.
        eps
            The relation's ε (0 gives the exact label).
        """
        y_hat = np.asarray(y_hat, dtype=float).reshape(len(y_hat), -1)
        nq = self.dfa.n_states
        out = np.zeros((y_hat.shape[0], nq, nq), dtype=bool)
        # Cells share letter sets; compute each distinct output once.
        uniq, inverse = np.unique(y_hat, axis=0, return_inverse=True)
        for k, y in enumerate(uniq):
            near = np.flatnonzero(self.labelling.letters_near(y, eps))
            mask = np.zeros((nq, nq), dtype=bool)
            for a in near:
                mask[np.arange(nq), self.dfa.delta[:, a]] = True
            out[inverse.ravel() == k] = mask
        return out

    @classmethod
    def from_config(cls, cfg: Mapping, output_dim: int | None = None) -> "Spec":
        """From a ``spec`` config block.

        Parameters
        ----------
        cfg
            The block (``problem``, ``horizon``, ``states``, ``initial``, ``accepting``,
            ``labels``, ``transitions``, optional ``sink_letter``), or ``atoms`` and an LTLf
            ``formula`` instead of the DFA and its labels (:func:`repro.spec.ltlf.spec_from_formula`).
        output_dim
            The number of outputs q of the model (rows of C).  Every region must have q
            sides.  The old key ``output_dim`` is accepted when it agrees with it.

        Examples
        --------
        >>> spec = Spec.from_config({"name": "stay", "problem": "violation", "horizon": 6,
        ...                          "states": ["ok", "out"], "initial": "ok", "accepting": ["out"],
        ...                          "labels": {"safe": "[19.5, 20.5] x [19.5, 20.5]", "unsafe": "else"},
        ...                          "transitions": {"ok": {"safe": "ok", "unsafe": "out"}, "out": "out"}},
        ...                         output_dim=2)
        >>> spec.labelling.label([[20.0, 20.0], [21.0, 20.0]]).tolist()
        [0, 1]
        >>> spec.neighbourhood([[20.45, 20.0]], 0.1)[0, 0].tolist()        # Q'_ε from "ok": both
        [True, True]
        """
        problem = check_problem(cfg)
        q = output_dimension(cfg, output_dim)
        if cfg.get("formula") is not None:
            raise SpecError("a spec with a formula is translated by repro.framework.build.spec_from_config",
                            key="spec.formula", fix="call repro.framework.build.spec_from_config(cfg, output_dim)")
        labelling = Labelling.from_config(cfg["labels"], q)
        dfa_cfg = dict(cfg)
        dfa_cfg["letters"] = list(labelling.letters)
        dfa = DFA.from_config(dfa_cfg)
        given = sink_letter_given(cfg)
        phi = str(given if given is not None else labelling.letters[-1])
        if phi not in labelling.letters:
            raise SpecError(f"sink_letter {phi!r} is not a letter", key="spec.sink_letter",
                            fix=f"use one of {list(labelling.letters)}")
        horizon = whole_horizon(cfg["horizon"])
        return cls(str(cfg.get("name", SpecSchema.name)), dfa, labelling, horizon, problem,
                   labelling.letters.index(phi), str(cfg.get("description", SpecSchema.description)))
