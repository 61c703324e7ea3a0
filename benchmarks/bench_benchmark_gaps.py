"""What closes the gap of a benchmark row: the bound against the ε-shrinkage of the labels, the grid and Û′.

Measures, for ``experiment=benchmarks/<name>`` (default ``bas4d_arch19``), the certified bound at x0 and its
maximum over the cells

* on the run's own abstraction and relation, with the labels shrunk by ε' ∈ {ε, ε/2, 0} instead of ε (ε' < ε is
  **not** a certificate: it is the part of the bound the shrinkage costs, i.e. what a grid with a smaller ε could
  at most recover on this abstraction), and
* for each ``--variant`` override set (a finer grid, another Û′), the certified bound of that run.

Usage: ``python benchmarks/bench_benchmark_gaps.py [name] [--variant "abstraction.eta=[...]" ...]``.
Prints one line per measurement (ε', bound at x0, max over cells, seconds).

``--chain n [n ...]``: for the integrator chain of dimension n (the model of conf/model/arch_integrator_chain_*.yaml)
reduced to ŝ = 1 and 2 (P from (A − λI)⁻¹B, λ = 0.99, 0.97), the smallest ε that any SDP solution of Algorithm 1
on a (κ, ε) grid supports (γ̃/(1 − √κ_min)), beside the largest input-feasible ε of that solution: no relation
exists on that grid when the first exceeds the second (or the target's half-width 8).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from repro.core.synthesis import synthesize
from repro.framework.config import compose_experiment
from repro.framework.stages import build_setup, initial_points, initial_state, label_epsilon


def bounds(setup, cfg, eps: float) -> tuple[float, float, float]:
    """(bound at x0, best bound over the cells, seconds) with the labels shrunk by ``eps``."""
    t0 = time.perf_counter()
    res = synthesize(setup.abstraction, setup.spec, eps, float(setup.relation.delta), store_adversary=False)
    x0, x0_hat = initial_points(cfg["initial"])
    init = initial_state(x0, x0_hat, setup.game, setup.abstraction, setup.reduction, setup.relation, setup.spec,
                         res)
    V0 = np.asarray(res.V[init.q0_bar], float)
    if res.problem == "satisfaction":
        return init.value, float(V0.max()), time.perf_counter() - t0
    return 1.0 - init.value, 1.0 - float(V0.min()), time.perf_counter() - t0


def chain_scan(n: int, delta: float = 1e-9) -> None:
    """The smallest ε Algorithm 1's SDP solutions support for the integrator chain n, reduced to ŝ = 1, 2."""
    import math

    from repro.core.abstraction import UniformGrid, input_points
    from repro.core.models import Box, Game
    from repro.core.reduction import default_R_tilde, reduce_game
    from repro.relation import RelationSDP, certify, input_constraint_alphas

    A, B = np.eye(n), np.zeros((n, 1))
    for i in range(n):
        for j in range(i + 1, n):
            A[i, j] = 0.1 ** (j - i) / math.factorial(j - i)
        B[i, 0] = 0.1 ** (n - i) / math.factorial(n - i)
    game = Game(A=A, B=B, C=np.eye(n), D=np.zeros((n, 1)), E=np.zeros(n), F=np.zeros(n), R=0.1 * np.eye(n),
                U=Box([-1.0], [1.0]), W=Box([0.0], [0.0]))
    for lams in ([0.99], [0.99, 0.97]):
        P = np.hstack([np.linalg.solve(A - lam * np.eye(n), B) for lam in lams])
        P = P / np.abs(P).max(axis=0)
        s_hat, up = P.shape[1], 0.02
        red = reduce_game(game, P, B_r=np.eye(s_hat), U_r=Box([-up] * s_hat, [up] * s_hat), W_r=Box([0.0], [0.0]))
        grid = UniformGrid(Box([-1.0] * s_hat, [1.0] * s_hat), [0.05] * s_hat)
        u_pts = input_points(Box([-up] * s_hat, [up] * s_hat), [up] * s_hat, "u")
        Rt = default_R_tilde(game.B, red.P, red.game_r.B)
        alphas = input_constraint_alphas(game, red, Rt, grid.centers(), u_pts)
        sdp = RelationSDP(game, alphas)
        gkw = dict(R_tilde=Rt, eta=[0.05] * s_hat, u_prime_points=u_pts, w_hat_points=np.zeros((1, 1)),
                   M_tilde=1.0, eps_tilde=0.0, delta=delta)
        best = None
        for eps in (1.0, 4.0, 8.0):
            for kappa in (0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999):
                sol = sdp.solve(kappa, eps)
                if sol.M is None:
                    continue
                cert = certify(game, red, sol.M, sol.K, sol.L, alphas=alphas, gamma_kwargs=gkw)
                if "epsilon_needed" in cert and (best is None or cert["epsilon_needed"] < best[0]):
                    best = (cert["epsilon_needed"], eps, kappa, cert["eps_input"], cert["gamma"]["gamma2"])
        print(f"integrator chain n = {n}, ŝ = {s_hat}: " + ("no SDP solution on the grid" if best is None else
              f"smallest ε supported {best[0]:.3g} (SDP at ε = {best[1]:g}, κ = {best[2]:g}; its input-feasible "
              f"ε {best[3]:.3g}, γ2 = {best[4]:.3g})"), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name", nargs="?", default="bas4d_arch19")
    ap.add_argument("--variant", action="append", default=[], help="override set, space-separated")
    ap.add_argument("--no-shrinkage", action="store_true", help="skip the ε' scan")
    ap.add_argument("--chain", type=int, nargs="*", help="scan Algorithm 1 for the integrator chain of these n")
    args = ap.parse_args()
    if args.chain:
        for n in args.chain:
            chain_scan(n)
        return
    base = ["tracking=none", "validation.enabled=false"]
    cfg = compose_experiment(f"benchmarks/{args.name}", base)
    t0 = time.perf_counter()
    setup = build_setup(cfg)
    eps = label_epsilon(setup.relation)
    print(f"{args.name}: ε = {eps:.6g}, δ = {setup.relation.delta:g}, {setup.abstraction.n_states} states, "
          f"setup {time.perf_counter() - t0:.1f} s", flush=True)
    if not args.no_shrinkage:
        for e in (eps, eps / 2, 0.0):
            at, best, sec = bounds(setup, cfg, e)
            tag = "certified" if e == eps else "NOT a certificate (labels shrunk by ε' < ε)"
            print(f"  ε' = {e:.4g}: bound at x0 {at:.6f}, max over cells {best:.6f} ({sec:.1f} s; {tag})",
                  flush=True)
    for variant in args.variant:
        t0 = time.perf_counter()
        vcfg = compose_experiment(f"benchmarks/{args.name}", base + variant.split())
        vs = build_setup(vcfg)
        e = label_epsilon(vs.relation)
        at, best, _ = bounds(vs, vcfg, e)
        print(f"  [{variant}]: ε = {e:.6g}, {vs.abstraction.n_states} states: bound at x0 {at:.6f}, "
              f"max over cells {best:.6f} (certified; {time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
