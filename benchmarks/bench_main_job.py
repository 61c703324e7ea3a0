"""The main job's wall time, broken down: ``python -m repro experiment=quadrotor_psi3`` (issue 25).

    python benchmarks/bench_main_job.py                 # 3 repeats of each variant
    python benchmarks/bench_main_job.py --repeat 5 --json out.json
    python benchmarks/bench_main_job.py --ref main      # this tree against another revision, interleaved

Each run is a fresh process (as a user's command is), one after the other on the same machine:

- ``import repro`` and ``import mlflow`` alone (the fixed cost of every command);
- the main job with the cache off (``cache.enabled=false``: relation repair, kernel, synthesis
  and Monte Carlo computed) and with the cache on (the second of two runs: everything cached);
- the first run after an install: the cache off and numba's cache empty (a fresh
  ``NUMBA_CACHE_DIR`` per run), so that every kernel compiles;

and, from each run's ``results.json``, the stages the run times itself (``timings_s``: model,
relation, abstraction, kernel, synthesis, initial, validation).  The rest of the wall time
(``other``) is the interpreter start, the imports, the config composition and guard, MLflow
tracking, the figures and the outputs.  Prints the best and the median of the repeats, the load
average and the date.  No timing is asserted anywhere: this script is where they live.

With ``--ref REV`` the same runs are made with a second tree, a git worktree of ``REV`` made in a
temporary directory (removed at the end; ``--ref-dir DIR`` keeps it there and reuses it, with its
compiled kernels, next time), interleaved with this tree's (ref, new, new, ref, ref, new, …) so that
both see the same load and neither always runs first.  Before the timed runs each tree runs the job once untimed (it compiles its
numba kernels on first use and fills its own cache).  Both trees are printed side by side, and the
numbers each run computed (the guarantee, ε, the Monte Carlo estimate and its interval, the
breaches per step, and a digest of every array of values.npz and policy.npz) are checked to be
identical between them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("model", "relation", "abstraction", "kernel", "synthesis", "initial", "validation")
ROOT = Path(__file__).resolve().parents[1]
#: The numbers of ``results.json`` that must not depend on the tree (``--ref``).
COMPUTED = ("guarantee", "guarantee_best", "guarantee_projection", "value", "epsilon", "delta", "x0_hat")
EMPIRICAL = ("p", "ci_low", "ci_high", "n_runs", "input_faults", "breaches_per_step", "contradicts_guarantee")
#: The run's arrays whose every bit must not depend on the tree (``--ref``).
ARRAYS = ("values.npz", "policy.npz")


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


def array_digests(path: Path) -> dict[str, str]:
    """SHA-256 of each array of an ``.npz`` file (dtype, shape and bytes)."""
    import numpy as np

    with np.load(path, allow_pickle=False) as npz:
        return {name: hashlib.sha256(f"{npz[name].dtype}{npz[name].shape}".encode()
                                     + np.ascontiguousarray(npz[name]).tobytes()).hexdigest() for name in npz.files}


def computed_numbers(run_dir: Path) -> dict:
    """What a run computed (not how long it took): the fields of :data:`COMPUTED` and :data:`EMPIRICAL`
    of ``results.json``, and the digest of every array of :data:`ARRAYS` (the values, the policy)."""
    results = json.loads((run_dir / "results.json").read_text())
    empirical = results.get("empirical") or {}
    out = {**{k: results.get(k) for k in COMPUTED}, **{f"empirical.{k}": empirical.get(k) for k in EMPIRICAL}}
    for name in ARRAYS:
        out.update({f"{name}:{k}": v for k, v in array_digests(run_dir / name).items()})
    return out


def summarise(rows: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    return {k: (min(r[k] for r in rows), statistics.median(r[k] for r in rows)) for k in rows[0]}


def _load() -> str:
    return "%.2f %.2f %.2f" % os.getloadavg()


def tree_env(root: Path, name: str, src: Path | None) -> dict[str, str]:
    """The environment of one tree's runs: its own MLflow store and cache under ``root``, and its
    ``src`` first on the path (None: whatever ``sys.executable`` imports)."""
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{root / f'mlflow-{name}.db'}",
           "REPRO_CACHE_DIR": str(root / f"cache-{name}"), "CI": "true"}
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def make_worktree(rev: str, dest: Path) -> Path:
    """A detached git worktree of ``rev`` at ``dest`` (reused when it is already a checkout of ``rev``)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", f"{rev}^{{commit}}"], check=True,
                         capture_output=True, text=True).stdout.strip()
    if (dest / ".git").exists():
        head = subprocess.run(["git", "-C", str(dest), "rev-parse", "HEAD"], capture_output=True, text=True)
        if head.stdout.strip() == sha:
            return dest
        raise SystemExit(f"{dest} is a checkout of {head.stdout.strip()[:12]}, not of {rev} ({sha[:12]})")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(dest), sha], check=True,
                   capture_output=True)
    return dest


def remove_worktree(dest: Path) -> None:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(dest)], capture_output=True)
    subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)


def measure(root: Path, envs: dict[str, dict[str, str]], repeat: int) -> dict[str, dict]:
    """The import times and the main job, cache off then from the cache, for each tree, interleaved."""
    names = list(envs)
    out = {n: {"imports": {"repro": [], "mlflow": []}, "cache_off": [], "cache_on": [], "first_run": [], "loads": []}
           for n in names}
    for n in names:                          # untimed: compiles the tree's kernels, fills its cache
        main_job(root, envs[n], True, f"{n}-fill")
    for i in range(repeat):
        for n in names:
            for mod in ("repro", "mlflow"):
                out[n]["imports"][mod].append(_wall([sys.executable, "-c", f"import {mod}"], envs[n], root))
    for key, cache in (("cache_off", False), ("cache_on", True)):
        for i in range(repeat):
            for n in names if i % 2 == 0 else names[::-1]:      # ref, new, then new, ref: no order bias
                out[n][key].append(main_job(root, envs[n], cache, f"{n}-{key}{i}"))
                out[n]["loads"].append(_load())
    for i in range(repeat):                  # the first run after an install: numba's cache empty
        for n in names if i % 2 == 0 else names[::-1]:
            env = {**envs[n], "NUMBA_CACHE_DIR": str(root / f"numba-{n}-{i}")}
            out[n]["first_run"].append(main_job(root, env, False, f"{n}-first_run{i}"))
            out[n]["loads"].append(_load())
    for n in names:
        out[n]["computed"] = computed_numbers(root / f"{n}-cache_on0")
        out[n]["computed_first"] = computed_numbers(root / f"{n}-first_run0")
        out[n]["computed_off"] = computed_numbers(root / f"{n}-cache_off0")
    return out


def print_one(res: dict, repeat: int) -> None:
    """The report of one tree (the script's output without ``--ref``)."""
    print(f"bench_main_job {time.strftime('%Y-%m-%d %H:%M')}  load {_load()}  cpus {os.cpu_count()}  "
          f"repeats {repeat} (best / median, seconds)")
    for name, walls in res["imports"].items():
        print(f"  python -c 'import {name}':{'':8s}{min(walls):7.2f} / {statistics.median(walls):7.2f}")
    cols = [summarise(res[k]) for k in ("cache_off", "cache_on", "first_run")]
    print(f"  {'':22s}{'cache off':>17s}   {'from the cache':>17s}   {'first run':>17s}")
    for key in ("wall", *STAGES, "other"):
        print(f"  {key:22s}" + "   ".join(f"{c[key][0]:7.2f} / {c[key][1]:7.2f}" for c in cols))


def print_pair(res: dict, rev: str, repeat: int) -> bool:
    """Both trees side by side; returns whether they computed the same numbers."""
    ref, new = res["ref"], res["new"]
    loads = sorted(set(ref["loads"] + new["loads"]))
    print(f"bench_main_job {time.strftime('%Y-%m-%d %H:%M')}  ref {rev} against this tree ({ROOT})  "
          f"cpus {os.cpu_count()}  repeats {repeat}, interleaved (best / median, seconds)")
    print(f"  load after each run: {loads[0]} … {loads[-1]}; now {_load()}")
    print(f"  {'':22s}{'ref':>17s}   {'new':>17s}   {'new / ref (best)':>16s}")
    for name in ("repro", "mlflow"):
        a, b = ref["imports"][name], new["imports"][name]
        print(f"  {'import ' + name:22s}{min(a):7.2f} / {statistics.median(a):7.2f}   "
              f"{min(b):7.2f} / {statistics.median(b):7.2f}   {min(b) / min(a):16.2f}")
    for label, key in (("cache off", "cache_off"), ("from the cache", "cache_on"),
                       ("first run after an install (numba's cache empty, cache off)", "first_run")):
        print(f"  {label}")
        s_ref, s_new = summarise(ref[key]), summarise(new[key])
        for k in ("wall", *STAGES, "other"):
            ratio = f"{s_new[k][0] / s_ref[k][0]:16.2f}" if s_ref[k][0] > 0.005 else f"{'':16s}"
            print(f"    {k:20s}{s_ref[k][0]:7.2f} / {s_ref[k][1]:7.2f}   {s_new[k][0]:7.2f} / {s_new[k][1]:7.2f}   {ratio}")
    same = (all(ref[k] == new[k] for k in ("computed", "computed_off", "computed_first"))
            and new["computed_first"] == new["computed_off"])      # a kernel compiled elsewhere computes the same
    if same:
        print("  computed numbers (guarantee, ε, Monte Carlo estimate and interval, breaches, values.npz and "
              "policy.npz arrays): identical")
    else:
        diff = {k: (ref["computed"].get(k), new["computed"].get(k)) for k in new["computed"]
                if ref["computed"].get(k) != new["computed"].get(k)}
        print(f"  computed numbers DIFFER: {diff}")
    return same


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="also write every measurement here")
    ap.add_argument("--ref", help="also run this git revision (a worktree of it), interleaved with this tree")
    ap.add_argument("--ref-dir", help="with --ref: make the worktree here and keep it (reused next time)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.ref is None:
            res = measure(root, {"new": tree_env(root, "new", None)}, args.repeat)["new"]
            print_one(res, args.repeat)
            same = True
        else:
            dest = Path(args.ref_dir).absolute() if args.ref_dir else root / "ref-tree"
            tree = make_worktree(args.ref, dest)
            try:
                envs = {"ref": tree_env(root, "ref", tree / "src"), "new": tree_env(root, "new", ROOT / "src")}
                res = measure(root, envs, args.repeat)
            finally:
                if not args.ref_dir:
                    remove_worktree(dest)
            same = print_pair(res, args.ref, args.repeat)
    if args.json:
        record = {"ref": args.ref, **res} if args.ref else {"load": _load(), **res}
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
