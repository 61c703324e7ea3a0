"""Full-size quadrotor cases with the paper's published relation (Tables 2 and 4).

The paper's numbers are targets here, never constants in the code.  Three sources:

* ``PAPER``: Tables 2 and 4 as printed (P_f in %, memory in GiB);
* ``NOTES``: the operator values at the paper's initial cells recomputed independently
  (``shared/NOTES.md``, six decimals): ψ1 worst-case violation 0.007353, ψ2 and ψ3 robust
  satisfaction 0.947716 and 0.987531;
* ``PINNED``: what this code computes, to full digits (δ = 0, so the choice between the
  paper's (1 − δ) operator and the sound δ operator does not matter).  They agree with
  ``NOTES`` to its printed digits (|Δ| ≤ 3.2e-7) and are pinned to 2e-6; the band
  truncation of the fast operator (≤ ~1e-12 per row) moves them by < 2e-9 over H = 1200.
"""

import pytest

from repro.tasks.runner import run as run_experiment

#: Table 4 (P_f, %) and Table 2 (dense kernel and policy memory, GiB) as printed.
PAPER = {
    "quadrotor_psi1": dict(P_f=99.26, kernel=7.13, policy=3.13e-2, states=3501, dfa=2, horizon=1200),
    "quadrotor_psi2": dict(P_f=94.77, kernel=32.70, policy=8.38e-3, states=7501, dfa=3, horizon=100),
    "quadrotor_psi3": dict(P_f=98.75, kernel=11.26, policy=3.93e-3, states=4401, dfa=6, horizon=40),
}
#: operator value V_H(x̂0, q̄0) recomputed independently (shared/NOTES.md)
NOTES = {"quadrotor_psi1": 0.007353, "quadrotor_psi2": 0.947716, "quadrotor_psi3": 0.987531}
#: operator value computed by this code (printed with repr and pinned)
PINNED = {"quadrotor_psi1": 0.00735280365055225, "quadrotor_psi2": 0.9477160134543697,
          "quadrotor_psi3": 0.9875306774378869}
#: the paper's initial cells (shared/NOTES.md)
X0_HAT = {"quadrotor_psi1": [0.19, 0.19], "quadrotor_psi2": [0.59, 0.10], "quadrotor_psi3": [-0.47, 0.44]}
GIB = 2 ** 30


@pytest.mark.parametrize("experiment", sorted(PAPER))
def test_table4_guarantee_and_table2_sizes(experiment, compose_config, tmp_path):
    paper = PAPER[experiment]
    res = run_experiment(compose_config([f"experiment={experiment}", "validation.enabled=false"]), tmp_path)
    assert res["x0_hat"] == pytest.approx(X0_HAT[experiment], abs=1e-12)
    value = res["value"]
    assert abs(value - NOTES[experiment]) <= 5e-7            # the independent value, to its printed digits
    assert abs(value - PINNED[experiment]) <= 2e-6
    guarantee = 1 - value if experiment == "quadrotor_psi1" else value   # ψ1 is a violation problem
    assert res["guarantee"] == pytest.approx(guarantee, abs=1e-15)
    assert abs(100 * res["guarantee"] - paper["P_f"]) <= 0.005            # Table 4 to its printed digits
    assert res["guarantee_best"] >= res["guarantee"]
    assert res["sizes"]["states"] == paper["states"]
    assert res["sizes"]["inputs"] == 13 and res["sizes"]["inputs_all"] == 25
    assert res["sizes"]["adversary_inputs"] == 12
    assert res["sizes"]["dfa_states"] == paper["dfa"] and res["sizes"]["horizon"] == paper["horizon"]
    # memory as the paper counts it: |X̂|² · |Û′| · |Ŵ| and |X̂| · |Q| · H entries of 4 bytes
    n = paper["states"]
    assert res["memory_gib"]["dense_kernel"] == pytest.approx(n * n * 13 * 12 * 4 / GIB, rel=1e-12)
    assert res["memory_gib"]["policy"] == pytest.approx(n * paper["dfa"] * paper["horizon"] * 4 / GIB, rel=1e-12)
    assert f"{res['memory_gib']['policy']:.2e}" == f"{paper['policy']:.2e}"
    if experiment == "quadrotor_psi1":
        # 3501² · 13 · 12 · 4 B = 7.1231 GiB, which prints as 7.12: the paper's 7.13 disagrees in
        # its last digit (it would take 3502 states, 7.1272 GiB, against its own |X̂| = 3501;
        # ψ2 and ψ3 agree to the printed digits)
        assert res["memory_gib"]["dense_kernel"] == pytest.approx(7.1231, abs=5e-5)
        assert f"{res['memory_gib']['dense_kernel']:.2f}" == "7.12" != f"{paper['kernel']:.2f}"
    else:
        assert f"{res['memory_gib']['dense_kernel']:.2f}" == f"{paper['kernel']:.2f}"
    assert (tmp_path / "results.json").exists() and (tmp_path / "values.npz").exists()
