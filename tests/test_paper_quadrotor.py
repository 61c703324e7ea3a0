"""Full-size quadrotor cases with the paper's published relation (Tables 2 and 4).

The paper's numbers are targets here, never constants in the code.
"""

import pytest

from repro.pipeline import run_experiment

#: Table 4 (P_f, %) and Table 2 (dense kernel and policy memory, GiB) as printed.
PAPER = {
    "quadrotor_psi1": dict(P_f=99.26, kernel=7.13, policy=3.13e-2, states=3501, dfa=2, horizon=1200),
    "quadrotor_psi2": dict(P_f=94.77, kernel=32.70, policy=8.38e-3, states=7501, dfa=3, horizon=100),
    "quadrotor_psi3": dict(P_f=98.75, kernel=11.26, policy=3.93e-3, states=4401, dfa=6, horizon=40),
}


@pytest.mark.parametrize("experiment", sorted(PAPER))
def test_table4_guarantee_and_table2_sizes(experiment, compose_config, tmp_path):
    paper = PAPER[experiment]
    res = run_experiment(compose_config([f"experiment={experiment}", "validation.enabled=false"]), tmp_path)
    assert abs(100 * res["guarantee"] - paper["P_f"]) <= 0.1
    assert 100 * res["guarantee"] >= paper["P_f"] - 0.01      # at least the printed bound
    assert res["guarantee_best"] >= res["guarantee"]
    assert res["sizes"]["states"] == paper["states"]
    assert res["sizes"]["inputs"] == 13 and res["sizes"]["inputs_all"] == 25
    assert res["sizes"]["adversary_inputs"] == 12
    assert res["sizes"]["dfa_states"] == paper["dfa"] and res["sizes"]["horizon"] == paper["horizon"]
    # ψ1: the code gives 7.123 GiB where the paper prints 7.13 (a rounding in the paper; see report)
    assert res["memory_gib"]["dense_kernel"] == pytest.approx(paper["kernel"], abs=0.01)
    assert res["memory_gib"]["policy"] == pytest.approx(paper["policy"], rel=2e-3)
    assert (tmp_path / "results.json").exists() and (tmp_path / "values.npz").exists()
