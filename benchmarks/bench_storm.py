"""Storm against our engine on the MDP special case at the paper's full size (ψ3).

ψ3 on its paper grid (80 × 55 cells, Û′ = 13 inputs, H = 40) with Ŵ = {0}, ε = 0
and δ = 0: the robust-satisfaction operator is then ``Pmax=? [F<=40 "goal"]`` on
the product MDP, which :mod:`repro.crosscheck.product` builds sparsely from the band rule
(entries below ``--drop-below``, 1e-13 by default, go to the losing sink with the
band's tail and the exit to φ).  Storm (stormpy) solves it; our engine runs
:func:`repro.core.synthesis.synthesize` on the same abstraction.

    python benchmarks/bench_storm.py                      # drop below 1e-13
    python benchmarks/bench_storm.py --drop-below 0       # the full band (more memory)
    python benchmarks/bench_storm.py --ref 5670e6e [--repeat 2]   # side by side with another commit

With ``--ref COMMIT`` the ``src`` tree and this script of COMMIT are exported (``git archive``, kept
in ``$TMPDIR`` so their compiled kernels are reused) and both trees run, each in its own process,
interleaved with the order alternating between repeats; the best of each figure is printed side
by side, with the largest |V_storm − V_engine| of each (the two engines must agree with Storm alike).

Prints the sizes, both times, the peak RSS after each phase and the largest
difference.  The memory the product will need is estimated first (before any
entry is built) and the run refuses to start above ``--budget-gib`` (6 GiB by
default; the machine is shared).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from repro.framework.build import abstraction_from_config, box_from_config, game_from_config

GIB = 2.0 ** 30
#: Bytes per product entry, measured with --drop-below 0 (71 M entries, 4.98 GiB peak with the
#: product kept): our CSR (int32 column + float64 value) twice while its pieces are joined, and
#: three copies in Storm (its matrix, the backward transitions and the maybe-state submatrix of
#: model checking, 16 bytes per entry each).
BYTES_OURS, BYTES_STORM = 24, 48


def peak_rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GIB


def setup():
    """ψ3's full-size abstraction with Ŵ = {0}, the spec, and the paper's Û′."""
    from repro.core.abstraction import Abstraction
    from repro.framework.config import compose_experiment
    from repro.spec.automata import Spec

    cfg = compose_experiment("quadrotor_psi3")
    game = game_from_config(cfg["model"])
    spec = Spec.from_config(cfg["spec"], output_dim=game.q)
    full = abstraction_from_config(game, cfg["abstraction"], box_from_config(cfg["abstraction"]["u_prime"]))
    ab = Abstraction(game, full.grid, full.u_hat, np.zeros((1, game.p)), u_hat_all=full.u_hat_all)
    return ab, spec


ROOT = Path(__file__).resolve().parents[1]
#: The figures --ref prints side by side (best of the repeats: the smallest time, the largest ratio).
REF_FIELDS = ("seconds_engine_kernel", "seconds_engine_kernel_warm", "seconds_engine", "seconds_product",
              "seconds_storm", "ratio_storm_to_ours", "ratio_storm_to_ours_warm", "peak_rss_gib_after_storm",
              "max_abs_diff")


def export_tree(ref: str) -> Path:
    """``src`` and this script of commit ``ref`` in a kept temporary directory (its root)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", ref], check=True, capture_output=True,
                         text=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"repro-bench-storm-{sha[:12]}"
    if not (dest / "benchmarks" / "bench_storm.py").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha, "src", "benchmarks/bench_storm.py"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def run_tree(root: Path, extra: list[str]) -> dict:
    """One run of ``root``'s bench_storm.py (``--json``) in its own process, on ``root``'s ``src``."""
    env = {**os.environ, "PYTHONPATH": str(root / "src")}
    out = subprocess.run([sys.executable, str(root / "benchmarks" / "bench_storm.py"), "--json", *extra],
                         env=env, capture_output=True, text=True, cwd=root)
    if out.returncode != 0:
        raise SystemExit(f"{root}: bench_storm.py failed ({out.returncode}):\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare(ref: str, repeat: int, extra: list[str]) -> None:
    """``ref`` and this tree, interleaved (the order alternating), best of ``repeat`` side by side."""
    trees = {"ref": export_tree(ref), "new": ROOT}
    rows: dict[str, list[dict]] = {"ref": [], "new": []}
    for rep in range(repeat):
        for name in (("ref", "new") if rep % 2 == 0 else ("new", "ref")):
            rows[name].append(run_tree(trees[name], extra))
    print(f"bench_storm {time.strftime('%Y-%m-%d %H:%M')}  ref {ref} against this tree  cpus {os.cpu_count()}  "
          f"repeats {repeat}, interleaved, best; load %.2f %.2f %.2f" % os.getloadavg())
    print(f"  {'':30s} {'ref':>12s} {'new':>12s}")
    for field in REF_FIELDS:
        pick = max if field.startswith(("ratio", "max_abs")) else min
        a, b = (pick(r[field] for r in rows[t]) for t in ("ref", "new"))
        print(f"  {field:30s} {a:12.4g} {b:12.4g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drop-below", type=float, default=1e-13,
                        help="drop product entries below this (their mass counts as failure)")
    parser.add_argument("--budget-gib", type=float, default=6.0,
                        help="refuse to build a product whose estimated memory exceeds this")
    parser.add_argument("--json", action="store_true", help="print one JSON record only")
    parser.add_argument("--ref", default=None, help="also run this commit, interleaved, side by side")
    parser.add_argument("--repeat", type=int, default=1, help="with --ref: runs of each tree")
    args = parser.parse_args()
    if args.ref:
        compare(args.ref, max(1, args.repeat), ["--drop-below", str(args.drop_below),
                                                 "--budget-gib", str(args.budget_gib)])
        return

    from repro.core.synthesis import synthesize
    from repro.crosscheck.product import (
        active_states,
        band_transitions,
        estimate_entries,
        product_mdp,
        read_values,
        to_storm,
    )

    ab, spec = setup()
    assert spec.problem == "satisfaction"
    n_active = int(active_states(spec).sum())
    bound = estimate_entries(ab, n_active)
    estimate = bound * (BYTES_OURS + BYTES_STORM) / GIB
    if not args.json:
        print(f"ψ3 full size, Ŵ = {{0}}, ε = δ = 0: {ab.grid.size} cells × {spec.dfa.n_states} DFA states, "
              f"|Û′| = {ab.u_hat.shape[0]}, H = {spec.horizon}")
        print(f"estimate before building: ≤ {bound / 1e6:.1f} M entries ({n_active} active DFA states), "
              f"≤ {estimate:.2f} GiB for our product and Storm's copies (budget {args.budget_gib} GiB)")
    if estimate > args.budget_gib:
        raise SystemExit(f"refused: the estimate {estimate:.2f} GiB exceeds --budget-gib {args.budget_gib}")

    # our engine first, so that the peak RSS after it is its own
    t0 = time.perf_counter()
    _ = ab.kernel
    t_kernel = time.perf_counter() - t0
    from repro.spec.automata import Spec
    warm = Spec(spec.name, spec.dfa, spec.labelling, 1, spec.problem, spec.sink_letter)
    synthesize(ab, warm, 0.0, 0.0, operator="paper", store_adversary=False, progress=False)   # compile
    ours = synthesize(ab, spec, 0.0, 0.0, operator="paper", store_adversary=False, progress=False)  # plain recursion
    rss_engine = peak_rss_gib()
    # the same kernel build again, with numba's compiled functions already loaded in this process
    ab_warm, _ = setup()
    t0 = time.perf_counter()
    _ = ab_warm.kernel
    t_kernel_warm = time.perf_counter() - t0
    del ab_warm

    t0 = time.perf_counter()
    T = band_transitions(ab, args.drop_below)
    model = product_mdp(ab, spec, transitions=T)
    t_product = time.perf_counter() - t0
    dropped_max = float(T.dropped.max())
    del T
    gc.collect()
    rss_product = peak_rss_gib()
    sizes = {"states": model.n_states, "choices": model.n_rows, "transitions": model.nnz,
             "product_gib": model.nbytes() / GIB}
    import stormpy

    t0 = time.perf_counter()
    mdp = to_storm(model)
    t_storm_build = time.perf_counter() - t0
    layout = model.layout
    del model                        # Storm holds its own copy now
    gc.collect()
    t0 = time.perf_counter()
    prop = stormpy.parse_properties(f'Pmax=? [F<={spec.horizon} "goal"]')[0]
    result = stormpy.model_checking(mdp, prop, only_initial_states=False)
    flat = np.asarray(result.get_value_vector(), dtype=float)
    t_storm = time.perf_counter() - t0
    rss_storm = peak_rss_gib()
    values = read_values(layout, spec, flat)
    diff = max(float(np.abs(values.V - ours.V).max()), float(np.abs(values.V_phi - ours.V_phi).max()))
    record = {"case": "psi3_full_W0_eps0", "drop_below": args.drop_below, **sizes,
              "entries_bound": bound, "estimate_gib": estimate, "dropped_mass_max": dropped_max,
              "seconds_engine_kernel": t_kernel, "seconds_engine_kernel_warm": t_kernel_warm,
              "seconds_engine": ours.seconds,
              "ratio_storm_to_ours": t_storm / (t_kernel + ours.seconds),
              "ratio_storm_to_ours_warm": t_storm / (t_kernel_warm + ours.seconds),
              "seconds_product": t_product, "seconds_storm_build": t_storm_build,
              "seconds_storm": t_storm, "peak_rss_gib_after_engine": rss_engine,
              "peak_rss_gib_after_product": rss_product, "peak_rss_gib_after_storm": rss_storm,
              "max_abs_diff": diff, "interior_states": int(((ours.V > 1e-12) & (ours.V < 1 - 1e-12)).sum())}
    if args.json:
        print(json.dumps(record))
        return
    print(f"product MDP: {sizes['states']} states, {sizes['choices']} choices, "
          f"{sizes['transitions'] / 1e6:.1f} M transitions ({sizes['product_gib']:.2f} GiB as CSR), "
          f"largest failure mass inside the region per row {dropped_max:.1e}")
    print(f"our engine:  kernel {t_kernel:.2f} s (first in the process; {t_kernel_warm:.2f} s with numba's "
          f"functions loaded), synthesis {ours.seconds:.2f} s (peak RSS {rss_engine:.2f} GiB)")
    print(f"Storm:       product {t_product:.2f} s (ours), hand-over to stormpy {t_storm_build:.2f} s, "
          f"model checking {t_storm:.2f} s (peak RSS {rss_product:.2f} GiB after the product, "
          f"{rss_storm:.2f} GiB after Storm)")
    print(f"max |V_storm − V_engine| = {diff:.2e} over all {values.V.size + values.V_phi.size} values "
          f"({record['interior_states']} strictly inside (0, 1))")
    print(f"Storm's model checking / (our kernel + synthesis) = {record['ratio_storm_to_ours']:.1f}× "
          f"({record['ratio_storm_to_ours_warm']:.1f}× with the warm kernel build); goal ≥ 30×; "
          "load %.2f %.2f %.2f" % os.getloadavg())


if __name__ == "__main__":
    main()
