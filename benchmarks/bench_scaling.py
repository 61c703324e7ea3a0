"""How the transition engine scales with dimension: 2-D to 5-D linear games at growing |X̂|.

For each dimension n and cells per axis m, a linear game on [-1, 1]^n with a chain
coupling (x_k⁺ depends on x_k and x_{k+1}), Player I's input on the first axis,
Player II's on the last, independent noise σ = 0.08 per axis, 5 × 3 inputs and a
2-state "stay" DFA (one live state) runs ``synthesize`` for H = 3 steps.  Each
configuration runs in its own process (its own peak RSS).  Reported: the kernel
build, the time per Bellman step and the peak RSS against |X̂|·|Û′|·|Ŵ| (the
number of means, i.e. of rows of the dense kernel), as a CSV and markdown table
and a log-log plot.

    python benchmarks/bench_scaling.py                        # default sizes, ~10 min
    python benchmarks/bench_scaling.py --quick                # the two smallest sizes per dimension
    python benchmarks/bench_scaling.py --out reports          # scaling.csv, scaling.md, figures/scaling.png

Timings on a shared machine are noisy: re-measure on a quiet one before quoting.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: cells per axis for each dimension (|X̂| from ~10³ to ~1.6·10⁵)
SIZES = {2: [25, 50, 100, 200, 400], 3: [10, 20, 30, 40, 54], 4: [6, 10, 14, 18, 20],
         5: [4, 6, 8, 10, 11]}
SIGMA = 0.08
N_U, N_W, HORIZON = 5, 3, 3


def chain_game(n: int):
    """x_k⁺ = 0.7 x_k + 0.2 x_{k+1} (+ 0.3 u on the first axis, + 0.1 w on the last) + σ ς_k."""
    from repro.core.models import Box, Game

    A = 0.7 * np.eye(n) + 0.2 * np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[0, 0] = 0.3
    D = np.zeros((n, 1))
    D[-1, 0] = 0.1
    return Game(A=A, B=B, C=np.eye(1, n), D=D, E=np.zeros(n), F=np.zeros(n), R=SIGMA * np.eye(n),
                U=Box([-1.0], [1.0]), W=Box([-0.5], [0.5]), name=f"chain{n}")


def run_config(n: int, m: int) -> dict:
    from repro.core.abstraction import Abstraction, UniformGrid, input_points
    from repro.core.models import Box
    from repro.core.synthesis import synthesize
    from repro.spec.automata import Spec

    game = chain_game(n)
    grid = UniformGrid(Box(-np.ones(n), np.ones(n)), np.full(n, 2.0 / m))
    u_hat = input_points(game.U, 2.0 / N_U, "u")
    w_hat = input_points(game.W, 1.0 / N_W, "w")
    spec_cfg = dict(name="stay", problem="violation", horizon=HORIZON, states=["q0", "q1"], initial="q0",
                    accepting=["q1"], labels={"p1": "[-0.8, 0.8]", "p2": "else"}, sink_letter="p2",
                    transitions={"q0": {"p1": "q0", "p2": "q1"}, "q1": "q1"})
    # numba's start-up and the compiled kernels, on a tiny grid of the same dimension
    tiny = Abstraction(game, UniformGrid(Box(-np.ones(n), np.ones(n)), np.full(n, 0.5)), u_hat, w_hat)
    synthesize(tiny, Spec.from_config({**spec_cfg, "horizon": 1}), 0.0, 0.0)
    ab = Abstraction(game, grid, u_hat, w_hat)
    t0 = time.perf_counter()
    kernel = ab.kernel
    t_kernel = time.perf_counter() - t0
    synthesize(ab, Spec.from_config({**spec_cfg, "horizon": 1}), 0.0, 0.0)   # work arrays
    t1, c1 = time.perf_counter(), time.process_time()
    synthesize(ab, Spec.from_config(spec_cfg), 0.0, 0.0)
    t_syn, c_syn = time.perf_counter() - t1, time.process_time() - c1
    return {"dim": n, "cells_per_axis": m, "cells": grid.size, "inputs": int(u_hat.shape[0]),
            "adversary_inputs": int(w_hat.shape[0]), "means": kernel.n_means,
            "band_width": [int(w) for w in kernel.truncation.width],
            "order": [int(a) for a in kernel.order],
            "class_mode": any(level.classes is not None for level in kernel.levels),
            "blocked": kernel._block_level is not None,
            "kernel_build_s": t_kernel, "ms_per_step": 1000 * t_syn / HORIZON,
            "cpu_ms_per_step": 1000 * c_syn / HORIZON,
            "ns_per_mean_step": 1e9 * t_syn / HORIZON / kernel.n_means,
            "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 2**30}


def write_outputs(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    fields = ["dim", "cells_per_axis", "cells", "means", "band_width", "kernel_build_s", "ms_per_step",
              "cpu_ms_per_step", "ns_per_mean_step", "peak_rss_gib", "class_mode", "blocked"]
    with open(out / "scaling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({**r, "band_width": "x".join(map(str, r["band_width"]))})
    lines = ["| n | cells/axis | abstract states | means (|X̂|·|Û′|·|Ŵ|) | band cells/axis | kernel build (s) "
             "| ms per Bellman step | ns per mean and step | peak RSS (GiB) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['dim']} | {r['cells_per_axis']} | {r['cells']:,} | {r['means']:,} | "
                     f"{'×'.join(map(str, r['band_width']))} | {r['kernel_build_s']:.2f} | "
                     f"{r['ms_per_step']:.1f} | {r['ns_per_mean_step']:.0f} | {r['peak_rss_gib']:.2f} |")
    (out / "scaling.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for n in sorted({r["dim"] for r in rows}):
        rs = [r for r in rows if r["dim"] == n]
        x = [r["means"] for r in rs]
        ax1.loglog(x, [r["ms_per_step"] for r in rs], "o-", label=f"{n}-D")
        ax2.loglog(x, [r["peak_rss_gib"] for r in rs], "o-", label=f"{n}-D")
    xs = np.array([min(r["means"] for r in rows), max(r["means"] for r in rows)], dtype=float)
    ax1.loglog(xs, xs * 1e-4, "k:", label="linear (100 ns per mean)")
    ax1.set_xlabel("|X̂|·|Û′|·|Ŵ| (means)")
    ax1.set_ylabel("time per Bellman step (ms)")
    ax2.set_xlabel("|X̂|·|Û′|·|Ŵ| (means)")
    ax2.set_ylabel("peak RSS (GiB)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("repro engine: chain-coupled linear games, 5 × 3 inputs, σ = 0.08")
    fig.tight_layout()
    (out / "figures").mkdir(exist_ok=True)
    fig.savefig(out / "figures" / "scaling.png", dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help="(one run) n,m")
    parser.add_argument("--dims", default="2,3,4,5")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "reports"))
    parser.add_argument("--replot", help="redraw the table and plot from this scaling.csv")
    args = parser.parse_args()
    if args.replot:
        with open(args.replot) as fh:
            rows = [{**r, "band_width": [int(w) for w in r["band_width"].split("x")],
                     **{k: int(r[k]) for k in ("dim", "cells_per_axis", "cells", "means")},
                     **{k: float(r[k]) for k in ("kernel_build_s", "ms_per_step", "cpu_ms_per_step",
                                                 "ns_per_mean_step", "peak_rss_gib")}}
                    for r in csv.DictReader(fh)]
        write_outputs(rows, Path(args.out))
        return
    if args.config:
        n, m = map(int, args.config.split(","))
        print(json.dumps(run_config(n, m)))
        return
    rows = []
    for n in map(int, args.dims.split(",")):
        for m in SIZES[n][:2] if args.quick else SIZES[n]:
            proc = subprocess.run([sys.executable, __file__, "--config", f"{n},{m}"], capture_output=True,
                                  text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"{n}-D m={m} failed:\n{proc.stderr[-3000:]}")
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append(r)
            print(f"{n}-D {m:4d}/axis  |X̂| {r['cells']:7d}  means {r['means']:8d}  bands {r['band_width']}  "
                  f"kernel {r['kernel_build_s']:6.2f} s  {r['ms_per_step']:8.1f} ms/step  "
                  f"{r['ns_per_mean_step']:5.0f} ns/mean  peak {r['peak_rss_gib']:.2f} GiB  "
                  f"class={r['class_mode']} blocked={r['blocked']}", flush=True)
    write_outputs(rows, Path(args.out))
    print(f"wrote {args.out}/scaling.csv, scaling.md, figures/scaling.png")


if __name__ == "__main__":
    main()
