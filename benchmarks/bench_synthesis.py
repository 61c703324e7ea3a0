"""Synthesis time and peak memory, old engine against new, at the paper's full size (ψ1, ψ2, ψ3)
and on a CS1BAS-size 4-D case (issue 15).

Every (case, engine) runs in its own process so that its peak RSS is its own; the
runs are interleaved (ψ1 old, ψ1 new, ψ2 old, …) and repeated, so that old and
new see the same machine load.  The old engine is the pinned copy of f9d8a91
(``benchmarks/_reference_engine.py``); both run under the same
``repro.core.synthesis.synthesize``.

    python benchmarks/bench_synthesis.py                  # all cases, once
    python benchmarks/bench_synthesis.py --repeat 3       # best of three per cell
    python benchmarks/bench_synthesis.py --json out.json  # also write every measurement
    python benchmarks/bench_synthesis.py --case psi1 --engine new   # one run, JSON on stdout
    python benchmarks/bench_synthesis.py --contended [--ref 0fd880c] --cases psi1 [--repeat 2]

``--contended`` (issue 25) measures the thread settings on a shared machine: the ``src`` of
``--ref`` (exported with ``git archive``, as ``bench_montecarlo.py --ref`` does) and this tree,
each with the default threads and with ``NUMBA_NUM_THREADS=1`` (in turn first and second),
each in its own process, first
alone ("quiet") and then beside one CPU-bound process ("contended", a ``while True: pass``
started and stopped by the script).  It prints the synthesis wall and CPU times with the load
average, the ratio default / one thread under both conditions, and whether V, V_phi, the policy
and λ* are bit-identical across all the runs (exit status 1 when not).  Goals: the default never
slower than one thread when contended, and at least 1.7× faster than one thread when quiet.

Goals (issue 15): ψ1 (3501 states, 13 × 12 inputs, H = 1200) at least 3× faster than
the old engine; values move by the truncation only (≤ 1e-9), never above the old
satisfaction value nor below the old violation value (the sound violation
operator counts each engine's dropped mass as violation); the CS1BAS-size case (40×40×10×10 cells, 14 inputs, H = 6)
in at most 30× the ψ3 synthesis time with peak RSS ≤ 2 GiB and a kernel build no
longer than its synthesis.  Timings on a shared machine are noisy: compare the
columns of one run, not numbers across runs.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# The functions that run against another commit's tree (``--ref``, ``--contended``) import repro by the
# pre-package module paths (repro.synthesis, repro.setup, …): they exist in every commit, forwarded with a
# FutureWarning since the layers became packages.
from repro.framework.build import abstraction_from_config, box_from_config, game_from_config

HERE = Path(__file__).resolve().parent
PAPER_CASES = ("psi1", "psi2", "psi3")
CASES = PAPER_CASES + ("cs1bas",)


# ---------------------------------------------------------------------------- the cases
def paper_case(case: str):
    """Abstraction, spec, ε and δ of a quadrotor experiment, composed from the shipped configs."""
    
    from repro.framework.config import compose_experiment

    cfg = compose_experiment(f"quadrotor_{case}")
    game = game_from_config(cfg["model"])
    ab = abstraction_from_config(game, cfg["abstraction"], box_from_config(cfg["abstraction"]["u_prime"]))
    return ab, dict(cfg["spec"]), float(cfg["relation"]["epsilon"]), float(cfg["relation"]["delta"])


def cs1bas_case():
    """The ARCH-COMP19 CS1BAS building model on a 40×40×10×10 grid, 14 inputs, H = 6.

    Model data of issue 15 (ARCH-COMP19 stochastic report, Sec. 4.2.1, eq. (5)), with the
    affine term c of the model class (no adversary).  The region is x1, x2 ∈ [19.5, 20.5] (the safe set, so leaving it is φ) and x3, x4 ∈
    [31.5, 34.5] (≈ 4σ around the operating point 33); the DFA reads y = x1, so
    "stay in [19.5, 20.5]² for 6 steps" is exactly: never leave the region.  ε = δ = 0:
    this measures the engine, not a certified bound.
    """
    from repro.core.abstraction import Abstraction, UniformGrid, input_points
    from repro.core.models import Box
    from repro.framework.config import compose_experiment

    # the model of experiment=arch_cs1bas (conf/model/cs1bas.yaml), read through y = x1
    game = game_from_config(compose_experiment("arch_cs1bas", ["model.C=[[1.0,0.0,0.0,0.0]]"])["model"])
    grid = UniformGrid(Box([19.5, 19.5, 31.5, 31.5], [20.5, 20.5, 34.5, 34.5]), [0.025, 0.025, 0.3, 0.3])
    ab = Abstraction(game, grid, input_points(game.U, 0.5, "u"), input_points(game.W, None, "w"))
    spec = dict(name="cs1bas_stay", problem="violation", horizon=6, states=["q0", "q1"],
                initial="q0", accepting=["q1"], labels={"p1": "[19.5, 20.5]", "p2": "else"},
                sink_letter="p2", transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"})
    return ab, spec, 0.0, 0.0


# ---------------------------------------------------------------------------- one run
def warm_engine(engine: str) -> None:
    """Load numba and the engine's compiled kernels on a tiny case, so that no timed stage
    pays numba's one-off start-up (about half a second per process)."""
    sys.path.insert(0, str(HERE))
    from _reference_engine import reference_abstraction
    from repro.core.abstraction import Abstraction, UniformGrid, input_points
    from repro.core.models import Box, Game

    for A, R in (([[1.0, 0.05], [0.0, 1.0]], np.eye(2) * 0.02), ([[0.5, 0.1], [0.2, 0.4]], np.eye(2) * 0.2)):
        game = Game(A=A, B=[[0.01], [0.5]], C=[[1.0, 0.0]], D=[[0.001], [0.05]], E=[0.0, 0.0],
                    F=[0.0, 0.0], R=R, U=Box([-0.25], [0.25]), W=Box([-0.6], [0.6]))
        ab = Abstraction(game, UniformGrid(Box([-0.2, -0.2], [0.2, 0.2]), [0.02, 0.04]),
                         input_points(game.U, 0.1, "u"), input_points(game.W, 0.4, "w"))
        if engine == "old":
            ab = reference_abstraction(ab)
        for B in (1, 2):
            ab.expect(np.ones((B, ab.grid.size)), np.zeros(B))


def run_case(case: str, engine: str, values_path: str | None) -> dict:
    sys.path.insert(0, str(HERE))
    from _reference_engine import reference_abstraction
    from repro.core.synthesis import synthesize
    from repro.spec.automata import Spec

    warm_engine(engine)
    ab, spec_cfg, eps, delta = cs1bas_case() if case == "cs1bas" else paper_case(case)
    t0 = time.perf_counter()          # the kernel build: means, plan, band tables, φ column
    if engine == "old":
        ab = reference_abstraction(ab)
    _ = ab.kernel
    t_kernel = time.perf_counter() - t0
    spec = Spec.from_config(spec_cfg)
    # warm the compiled kernels and the work arrays (numba caches the code on disk)
    synthesize(ab, Spec.from_config({**spec_cfg, "horizon": 1}), eps, delta, store_adversary=False)
    t1, c1 = time.perf_counter(), time.process_time()
    res = synthesize(ab, spec, eps, delta)
    t_syn, c_syn = time.perf_counter() - t1, time.process_time() - c1
    out = {"case": case, "engine": engine, "states": ab.n_states, "inputs": int(ab.u_hat.shape[0]),
           "adversary_inputs": int(ab.w_hat.shape[0]), "dfa_states": spec.dfa.n_states,
           "horizon": spec.horizon, "problem": spec.problem, "kernel_build_s": t_kernel,
           "synthesis_s": t_syn, "synthesis_cpu_s": c_syn, "per_step_ms": 1000 * t_syn / spec.horizon,
           "band_entries": ab.kernel.band_entries,
           "dropped_mass_bound": float(getattr(ab.kernel, "dropped_mass_bound", 0.0)),
           "dense_kernel_gib": ab.dense_kernel_entries() * 4 / 2**30}
    arrays = {"V": res.V, "V_phi": res.V_phi}
    out["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 2**30
    if values_path:
        np.savez(values_path, **arrays)
    return out


def spawn(case: str, engine: str, values_path: str) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--case", case, "--engine", engine,
                           "--values", values_path], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{case}/{engine} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------- --contended
def contended_worker(case: str) -> dict:
    """One timed synthesis of a paper case with the ``repro`` on ``sys.path`` (a JSON-able dict)."""
    import hashlib
    import os

    import numba
    from repro.automata import Spec
    from repro.synthesis import synthesize

    ab, spec_cfg, eps, delta = paper_case(case)
    _ = ab.kernel
    for h in (1, 8):       # compile and load every kernel (the thread choice starts at 6 steps)
        synthesize(ab, Spec.from_config({**spec_cfg, "horizon": h}), eps, delta, progress=False)
    spec = Spec.from_config(spec_cfg)
    t0, c0 = time.perf_counter(), time.process_time()
    res = synthesize(ab, spec, eps, delta, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    digest = hashlib.sha256()
    for a in (res.V, res.V_phi, res.policy, res.adversary):
        digest.update(np.ascontiguousarray(a).tobytes())
    return {"case": case, "synthesis_s": wall, "synthesis_cpu_s": cpu, "per_step_ms": 1e3 * wall / spec.horizon,
            "threads": numba.get_num_threads(), "load": "%.2f %.2f %.2f" % os.getloadavg(),
            "digest": digest.hexdigest()}


def contended(args) -> int:
    """Old and new, default threads and one thread, quiet and beside a busy process (see the docstring)."""
    import os

    from bench_montecarlo import export_ref

    trees = {"old": export_ref(args.ref), "new": HERE.parent / "src"}
    cases = [c for c in args.cases.split(",") if c in PAPER_CASES]
    rows = []
    for rep in range(args.repeat):
        for condition in ("quiet", "contended"):
            busy = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if condition == "contended"
                    else None)
            try:
                for case in cases:
                    for engine in ("old", "new"):
                        for threads in (("default", "1") if rep % 2 == 0 else ("1", "default")):
                            env = dict(os.environ, PYTHONPATH=str(trees[engine]))
                            env.pop("NUMBA_NUM_THREADS", None)
                            if threads == "1":
                                env["NUMBA_NUM_THREADS"] = "1"
                            proc = subprocess.run([sys.executable, __file__, "--contended-worker", case],
                                                  env=env, capture_output=True, text=True)
                            if proc.returncode:
                                raise RuntimeError(f"{case}/{engine}/{threads} failed:\n{proc.stderr[-3000:]}")
                            r = json.loads(proc.stdout.strip().splitlines()[-1])
                            r.update(rep=rep, condition=condition, engine=engine, setting=threads)
                            rows.append(r)
                            print(f"  [{rep}] {condition:9} {case} {engine} threads={threads:7}: "
                                  f"{r['synthesis_s']:6.2f} s wall, {r['synthesis_cpu_s']:6.2f} s CPU "
                                  f"({r['per_step_ms']:.2f} ms/step; load {r['load']})", flush=True)
            finally:
                if busy is not None:
                    busy.kill()
                    busy.wait()

    def best(**kw) -> float:
        return min(r["synthesis_s"] for r in rows if all(r[k] == v for k, v in kw.items()))

    print(f"\nbest of {args.repeat}; old = {args.ref}, new = this tree; 'contended' = beside one busy process\n")
    print(f"{'case':5} {'condition':10} | {'old default':>11} {'old 1 thr':>9} {'ratio':>6} | "
          f"{'new default':>11} {'new 1 thr':>9} {'ratio':>6}")
    for case in cases:
        for condition in ("quiet", "contended"):
            cells = []
            for engine in ("old", "new"):
                d = best(case=case, condition=condition, engine=engine, setting="default")
                o = best(case=case, condition=condition, engine=engine, setting="1")
                cells.append(f"{d:10.2f}s {o:8.2f}s {o / d:5.2f}×")
            print(f"{case:5} {condition:10} | {cells[0]} | {cells[1]}")
    same = all(r["digest"] == next(x["digest"] for x in rows if x["case"] == r["case"]) for r in rows)
    print("\nV, V_phi, policy and λ* bit-identical across engines, thread settings and conditions:", same)
    print("(ratio = one thread / default: > 1 means the default is faster; goals: ≥ 1.7× quiet, ≥ 1.0× contended)")
    if args.json:
        Path(args.json).write_text(json.dumps({"ref": args.ref, "rows": rows, "identical": same}, indent=1))
    return 0 if same else 1


# ---------------------------------------------------------------------------- comparison
def value_change(new: dict, old: dict) -> dict:
    """max |ΔV| and the signed extremes of new − old over cells and φ."""
    d = np.concatenate([(new["V"] - old["V"]).ravel(), new["V_phi"] - old["V_phi"]])
    return {"max_abs": float(np.abs(d).max()), "max_new_minus_old": float(d.max()),
            "min_new_minus_old": float(d.min())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=CASES)
    parser.add_argument("--engine", choices=["old", "new"], default="new")
    parser.add_argument("--values", help="(one run) write V to this .npz")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--cs1bas-old", action="store_true",
                        help="also run the old engine on the 4-D case (issue 15 measured 6.35 GiB peak)")
    parser.add_argument("--json", help="write all measurements here")
    parser.add_argument("--contended", action="store_true",
                        help="default threads against one thread, quiet and beside a busy process, old and new")
    parser.add_argument("--ref", default="0fd880c", help="(--contended) the old tree: a commit (default: the "
                        "commit before issue 25)")
    parser.add_argument("--contended-worker", choices=PAPER_CASES, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.contended_worker:
        print(json.dumps(contended_worker(args.contended_worker)))
        return
    if args.contended:
        sys.path.insert(0, str(HERE))
        if args.cases == ",".join(CASES):
            args.cases = "psi1"
        raise SystemExit(contended(args))
    if args.case:
        print(json.dumps(run_case(args.case, args.engine, args.values)))
        return

    cases = [c for c in args.cases.split(",") if c]
    runs: list[dict] = []
    changes: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for case in cases:
                engines = ("old", "new") if case != "cs1bas" or args.cs1bas_old else ("new",)
                vals = {}
                for engine in engines:
                    path = str(Path(tmp) / f"{case}_{engine}.npz")
                    r = spawn(case, engine, path)
                    r["repeat"] = rep
                    runs.append(r)
                    with np.load(path) as z:
                        vals[engine] = {k: z[k] for k in z.files}
                    print(f"  [{rep}] {case:7} {engine}: synthesis {r['synthesis_s']:.2f} s, "
                          f"kernel {r['kernel_build_s']:.2f} s, peak {r['peak_rss_gib']:.2f} GiB",
                          file=sys.stderr, flush=True)
                if "old" in vals and case not in changes:
                    changes[case] = value_change(vals["new"], vals["old"])

    def best(case: str, engine: str, key: str) -> float | None:
        xs = [r[key] for r in runs if r["case"] == case and r["engine"] == engine]
        return min(xs) if xs else None

    print(f"\nbest of {args.repeat} run(s) per cell; old = pinned engine of f9d8a91, new = this tree\n")
    print(f"{'case':7} {'|X̂|':>7} {'|Q|':>4} {'H':>5} | {'kernel s':>15} | {'synthesis s':>15} | "
          f"{'speed-up':>8} | {'ms/step':>15} | {'peak RSS GiB':>13} | {'max |ΔV|':>9}")
    print(f"{'':7} {'':>7} {'':>4} {'':>5} | {'old':>7} {'new':>7} | {'old':>7} {'new':>7} | {'':>8} | "
          f"{'old':>7} {'new':>7} | {'old':>6} {'new':>6} |")
    for case in cases:
        r = next(x for x in runs if x["case"] == case)
        cells = []
        for key, fmt in (("kernel_build_s", "{:7.2f}"), ("synthesis_s", "{:7.2f}")):
            cells.append(" ".join("      —" if best(case, e, key) is None else fmt.format(best(case, e, key))
                                  for e in ("old", "new")))
        so, sn = best(case, "old", "synthesis_s"), best(case, "new", "synthesis_s")
        speed = "       —" if so is None else f"{so / sn:7.2f}×"
        ms = " ".join("      —" if best(case, e, "per_step_ms") is None else f"{best(case, e, 'per_step_ms'):7.2f}"
                      for e in ("old", "new"))
        rss = " ".join("     —" if best(case, e, "peak_rss_gib") is None else f"{best(case, e, 'peak_rss_gib'):6.2f}"
                       for e in ("old", "new"))
        dv = f"{changes[case]['max_abs']:9.1e}" if case in changes else "        —"
        print(f"{case:7} {r['states']:7d} {r['dfa_states']:4d} {r['horizon']:5d} | {cells[0]} | {cells[1]} | "
              f"{speed} | {ms} | {rss} | {dv}")
    print()
    for case, ch in changes.items():
        problem = next(x["problem"] for x in runs if x["case"] == case)
        goal = "≤ 0: never above the old bound" if problem == "satisfaction" else "≥ 0: never below the old bound"
        print(f"{case}: {problem}, new − old ∈ [{ch['min_new_minus_old']:.2e}, {ch['max_new_minus_old']:.2e}] "
              f"(goal {goal}, up to rounding)")
    bound = {c: next(x["dropped_mass_bound"] for x in runs if x["case"] == c and x["engine"] == "new")
             for c in cases}
    print("dropped mass bound per row (new): " + ", ".join(f"{c} {b:.2e}" for c, b in bound.items()))
    if "cs1bas" in cases and "psi3" in cases:
        s4, s3 = best("cs1bas", "new", "synthesis_s"), best("psi3", "new", "synthesis_s")
        k4 = best("cs1bas", "new", "kernel_build_s")
        print(f"cs1bas: synthesis {s4:.2f} s = {s4 / s3:.1f}× ψ3's {s3:.2f} s (goal ≤ 30×); kernel build "
              f"{k4:.2f} s ({'≤' if k4 <= s4 else '>'} synthesis); peak RSS "
              f"{best('cs1bas', 'new', 'peak_rss_gib'):.2f} GiB (goal ≤ 2)")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "value_change": changes}, indent=1))


if __name__ == "__main__":
    main()
