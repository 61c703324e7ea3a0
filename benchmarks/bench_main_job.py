"""The main job's wall time, broken down: ``python -m repro experiment=quadrotor_psi3`` (issue 25).

    python benchmarks/bench_main_job.py                 # 3 repeats of each variant
    python benchmarks/bench_main_job.py --repeat 5 --json out.json

Each run is a fresh process (as a user's command is), one after the other on the same machine:

- ``import repro`` and ``import mlflow`` alone (the fixed cost of every command);
- the main job with the cache off (``cache.enabled=false``: relation repair, kernel, synthesis
  and Monte Carlo computed) and with the cache on (the second of two runs: everything cached);

and, from each run's ``results.json``, the stages the run times itself (``timings_s``: model,
relation, abstraction, kernel, synthesis, initial, validation).  The rest of the wall time
(``other``) is the interpreter start, the imports, the config composition and guard, MLflow
tracking, the figures and the outputs.  Prints the best and the median of the repeats, the load
average and the date.  No timing is asserted anywhere: this script is where they live.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("model", "relation", "abstraction", "kernel", "synthesis", "initial", "validation")


def _wall(cmd: list[str], env: dict[str, str], cwd: Path) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return wall


def main_job(root: Path, env: dict[str, str], cache: bool, tag: str) -> dict[str, float]:
    """One run of the main job in a fresh process: its wall time and its own stage timings."""
    out = root / tag
    cmd = [sys.executable, "-m", "repro", "experiment=quadrotor_psi3", f"cache.enabled={str(cache).lower()}",
           f"hydra.run.dir={out}"]
    wall = _wall(cmd, env, root)
    timings = json.loads((out / "results.json").read_text())["timings_s"]
    row = {"wall": wall, **{s: float(timings.get(s, 0.0)) for s in STAGES}}
    row["other"] = wall - sum(row[s] for s in STAGES)
    return row


def summarise(rows: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    return {k: (min(r[k] for r in rows), statistics.median(r[k] for r in rows)) for k in rows[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="also write every measurement here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{root / 'mlflow.db'}",
               "REPRO_CACHE_DIR": str(root / "cache"), "CI": "true"}
        imports = {name: [_wall([sys.executable, "-c", f"import {name}"], env, root) for _ in range(args.repeat)]
                   for name in ("repro", "mlflow")}
        off = [main_job(root, env, False, f"off{i}") for i in range(args.repeat)]
        main_job(root, env, True, "fill")                                  # fills the cache
        on = [main_job(root, env, True, f"on{i}") for i in range(args.repeat)]
    load = "%.2f %.2f %.2f" % os.getloadavg()
    print(f"bench_main_job {time.strftime('%Y-%m-%d %H:%M')}  load {load}  cpus {os.cpu_count()}  "
          f"repeats {args.repeat} (best / median, seconds)")
    for name, walls in imports.items():
        print(f"  python -c 'import {name}':{'':8s}{min(walls):7.2f} / {statistics.median(walls):7.2f}")
    s_off, s_on = summarise(off), summarise(on)
    print(f"  {'':22s}{'cache off':>17s}   {'from the cache':>17s}")
    for key in ("wall", *STAGES, "other"):
        print(f"  {key:22s}{s_off[key][0]:7.2f} / {s_off[key][1]:7.2f}   {s_on[key][0]:7.2f} / {s_on[key][1]:7.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"load": load, "imports": imports, "cache_off": off, "cache_on": on},
                                              indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
