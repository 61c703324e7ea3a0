"""Digests of every paper experiment's certified numbers, to show that a change kept them bit for bit.

Uses only the public API (``repro.Problem``), so the same file runs on any commit::

    python benchmarks/check_paper_digests.py --out after.json
    git worktree add /tmp/before <commit> && PYTHONPATH=/tmp/before/src python benchmarks/check_paper_digests.py --out before.json
    python benchmarks/check_paper_digests.py --compare before.json after.json

For each experiment it records the relation's ε and δ, the certified guarantee at x0 (``repr``
of the float), SHA-256 digests of the whole value function V and the policy, and a short Monte
Carlo (``--n-runs`` runs, seed 0, uniform adversary): the digest of every realisation's outcome,
of the hit histogram and of the kept trajectories.  ``--compare`` exits 1 when any field differs.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _digests import array_digest, compare, emit

EXPERIMENTS = ("running_example_psi", "quadrotor_psi3", "quadrotor_psi2", "quadrotor_psi1")


def digests(name: str, n_runs: int) -> dict:
    """The certified numbers of one experiment (cache off, so that everything is computed)."""
    import repro

    t = time.perf_counter()
    p = repro.Problem.from_experiment(name, ["cache.enabled=false"])
    s = p.solve()
    out = {"epsilon": repr(float(p.relation.epsilon)), "delta": repr(float(p.relation.delta)),
           "guarantee": repr(s.guarantee_at(p.x0)), "V": array_digest(s.V), "policy": array_digest(s.policy)}
    if n_runs:
        mc = s.simulate(n_runs=n_runs, seed=0, adversary="uniform", executor="serial")
        out["mc_outcomes"] = mc.outcome_digest
        out["mc_hits"] = array_digest(mc.hit_histogram)
        out["mc_samples"] = array_digest(np.concatenate([np.asarray(v, float).ravel() for _, v in sorted(mc.samples.items())]))
    out["seconds"] = round(time.perf_counter() - t, 1)
    return out


def _certified(record: dict) -> dict:
    """The fields compared: every experiment's, without its wall time."""
    return {name: {k: v for k, v in fields.items() if k != "seconds"} for name, fields in record["experiments"].items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs="+", help="compare the JSON outputs of earlier runs")
    ap.add_argument("--out", help="write the JSON here (default: stdout)")
    ap.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS))
    ap.add_argument("--n-runs", type=int, default=2000, help="Monte Carlo runs per experiment (0: none)")
    args = ap.parse_args()
    if args.compare:
        return compare(args.compare, _certified)
    import repro

    record = {"repro": repro.__file__, "experiments": {}}
    for name in args.experiments:
        record["experiments"][name] = digests(name, args.n_runs)
        print(name, record["experiments"][name], file=sys.stderr)
    emit(record, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
