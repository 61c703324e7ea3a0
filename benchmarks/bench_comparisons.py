"""Benchmark of the comparison experiments of Sections 6.3 and 6.4 at full size.

Usage:  python benchmarks/bench_comparisons.py [--which haesaert grid_bound] [--out DIR]
                                              [extra hydra overrides ...]

Runs ``python -m repro experiment=compare_haesaert`` (101 x̃, H = 90) and
``python -m repro experiment=compare_grid_bound`` (ψ1 H = 1200 and ψ2 H = 100:
both syntheses and 1e5 Monte Carlo realisations per controller) in fresh
processes and prints their wall time, the peak resident memory of the process
largest process (``RUSAGE_CHILDREN``: the run or one of its loky workers), the per-stage timings of the
run and its summary.  Extra arguments are passed to both runs as Hydra overrides
(e.g. ``validation.n_runs=10000``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXPERIMENTS = {"haesaert": "compare_haesaert", "grid_bound": "compare_grid_bound"}


def run(experiment: str, out: Path, overrides: list[str]) -> dict:
    """One experiment in a fresh process: wall time, peak RSS of the tree, results.json."""
    args = [sys.executable, "-m", "repro", f"experiment={experiment}", f"hydra.run.dir={out}",
            "tracking.enabled=false", *overrides]
    t0 = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{experiment} failed ({proc.returncode}):\n{stderr[-3000:]}")
    res = json.loads((out / "results.json").read_text())
    return {"experiment": experiment, "wall_s": wall, "stdout": stdout, "results": res,
            "peak_rss_gib_run": res.get("peak_rss_gib")}


def peak_children_gib() -> float:
    import resource
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024 / 2**30


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--which", nargs="+", choices=sorted(EXPERIMENTS), default=["haesaert", "grid_bound"])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the measurements here")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    root = a.out or Path(tempfile.mkdtemp(prefix="bench_comparisons_"))
    report = []
    for key in a.which:
        before = peak_children_gib()
        r = run(EXPERIMENTS[key], root / key, a.overrides)
        after = peak_children_gib()
        r["peak_rss_gib_largest_process"] = after if after > before else None  # max over children so far
        print(f"== {r['experiment']}: wall {r['wall_s']:.1f} s, peak RSS of the run "
              f"{r['peak_rss_gib_run']:.3f} GiB, largest process so far {after:.3f} GiB")
        print("   stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in r["results"]["timings_s"].items()))
        for line in r["results"].get("summary", []):
            print("   " + line)
        report.append({k: v for k, v in r.items() if k not in ("stdout", "results")}
                      | {"timings_s": r["results"]["timings_s"]})
    if a.json:
        a.json.write_text(json.dumps(report, indent=2))
    print(f"outputs: {root}")


if __name__ == "__main__":
    main()
