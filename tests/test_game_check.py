"""Independent check of the robust operator with paynt's game solver (issue 16).

With δ = 0 the robust-satisfaction and worst-case-violation operators are
bounded reachability in the turn-based stochastic game of
:func:`repro.crosscheck.product.product_game` (Player I picks û, Player II picks ŵ,
nature draws x̂′, Player II picks q′ ∈ Q′_ε(x̂′, q)).  paynt solves that game;
the engine (:func:`repro.core.synthesis.synthesize`) must give the same values at
every product state to 1e-9.

The small games get their Q′_ε from a brute force written here (the labels'
intervals, cut at every breakpoint inside [ŷ − ε, ŷ + ε], one point per piece),
not from :meth:`Spec.neighbourhood`, so a fault in the engine's
neighbourhood shows up as a disagreement.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from repro.core.synthesis import synthesize
from repro.errors import ConfigError
from repro.framework.config import compose_experiment
from repro.spec.automata import Spec
from repro.tasks.runner import run as run_experiment
from systems import random_abstraction, tiny_quadrotor

pytest.importorskip("payntbind", reason="test extra missing: paynt (install with pip install -e '.[test]')")
from repro.crosscheck.game_check import check_game  # noqa: E402

TOL = 1e-9
INF = math.inf


# --------------------------------------------------------------------------- brute-force Q'_eps
@dataclass(frozen=True)
class Piece:
    """An interval of the real line with open or closed ends."""

    lo: float
    hi: float
    lo_closed: bool = True
    hi_closed: bool = True

    def holds(self, y: float) -> bool:
        above = y >= self.lo if self.lo_closed else y > self.lo
        below = y <= self.hi if self.hi_closed else y < self.hi
        return above and below

    def text(self) -> str:
        return f"{'[' if self.lo_closed else '('}{self.lo}, {self.hi}{']' if self.hi_closed else ')'}"


@dataclass(frozen=True)
class Letters:
    """Letters as unions of pieces, in order; the last is written ``else`` in the config."""

    names: tuple[str, ...]
    pieces: tuple[tuple[Piece, ...], ...]

    def letter(self, y: float) -> int:
        hits = [i for i, ps in enumerate(self.pieces) if any(p.holds(y) for p in ps)]
        assert len(hits) == 1, (y, hits)
        return hits[0]

    def near(self, y: float, eps: float) -> set[int]:
        """Letters met by [y − ε, y + ε]: label each breakpoint and one point between consecutive ones."""
        a, b = y - eps, y + eps
        cuts = sorted({a, b} | {e for ps in self.pieces for p in ps for e in (p.lo, p.hi) if a < e < b})
        points = cuts + [0.5 * (u + v) for u, v in zip(cuts[:-1], cuts[1:])]
        return {self.letter(p) for p in points}

    def config(self) -> dict:
        labels = {n: [p.text() for p in ps] for n, ps in zip(self.names[:-1], self.pieces[:-1])}
        labels[self.names[-1]] = "else"
        return labels


def brute_neighbourhood(spec: Spec, letters: Letters, y: np.ndarray, eps: float) -> np.ndarray:
    """Q′_ε as a mask (n_x, |Q|, |Q|) from the letters' own geometry."""
    assert spec.labelling.letters == letters.names
    nq = spec.dfa.n_states
    out = np.zeros((y.size, nq, nq), dtype=bool)
    for i, yi in enumerate(y):
        for a in letters.near(float(yi), eps):
            out[i, np.arange(nq), spec.dfa.delta[:, a]] = True
    return out


def make_spec(letters: Letters, problem: str, horizon: int, dfa: dict) -> Spec:
    return Spec.from_config(dict(name=f"{problem}_{len(dfa['states'])}", problem=problem, horizon=horizon,
                                 labels=letters.config(), sink_letter=letters.names[-1], **dfa))


def reach(scale: float) -> Letters:
    """p2 = [-s/3, s/3] is the target, p1 the band around it, p3 (else) leaves it."""
    t, o = scale / 3, scale
    return Letters(("p1", "p2", "p3"),
                   ((Piece(-o, -t, True, False), Piece(t, o, False, True)), (Piece(-t, t),),
                    (Piece(-INF, -o, False, False), Piece(o, INF, False, False))))


def stay(scale: float) -> Letters:
    return Letters(("p1", "p2"), ((Piece(-scale, scale),),
                                  (Piece(-INF, -scale, False, False), Piece(scale, INF, False, False))))


REACH_DFA = dict(states=["q0", "q1", "q2"], initial="q0", accepting=["q1"],
                 transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"})
STAY_DFA = dict(states=["q0", "q1"], initial="q0", accepting=["q1"],
                transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"})
# two visits to p2 in a row, never p3: several live DFA states
TWICE_DFA = dict(states=["a", "b", "acc", "trap"], initial="a", accepting=["acc"],
                 transitions={"a": {"p2": "b", "p1": "a", "p3": "trap"},
                              "b": {"p2": "acc", "p1": "a", "p3": "trap"}, "acc": "acc", "trap": "trap"})

# (abstraction, letters, problem, DFA, horizon, ε)
SMALL = {
    "quadrotor_reach_sat": (tiny_quadrotor, reach(0.15), "satisfaction", REACH_DFA, 6, 0.015),
    "quadrotor_reach_sat_wide_eps": (tiny_quadrotor, reach(0.15), "satisfaction", REACH_DFA, 6, 0.025),
    "quadrotor_stay_viol": (tiny_quadrotor, stay(0.15), "violation", STAY_DFA, 6, 0.035),
    "quadrotor_stay_viol_wide_eps": (tiny_quadrotor, stay(0.15), "violation", STAY_DFA, 6, 0.065),
    "quadrotor_twice_sat": (tiny_quadrotor, reach(0.15), "satisfaction", TWICE_DFA, 6, 0.015),
    "random2d_twice_sat": (lambda: random_abstraction(3, 2), reach(0.9), "satisfaction", TWICE_DFA, 5, 0.12),
    "random2d_stay_viol": (lambda: random_abstraction(3, 2), stay(0.7), "violation", STAY_DFA, 5, 0.12),
    "random1d_reach_sat": (lambda: random_abstraction(1, 1), reach(0.9), "satisfaction", REACH_DFA, 8, 0.13),
    "random3d_stay_viol": (lambda: random_abstraction(5, 3), stay(0.8), "violation", STAY_DFA, 4, 0.2),
}


def small_case(name: str):
    make, letters, problem, dfa, horizon, eps = SMALL[name]
    abstraction = make()
    spec = make_spec(letters, problem, horizon, dfa)
    y = abstraction.game.output(abstraction.centers).reshape(-1)
    return abstraction, spec, eps, brute_neighbourhood(spec, letters, y, eps)


@pytest.mark.parametrize("name", sorted(SMALL))
def test_small_games_agree_with_engine(name):
    abstraction, spec, eps, nbh = small_case(name)
    check = check_game(abstraction, spec, eps, neighbourhood=nbh)
    print(f"{name}: {check.states} states, {check.transitions} transitions, "
          f"max |V_paynt - V_engine| = {check.max_abs_diff:.2e}")
    assert check.max_abs_diff <= TOL
    # not vacuous: an adversary, a choice of q' somewhere, values strictly inside (0, 1)
    assert abstraction.w_hat.shape[0] > 1
    live = ~spec.dfa.accepting_mask()
    assert nbh[:, live, :].sum(axis=2).max() >= 2
    assert check.interior_states > 0
    # ε matters on these games: the ε = 0 values differ
    flat = synthesize(abstraction, spec, 0.0, 0.0, operator="paper", store_adversary=False, progress=False)
    assert np.abs(flat.V - check.ours.V).max() > 1e-6


def test_check_detects_a_wrong_neighbourhood():
    """A game built with the ε = 0 neighbourhood must disagree with the engine at ε > 0."""
    abstraction, spec, eps, _ = small_case("quadrotor_reach_sat_wide_eps")
    y = abstraction.game.output(abstraction.centers).reshape(-1)
    nbh0 = brute_neighbourhood(spec, SMALL["quadrotor_reach_sat_wide_eps"][1], y, 0.0)
    assert check_game(abstraction, spec, eps, neighbourhood=nbh0).max_abs_diff > 1e-4


def test_dropping_small_entries_only_lowers_satisfaction():
    """Entries below a tolerance go to the losing sink: the game value can only drop, by little."""
    abstraction, spec, eps, nbh = small_case("quadrotor_twice_sat")
    exact = check_game(abstraction, spec, eps, neighbourhood=nbh)
    cut = check_game(abstraction, spec, eps, neighbourhood=nbh, tolerance=1e-4)
    assert cut.transitions < exact.transitions
    assert np.all(cut.values.V <= exact.values.V + 1e-15)
    assert 0 < np.abs(cut.values.V - exact.values.V).max() <= spec.horizon * cut.dropped_max


# --------------------------------------------------------------------------- the paper's cases
COARSE = ["task=game_check", "abstraction.eta=[0.1,0.1]"]


@pytest.mark.parametrize("experiment,extra", [("quadrotor_psi1", ["spec.horizon=300"]), ("quadrotor_psi2", [])])
def test_paper_cases_on_coarse_grids(experiment, extra, tmp_path):
    # ψ1 at H = 300 (paynt's F<=900): long enough for paynt's early stop to matter (the clock chain
    # of game_check.with_clock is what forces every iteration); the full H = 1200 is the task's
    cfg = compose_experiment(experiment, COARSE + extra)
    record = run_experiment(cfg, tmp_path)
    saved = json.loads((tmp_path / "game_check.json").read_text())
    assert {"solver", "states", "choices", "transitions", "horizon", "max_abs_diff", "seconds_ours",
            "seconds_solver"} <= set(saved)
    assert saved["horizon"] == 3 * cfg["spec"]["horizon"]
    assert saved["max_abs_diff"] <= TOL and saved["agree"]
    assert saved["interior_states"] > 0 and saved["epsilon"] > 0
    assert record["summary"][0].startswith(f"game_check {experiment}") and "AGREE" in record["summary"][0]


def test_psi3_command_line(tmp_path):
    """The command of issue 16, as a user types it (no '+' before task)."""
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "repro", "experiment=quadrotor_psi3", *COARSE,
                           "tracking=none", f"hydra.run.dir={out}"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    saved = json.loads((out / "game_check.json").read_text())
    assert saved["max_abs_diff"] <= TOL and saved["interior_states"] > 0
    assert saved["states"] > 10_000 and saved["horizon"] == 120
    assert "AGREE" in proc.stdout


def test_delta_is_refused():
    cfg = compose_experiment("quadrotor_psi3", [*COARSE, "relation.delta=0.001"])
    with pytest.raises(ConfigError) as err:
        run_experiment(cfg, None)
    assert err.value.key == "relation.delta"
