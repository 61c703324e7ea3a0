"""The rounding bound of the Bellman sums is a theorem in the regimes an audit broke it in (issue 33 §1).

``Abstraction.rounding_bound`` bounds |expect(V) − Σ V T̂| where T̂ holds the exact Gaussian cell
masses of the exact means of the float data.  The audit of aaff717 found two regimes where the
float means are much further from the exact ones than the bound allowed:

1. a large argument of φ: the kernel evaluates sin(fl(F·x̂)), off by up to u·|F·x̂|, while the
   bound charged only the rounding of φ's value (F = 10⁴, σ ≈ 10⁻¹²);
2. many terms: a left-to-right sum of n products is off by ~n·u·scale, while the bound charged
   16u·scale (a thousand inputs, σ = 10⁻¹²).

Here an exact evaluation in ball arithmetic (arb, 256 bits) checks the bound on rows whose float
mean is put on a cell edge (where the error of a mean moves the most mass), in both regimes and on
a random family; and the pipeline either refuses such a problem (``synthesis.max_rounding_share``)
or certifies at most the exact sound operator's value.
"""

from __future__ import annotations

import numpy as np
import pytest
from flint import arb, ctx

import repro
from repro.core.abstraction import Abstraction, mean_error_bound
from repro.core.grid import UniformGrid
from repro.core.models import NONLINEARITIES, Box, Game
from repro.core.synthesis import check_rounding_charge
from repro.core.truncation import U_ROUND, noise_correlation_charge
from repro.errors import ConfigError, NoiseError
from repro.relation import Relation
from repro.spec.automata import Spec


@pytest.fixture(autouse=True)
def _precision():
    old = ctx.prec
    ctx.prec = 256
    yield
    ctx.prec = old


def _Phi(z: arb) -> arb:
    return (-z / arb(2).sqrt()).erfc() / 2


def _exact_mean(game: Game, x: np.ndarray, u: np.ndarray, w: np.ndarray, i: int) -> arb:
    """μ_i = Σ A_ij x_j + E_i φ(Σ F_j x_j) + c_i + Σ B_ik u_k + Σ D_il w_l of the float data, in arb."""
    def dot(row, vec) -> arb:
        return sum((arb(float(a)) * arb(float(v)) for a, v in zip(row, vec) if a != 0), arb(0))
    mu = dot(game.A[i], x) + dot(game.B[i], u) + dot(game.D[i], w) + arb(float(game.c[i]))
    if game.E[i, 0] != 0:
        method = NONLINEARITIES[game.nonlinearity].arb
        z = dot(game.F[0], x)
        mu += arb(float(game.E[i, 0])) * getattr(z, method)()
    return mu


def _exact_row(ab: Abstraction, V: np.ndarray, v_phi: float, row: int) -> arb:
    """Σ_x̂' V(x̂') T̂(x̂' | x̂, û, ŵ) + v_phi T̂(φ | …) exactly, for a 1-D abstraction."""
    n_u, n_w = ab.u_hat.shape[0], ab.w_hat.shape[0]
    x, rest = divmod(row, n_u * n_w)
    u, w = divmod(rest, n_w)
    mu = _exact_mean(ab.game, ab.centers[x], ab.u_hat[u], ab.w_hat[w], 0)
    sig = abs(arb(float(ab.game.R[0, 0])))
    edges = [arb(float(e)) for e in ab.grid.edges_along(0)]
    cdf = [_Phi((e - mu) / sig) for e in edges]
    total = sum((arb(float(V[j])) * (cdf[j + 1] - cdf[j]) for j in range(ab.grid.size)), arb(0))
    return total + arb(float(v_phi)) * (1 - (cdf[-1] - cdf[0]))


def _check_rows(ab: Abstraction, rows, seed: int = 0, V: np.ndarray | None = None) -> float:
    """Assert |expect − exact| ≤ rounding_bound + dropped on ``rows`` for V (default: random 0/1 values);
    return the worst error."""
    rng = np.random.default_rng(seed)
    V = rng.integers(0, 2, ab.grid.size).astype(float) if V is None else V
    v_phi = float(rng.integers(0, 2))
    E = ab.expect(V[None, :], np.array([v_phi])).reshape(-1)
    bound = ab.rounding_bound + ab.dropped_mass_bound
    worst = 0.0
    for r in rows:
        exact = _exact_row(ab, V, v_phi, int(r))
        err = abs(arb(float(E[r])) - exact)
        assert err < arb(bound), (int(r), float(E[r]), float(exact.mid()), bound)
        worst = max(worst, float(err.mid()))
    return worst


def _sin_game(F: float, sigma: float, U: float = 2000.0) -> Game:
    return Game(A=[[0.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], E=[1.0], F=[F], R=[[sigma]], nonlinearity="sin",
                U=Box([-U], [U]), W=Box([0.0], [0.0]), name="sin_big_F")


def _sin_delta(F: float, c: float) -> float:
    """sin(F c) − fl(sin(fl(F c))): how far the kernel's φ term is from the exact one."""
    return float((arb(float(c)) * arb(F)).sin().mid()) - float(np.sin(np.float64(F) * c))


def _on_edge_inputs(grid: UniformGrid, phi_float: float) -> np.ndarray:
    """One input per interior edge e of the grid: û = e − φ̃, so that the float mean û + φ̃ lands on e."""
    return np.array([[e - phi_float] for e in grid.edges_along(0)[1:-1]])


def test_the_float_models_of_sin_and_tanh_hold_against_arb():
    """|fl φ(z) − φ(z)| ≤ float_rel·u·|φ(z)| + 2⁻¹⁰⁷⁴ on arguments from subnormal to 1e18 (the model the
    mean's error bound rests on, :attr:`Nonlinearity.float_rel`)."""
    rng = np.random.default_rng(11)
    z = np.concatenate([rng.uniform(-s, s, 400) for s in (1e-300, 1e-10, 1.0, 10.0, 1e4, 1e8, 1e18)]
                       + [np.array([0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-300, np.pi, 1e22])])
    for name in ("sin", "tanh"):
        nl = NONLINEARITIES[name]
        assert nl.float_rel > 0
        for zi, fi in zip(z, nl.fn(z)):
            ref = getattr(arb(float(zi)), nl.arb)()
            err = abs(arb(float(fi)) - ref)
            assert err <= nl.float_rel * U_ROUND * abs(ref) + arb(2.0 ** -1074), (name, zi)


def test_a_large_argument_of_phi_is_charged():
    """Regime 1: x⁺ = u + sin(F x) + σς with F = 10⁴, σ = 10⁻¹², the float mean put on every interior
    edge from the cell where fl(sin(fl(F x̂))) is furthest from sin(F x̂)."""
    F, sigma = 1e4, 1e-12
    grid = UniformGrid(Box([-1.0], [1.0]), [0.1])
    c = min(grid.centers()[:, 0], key=lambda c: _sin_delta(F, c))
    assert abs(_sin_delta(F, c)) > 0.2 * sigma            # the regime: the φ term is off by a share of σ
    ab = Abstraction(_sin_game(F, sigma), UniformGrid(Box([-1.0], [1.0]), [0.1]),
                     _on_edge_inputs(grid, float(np.sin(np.float64(F) * c))), np.zeros((1, 1)))
    cell = int(grid.locate([c])[0])
    rows = range(cell * ab.u_hat.shape[0], (cell + 1) * ab.u_hat.shape[0])
    worst = _check_rows(ab, rows)
    assert worst > 0.05            # a real error (the bound of aaff717, ~1e-2 here, did not cover it)
    err, _ = mean_error_bound(ab.game, ab.centers, ab.u_hat, ab.w_hat)
    assert err[0] >= abs(_sin_delta(F, c))


def test_many_terms_are_charged():
    """Regime 2: a 1-D state with a thousand inputs, σ = 10⁻¹²: the left-to-right sum of
    [−1, −2⁻⁵⁴, …, −2⁻⁵⁴, 1] is 0 in floats and −998·2⁻⁵⁴ ≈ −5.5e-14 exactly."""
    m, sigma = 1000, 1e-12
    tiny = 2.0 ** -54
    grid = UniformGrid(Box([-1e-10], [1e-10]), [1e-11])
    rows = np.array([[-1.0] + [-tiny] * (m - 2) + [1.0], [0.0] * m])
    game = Game(A=[[0.0]], B=np.ones((1, m)), C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[sigma]],
                U=Box([-2.0] * m, [2.0] * m), W=Box([0.0], [0.0]), name="thousand_inputs")
    ab = Abstraction(game, grid, rows, np.zeros((1, 1)))
    assert ab.means()[0, 0, 0, 0] == 0.0
    step = (ab.centers[:, 0] > 0).astype(float)            # 1 above the edge at 0, where the float mean is
    worst = _check_rows(ab, range(0, ab.grid.size * 2, 2), V=step)
    assert worst > 0.02
    err, _ = mean_error_bound(ab.game, ab.centers, ab.u_hat, ab.w_hat)
    assert err[0] >= (m - 2) * tiny


@pytest.mark.parametrize("seed", range(6))
def test_the_bound_holds_on_a_random_family(seed):
    """Random 1-D games (F up to 10⁵, σ from 10⁻¹³ to 1, up to 300 inputs), the float mean of a random
    cell put on every interior edge: the exact error never exceeds the bound."""
    rng = np.random.default_rng(100 + seed)
    m = int(rng.choice([1, 3, 50, 300]))
    sigma = float(10.0 ** rng.uniform(-13, 0))
    F = float(10.0 ** rng.uniform(0, 5)) * rng.choice([-1, 1])
    phi = str(rng.choice(["sin", "tanh", "zero"]))
    a = float(rng.uniform(-0.9, 0.9))
    B = rng.normal(size=(1, m))
    eta = float(rng.choice([0.05, 0.1, 0.25]))
    grid = UniformGrid(Box([-1.0], [1.0]), [eta])
    c = float(rng.choice(grid.centers()[:, 0]))
    base = rng.uniform(-1, 1, m)
    game = Game(A=[[a]], B=B, C=[[1.0]], D=[[0.0]], E=[0.0 if phi == "zero" else 1.0],
                F=[0.0 if phi == "zero" else F], R=[[sigma]], nonlinearity=phi,
                U=Box([-5.0] * m, [5.0] * m), W=Box([0.0], [0.0]), name="random")
    probe = Abstraction(game, grid, base[None, :], np.zeros((1, 1)))
    cell = int(grid.locate([c])[0])
    mu0 = float(probe.means()[cell, 0, 0, 0])
    # shift the inputs along B so that the float mean of the chosen cell lands near each edge
    step = B[0] / float(B[0] @ B[0])
    inputs = np.array([base + (e - mu0) * step for e in grid.edges_along(0)[1:-1]])
    ab = Abstraction(game, grid, inputs, np.zeros((1, 1)))
    _check_rows(ab, range(cell * inputs.shape[0], (cell + 1) * inputs.shape[0]), seed)


def _sure_goal(spec: Spec, ab: Abstraction, eps: float) -> np.ndarray:
    """Cells from which every letter within ε of the output reaches the accepting state from q0."""
    nbh = spec.neighbourhood(ab.game.output(ab.centers), eps)          # (n_x, q, q')
    acc = spec.dfa.accepting_mask()
    q0 = spec.dfa.initial
    return np.array([bool(np.all(acc[nbh[j, q0]])) for j in range(ab.grid.size)])


def _reach_spec(goal: str) -> Spec:
    return Spec.from_config(dict(name="reach", problem="satisfaction", horizon=1, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"], labels={"goal": goal, "other": "else"},
                                 transitions={"q0": {"goal": "q1", "other": "q0"}, "q1": "q1"}))


def _exact_one_step_value(ab: Abstraction, sure: np.ndarray, cell: int) -> arb:
    """The exact sound operator's V_1 at a cell: max over û of the exact mass of the sure goal cells (δ = 0)."""
    V = sure.astype(float)
    n_u = ab.u_hat.shape[0]
    best = arb(0)
    for u in range(n_u):
        value = _exact_row(ab, V, 0.0, cell * n_u + u)
        best = value if value > best else best
    return best


def _refused_or_below(problem: repro.Problem, x0: float, exact: arb) -> None:
    try:
        solution = problem.solve()
    except ConfigError as exc:
        assert exc.key == "synthesis.max_rounding_share"
        return
    assert arb(solution.guarantee_at([x0])) <= exact, (solution.guarantee_at([x0]), float(exact.mid()))


def test_the_audits_large_argument_case_is_refused_or_below_the_truth(tmp_path):
    """The audit's case 1: x⁺ = u + sin(10⁴x) + σς, σ = 10⁻¹², relation L = −F, κ = 0 (verified); one
    input puts the float mean of x̂0 on the edge of the first sure goal cell.  aaff717 certified
    0.4345 where the exact sound operator gives 0.3310."""
    F, sigma, eta = 1e4, 1e-12, 0.1
    grid = UniformGrid(Box([-1.0], [1.0]), [eta])
    c = min(grid.centers()[:, 0], key=lambda c: _sin_delta(F, c))
    eps = eta / 2 * (1 + 1e-6)
    spec = _reach_spec("[0.3, 0.9]")
    probe = Abstraction(_sin_game(F, sigma), grid, np.zeros((1, 1)), np.zeros((1, 1)))
    sure = _sure_goal(spec, probe, eps)
    e = grid.edges_along(0)[int(np.flatnonzero(sure)[0])]
    ab = Abstraction(_sin_game(F, sigma), grid, np.array([[e - float(np.sin(np.float64(F) * c))], [-5.0]]),
                     np.zeros((1, 1)))
    rel = Relation(M=np.eye(1), K=np.zeros((1, 1)), L=np.array([[-F]]), epsilon=eps, delta=0.0, kappa=0.0,
                   R_tilde=np.eye(1), source="audit")
    problem = repro.Problem(game=ab.game, spec=spec, abstraction=ab, relation=rel, x0=[c], cache_dir=tmp_path)
    assert problem.verified
    exact = _exact_one_step_value(ab, _sure_goal(spec, ab, eps), int(grid.locate([c])[0]))
    assert exact < arb(0.4)
    _refused_or_below(problem, c, exact)


def test_the_audits_many_inputs_case_is_refused_or_below_the_truth(tmp_path):
    """The audit's case 2: a 1-D state with a thousand inputs and σ = 10⁻¹²; the float mean of one input
    lands on the edge of the first sure goal cell, the exact one 5.5e-14 below it."""
    m, sigma, eta = 1000, 1e-12, 1e-11
    tiny = 2.0 ** -54
    grid = UniformGrid(Box([-1e-10], [1e-10]), [eta])
    spec = _reach_spec("[1e-11, 8e-11]")
    eps = eta / 2 * (1 + 1e-6)
    game = Game(A=[[0.0]], B=np.ones((1, m)), C=[[1.0]], D=[[0.0]], E=[0.0], F=[0.0], R=[[sigma]],
                U=Box([-4.0] * m, [4.0] * m), W=Box([0.0], [0.0]), name="thousand_inputs")
    probe = Abstraction(game, grid, np.zeros((1, m)), np.zeros((1, 1)))
    sure = _sure_goal(spec, probe, eps)
    e = float(grid.edges_along(0)[int(np.flatnonzero(sure)[0])])
    row = np.array([-1.0] + [-tiny] * (m - 2) + [1.0])
    row[0] = row[0] + e                                     # −1 + e, …: the float sum is e
    ab = Abstraction(game, grid, np.stack([row, np.zeros(m)]), np.zeros((1, 1)))
    x0 = float(grid.centers()[0, 0])
    assert ab.means()[0, 0, 0, 0] >= e - 1e-16
    rel = Relation(M=np.eye(1), K=np.zeros((m, 1)), L=None, epsilon=eps, delta=0.0, kappa=0.0,
                   R_tilde=np.eye(m), source="audit")
    problem = repro.Problem(game=game, spec=spec, abstraction=ab, relation=rel, x0=[x0], cache_dir=tmp_path)
    assert problem.verified
    exact = _exact_one_step_value(ab, _sure_goal(spec, ab, eps), 0)
    _refused_or_below(problem, x0, exact)


def test_the_rounding_share_is_refused_naming_its_key():
    """synthesis.max_rounding_share outside (0, 1], or a charge above it, is refused by name."""
    check_rounding_charge(1e-12, 1000, 0.01)
    for share in (0.0, -1.0, 1.5, float("nan")):
        with pytest.raises(ConfigError) as info:
            check_rounding_charge(1e-12, 10, share)
        assert info.value.key == "synthesis.max_rounding_share"
    for rounding in (0.02, float("inf"), float("nan")):
        with pytest.raises(ConfigError) as info:
            check_rounding_charge(rounding, 1, 0.01)
        assert info.value.key == "synthesis.max_rounding_share"
    with pytest.raises(ConfigError):
        check_rounding_charge(1e-5, 1001, 0.01)           # 1.001e-2 over 1001 steps


def test_correlated_noise_is_judged_by_its_correlation_and_charged():
    """An axis of tiny variance fully correlated with a large one has a tiny covariance: the old test
    (relative to the largest variance) accepted it as independent.  A correlation below the tolerance
    is accepted and charged as a total variation."""
    from repro.core.truncation import independent_noise_sigma

    with pytest.raises(NoiseError):
        independent_noise_sigma(np.array([[1.0, 0.0], [1e-13, 1e-13]]))
    assert noise_correlation_charge(np.eye(2) * 0.3) == 0.0
    R = np.array([[1.0, 0.0], [1e-14, 1.0]])              # correlation 1e-14
    independent_noise_sigma(R)
    charge = noise_correlation_charge(R)
    assert 1.5 * np.sqrt(2) * 1e-14 <= charge <= 1.6 * np.sqrt(2) * 1e-14
