"""Synthesis time and peak memory for the paper's full-size quadrotor cases (ψ1, ψ2, ψ3).

Each case runs in its own process so that its peak RSS is its own:

    python benchmarks/bench_synthesis.py            # all three
    python benchmarks/bench_synthesis.py --case psi1

Goal on a 2-core machine: ψ1 (3501 states, 13 × 12 inputs, H = 1200) in ≤ 15 s
with peak RSS ≤ 1 GB.  The paper needed a 378 GB machine for the dense kernel.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def run_case(case: str) -> dict:
    from hydra import compose, initialize_config_module

    from repro.abstraction import abstraction_from_config
    from repro.automata import Spec
    from repro.models import Box, Game
    from repro.synthesis import synthesize

    with initialize_config_module("repro.conf", version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment=quadrotor_{case}"])
    game = Game.from_config(cfg.model)
    spec = Spec.from_config(cfg.spec)
    u_prime = Box.from_config(cfg.relation.u_prime)
    t0 = time.perf_counter()
    ab = abstraction_from_config(game, cfg.abstraction, u_prime)
    _ = ab.kernel
    t_kernel = time.perf_counter() - t0
    # warm the compiled kernels (numba caches them on disk after the first run)
    synthesize(ab, Spec.from_config({**cfg.spec, "horizon": 1}), cfg.relation.epsilon, cfg.relation.delta)
    t1 = time.perf_counter()
    res = synthesize(ab, spec, cfg.relation.epsilon, cfg.relation.delta)
    t_syn = time.perf_counter() - t1
    return {"case": case, "states": ab.n_states, "inputs": int(ab.u_hat.shape[0]),
            "adversary_inputs": int(ab.w_hat.shape[0]), "dfa_states": spec.dfa.n_states,
            "horizon": spec.horizon, "kernel_build_s": round(t_kernel, 3),
            "synthesis_s": round(t_syn, 3), "per_step_ms": round(1000 * t_syn / spec.horizon, 3),
            "total_s": round(t_kernel + t_syn, 3),
            "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 2**30,
            "band_entries": ab.kernel.band_entries,
            "dense_kernel_gib": ab.dense_kernel_entries() * 4 / 2**30,
            "V_max": float(res.V.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=["psi1", "psi2", "psi3"])
    args = parser.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case)))
        return
    print(f"{'case':6} {'|X̂|':>6} {'|Q|':>4} {'H':>5} {'kernel s':>9} {'synth s':>8} {'ms/step':>8} "
          f"{'peak RSS GiB':>12} {'dense kernel GiB':>16}")
    for case in ("psi1", "psi2", "psi3"):
        out = subprocess.run([sys.executable, __file__, "--case", case], capture_output=True,
                             text=True, check=True).stdout.strip().splitlines()[-1]
        r = json.loads(out)
        print(f"{case:6} {r['states']:6d} {r['dfa_states']:4d} {r['horizon']:5d} {r['kernel_build_s']:9.2f} "
              f"{r['synthesis_s']:8.2f} {r['per_step_ms']:8.2f} {r['peak_rss_gib']:12.3f} "
              f"{r['dense_kernel_gib']:16.2f}")


if __name__ == "__main__":
    main()
