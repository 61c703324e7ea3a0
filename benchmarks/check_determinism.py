"""Print what a number depends on: Algorithm 1's results and certified values, with digests.

Run it under different environments (thread counts, ``OPENBLAS_CORETYPE``, solver releases) and
compare the outputs line by line::

    python benchmarks/check_determinism.py --out a.json
    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/check_determinism.py --out b.json
    OPENBLAS_CORETYPE=Zen python benchmarks/check_determinism.py --out c.json
    python benchmarks/check_determinism.py --compare a.json b.json c.json

For each case of the test suite's Algorithm 1 runs it prints ε, κ and SHA-256 digests of M and K,
and for two paper experiments the certified guarantee and digests of V and the policy.
"""

from __future__ import annotations

import argparse
import hashlib
import os

import numpy as np

from _digests import compare, emit


def _digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, float)).tobytes()).hexdigest()[:16]


def algorithm1() -> dict:
    from repro.framework.testing import paper_case
    from repro.relation import find_relation

    keys = ("eta", "u_prime_points", "w_hat_points", "x_hat_points", "M_tilde", "eps_tilde")
    cases = {"running_example/sqrt": ("running_example", dict(delta=1e-3, eps_range=[0.01, 2.0])),
             "running_example/literal": ("running_example", dict(delta=1e-3, eps_range=[0.01, 2.0],
                                                                 chi2_reading="literal")),
             "quadrotor": ("quadrotor", dict(delta=0.0)),
             "comparison": ("comparison", dict(delta=0.1, eps_range=[0.05, 1.0]))}
    out = {}
    for name, (case_name, kw) in cases.items():
        case = paper_case(case_name)
        kw = dict(kw)
        kw.setdefault("eps_range", case["eps_range"])
        extra = {"u_prime": case["u_prime"]} if case.get("u_prime") is not None else {}
        rel = find_relation(case["game"], case["reduction"], **kw, **extra, **{k: case[k] for k in keys})
        out[name] = {"epsilon": rel.epsilon, "kappa": rel.kappa, "M": _digest(rel.M), "K": _digest(rel.K),
                     "L": None if rel.L is None else _digest(rel.L), "n_sdp": rel.search["n_sdp"]}
    return out


def certified() -> dict:
    import repro

    out = {}
    for name in ("quadrotor_psi3", "running_example_psi"):
        p = repro.Problem.from_experiment(name, ["cache.enabled=false"])
        s = p.solve()
        out[name] = {"guarantee": s.guarantee_at(p.x0), "epsilon": p.relation.epsilon,
                     "V": _digest(s.V), "policy": _digest(s.policy.astype(float))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs="+", help="compare outputs of earlier runs")
    ap.add_argument("--out", help="write the JSON here (default: stdout)")
    args = ap.parse_args()
    if args.compare:
        return compare(args.compare, lambda record: {s: record[s] for s in ("algorithm1", "certified")})
    from repro.framework.provenance import environment

    env = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                          "OPENBLAS_CORETYPE")}
    record = {"environment": environment(), "variables": env, "algorithm1": algorithm1(), "certified": certified()}
    emit(record, args.out, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
