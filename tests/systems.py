"""Reference systems shared by the tests: tiny grids with brute-force answers.

Every operator and backend must match the plain-loop references below on these.
"""

from __future__ import annotations

import numpy as np

from repro.abstraction import Abstraction, UniformGrid, input_points
from repro.automata import Spec
from repro.models import Box, Game

DT = 0.05


def quadrotor_game() -> Game:
    """The quadrotor of Section 6.2."""
    return Game(A=[[1, DT], [0, 1]], B=[[DT * DT * 9.8 / 2], [DT * 9.8]], C=[[1, 0]],
                D=[[DT * DT / 2], [DT]], E=[0, 0], F=[0, 0], R=np.eye(2) * 0.4 * DT,
                U=Box([-0.25], [0.25]), W=Box([-0.6], [0.6]), name="quadrotor")


def tiny_quadrotor(eta: float = 0.04) -> Abstraction:
    """A coarse quadrotor abstraction (shift axes on both coordinates)."""
    grid = UniformGrid(Box([-0.2, -0.12], [0.2, 0.12]), [eta, eta])
    return Abstraction(quadrotor_game(), grid, input_points(Box([-0.12], [0.12]), 0.08, "u"),
                       input_points(Box([-0.6], [0.6]), 0.4, "w"))


def random_game(seed: int, s: int, m: int = 1, nonlinear: bool = False) -> Game:
    """A random game with a dense A (no shift structure) and diagonal noise."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(s, s)) * 0.4
    return Game(A=A, B=rng.normal(size=(s, m)) * 0.5, C=np.eye(1, s), D=rng.normal(size=(s, 1)) * 0.3,
                E=rng.normal(size=s) * 0.3 if nonlinear else np.zeros(s),
                F=rng.normal(size=s) * 0.5 if nonlinear else np.zeros(s),
                R=np.diag(rng.uniform(0.15, 0.4, size=s)), U=Box(-np.ones(m), np.ones(m)),
                W=Box([-0.5], [0.5]), nonlinearity="sin" if nonlinear else "zero", name=f"random{s}")


def random_abstraction(seed: int, s: int, nonlinear: bool = False) -> Abstraction:
    """A random game on a small grid of [-1, 1]^s."""
    game = random_game(seed, s, nonlinear=nonlinear)
    etas = {1: [0.2], 2: [0.25, 0.4], 3: [0.5, 0.4, 1.0]}[s]
    grid = UniformGrid(Box(-np.ones(s), np.ones(s)), etas)
    return Abstraction(game, grid, input_points(Box([-1], [1]), 0.5, "u"),
                       input_points(Box([-0.5], [0.5]), 0.5, "w"))


def reach_avoid_spec(horizon: int = 6, problem: str = "satisfaction") -> Spec:
    """Reach [-0.05, 0.05] avoiding |y| > 0.15 (satisfaction), or its violation reading."""
    if problem == "satisfaction":
        return Spec.from_config(dict(
            name="reach", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2"],
            initial="q0", accepting=["q1"],
            labels={"p1": ["[-0.15, -0.05)", "(0.05, 0.15]"], "p2": "[-0.05, 0.05]", "p3": "else"},
            phi_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"}))
    return Spec.from_config(dict(
        name="stay", problem="violation", horizon=horizon, states=["q0", "q1"], initial="q0",
        accepting=["q1"], labels={"p1": "[-0.15, 0.15]", "p2": "else"}, phi_letter="p2",
        transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))


def sequence_spec(horizon: int = 5) -> Spec:
    """A ψ3-like DFA: two visits to [-0.1, 0.1] in a row, never |y| > 0.2 (several live states)."""
    return Spec.from_config(dict(
        name="twice", problem="satisfaction", horizon=horizon, states=["a", "b", "acc", "trap"],
        initial="a", accepting=["acc"],
        labels={"in": "[-0.1, 0.1]", "mid": ["[-0.2, -0.1)", "(0.1, 0.2]"], "out": "else"},
        phi_letter="out",
        transitions={"a": {"in": "b", "mid": "a", "out": "trap"}, "b": {"in": "acc", "mid": "a", "out": "trap"},
                     "acc": "acc", "trap": "trap"}))


def brute_force_operator(abstraction: Abstraction, spec: Spec, eps: float, delta: float,
                         operator: str = "sound"):
    """The operators of Section 5 (and the sound variant) with the dense kernel and plain loops.

    ``operator="sound"``: V = max_û min_ŵ max(0, ΣVT̂ − δ) (satisfaction), min_û max_ŵ
    min(1, ΣVT̂ + δ) (violation), dead DFA states 0; ``"paper"``: (1 − δ)ΣVT̂ (+ δ), dead
    states of a violation spec 1 − (1 − δ)^n.  Leaving the region (φ) is failure in both:
    value 0 (satisfaction) or 1 (violation) for every q ∉ F.

    Returns V_H over (cells + φ) for every DFA state, shape (|Q|, n_x + 1), the
    policy of the first step, shape (|Q|, n_x), and the value of each input at
    the first step (after the adversary's reply), shape (|Q|, n_x, n_u).
    """
    T = abstraction.dense_kernel()                     # (n_x, n_u, n_w, n_x + 1)
    n_x, n_u, n_w, _ = T.shape
    dfa, lab = spec.dfa, spec.labelling
    nq = dfa.n_states
    y = abstraction.game.output(abstraction.centers)
    sat = spec.problem == "satisfaction"
    # states that can reach F (plain fixed point)
    reach = set(dfa.accepting)
    changed = True
    while changed:
        changed = False
        for q in range(nq):
            if q not in reach and any(int(dfa.delta[q, a]) in reach for a in range(len(lab.letters))):
                reach.add(q)
                changed = True
    dead = [q for q in range(nq) if q not in reach]
    # Q'_eps per (cell, current q)
    succ = []
    for j in range(n_x):
        near = lab.letters_near(y[j], eps)
        succ.append([{int(dfa.delta[q, a]) for a in range(len(lab.letters)) if near[a]} for q in range(nq)])
    fail = 0.0 if sat else 1.0
    V = np.zeros((nq, n_x + 1))
    for q in range(nq):
        V[q, n_x] = 1.0 if q in dfa.accepting else (0.0 if q in dead else fail)
    for q in dfa.accepting:
        V[q] = 1.0
    policy = np.zeros((nq, n_x), dtype=int)
    per_input = np.zeros((nq, n_x, n_u))
    dead_value = 0.0

    def step_value(dot: float) -> float:
        if operator == "sound":
            return max(0.0, dot - delta) if sat else min(1.0, dot + delta)
        return (1 - delta) * dot if sat else (1 - delta) * dot + delta

    for _ in range(spec.horizon):
        if operator == "paper" and not sat:
            dead_value = (1 - delta) * dead_value + delta
        Vn = V.copy()
        for q in range(nq):
            if q in dfa.accepting:
                continue
            if q in dead:
                Vn[q, :n_x] = dead_value
                Vn[q, n_x] = dead_value
                continue
            eff = np.array([(min if sat else max)(V[qq, j] for qq in succ[j][q]) for j in range(n_x)]
                           + [fail])
            for i in range(n_x):
                best, best_u = None, 0
                for u in range(n_u):
                    inner = None
                    for w in range(n_w):
                        val = step_value(float(np.dot(T[i, u, w], eff)))
                        if inner is None or (val < inner if sat else val > inner):
                            inner = val
                    per_input[q, i, u] = inner
                    if best is None or (inner > best if sat else inner < best):
                        best, best_u = inner, u
                Vn[q, i] = best
                policy[q, i] = best_u
        V = Vn
    return V, policy, per_input


# ---------------------------------------------------------------------------- partial bands (issue 12)
# Grids with many cells per noise σ: the successor mass of a row covers a few cells of a
# long axis, so the factorised operator keeps bands narrower than the axis (and truncates).
def partial_band_1d() -> Abstraction:
    """1-D sin game, 200 cells of 0.01 and σ = 0.004: a row spans ~10 of 200 cells."""
    g = Game(A=[[0.8]], B=[[0.5]], C=[[1.0]], D=[[0.3]], E=[[0.3]], F=[[0.7]], R=[[0.004]],
             U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]), nonlinearity="sin", name="partial1d")
    return Abstraction(g, UniformGrid(Box([-1.0], [1.0]), [0.01]),
                       input_points(Box([-1.0], [1.0]), 0.5, "u"), input_points(Box([-0.5], [0.5]), 0.5, "w"))


def partial_band_2d(seed: int = 3, nonlinear: bool = False) -> Abstraction:
    """Dense random A on 40 × 30 cells with σ ≈ 0.3 η per axis."""
    rng = np.random.default_rng(seed)
    g = Game(A=rng.normal(size=(2, 2)) * 0.4, B=rng.normal(size=(2, 1)) * 0.5, C=np.eye(1, 2),
             D=rng.normal(size=(2, 1)) * 0.3, E=rng.normal(size=2) * 0.3 if nonlinear else np.zeros(2),
             F=rng.normal(size=2) * 0.5 if nonlinear else np.zeros(2), R=np.diag([0.015, 0.02]),
             U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]), nonlinearity="sin" if nonlinear else "zero",
             name="partial2d")
    return Abstraction(g, UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.05, 2 / 30]),
                       input_points(Box([-1.0], [1.0]), 1.0, "u"), input_points(Box([-0.5], [0.5]), 0.5, "w"))


def partial_band_shift() -> Abstraction:
    """The quadrotor's dynamics (both axes shift axes) with R = 0.004 I on 30 × 30 cells of 0.02."""
    q = quadrotor_game()
    g = Game(A=q.A, B=q.B, C=q.C, D=q.D, E=q.E, F=q.F, R=np.eye(2) * 0.004, U=q.U, W=q.W,
             name="partial_shift")
    return Abstraction(g, UniformGrid(Box([-0.3, -0.3], [0.3, 0.3]), [0.02, 0.02]),
                       input_points(Box([-0.12], [0.12]), 0.12, "u"), input_points(Box([-0.6], [0.6]), 0.6, "w"))


def stay_spec(bound: float, horizon: int) -> Spec:
    """Worst-case violation of "stay in [-bound, bound]" (ψ1 in miniature)."""
    return Spec.from_config(dict(
        name="stay", problem="violation", horizon=horizon, states=["q0", "q1"], initial="q0",
        accepting=["q1"], labels={"p1": f"[-{bound}, {bound}]", "p2": "else"}, phi_letter="p2",
        transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))


def reach_spec(target: float, safe: float, horizon: int) -> Spec:
    """Robust satisfaction of "reach [-target, target] within [-safe, safe]" (ψ2 in miniature)."""
    return Spec.from_config(dict(
        name="reach", problem="satisfaction", horizon=horizon, states=["q0", "q1", "q2"],
        initial="q0", accepting=["q1"],
        labels={"p1": [f"[-{safe}, -{target})", f"({target}, {safe}]"], "p2": f"[-{target}, {target}]",
                "p3": "else"},
        phi_letter="p3", transitions={"q0": {"p1": "q0", "p2": "q1", "p3": "q2"}, "q1": "q1", "q2": "q2"}))


def twice_spec(inner: float, outer: float, horizon: int) -> Spec:
    """:func:`sequence_spec` with its labels at ±inner and ±outer."""
    return Spec.from_config(dict(
        name="twice", problem="satisfaction", horizon=horizon, states=["a", "b", "acc", "trap"],
        initial="a", accepting=["acc"],
        labels={"in": f"[-{inner}, {inner}]", "mid": [f"[-{outer}, -{inner})", f"({inner}, {outer}]"],
                "out": "else"},
        phi_letter="out",
        transitions={"a": {"in": "b", "mid": "a", "out": "trap"}, "b": {"in": "acc", "mid": "a", "out": "trap"},
                     "acc": "acc", "trap": "trap"}))
