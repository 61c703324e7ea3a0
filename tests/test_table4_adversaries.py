"""Table 4 against every Player II strategy: the formal bound holds empirically.

The full-size check (10⁵ realisations, ψ, ψ1, ψ2, ψ3) is a sweep recorded in the README;
here ψ3 and ψ run at full size with 10⁴ realisations per strategy.
"""

import pytest

from repro.tasks.runner import run as run_experiment

ADVERSARIES = ["uniform", "extremes", "worst_case", "greedy"]


@pytest.mark.parametrize("experiment", ["quadrotor_psi3", "running_example_psi"])
@pytest.mark.parametrize("adversary", ADVERSARIES)
def test_clopper_pearson_lower_bound_at_least_P_f(experiment, adversary, compose_config, tmp_path):
    cfg = compose_config([f"experiment={experiment}", f"validation.adversary={adversary}",
                          "validation.n_runs=10000", "validation.latency_steps=10"])
    res = run_experiment(cfg, None)
    emp = res["empirical"]
    assert emp["adversary"] == adversary and emp["n_runs"] == 10000
    assert emp["ci_low"] >= res["guarantee"], (emp, res["guarantee"])
    assert emp["input_faults"] == 0
