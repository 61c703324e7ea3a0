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

HERE = Path(__file__).resolve().parent
PAPER_CASES = ("psi1", "psi2", "psi3")
CASES = PAPER_CASES + ("cs1bas",)


# ---------------------------------------------------------------------------- the cases
def paper_case(case: str):
    """Abstraction, spec, ε and δ of a quadrotor experiment, composed from the shipped configs."""
    from repro.core.abstraction import abstraction_from_config
    from repro.core.models import Box, Game
    from repro.framework.config import compose_experiment

    cfg = compose_experiment(f"quadrotor_{case}")
    game = Game.from_config(cfg["model"])
    ab = abstraction_from_config(game, cfg["abstraction"], Box.from_config(cfg["abstraction"]["u_prime"]))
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
    from repro.core.models import Box, Game
    from repro.framework.config import compose_experiment

    # the model of experiment=arch_cs1bas (conf/model/cs1bas.yaml), read through y = x1
    game = Game.from_config(compose_experiment("arch_cs1bas", ["model.C=[[1.0,0.0,0.0,0.0]]"])["model"])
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
    args = parser.parse_args()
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
