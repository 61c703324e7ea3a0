"""The Bellman operators against a plain-loop reference on a dense kernel."""

import dataclasses

import numpy as np
import pytest

from repro.core.synthesis import synthesize
from systems import (
    brute_force_operator,
    partial_band_1d,
    partial_band_2d,
    partial_band_shift,
    random_abstraction,
    reach_avoid_spec,
    reach_spec,
    sequence_spec,
    stay_spec,
    tiny_quadrotor,
    twice_spec,
)

CASES = [
    ("quadrotor-sat", tiny_quadrotor, lambda: reach_avoid_spec(5, "satisfaction"), 0.0, 0.0),
    ("quadrotor-sat-eps", tiny_quadrotor, lambda: reach_avoid_spec(5, "satisfaction"), 0.03, 0.01),
    ("quadrotor-vio-eps", tiny_quadrotor, lambda: reach_avoid_spec(6, "violation"), 0.05, 0.002),
    ("quadrotor-sequence", tiny_quadrotor, lambda: sequence_spec(5), 0.02, 0.0),
    # labels scaled to the grids of [-1, 1]^s (with the quadrotor's labels V was ≡ 1 and ≡ 0 here)
    ("1d-sin-vio", lambda: random_abstraction(5, 1, nonlinear=True), lambda: stay_spec(0.6, 4), 0.1, 0.01),
    ("2d-dense-sat", lambda: random_abstraction(6, 2), lambda: twice_spec(0.3, 0.8, 4), 0.05, 0.001),
    # partial bands: many cells per σ, so the fast operator truncates bands on long axes
    ("partial-1d-sin-sat", partial_band_1d, lambda: reach_spec(0.1, 0.9, 6), 0.01, 0.0),
    ("partial-2d-sin-sat", lambda: partial_band_2d(5, nonlinear=True), lambda: twice_spec(0.3, 0.8, 3), 0.02, 0.0),
    ("partial-2d-dense-vio", lambda: partial_band_2d(3), lambda: stay_spec(0.6, 4), 0.03, 0.0),
    ("partial-2d-shift-vio", partial_band_shift, lambda: stay_spec(0.2, 5), 0.01, 0.0),
]


@pytest.mark.parametrize("operator", ["sound", "paper"])
@pytest.mark.parametrize("name,make_ab,make_spec,eps,delta", CASES, ids=[c[0] for c in CASES])
def test_operator_matches_brute_force(name, make_ab, make_spec, eps, delta, operator):
    ab, spec = make_ab(), make_spec()
    res = synthesize(ab, spec, eps, delta, operator=operator)
    V_ref, _, per_input = brute_force_operator(ab, spec, eps, delta, operator)
    live_mask = spec.dfa.can_reach_accepting() & ~spec.dfa.accepting_mask()
    # not vacuous: on the live DFA states some values are strictly inside (0, 1)
    assert np.any((V_ref[live_mask] > 1e-3) & (V_ref[live_mask] < 1 - 1e-3)), name
    # full bands: nothing is truncated, rounding only; partial bands: the fast operator may drop
    # band tails of ≤ ~1e-12 per row and step
    tol = 1e-10 if name.startswith("partial") else 1e-12
    np.testing.assert_allclose(res.V, V_ref[:, :-1], atol=tol, rtol=0)
    np.testing.assert_allclose(res.V_phi, V_ref[:, -1], atol=tol, rtol=0)
    assert res.policy.shape == (spec.horizon, spec.dfa.n_states, ab.grid.size)
    assert res.adversary.shape == (spec.horizon, spec.dfa.n_states, ab.grid.size, ab.u_hat.shape[0])
    # the input ρ_0 picks attains the reference optimum (ties may pick another input)
    live = [q for q in range(spec.dfa.n_states) if spec.dfa.can_reach_accepting()[q]
            and q not in spec.dfa.accepting]
    for q in live:
        chosen = np.take_along_axis(per_input[q], res.policy[0, q][:, None].astype(int), axis=1)[:, 0]
        np.testing.assert_allclose(chosen, V_ref[q, :-1], atol=tol, rtol=0)


@pytest.mark.parametrize("operator", ["sound", "paper"])
@pytest.mark.parametrize("name,make_ab,make_spec,eps,delta", CASES, ids=[c[0] for c in CASES])
def test_values_are_probabilities(name, make_ab, make_spec, eps, delta, operator):
    """Exactly in [0, 1]: on the partial-band systems rows sum to 1 + ulp in floating point, and
    before values were clipped V came out as 1 + 2.2e-16 there."""
    res = synthesize(make_ab(), make_spec(), eps, delta, operator=operator)
    for arr in (res.V, res.V_phi):
        assert np.all((arr >= 0) & (arr <= 1))


def test_adversary_never_helps_player_one():
    ab = tiny_quadrotor()
    spec = reach_avoid_spec(5, "satisfaction")
    with_w = synthesize(ab, spec, 0.02, 0.0).V
    ab0 = dataclasses.replace(tiny_quadrotor(), w_hat=np.zeros((1, 1)))
    without = synthesize(ab0, spec, 0.02, 0.0).V
    assert np.all(with_w <= without + 1e-15)


def test_larger_eps_or_delta_never_helps():
    ab = tiny_quadrotor()
    for problem in ("satisfaction", "violation"):
        spec = reach_avoid_spec(5, problem)
        base = synthesize(ab, spec, 0.02, 0.001).V
        more_eps = synthesize(ab, spec, 0.06, 0.001).V
        more_delta = synthesize(ab, spec, 0.02, 0.01).V
        if problem == "satisfaction":
            assert np.all(more_eps <= base + 1e-15) and np.all(more_delta <= base + 1e-15)
        else:
            assert np.all(more_eps >= base - 1e-15) and np.all(more_delta >= base - 1e-15)


def test_dead_state_closed_form_under_delta():
    ab = tiny_quadrotor()
    spec = reach_avoid_spec(7, "satisfaction")
    res = synthesize(ab, spec, 0.0, 0.01)
    trap = spec.dfa.states.index("q2")
    assert np.all(res.V[trap] == 0.0)
    vio = reach_avoid_spec(7, "violation")
    res = synthesize(ab, vio, 0.0, 0.01)
    assert np.all(res.V[1] == 1.0)  # the accepting (bad) state
    assert res.meta["dead_states"] == []


def test_horizon_monotone_for_reachability():
    ab = tiny_quadrotor()
    values = [synthesize(ab, reach_avoid_spec(h, "satisfaction"), 0.0, 0.0).V[0] for h in (1, 3, 6)]
    assert np.all(values[0] <= values[1] + 1e-15) and np.all(values[1] <= values[2] + 1e-15)


class _FakeClock:
    """perf_counter for synthesis' thread choice: a step costs ``cost[threads]`` seconds."""

    def __init__(self, cost):
        self.cost, self.now, self.used = cost, 0.0, []

    def __call__(self):
        import numba

        n = numba.get_num_threads()
        if len(self.used) % 2:                 # the second call of a step: its end
            self.now += self.cost(n, len(self.used) // 2)
        self.used.append(n)
        return self.now


@pytest.mark.parametrize("slow", ["many", "one", "switch"])
def test_thread_choice_follows_the_faster_setting(monkeypatch, slow):
    import numba

    import repro.core.synthesis as syn

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only: the choice is off")
    numba.set_num_threads(2)
    H = 400

    def cost(n, step):           # 'switch': the many-thread setting becomes slow half-way
        many_slow = slow == "many" or (slow == "switch" and step >= H // 2)
        return (3.0 if n > 1 else 1.0) if many_slow else (1.0 if n > 1 else 2.0)

    clock = _FakeClock(cost)

    class Timed(syn._ThreadChoice):
        def __init__(self, horizon):
            super().__init__(horizon)
            self.clock = clock

    monkeypatch.setattr(syn, "_ThreadChoice", Timed)
    res = syn.synthesize(tiny_quadrotor(), reach_avoid_spec(H, "satisfaction"), 0.02, 0.0, progress=False)
    used = np.array(clock.used[1::2])          # the thread count of each step (at its end)
    assert used.size == H
    monkeypatch.undo()
    assert numba.get_num_threads() == 2        # restored
    first, second = used[:H // 2], used[H // 2:]
    if slow == "many":
        assert np.mean(used == 1) > 0.95
    elif slow == "one":
        assert np.mean(used == 2) > 0.95
    else:
        assert np.mean(first == 2) > 0.9 and np.mean(second[16:] == 1) > 0.9
    # every step's thread count is its own: the results do not depend on it
    numba.set_num_threads(1)
    try:
        one = syn.synthesize(tiny_quadrotor(), reach_avoid_spec(H, "satisfaction"), 0.02, 0.0, progress=False)
    finally:
        numba.set_num_threads(2)
    for a, b in ((res.V, one.V), (res.V_phi, one.V_phi), (res.policy, one.policy), (res.adversary, one.adversary)):
        assert a.tobytes() == b.tobytes()
