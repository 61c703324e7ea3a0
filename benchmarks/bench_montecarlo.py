"""Monte Carlo benchmark: quadrotor ψ1 (Section 6.2), 1e5 realisations × 1200 steps.

Usage:  python benchmarks/bench_montecarlo.py [--n-runs 100000] [--n-jobs -1] [--executor loky]
                                              [--adversary uniform] [--plot out.png]

Prints the synthesis time, the Monte Carlo wall time, the peak RSS (this process
and its children), P_e with its 99 % Clopper–Pearson interval and the per-step
controller latency.  Goal: ≤ 60 s for the Monte Carlo on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import numpy as np

from repro.core.synthesis import synthesize
from repro.core.validation import monte_carlo
from repro.framework.config import compose_experiment
from repro.framework.stages import build_setup


def quadrotor_psi1(horizon: int = 1200):
    """Game, abstraction, spec and (verified) relation of ``experiment=quadrotor_psi1``."""
    setup = build_setup(compose_experiment("quadrotor_psi1", [f"spec.horizon={horizon}", "cache.enabled=false"]))
    return setup.game, setup.abstraction, setup.spec, setup.relation


def peak_rss_mib() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return own, kids


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-runs", type=int, default=100_000)
    ap.add_argument("--horizon", type=int, default=1200)
    ap.add_argument("--n-jobs", type=int, default=-1)
    ap.add_argument("--executor", default="loky")
    ap.add_argument("--adversary", default="uniform")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk-size", type=int, default=None)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()

    game, ab, spec, rel, = quadrotor_psi1(args.horizon)
    t0 = time.perf_counter()
    syn = synthesize(ab, spec, rel.epsilon, rel.delta, store_adversary=args.adversary == "worst_case")
    t_syn = time.perf_counter() - t0
    x0 = np.array([0.2, 0.2])
    cell0 = int(ab.grid.locate([[0.19, 0.19]])[0])
    v = syn.value_at(cell0, spec.dfa.delta[spec.dfa.initial, spec.labelling.label(game.output(x0))[0]])
    print(f"synthesis: {t_syn:.1f} s, P_f >= {100 * syn.guarantee(v):.3f} %")

    t0 = time.perf_counter()
    res = monte_carlo(game, ab, spec, rel, syn, None, x0, cell0, n_runs=args.n_runs,
                      adversary=args.adversary, seed=args.seed, executor=args.executor,
                      n_jobs=args.n_jobs, chunk_size=args.chunk_size)
    t_mc = time.perf_counter() - t0
    own, kids = peak_rss_mib()
    s = res.summary()
    print(f"monte carlo: {args.n_runs} x {spec.horizon} steps in {t_mc:.1f} s "
          f"(simulation {res.meta['simulation_seconds']:.1f} s CPU in workers), "
          f"peak RSS {own:.0f} MiB (main), {kids:.0f} MiB (largest worker)")
    print(f"P_e = {100 * s['p']:.3f} %  99% CI [{100 * s['ci_low']:.3f}, {100 * s['ci_high']:.3f}] %")
    print(f"step latency {s['step_latency_ms'] * 1e3:.1f} us; breaches/step {s['breaches_per_step']:.3g} "
          f"(delta = {rel.delta}); input faults {s['input_faults']}")
    print(json.dumps({"summary": s, "details": res.details(), "t_synthesis": t_syn, "t_mc": t_mc,
                      "peak_rss_mib": {"main": own, "children": kids}}, default=float))
    if args.plot:
        from repro.plots import plot_trajectories
        plot_trajectories(res, spec, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
