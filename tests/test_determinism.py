"""Determinism and kernel sanity (issue 7).

* The same config and seed give the same ``results.json`` (timings and
  peak RSS aside) and bit-identical ``values.npz`` / ``policy.npz``, run
  after run, whatever the executor backend, worker count or chunk size.
* On the paper's full-size quadrotor ψ1 abstraction the factorised operator's
  rows are distributions: Σ_x̂' T̂(x̂'|·) + T̂(φ|·) = 1 within 1e-12, with no NaN
  and no negative probability.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from reference import ref_means, ref_phi_mass, ref_row, ref_sigma
from repro.framework.build import abstraction_from_config, game_from_config
from repro.tasks.runner import run as run_experiment

#: the content cache is off so that every run recomputes the relation check and the synthesis
BASE = ["experiment=quadrotor_psi3", "spec.horizon=4", "validation.n_runs=3000", "cache.enabled=false"]
#: results.json entries that measure the machine (or the cache), not the computation
VOLATILE = [("timings_s",), ("memory_gib", "peak_rss"), ("empirical", "step_latency_ms"), ("cache_hits",)]


def strip(results: dict) -> dict:
    out = copy.deepcopy(results)
    for path in VOLATILE:
        node = out
        for key in path[:-1]:
            node = node.get(key, {})
        node.pop(path[-1], None)
    return out


def run(compose_config, out_dir: Path, extra: list[str]) -> tuple[dict, dict]:
    results = run_experiment(compose_config(BASE + extra), out_dir)
    on_disk = json.loads((out_dir / "results.json").read_text())
    arrays = {}
    for name in ("values.npz", "policy.npz"):
        with np.load(out_dir / name) as data:
            arrays.update({f"{name}:{k}": data[k] for k in data.files})
    assert strip(on_disk) == strip(json.loads(json.dumps(results, default=_plain)))
    return strip(on_disk), arrays


def _plain(obj):
    return obj.tolist() if isinstance(obj, np.ndarray) else obj.item()


def assert_same(a: tuple[dict, dict], b: tuple[dict, dict]) -> None:
    assert a[0] == b[0]
    assert a[1].keys() == b[1].keys()
    for key in a[1]:
        assert np.array_equal(a[1][key], b[1][key]), key


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from hydra import compose, initialize_config_module

    def _compose(overrides):
        with initialize_config_module("repro.conf", version_base="1.3"):
            return compose("config", overrides=overrides)
    return run(_compose, tmp_path_factory.mktemp("ref"), ["executor=local", "executor.n_jobs=1"])


def test_reference_run_is_not_trivial(reference):
    results, arrays = reference
    assert results["empirical"]["n_runs"] == 3000
    assert 0.0 < results["empirical"]["p"] < 1.0
    assert arrays["values.npz:V"].max() > 0.0


def test_same_config_same_results(reference, compose_config, tmp_path):
    assert_same(reference, run(compose_config, tmp_path, ["executor=local", "executor.n_jobs=1"]))


@pytest.mark.parametrize("extra", [
    ["executor=local", "executor.n_jobs=2"],
    ["executor=local", "executor.n_jobs=2", "validation.chunk_size=1000"],
    ["executor=local", "executor.n_jobs=1", "validation.chunk_size=2000"],
    ["executor=local", "executor.backend=threads", "executor.n_jobs=2", "validation.chunk_size=1000"],
], ids=["loky-2", "loky-2-chunk1000", "serial-chunk2000", "threads-2-chunk1000"])
def test_executor_does_not_change_results(reference, compose_config, tmp_path, extra):
    assert_same(reference, run(compose_config, tmp_path, extra))


def test_cached_run_gives_the_same_results(reference, tmp_path):
    """With the content cache on, a miss and then a hit both reproduce the uncached run."""
    from hydra import compose, initialize_config_module

    overrides = [o for o in BASE if not o.startswith("cache.")] + [
        "executor=local", "executor.n_jobs=1", "cache.enabled=true", f"cache.dir={tmp_path / 'cache'}"]

    def _compose(_):
        with initialize_config_module("repro.conf", version_base="1.3"):
            return compose("config", overrides=overrides)
    hits = []
    for name in ("miss", "hit"):
        assert_same(reference, run(_compose, tmp_path / name, []))
        hits.append(json.loads((tmp_path / name / "results.json").read_text()).get("cache_hits", {}))
    assert not hits[0].get("synthesis") and hits[1].get("synthesis") is True


def test_dask_executor_does_not_change_results(reference, compose_config, tmp_path):
    pytest.importorskip("dask.distributed")
    assert_same(reference, run(compose_config, tmp_path,
                               ["executor=dask", "executor.n_workers=2", "validation.chunk_size=1000"]))


def test_full_size_psi1_rows_are_distributions(compose_config):
    cfg = compose_config(["experiment=quadrotor_psi1"])
    game = game_from_config(cfg.model)
    ab = abstraction_from_config(game, cfg.abstraction)
    assert ab.grid.shape == (70, 50)
    kernel = ab.kernel
    for step in kernel.steps:
        for table in (step.probs, step.dense):
            if table is not None:
                assert np.all(np.isfinite(table)) and np.all(table >= 0.0) and np.all(table <= 1.0)
    assert np.all(np.isfinite(kernel.phi_mass))
    assert np.all((kernel.phi_mass >= 0.0) & (kernel.phi_mass <= 1.0))
    n = ab.grid.size
    total = ab.expect(np.ones((1, n)), np.ones(1))
    assert total.shape == (1, n, ab.u_hat.shape[0], ab.w_hat.shape[0])
    assert np.all(np.isfinite(total))
    assert np.abs(total - 1.0).max() <= 1e-12
    phi = ab.expect(np.zeros((1, n)), np.ones(1))
    assert np.all((phi >= 0.0) & (phi <= 1.0))
    # the φ mass of every mean against 1 − Π_k P{lo_k ≤ μ_k + σ_k ς ≤ hi_k} (scipy.stats.norm at
    # the means written out: tests/reference.py)
    means = ref_means(game, ab.centers, ab.u_hat, ab.w_hat)
    np.testing.assert_allclose(phi[0], ref_phi_mass(ab.grid, means, ref_sigma(game)), atol=1e-10, rtol=0)
    inside = ab.expect(np.ones((1, n)), np.zeros(1))
    assert np.all(inside >= -1e-15) and np.all(inside <= 1.0 + 1e-12)
    # some successors do leave the region (the check is not vacuous)
    assert phi.max() > 0.1
    # full rows of T̂ at 300 random (x̂, û, ŵ), from scratch, against expect on a random V: the
    # paper's grid has bands much narrower than its axes (σ = η = 0.02 on 70 × 50 cells)
    rng = np.random.default_rng(1200)
    V = rng.random((1, n))
    v_phi = rng.random(1)
    got = ab.expect(V, v_phi)[0]
    sigma = ref_sigma(game)
    for flat in rng.choice(got.size, size=300, replace=False):
        i, iu, iw = np.unravel_index(flat, got.shape)
        row = ref_row(ab.grid, means[i, iu, iw], sigma)
        assert got[i, iu, iw] == pytest.approx(row[:-1] @ V[0] + row[-1] * v_phi[0], abs=1e-10)
