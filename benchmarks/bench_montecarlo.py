"""Monte Carlo benchmark: quadrotor ψ1 (Section 6.2), 1e5 realisations × 1200 steps, old against new.

Usage:  python benchmarks/bench_montecarlo.py [--n-runs 100000] [--n-jobs -1] [--executor loky]
                                              [--adversary uniform] [--plot out.png]
        python benchmarks/bench_montecarlo.py --ref 0fd880c [--repeat 2] [--n-runs 100000]

Without ``--ref``: one run in this process; prints the synthesis time, the Monte Carlo wall
time, the peak RSS (this process and its children), P_e with its 99 % Clopper–Pearson interval
and the per-step controller latency.

With ``--ref COMMIT`` (issue 25): the ``src`` tree of COMMIT is exported (``git archive``) to
``$TMPDIR/repro-bench-ref-<sha>`` and each measurement runs in its own process, old then new,
repeated ``--repeat`` times (interleaved, so that both see the same machine load).  Each process
reports

* the kernel's CPU time per simulated step (one stream block of 1000 realisations × H steps,
  run serially in the process, best of three; the draws excluded),
* the draws' CPU time per step (``standard_normal`` and ``random`` of one block),
* the Monte Carlo's wall time on ``--n-jobs`` workers of ``--executor`` (threads, the run's
  default, or loky processes; ``--n-runs`` realisations), and the time of its chunks (each
  chunk's wall time, from its draws to its counts) summed over the chunks, per step: about the
  CPU time per step when the workers are never descheduled,
* P_e, the hit count and the outcome digest (SHA-256 over every realisation's outcome) plus a
  digest of the kept trajectories: old and new must print the same digests (bit-identical
  results for the same seed), and the script exits with status 1 when they do not.

The policy is synthesised once (by the first process) and handed to the others as a pickle,
so that only the Monte Carlo is compared.  The load average (``os.getloadavg``) is printed beside
every figure: on a shared machine compare the columns of one run, not numbers across runs.
Goals (issue 25): < 0.3 µs of kernel CPU per step, the ψ1 Monte Carlo under 20 s on 2 cores.
"""

from __future__ import annotations

# The functions that run against another commit's tree (``--ref``, ``--contended``) import repro by the
# pre-package module paths (repro.synthesis, repro.setup, …): they exist in every commit, forwarded with a
# FutureWarning since the layers became packages.
import argparse
import hashlib
import json
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def quadrotor_psi1(horizon: int = 1200):
    """Game, abstraction, spec and (verified) relation of ``experiment=quadrotor_psi1``."""
    from repro.framework.config import compose_experiment
    from repro.framework.stages import build_setup

    setup = build_setup(compose_experiment("quadrotor_psi1", [f"spec.horizon={horizon}", "cache.enabled=false"]))
    return setup.game, setup.abstraction, setup.spec, setup.relation


def peak_rss_mib() -> tuple[float, float]:
    """Peak RSS in MiB of this process and of its largest child."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return own, kids


def _load() -> str:
    return "load %.2f %.2f %.2f" % os.getloadavg()


# ---------------------------------------------------------------------------- one measurement
def measure(n_runs: int, horizon: int, n_jobs: int, adversary: str, seed: int, syn_path: str,
            executor: str = "threads") -> dict:
    """The figures of one engine (the ``repro`` on ``sys.path``), as a dict (see the module docstring)."""
    import dataclasses

    from repro.controller import RefinedController
    from repro.synthesis import SynthesisResult, synthesize
    from repro.validation import block_streams, monte_carlo

    game, ab, spec, rel = quadrotor_psi1(horizon)
    t0 = time.perf_counter()
    if os.path.exists(syn_path):
        with open(syn_path, "rb") as fh:                 # the fields, not the class: trees may differ
            syn = SynthesisResult(**pickle.load(fh))
    else:
        syn = synthesize(ab, spec, rel.epsilon, rel.delta, store_adversary=adversary == "worst_case", progress=False)
        with open(syn_path, "wb") as fh:
            pickle.dump({f.name: getattr(syn, f.name) for f in dataclasses.fields(syn)}, fh)
    t_syn = time.perf_counter() - t0
    x0 = np.array([0.2, 0.2])
    cell0 = int(ab.grid.locate([[0.19, 0.19]])[0])
    ctrl = RefinedController(game, ab, spec, rel, syn, None)
    sim = ctrl.simulator(adversary)
    H, nb = int(spec.horizon), 1000
    rng = block_streams(seed, 0)
    c0 = time.process_time()
    noise = rng.standard_normal((H, nb, game.d))
    wu = rng.random((H, nb, game.p)) if sim.mode == 1 else None
    rng_ns = (time.process_time() - c0) / (H * nb) * 1e9
    sim.run(x0, cell0, noise[:2, :4], None if wu is None else wu[:2, :4])         # compile / load
    best = np.inf
    for _ in range(3):
        c0 = time.process_time()
        sim.run(x0, cell0, noise, wu, n_keep=100)
        best = min(best, time.process_time() - c0)
    load_kernel = _load()
    t0 = time.perf_counter()
    res = monte_carlo(game, ab, spec, rel, syn, None, x0, cell0, n_runs=n_runs, adversary=adversary,
                      seed=seed, executor=executor, n_jobs=n_jobs, latency_steps=0, controller=ctrl)
    t_mc = time.perf_counter() - t0
    samples = hashlib.sha256(b"".join(np.ascontiguousarray(res.samples[k]).tobytes()
                                      for k in ("y", "u", "cell", "q"))).hexdigest()
    return {"kernel_ns_per_step": best / (H * nb) * 1e9, "rng_ns_per_step": rng_ns, "load_kernel": load_kernel,
            "mc_wall_s": t_mc, "mc_cpu_ns_per_step": res.meta["simulation_seconds"] / (n_runs * H) * 1e9,
            "load_mc": _load(), "p": res.p, "hits": res.hits, "outcome_digest": res.outcome_digest,
            "samples_digest": samples, "breaches": int(res.breach_count.sum()), "faults": res.input_faults,
            "t_synthesis_or_load": t_syn}


def export_ref(ref: str) -> Path:
    """``src`` of commit ``ref`` exported to a temporary directory (kept, so that its numba cache is reused)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", ref], check=True, capture_output=True,
                         text=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"repro-bench-ref-{sha[:12]}"
    if not (dest / "src" / "repro" / "__init__.py").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha, "src"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest / "src"


def compare(args) -> int:
    """Old (``--ref``) and new, interleaved in separate processes; 1 when the results differ."""
    trees = {"old": export_ref(args.ref), "new": ROOT / "src"}
    syn_path = os.path.join(tempfile.mkdtemp(prefix="bench-mc-"), "synthesis.pkl")
    rows = []
    for rep in range(args.repeat):
        for engine in ("old", "new"):
            env = dict(os.environ, PYTHONPATH=str(trees[engine]))
            cmd = [sys.executable, __file__, "--worker", "--n-runs", str(args.n_runs), "--horizon",
                   str(args.horizon), "--n-jobs", str(args.n_jobs), "--adversary", args.adversary,
                   "--seed", str(args.seed), "--synthesis", syn_path, "--executor", args.executor]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True)
            if out.returncode:
                sys.stderr.write(out.stderr)
                raise SystemExit(f"{engine} run failed")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            r.update(engine=engine, rep=rep)
            rows.append(r)
            print(f"[{rep}] {engine}: kernel {r['kernel_ns_per_step']:6.1f} ns/step ({r['load_kernel']}), draws "
                  f"{r['rng_ns_per_step']:.1f} ns/step; MC {args.n_runs} x {args.horizon}: {r['mc_wall_s']:.1f} s wall, "
                  f"{r['mc_cpu_ns_per_step']:.1f} ns/step in the chunks ({r['load_mc']}); P_e = {r['p']:.6f}, "
                  f"hits {r['hits']}, digest {r['outcome_digest'][:16]}, samples {r['samples_digest'][:16]}",
                  flush=True)
    best = {e: {k: min(r[k] for r in rows if r["engine"] == e)
                for k in ("kernel_ns_per_step", "mc_wall_s", "mc_cpu_ns_per_step")} for e in ("old", "new")}
    print(f"best of {args.repeat}: kernel {best['old']['kernel_ns_per_step']:.1f} -> "
          f"{best['new']['kernel_ns_per_step']:.1f} ns/step "
          f"({best['old']['kernel_ns_per_step'] / best['new']['kernel_ns_per_step']:.2f}x); MC wall "
          f"{best['old']['mc_wall_s']:.1f} -> {best['new']['mc_wall_s']:.1f} s "
          f"({best['old']['mc_wall_s'] / best['new']['mc_wall_s']:.2f}x); per step in the chunks "
          f"{best['old']['mc_cpu_ns_per_step']:.1f} -> {best['new']['mc_cpu_ns_per_step']:.1f} ns")
    keys = ("p", "hits", "outcome_digest", "samples_digest", "breaches", "faults")
    same = all(r[k] == rows[0][k] for r in rows for k in keys)
    print("results bit-identical (outcome and sample digests, P_e, counts):", same)
    if args.json:
        Path(args.json).write_text(json.dumps({"ref": args.ref, "rows": rows, "best": best, "identical": same},
                                              indent=1))
    return 0 if same else 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-runs", type=int, default=100_000)
    ap.add_argument("--horizon", type=int, default=1200)
    ap.add_argument("--n-jobs", type=int, default=-1)
    ap.add_argument("--executor", default="threads", help="threads (the run's default), loky, serial")
    ap.add_argument("--adversary", default="uniform")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk-size", type=int, default=None)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--ref", default=None, help="compare with this commit (old) in separate processes")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--synthesis", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(measure(args.n_runs, args.horizon, args.n_jobs, args.adversary, args.seed,
                                 args.synthesis, args.executor), default=float))
        return
    if args.ref:
        raise SystemExit(compare(args))

    from repro.synthesis import synthesize
    from repro.validation import monte_carlo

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
          f"(simulation {res.meta['simulation_seconds']:.1f} s summed over the chunks), "
          f"peak RSS {own:.0f} MiB (main), {kids:.0f} MiB (largest worker); {_load()}")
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
