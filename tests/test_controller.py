"""The refined controller C̃_ρ (Definition 5.1): interface, coupling, DFA tracking, faults."""

from types import SimpleNamespace

import numpy as np
import pytest

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.controller import RefinedController
from repro.core.models import Box, Game
from repro.errors import NoiseError, ReproError
from repro.relation import Relation
from repro.spec.automata import Spec

REACH = dict(name="reach", problem="satisfaction", states=["q0", "q1"], initial="q0",
             accepting=["q1"], labels={"t": "[-0.2,0.2]", "o": "else"}, sink_letter="o",
             transitions={"q0": {"t": "q1", "o": "q0"}, "q1": "q1"})


def fake_synthesis(H, nq, n_x, n_u, n_w=1, seed=0):
    rng = np.random.default_rng(seed)
    return SimpleNamespace(policy=rng.integers(0, n_u, size=(H, nq, n_x)).astype(np.int16),
                           adversary=rng.integers(0, n_w, size=(H, nq, n_x, n_u)).astype(np.int8))


def game_2d(nonlinearity="sin", U=(-5.0, 5.0), R=((0.05, 0.0), (0.0, 0.04))):
    return Game(A=[[1.0, 0.1], [-0.2, 0.9]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=[[0.0], [0.1]],
                E=[[0.0], [0.3]], F=[[1.0, 0.5]], R=np.asarray(R),
                U=Box([U[0]], [U[1]]), W=Box([-0.5], [0.5]), nonlinearity=nonlinearity)


def setup_2d(U=(-5.0, 5.0), H=5, K=((-0.4, -0.3),), L=((0.2, 0.1),), reduction=None, R_tilde=None):
    g = game_2d(U=U)
    ab = Abstraction(game=g, grid=UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.1, 0.1]),
                     u_hat=input_points(Box([-0.5], [0.5]), [0.1], "u"),
                     w_hat=input_points(g.W, [0.25], "w"))
    spec = Spec.from_config(dict(REACH, horizon=H))
    rel = Relation(M=np.array([[2.0, 0.3], [0.3, 1.0]]), K=np.asarray(K), L=np.asarray(L),
                   epsilon=0.3, delta=0.0, R_tilde=R_tilde)
    syn = fake_synthesis(H, 2, ab.grid.size, ab.u_hat.shape[0], ab.w_hat.shape[0])
    return g, ab, spec, rel, syn, RefinedController(g, ab, spec, rel, syn, reduction)


def test_interface_by_hand():
    red = SimpleNamespace(P=np.eye(2), G=np.array([[0.7]]), Q=np.array([[0.25, -0.5]]), g_c=np.zeros(1))
    g, ab, spec, rel, syn, c = setup_2d(reduction=red, R_tilde=np.array([[1.5]]))
    K, L = rel.K, rel.L
    x, xh, uh = np.array([0.31, -0.12]), np.array([0.25, -0.05]), np.array([0.2])
    e = x - xh
    b = (np.sin(g.F @ x) - np.sin(g.F @ xh)) / (g.F @ e)
    want = (K + b * L) @ e + red.Q @ xh + 1.5 * uh + red.G @ np.sin(g.F @ xh)
    np.testing.assert_allclose(c.interface(x, xh, uh), want, rtol=1e-13, atol=1e-15)
    # b = 0 when F(x − P x̂) = 0
    x2 = xh + np.array([0.05, -0.1])           # F e = 0.05 − 0.05 = 0
    want2 = K @ (x2 - xh) + red.Q @ xh + 1.5 * uh + red.G @ np.sin(g.F @ xh)
    np.testing.assert_allclose(c.interface(x2, xh, uh), want2, rtol=1e-13, atol=1e-15)
    # the first step applies ν(x0, x̂0, ρ_0(x̂0, q̄0))
    x0 = np.array([0.33, 0.07])
    cell = int(ab.grid.locate(x0)[0])
    c.reset(x0, cell)
    u = c.step(x0)
    q0 = spec.dfa.delta[spec.dfa.initial, spec.labelling.label(g.output(x0))[0]]
    uh0 = ab.u_hat[syn.policy[0, q0, cell]]
    np.testing.assert_array_equal(u, c.interface(x0, ab.centers[cell], uh0))


def test_default_R_tilde_is_least_squares():
    g, ab, spec, rel, syn, c = setup_2d()
    np.testing.assert_allclose(c.R_tilde, [[1.0]])        # B̂_r = B, P = I


def test_tracking_reproduces_abstract_successor():
    """With the noise known, x̂(k+1) is Π_x of the abstract step under the same ς, ŵ = Π_w(w)."""
    g, ab, spec, rel, syn, c = setup_2d(H=20)
    rng = np.random.default_rng(3)
    x = np.array([0.42, -0.18])
    c.reset(x)
    cell = c.memory["cell"]
    u = c.step(x)
    checked = 0
    for k in range(1, 20):
        w = rng.uniform(-0.5, 0.5, 1)
        noise = rng.standard_normal(2)
        ui = c.memory["ui"]
        x_new = g.step(x, u, w, noise)
        w_hat = ab.w_hat[np.argmin(np.abs(ab.w_hat[:, 0] - w[0]))]
        if cell >= 0:
            succ = ab.game.step(ab.centers[cell], ab.u_hat[ui], w_hat, noise)
            want = int(ab.grid.locate(succ)[0])
        else:
            want = -1
        u = c.step(x_new, w)
        assert c.memory["cell"] == want
        # the DFA follows the concrete output
        checked += want >= 0
        x, cell = x_new, want
    assert checked > 5


def test_vectorised_path_matches_step_api():
    g, ab, spec, rel, syn, c = setup_2d(H=15)
    x0 = np.array([0.42, -0.18])
    cell0 = c.initial_cell(x0)
    rng = np.random.default_rng(5)
    noise = rng.standard_normal((15, 4, 2))
    wu = rng.random((15, 4, 1))
    r = c.simulate_block(x0, cell0, noise, wu, adversary="uniform", n_keep=4)
    for i in range(4):
        c.reset(x0, cell0)
        x = x0.copy()
        u = c.step(x)
        cells, qs, us = [c.memory["cell"]], [c.memory["q"]], [u]
        for k in range(15):
            w = g.W.lo + (g.W.hi - g.W.lo) * wu[k, i]
            x = g.step(x, u, w, noise[k, i])
            if k == 14:
                break
            u = c.step(x, w)
            cells.append(c.memory["cell"]), qs.append(c.memory["q"]), us.append(u)
        np.testing.assert_array_equal(r.keep_cell[i, :15], cells)
        np.testing.assert_array_equal(r.keep_q[i, :15], qs)
        # the two paths propagate x with two implementations of φ (numpy's sin here, the compiled
        # math.sin in the kernel), which may differ by an ulp: the inputs agree to a few ulps
        np.testing.assert_array_max_ulp(r.keep_u[i, :, 0], np.concatenate(us), maxulp=4)
        np.testing.assert_allclose(r.keep_y[i, -1, 0], g.output(x)[0], rtol=0, atol=1e-12)


def test_dfa_state_follows_concrete_output():
    g, ab, spec, rel, syn, c = setup_2d(H=5)
    x0 = np.array([0.1, 0.0])                    # y0 = 0.1 ∈ [-0.2, 0.2]: q̄0 = q1
    c.reset(x0)
    c.step(x0)
    assert spec.dfa.states[c.memory["q"]] == "q1"
    x0 = np.array([0.5, 0.0])
    c.reset(x0)
    c.step(x0)
    assert spec.dfa.states[c.memory["q"]] == "q0"


def test_input_faults_are_counted_not_clipped():
    g, ab, spec, rel, syn, c = setup_2d(U=(-1e-3, 1e-3), H=6)
    x0 = np.array([0.42, -0.18])
    c.reset(x0)
    u = c.step(x0)
    want = c.interface(x0, ab.centers[c.memory["cell"]], ab.u_hat[c.memory["ui"]])
    np.testing.assert_array_equal(u, want)
    assert abs(u[0]) > 1e-3 and c.faults == 1
    r = c.simulate_block(x0, c.initial_cell(x0), np.random.default_rng(0).standard_normal((6, 50, 2)),
                         np.random.default_rng(1).random((6, 50, 1)), n_keep=50)
    out = (np.abs(r.keep_u[..., 0]) > 1e-3 + 1e-9).sum(axis=1)
    np.testing.assert_array_equal(r.faults, out)
    assert r.faults.sum() > 0
    assert np.abs(r.keep_u).max() > 1e-3          # applied as computed


def test_rank_deficient_noise_refused():
    g_ok = game_2d()
    g_bad = game_2d(R=((0.05, 0.05), (0.0, 0.0)))
    ab = Abstraction(game=g_ok, grid=UniformGrid(Box([-1.0, -1.0], [1.0, 1.0]), [0.1, 0.1]),
                     u_hat=input_points(Box([-0.5], [0.5]), [0.1], "u"), w_hat=np.zeros((1, 1)))
    spec = Spec.from_config(dict(REACH, horizon=2))
    rel = Relation(M=np.eye(2), K=np.zeros((1, 2)), L=None, epsilon=0.3, delta=0.0)
    syn = fake_synthesis(2, 2, ab.grid.size, ab.u_hat.shape[0])
    with pytest.raises(NoiseError) as err:
        RefinedController(g_bad, ab, spec, rel, syn)
    assert isinstance(err.value, ReproError) and "full column rank" in str(err.value)


def test_phi_is_absorbing_and_latency_recorded():
    g, ab, spec, rel, syn, c = setup_2d(H=10)
    x0 = np.array([0.95, 0.95])
    c.reset(x0)
    u = c.step(x0)
    x = g.step(x0, u, np.zeros(1), np.array([30.0, 30.0]))     # far out of the region
    u = c.step(x, np.zeros(1))
    assert c.memory["cell"] == -1
    x = np.array([0.0, 0.0])
    c.step(x, np.zeros(1))
    assert c.memory["cell"] == -1
    assert len(c.latencies) == 3 and all(t > 0 for t in c.latencies)


def test_the_interface_slope_is_the_mean_value_slope_even_when_F_e_is_tiny():
    """Issue 21 §4: the quotient (φ(Fx) − φ(FPx̂))/F(x − Px̂) loses every digit as F(x − Px̂) → 0; the
    product forms the interface uses stay within a few ulps of the true slope, inside [b_lo, b_hi]."""
    import math

    from flint import arb, ctx

    from repro.core.controller import _slope

    rng = np.random.default_rng(5)
    old = ctx.prec
    ctx.prec = 128
    bad_quotients = 0
    try:
        for code, (lo, hi), fn in ((1, (-1.0, 1.0), math.sin), (2, (0.0, 1.0), math.tanh)):
            for _ in range(300):
                a = float(rng.uniform(-3, 3))
                c = math.nextafter(a, math.inf) if rng.uniform() < 0.5 else a + float(rng.uniform(-1e-9, 1e-9))
                fe = a - c                                       # exact (Sterbenz)
                if fe == 0.0:
                    continue
                A, Cc = arb(a), arb(c)
                true = ((A.sin() - Cc.sin()) if code == 1 else (A.tanh() - Cc.tanh())) / (A - Cc)
                b = _slope(code, a, c, fe, lo, hi)
                assert lo <= b <= hi
                assert abs(arb(b) - true) < 1e-12, (code, a, c, b, float(true.mid()))
                q = (fn(a) - fn(c)) / fe
                bad_quotients += not (lo <= q <= hi) or abs(q - float(true.mid())) > 1e-3
    finally:
        ctx.prec = old
    assert bad_quotients > 0          # the quotient it replaces is not a slope there
