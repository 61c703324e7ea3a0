"""Monte Carlo validation: exact agreement, reproducibility across chunking, workers and backends."""

import numpy as np
import pytest
from scipy.special import ndtr

from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.core.validation import SUMMARY_KEYS, clopper_pearson, monte_carlo
from repro.relation import Relation
from repro.spec.automata import Spec

SIGMA = 0.1
REACH = dict(name="reach", problem="satisfaction", states=["q0", "q1"], initial="q0",
             accepting=["q1"], labels={"t": "[-0.2,0.2]", "o": "else"}, sink_letter="o",
             transitions={"q0": {"t": "q1", "o": "q0"}, "q1": "q1"})


def system_1d(H=2, adversary=False):
    W = Box([-0.05], [0.05]) if adversary else Box([0.0], [0.0])
    g = Game(A=[[0.9]], B=[[1.0]], C=[[1.0]], D=[[1.0 if adversary else 0.0]], E=[[0.0]], F=[[0.0]],
             R=[[SIGMA]], U=Box([-1.0], [1.0]), W=W)
    w_hat = input_points(W, [0.05], "w")
    ab = Abstraction(game=g, grid=UniformGrid(Box([-1.0], [1.0]), [0.05]),
                     u_hat=input_points(Box([-0.5], [0.5]), [0.1], "u"), w_hat=w_hat)
    spec = Spec.from_config(dict(REACH, horizon=H))
    rel = Relation(M=np.eye(1), K=[[-0.5]], L=None, epsilon=0.05, delta=0.0)
    syn = synthesize(ab, spec, rel.epsilon, rel.delta, progress=False)
    return g, ab, spec, rel, syn


@pytest.fixture(scope="module")
def sys2():
    return system_1d(H=2)


def exact_two_step(g, ab, spec, rel, syn, x0):
    """P{y(k) ∈ [-0.2, 0.2] for some k ≤ 2} by quadrature over ς(0) (x̂(1) is piecewise constant in it)."""
    lo, hi = -0.2, 0.2
    cell0 = int(ab.grid.locate([x0])[0])
    xh0 = ab.centers[cell0, 0]
    K = rel.K[0][0]
    u0 = K * (x0 - xh0) + ab.u_hat[syn.policy[0, 0, cell0], 0]
    z = np.linspace(-12, 12, 2_400_001)
    dz = z[1] - z[0]
    wz = np.exp(-0.5 * z ** 2) / np.sqrt(2 * np.pi) * dz
    x1 = 0.9 * x0 + u0 + SIGMA * z
    in1 = (x1 >= lo) & (x1 <= hi)
    cell1 = ab.grid.locate((0.9 * xh0 + ab.u_hat[syn.policy[0, 0, cell0], 0] + SIGMA * z)[:, None])
    safe = np.where(cell1 >= 0, cell1, 0)
    uh1 = np.where(cell1 >= 0, ab.u_hat[syn.policy[1, 0, safe], 0], 0.0)
    xh1 = np.where(cell1 >= 0, ab.centers[safe, 0], x1)     # φ: fallback x̄ = x (P = I)
    mu2 = 0.9 * x1 + K * (x1 - xh1) + uh1
    p2 = ndtr((hi - mu2) / SIGMA) - ndtr((lo - mu2) / SIGMA)
    return float(np.sum(wz * np.where(in1, 1.0, p2)))


def test_exact_two_step_probability(sys2):
    g, ab, spec, rel, syn = sys2
    x0 = np.array([0.9])
    exact = exact_two_step(g, ab, spec, rel, syn, 0.9)
    res = monte_carlo(g, ab, spec, rel, syn, None, x0, n_runs=40_000, seed=11, executor="serial",
                      block_size=5000, latency_steps=0)
    s = res.summary()
    assert set(s) == set(SUMMARY_KEYS)
    assert s["ci_low"] <= exact <= s["ci_high"], (exact, s)
    assert 0.2 < exact < 0.95
    assert s["input_faults"] == 0


def test_exact_one_step_violation():
    """ψ1-like violation spec, H = 1: P_e = P{y(1) ∈ [-0.7, 0.7]} in closed form."""
    g, ab0, _, rel, _ = system_1d(H=1)
    ab = Abstraction(game=g, grid=ab0.grid, u_hat=np.zeros((1, 1)), w_hat=ab0.w_hat)   # Û′ = {0}
    spec = Spec.from_config(dict(name="psi1", problem="violation", horizon=1, states=["q0", "q1"],
                                 initial="q0", accepting=["q1"],
                                 labels={"p1": "[-0.7,0.7]", "p2": "else"}, sink_letter="p2",
                                 transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"}))
    syn = synthesize(ab, spec, rel.epsilon, rel.delta, progress=False)
    x0 = 0.69
    cell0 = int(ab.grid.locate([[x0]])[0])
    u0 = -0.5 * (x0 - ab.centers[cell0, 0]) + ab.u_hat[syn.policy[0, 0, cell0], 0]
    mu = 0.9 * x0 + u0
    exact = ndtr((0.7 - mu) / SIGMA) - ndtr((-0.7 - mu) / SIGMA)
    res = monte_carlo(g, ab, spec, rel, syn, None, [x0], n_runs=30_000, seed=2, executor="serial",
                      latency_steps=0)
    lo, hi = res.interval()
    assert lo <= exact <= hi and 0.5 < exact < 0.95


def _same(a, b):
    assert a.outcome_digest == b.outcome_digest       # every realisation's outcome, bit for bit
    np.testing.assert_array_equal(a.hit_histogram, b.hit_histogram)
    assert a.faults_total == b.faults_total
    np.testing.assert_array_equal(a.breach_count, b.breach_count)
    np.testing.assert_array_equal(a.new_breach, b.new_breach)
    for k in a.samples:
        np.testing.assert_array_equal(a.samples[k], b.samples[k])
    sa, sb = a.summary(), b.summary()
    sa.pop("step_latency_ms"), sb.pop("step_latency_ms")
    assert sa == sb


@pytest.fixture(scope="module")
def sys_adv():
    g, ab, spec, rel, _ = system_1d(H=6, adversary=True)
    syn = synthesize(ab, spec, rel.epsilon, rel.delta, progress=False)
    return g, ab, spec, rel, syn


def test_identical_across_chunks_and_jobs(sys_adv):
    g, ab, spec, rel, syn = sys_adv
    kw = dict(n_runs=3000, seed=7, block_size=250, latency_steps=0, n_samples=20)
    a = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="serial", chunk_size=250, **kw)
    b = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="serial", chunk_size=1000, **kw)
    c = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="loky", n_jobs=2, chunk_size=500, **kw)
    d = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="threads", n_jobs=2, **kw)
    for other in (b, c, d):
        _same(a, other)
    assert a.samples["y"].shape == (20, 7, 1)
    e = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="serial", **dict(kw, seed=8))
    assert a.outcome_digest != e.outcome_digest and not np.array_equal(a.samples["y"], e.samples["y"])


def test_loky_and_dask_bit_identical(sys_adv):
    pytest.importorskip("dask.distributed")
    g, ab, spec, rel, syn = sys_adv
    kw = dict(n_runs=2000, seed=3, block_size=200, latency_steps=0, n_samples=10, adversary="uniform")
    a = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="loky", n_jobs=2, **kw)
    b = monte_carlo(g, ab, spec, rel, syn, None, [0.7], executor="dask", n_workers=2, chunk_size=600, **kw)
    _same(a, b)


@pytest.mark.parametrize("adversary", ["lo", "hi", "extremes", "worst_case", "greedy"])
def test_adversaries_run(sys_adv, adversary):
    g, ab, spec, rel, syn = sys_adv
    res = monte_carlo(g, ab, spec, rel, syn, None, [0.7], n_runs=400, seed=1, adversary=adversary,
                      executor="serial", block_size=200, latency_steps=0)
    s = res.summary()
    assert 0.0 <= s["ci_low"] <= s["p"] <= s["ci_high"] <= 1.0
    assert s["adversary"] == adversary
    if adversary == "extremes":
        d = res.details()
        assert d["p_lo"] is not None and d["p_hi"] is not None


def test_greedy_pushes_towards_the_bad_set(sys_adv):
    """From x0 = 0.7 the greedy adversary pushes outward (w = +0.05) more often than W.lo would."""
    g, ab, spec, rel, syn = sys_adv
    kw = dict(n_runs=2000, seed=4, executor="serial", block_size=500, latency_steps=0)
    lo = monte_carlo(g, ab, spec, rel, syn, None, [0.7], adversary="lo", **kw)
    greedy = monte_carlo(g, ab, spec, rel, syn, None, [0.7], adversary="greedy", **kw)
    assert greedy.p <= lo.p


def test_latency_and_summary_contract(sys2):
    g, ab, spec, rel, syn = sys2
    res = monte_carlo(g, ab, spec, rel, syn, None, [0.9], n_runs=100, seed=0, executor="serial",
                      latency_steps=2)
    s = res.summary()
    assert list(s) == list(SUMMARY_KEYS)
    assert s["step_latency_ms"] > 0 and s["breaches_per_step"] >= 0.0


def test_clopper_pearson_edges():
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    lo, hi = clopper_pearson(50, 100)
    assert lo < 0.5 < hi and abs((0.5 - lo) - (hi - 0.5)) < 1e-12


def test_plot_trajectories(sys_adv, tmp_path):
    from repro.plots import plot_trajectories
    g, ab, spec, rel, syn = sys_adv
    res = monte_carlo(g, ab, spec, rel, syn, None, [0.7], n_runs=300, seed=0, executor="serial",
                      block_size=100, latency_steps=0)
    assert res.samples["y"].shape[0] == 100
    out = plot_trajectories(res, spec, tmp_path / "traj.png", dt=0.05)
    data = open(out, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_phase_plot_limits_cover_each_axis_own_regions():
    """The phase plot's limits on axis k hold the samples and the regions' bounds on axis k only."""
    from repro.framework.build import spec_from_config
    from repro.plots import _limits

    spec = spec_from_config(dict(
        name="t", problem="satisfaction", horizon=2, states=["a", "b"], initial="a", accepting=["b"],
        labels={"g": "[0, 1] x [100, 101]", "h": "[2, 3] x [200, 201]", "o": "else"},
        transitions={"a": {"g": "b", "h": "a", "o": "a"}, "b": "b"}), output_dim=2)
    y = np.full((1, 3, 2), 0.5)
    assert _limits(y[..., 0], spec, 0) == pytest.approx((0 - 0.24, 3 + 0.24))
    assert _limits(y[..., 1], spec, 1) == pytest.approx((0.5 - 0.08 * 200.5, 201 + 0.08 * 200.5))
