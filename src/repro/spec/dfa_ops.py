"""Operations on DFAs and labelled specifications: minimisation, language checks, equivalence, DOT.

All languages here are sets of *non-empty* words: the engine reads the first letter
L(y(0)) before any decision (q̄0 = τ(q0, L(y(0)))), so whether the initial state accepts
never matters.  Equivalence of two specifications whose letters differ is decided over
the common refinement of their two partitions of the output space, with exact interval
geometry (the elementary pieces of :mod:`repro.spec.automata`), never by sampling outputs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from repro.spec.automata import DFA, Labelling, Region, Spec, _elementary_pieces, _representative


def reachable_order(dfa: DFA) -> list[int]:
    """States reachable from q0, in breadth-first order (letters in alphabet order)."""
    seen = {dfa.initial}
    order = [dfa.initial]
    queue = deque(order)
    while queue:
        q = queue.popleft()
        for r in dfa.delta[q]:
            r = int(r)
            if r not in seen:
                seen.add(r)
                order.append(r)
                queue.append(r)
    return order


def minimise(dfa: DFA, prefix: str = "q") -> DFA:
    """The minimal complete DFA of the same language (Moore's partition refinement).

    Unreachable states are dropped, states with the same residual language merged; the
    states of the result are named ``q0, q1, …`` in breadth-first order from q0, which makes
    the result canonical: two DFAs of the same language over the same alphabet minimise to
    identical tables.
    """
    keep = reachable_order(dfa)
    where = {q: i for i, q in enumerate(keep)}
    delta = np.vectorize(where.__getitem__, otypes=[np.int64])(dfa.delta[keep]) if keep else dfa.delta
    acc = np.array([q in dfa.accepting for q in keep], dtype=np.int64)
    block = np.unique(acc, return_inverse=True)[1].ravel()
    n_blocks = int(block.max()) + 1
    while True:
        signature = np.column_stack([block, block[delta]])
        new = np.unique(signature, axis=0, return_inverse=True)[1].ravel()
        if int(new.max()) + 1 == n_blocks:
            break
        block, n_blocks = new, int(new.max()) + 1
    rep = np.unique(block, return_index=True)[1]              # the first state of each block
    table = block[delta[rep]]
    quotient = DFA(tuple(str(b) for b in range(n_blocks)), int(block[0]), dfa.letters, table,
                   frozenset(int(b) for b in range(n_blocks) if acc[rep[b]]))
    order = reachable_order(quotient)
    rename = np.empty(n_blocks, dtype=np.int64)
    rename[order] = np.arange(n_blocks)
    return DFA(tuple(f"{prefix}{i}" for i in range(n_blocks)), 0, dfa.letters, rename[table[order]],
               frozenset(int(rename[b]) for b in quotient.accepting))


def is_minimal(dfa: DFA) -> bool:
    """Whether no DFA of the same language has fewer states."""
    return minimise(dfa).n_states == dfa.n_states


def after_one_letter(dfa: DFA) -> list[int]:
    """States reachable by a non-empty word."""
    return sorted(shortest_words(dfa))


def is_empty(dfa: DFA) -> bool:
    """Whether no non-empty word is accepted."""
    return not any(q in dfa.accepting for q in after_one_letter(dfa))


def is_universal(dfa: DFA) -> bool:
    """Whether every non-empty word is accepted."""
    return all(q in dfa.accepting for q in after_one_letter(dfa))


def extension_violations(dfa: DFA) -> list[tuple[int, int]]:
    """(accepting state, letter) pairs whose step leaves F, among the reachable states.

    Empty exactly when the language is closed under extension (every accepted word stays
    accepted whatever follows): then "some prefix within the horizon is accepted", what the
    Bellman operators compute, is the same event as "the trace is accepted".
    """
    return [(q, a) for q in reachable_order(dfa) if q in dfa.accepting
            for a in range(len(dfa.letters)) if int(dfa.delta[q, a]) not in dfa.accepting]


def shortest_words(dfa: DFA) -> dict[int, list[int]]:
    """A shortest non-empty word (letter indices) reaching each state reachable by one."""
    words: dict[int, list[int]] = {}
    queue: deque[int] = deque()
    for a, r in enumerate(dfa.delta[dfa.initial]):
        if int(r) not in words:
            words[int(r)] = [a]
            queue.append(int(r))
    while queue:
        q = queue.popleft()
        for a, r in enumerate(dfa.delta[q]):
            if int(r) not in words:
                words[int(r)] = words[q] + [a]
                queue.append(int(r))
    return words


def _letter_at(labelling: Labelling, y: np.ndarray) -> int:
    for i, rs in enumerate(labelling.regions):
        if any(bool(r.contains(y)) for r in rs):
            return i
    raise ValueError(f"no letter labels {y}")   # a Labelling is a partition: cannot happen


def refinement(a: Labelling, b: Labelling) -> dict[tuple[int, int], tuple[Region, ...]]:
    """The common refinement of two partitions of Y: (letter of a, letter of b) → its boxes.

    Only the pairs whose intersection is non-empty appear; the boxes of each pair are the
    elementary pieces of all regions of both labellings that it holds.
    """
    if a.q != b.q:
        raise ValueError(f"the labellings are over R^{a.q} and R^{b.q}")
    flat = [r for rs in (*a.regions, *b.regions) for r in rs]
    pairs: dict[tuple[int, int], list[Region]] = {}
    for piece in _elementary_pieces(flat, a.q):
        y = _representative(piece)
        pairs.setdefault((_letter_at(a, y), _letter_at(b, y)), []).append(piece)
    return {k: tuple(v) for k, v in pairs.items()}


@dataclass(frozen=True)
class Equivalence:
    """The outcome of comparing two specifications' languages over the refined letters.

    Attributes
    ----------
    equivalent
        Whether both accept the same non-empty output traces.
    refined_letters
        The letter pairs (name in a, name in b) of the common refinement.
    product_states
        Product states visited.
    counterexample
        A shortest trace (as refined letter pairs) accepted by exactly one of them, or ().
    """

    equivalent: bool
    refined_letters: tuple[tuple[str, str], ...]
    product_states: int
    counterexample: tuple[tuple[str, str], ...] = ()


def equivalence(a: Spec, b: Spec) -> Equivalence:
    """Decide whether two specs accept the same output traces (breadth-first product search).

    Their letters may be different partitions of Y: the product automaton reads the
    letters of the common refinement (:func:`refinement`), each of which lies in exactly
    one letter of either spec.
    """
    pairs = list(refinement(a.labelling, b.labelling))
    names = tuple((a.labelling.letters[i], b.labelling.letters[j]) for i, j in pairs)
    da, db = a.dfa, b.dfa
    start = (da.initial, db.initial)
    seen: dict[tuple[int, int], tuple[int, ...]] = {}
    queue: deque[tuple[tuple[int, int], tuple[int, ...]]] = deque([(start, ())])
    while queue:
        (p, r), word = queue.popleft()
        for k, (i, j) in enumerate(pairs):
            nxt = (int(da.delta[p, i]), int(db.delta[r, j]))
            if nxt in seen:
                continue
            seen[nxt] = word + (k,)
            if (nxt[0] in da.accepting) != (nxt[1] in db.accepting):
                return Equivalence(False, names, len(seen), tuple(names[m] for m in seen[nxt]))
            queue.append((nxt, seen[nxt]))
    return Equivalence(True, names, len(seen))


# ---------------------------------------------------------------------------
# records and drawing
# ---------------------------------------------------------------------------

def region_text(region: Region) -> str:
    """A box in the config grammar: ``"[a, b] x (c, d]"``."""
    return " x ".join(str(s) for s in region.sides)


def dfa_record(spec: Spec) -> dict[str, Any]:
    """The automaton of a spec as plain data (``results.json``'s ``dfa``)."""
    dfa, lab = spec.dfa, spec.labelling
    return {
        "states": list(dfa.states),
        "initial": dfa.states[dfa.initial],
        "accepting": [dfa.states[q] for q in sorted(dfa.accepting)],
        "letters": {name: [region_text(r) for r in rs] for name, rs in zip(lab.letters, lab.regions)},
        "sink_letter": lab.letters[spec.sink_letter],
        "transitions": {dfa.states[q]: {dfa.letters[a]: dfa.states[int(dfa.delta[q, a])]
                                        for a in range(len(dfa.letters))} for q in range(dfa.n_states)},
        "minimal": is_minimal(dfa),
        "formula": spec.formula,
        "accepts": "good prefixes" if spec.problem == "satisfaction" else "bad prefixes",
    }


def spec_to_config(spec: Spec) -> dict[str, Any]:
    """The ``spec`` config block of a hand-written DFA that :func:`repro.framework.build.spec_from_config` turns
    back into an equal spec (a spec from a formula is written as its DFA, the formula kept as a note)."""
    dfa, lab = spec.dfa, spec.labelling
    labels = {name: ("else" if a == lab.rest else [region_text(r) for r in rs])
              for a, (name, rs) in enumerate(zip(lab.letters, lab.regions))}
    out = {"name": spec.name, "problem": spec.problem, "horizon": int(spec.horizon),
           "states": list(dfa.states), "initial": dfa.states[dfa.initial],
           "accepting": [dfa.states[q] for q in sorted(dfa.accepting)], "labels": labels,
           "transitions": {dfa.states[q]: {dfa.letters[a]: dfa.states[int(dfa.delta[q, a])]
                                           for a in range(len(dfa.letters))} for q in range(dfa.n_states)},
           "sink_letter": lab.letters[spec.sink_letter]}
    return out


def edge_labels(record: Mapping[str, Any]) -> dict[tuple[str, str], list[str]]:
    """(source, target) → the letters of that edge, from a :func:`dfa_record`."""
    edges: dict[tuple[str, str], list[str]] = {}
    for src, row in record["transitions"].items():
        for letter, dst in row.items():
            edges.setdefault((src, dst), []).append(letter)
    return edges


def _quote(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(record: Mapping[str, Any], name: str = "dfa") -> str:
    """Graphviz DOT text of a :func:`dfa_record` (accepting states drawn as double circles)."""
    lines = [f"digraph {_quote(name)} {{", "  rankdir=LR;", '  node [shape=circle];',
             '  __start [shape=point, label=""];']
    title = record.get("formula") or ""
    if title:
        lines.insert(1, f"  label={_quote(title)}; labelloc=t;")
    for s in record["states"]:
        shape = "doublecircle" if s in record["accepting"] else "circle"
        lines.append(f"  {_quote(s)} [shape={shape}];")
    lines.append(f"  __start -> {_quote(record['initial'])};")
    for (src, dst), letters in edge_labels(record).items():
        lines.append(f"  {_quote(src)} -> {_quote(dst)} [label={_quote(', '.join(letters))}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
