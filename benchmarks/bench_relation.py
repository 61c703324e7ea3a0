"""Benchmark of Algorithm 1 (repro.relation.find_relation) on the paper's three systems.

Prints, per system: the ε found, κ, the number of SDPs solved, wall time, SDP
time and peak resident memory (resource.getrusage, KiB on Linux).  Run as

    python benchmarks/bench_relation.py [--solver CLARABEL|SCS] [--chi2 sqrt|literal] [--deltas]
"""

from __future__ import annotations

import argparse
import resource
import time

from repro.framework.testing import paper_case
from repro.relation import find_relation

ABS_KEYS = ("eta", "u_prime_points", "w_hat_points", "x_hat_points", "M_tilde", "eps_tilde")
#: the ε search ranges: the paper's, and a wider one for the running example
RANGES = {"quadrotor": [0.05, 0.4], "running_example": [0.01, 2.0], "comparison": [0.05, 1.0]}


def run(name: str, delta: float | None = None, solver: str = "CLARABEL", chi2: str = "sqrt") -> dict:
    """Run Algorithm 1 on one system and return its statistics."""
    case = paper_case(name)
    delta = case["delta"] if delta is None else delta
    t0 = time.perf_counter()
    rel = find_relation(case["game"], case["reduction"], delta=delta, eps_range=RANGES[name], solver=solver,
                        chi2_reading=chi2, u_prime=case["u_prime"], **{k: case[k] for k in ABS_KEYS})
    wall = time.perf_counter() - t0
    margins = {k: v for k, v in rel.verification["margins"].items() if k != "M_symmetric"}
    return {"system": name, "delta": delta, "epsilon": rel.epsilon, "paper_epsilon": case["paper_epsilon"],
            "kappa": rel.kappa, "n_sdp": rel.search["n_sdp"], "wall_s": wall, "sdp_s": rel.search["sdp_time_s"],
            "min_margin": min(margins.values()), "valid": rel.verification["valid"],
            "peak_rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", default="CLARABEL", choices=["CLARABEL", "SCS"])
    ap.add_argument("--chi2", default="sqrt", choices=["sqrt", "literal"])
    ap.add_argument("--deltas", action="store_true", help="also the running example for δ ∈ {1e-3, 1e-4, 1e-6, 1e-9}")
    args = ap.parse_args()
    jobs = [(n, None) for n in ("quadrotor", "running_example", "comparison")]
    if args.deltas:
        jobs += [("running_example", d) for d in (1e-3, 1e-4, 1e-6, 1e-9)]
    print(f"solver={args.solver} chi2_reading={args.chi2}")
    print(f"{'system':<16} {'delta':>7} {'epsilon':>9} {'paper':>7} {'kappa':>7} {'SDPs':>5} "
          f"{'wall[s]':>8} {'sdp[s]':>7} {'min margin':>11} {'valid':>5} {'peak RSS[MiB]':>13}")
    for name, delta in jobs:
        r = run(name, delta, args.solver, args.chi2)
        print(f"{r['system']:<16} {r['delta']:>7.0e} {r['epsilon']:>9.5f} {r['paper_epsilon']:>7.4f} "
              f"{r['kappa']:>7.4f} {r['n_sdp']:>5d} {r['wall_s']:>8.2f} {r['sdp_s']:>7.2f} "
              f"{r['min_margin']:>11.2e} {str(r['valid']):>5} {r['peak_rss_kib'] / 1024:>13.1f}")


if __name__ == "__main__":
    main()
