"""Mutation check of the test suite (issue 12): ``make mutants``.

Applies small semantic mutations of ``src/repro``, one at a time, each to a fresh COPY of
the working tree (``src/`` itself is never touched), runs the fast test files against the
copy and reports which mutants survive.  A surviving mutant is a change of the mathematics
that no fast test notices.

    python tests/mutants.py                 # every mutant, stop each run at its first failure
    python tests/mutants.py --all-failures  # list every failing test per mutant (slower)
    python tests/mutants.py --only sigma_x1.5 lambda_zero
    python tests/mutants.py --list

Each mutation is an exact text replacement that must match exactly once; a mutant whose
text no longer occurs is reported as ``NOT APPLICABLE`` (update it with the code).  The
copy imports ``repro`` from its own ``src`` (PYTHONPATH first), checked before each run.
Exit status: 0 when every REQUIRED mutant is killed and the unmutated copy passes, 1 otherwise.

Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The fast test files: everything except the command-line, sweep and full-size runs.
FAST_TESTS = [
    "tests/test_transition_reference.py", "tests/test_abstraction.py", "tests/test_adversary_table.py",
    "tests/test_synthesis.py", "tests/test_adversaries_exact.py", "tests/test_validation.py",
    "tests/test_controller.py", "tests/test_verifier.py", "tests/test_relation.py",
    "tests/test_grid_bound.py", "tests/test_haesaert.py", "tests/test_storm.py",
    "tests/test_automata.py", "tests/test_models.py", "tests/test_reduction.py", "tests/test_properties.py",
    "tests/test_greedy_choice.py", "tests/test_numba_cache.py", "tests/test_precompile.py",
    # issue 33: the rounding bound, frozen objects, the initial state, the cache's tags, the export's digest
    "tests/test_rounding_regimes.py", "tests/test_frozen_objects.py", "tests/test_issue33_gaps.py",
    "tests/test_initial_exact.py", "tests/test_cache_auth.py", "tests/test_export_edges.py",
    "tests/test_export_digest.py", "tests/test_point_sets.py",
]


@dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    file: str
    old: str
    new: str
    required: bool = True       # a mutation class issue 12 requires the fast tests to kill


MUTANTS = [
    Mutant("mean_drop_Dw", "kernel means: drop D·ŵ", "core/abstraction.py",
           "ws = ws + game.D[i, j] * w[:, j]", "ws = ws + 0.0 * w[:, j]"),
    Mutant("mean_drop_Bu", "kernel means: drop B·û", "core/abstraction.py",
           "us = us + game.B[i, j] * u[:, j]", "us = us + 0.0 * u[:, j]"),
    Mutant("sigma_x1.5", "kernel: σ scaled by 1.5", "core/abstraction.py",
           'set_(self, "sigma", frozen(independent_noise_sigma(self.game.R)))',
           'set_(self, "sigma", frozen(1.5 * independent_noise_sigma(self.game.R)))'),
    Mutant("lambda_zero", "synthesis: λ* table zeroed", "core/synthesis.py",
           "adversary[k, rows] = w_star", "adversary[k, rows] = 0"),
    Mutant("input_lower_flipped", "verifier: lower side of ν ∈ U uses centre + spread", "relation/verify.py",
           "float((c_lo - spread[j]) - lo[j])", "float((c_lo + spread[j]) - lo[j])"),
    Mutant("input_upper_flipped", "verifier: upper side of ν ∈ U uses centre − spread", "relation/verify.py",
           "float(hi[j] - (c_hi + spread[j]))", "float(hi[j] - (c_hi - spread[j]))"),
    Mutant("input_pairs_one_sided", "verifier: the pairs' largest sum from max a + min b", "relation/verify.py",
           "hi = np.max(a, axis=0) + np.max(b, axis=0)", "hi = np.max(a, axis=0) + np.min(b, axis=0)"),
    Mutant("cp_level_function", "Clopper–Pearson default level 99 % → 90 % (clopper_pearson)", "core/validation.py",
           "def clopper_pearson(k: int, n: int, level: float = 0.99)",
           "def clopper_pearson(k: int, n: int, level: float = 0.90)"),
    Mutant("cp_level_result", "Clopper–Pearson default level 99 % → 90 % (MonteCarloResult.interval)",
           "core/validation.py", "def interval(self, level: float = 0.99)", "def interval(self, level: float = 0.90)"),
    Mutant("gamma2_literal", "verifier γ2: literal radius χ⁻¹ instead of √χ⁻¹ (the exact bound)", "relation/verify.py",
           "c_up = X.chi2_radius_upper(float(delta), game.d, chi2_reading)",
           "c_up = X.chi2_radius_upper(float(delta), game.d, chi2_reading) ** 2"),
    Mutant("gamma2_no_radius", "verifier γ2: chi-square radius dropped (the exact bound)", "relation/verify.py",
           'out["gamma2"] = c_up * arb(t2).sqrt()', 'out["gamma2"] = arb(1) * arb(t2).sqrt()'),
    Mutant("slopes_zero_only", "verifier slopes: only b = 0", "relation/verify.py",
           "slopes = sorted({float(b_lo), float(b_hi), 0.0})", "slopes = [0.0] or sorted({float(b_lo), float(b_hi), 0.0})"),
    Mutant("slopes_drop_lo", "verifier slopes: b_lo dropped", "relation/verify.py",
           "slopes = sorted({float(b_lo), float(b_hi), 0.0})", "slopes = sorted({float(b_hi), 0.0})"),
    # further mutations (not named in the issue)
    Mutant("mean_drop_Ephi", "kernel means: drop E·φ(F x̂)", "core/abstraction.py",
           "xs = xs + game.E[i, 0] * phi", "xs = xs + 0.0 * phi", required=False),
    Mutant("phi_lower_tail", "φ mass (outside_mass, dense kernel): lower tail dropped", "core/abstraction.py",
           "b = (grid.box.hi[k] - means[:, k]) / sigma[k]\n        outside = ndtr(a) + ndtr(-b)",
           "b = (grid.box.hi[k] - means[:, k]) / sigma[k]\n        outside = ndtr(-b)", required=False),
    Mutant("phi_lower_tail_fast", "φ mass (fast operator): lower tail dropped", "core/kernel.py",
           "b = (grid.box.hi[k] - mu) / self.sigma[k]\n            outside = ndtr(a) + ndtr(-b)",
           "b = (grid.box.hi[k] - mu) / self.sigma[k]\n            outside = ndtr(-b)", required=False),
    Mutant("saddle_last_tie", "saddle: last index on ties", "core/synthesis.py",
           "if (v < worst) if maximise else (v > worst):", "if (v <= worst) if maximise else (v >= worst):",
           required=False),
    Mutant("greedy_nothing", "greedy adversary plays its first candidate", "core/controller.py",
           "w[j] = cands[ci, j]", "w[j] = cands[0, j]", required=False),
    Mutant("greedy_bounds_no_margin", "greedy choice decided by bounds within a factor e", "core/adversaries.py",
           "if c != lead and not (risks[c] + 2.0 * _LOG_MARGIN < low):",
           "if c != lead and not (risks[c] - 1.0 < low):"),
    Mutant("greedy_prune_too_much", "greedy choice skips candidates within a factor e of the best",
           "core/adversaries.py", "if scan or i == 0 or risks[c] + _LOG_MARGIN >= log_r:",
           "if scan or i == 0 or risks[c] - 1.0 >= log_r:"),
    Mutant("greedy_lower_is_upper", "greedy choice: the A&S upper bound taken as the lower one",
           "core/adversaries.py", "out = -(x * x + math.log(_SQRT_PI * (x + math.sqrt(x * x + 2.0))))",
           "out = -(x * x + math.log(_SQRT_PI * (x + math.sqrt(x * x + _FOUR_OVER_PI))))"),
    Mutant("greedy_tail_sign", "greedy choice: the lower tail's argument with the wrong sign", "core/adversaries.py",
           "return max((lo - mu) * inv_r2, (mu - hi) * inv_r2)", "return max((lo - mu) * inv_r2, (hi - mu) * inv_r2)"),
    Mutant("numba_cache_own_file_only", "a cached kernel stamped with its own file only (numba's rule)",
           "base/numba_cache.py", "return super().get_source_stamp(), self._folder_digest",
           "return super().get_source_stamp(), None"),
    Mutant("precompile_wrong_dtype", "the precompiled kernel's stand-in policy of another dtype than the synthesis'",
           "core/precompile.py", "stand_in = _StandIn(policy=frozen_array(np.zeros((H, nq, n_x), u_dtype)),",
           "stand_in = _StandIn(policy=frozen_array(np.zeros((H, nq, n_x), np.int32)),"),
    Mutant("precompile_child_idle", "the precompiling child compiles nothing", "core/precompile.py",
           "table[name].compile(tuple(sig))", "pass"),
    Mutant("worst_case_ignores_table", "worst_case adversary plays ŵ[0]", "core/controller.py",
           "w[j] = w_hat[wi, j]", "w[j] = w_hat[0, j]", required=False),
    Mutant("coupling_without_w", "controller coupling: abstract successor without ŵ", "core/controller.py",
           "_mean(xh, uh, wh, Ah, Bh, Eh, Fh, Dh, ch, phicode, xhn)",
           "_mean(xh, uh, wh * 0.0, Ah, Bh, Eh, Fh, Dh, ch, phicode, xhn)", required=False),
    # issue 33: four gaps no test exercised
    Mutant("gamma3_one_corner", "verifier γ3 (exact bound): one corner (−η₁/2, +η₂/2) instead of the max over "
           "the cell's corners (the same on a 1-D cell)", "relation/verify.py",
           "corners = Box(-half, half).vertices()", "corners = Box(-half, half).vertices()[1:2]"),
    Mutant("input_exact_lower_from_hi", "verifier: the exact input decision's lower side measured from −hi, "
           "not lo (the same for a symmetric U)", "relation/verify.py",
           "- spread) - arb(X.q(game.U.lo[j]))", "- spread) + arb(X.q(game.U.hi[j]))"),
    Mutant("unbounded_lower_is_upper", "unbounded record: lower_at_x0 reports the upper iterate",
           "tasks/unbounded.py", "record.update(lower_at_x0=float(it.lower[q, cell])",
           "record.update(lower_at_x0=float(it.upper[q, cell])"),
    Mutant("repair_hit_not_reverified", "a cached repair of a published relation used without verifying it again",
           "framework/stages.py", "        if hit:\n            rel = replace(rel, verification=verify(rel))",
           "        if False:\n            rel = replace(rel, verification=verify(rel))"),
    # issue 33: the new checks
    Mutant("rounding_phi_argument_free", "rounding bound: fl(F·x̂)'s error not carried through φ",
           "core/abstraction.py", "d_phi = (lip * g_F * s_F + nl.float_rel", "d_phi = (0.0 * g_F * s_F + nl.float_rel"),
    Mutant("rounding_sum_length_fixed", "rounding bound: the mean's sum charged as 12 leaves whatever its length",
           "core/abstraction.py", "        g = gamma_n(leaves + 4)", "        g = gamma_n(16)"),
    Mutant("rounding_share_unchecked", "synthesis.max_rounding_share never refuses", "core/synthesis.py",
           "    if not total <= share:", "    if False:"),
    Mutant("points_not_a_set", "Û′ and Ŵ: a repeated point let through", "core/grid.py",
           "    if uniq.shape[0] != pts.shape[0]:", "    if False:"),
    Mutant("abstraction_mutable", "Abstraction a mutable dataclass again", "core/abstraction.py",
           "@dataclass(frozen=True, eq=False)\nclass Abstraction:", "@dataclass(eq=False)\nclass Abstraction:"),
    Mutant("solution_content_not_rechecked", "Solution: the problem's content not hashed again before a guarantee",
           "api.py", "or p._content() != p._pieces", "or False"),
    Mutant("contradiction_forgotten", "guarantee_at: a Monte Carlo contradiction of the start ignored", "api.py",
           "_CONTRADICTED.get(self.pieces, ())", "()"),
    Mutant("cache_tag_unchecked", "cache: an entry's HMAC tag not compared", "framework/io.py",
           "    if not hmac.compare_digest(tag.encode(),", "    if False and hmac.compare_digest(tag.encode(),"),
    Mutant("initial_label_float", "initial state: q̄0's letter from the float fl(C·x0)", "framework/stages.py",
           "    letter = exact_label(spec.labelling, exact_output(game, x0))",
           "    letter = int(np.ravel(spec.labelling.label(game.output(x0)[None, :] if spec.labelling.q > 1 "
           "else game.output(x0)))[0])"),
    Mutant("related_float_rule", "initial state: related cells by the float ‖x0 − Px̂‖² ≤ ε² (no exact band)",
           "framework/stages.py",
           "            far = np.abs(d2 - eps2) > band                # False for NaN: decided exactly\n"
           "            related[start:start + c.shape[0]] = far & (d2 < eps2)",
           "            far = np.abs(d2 - eps2) >= 0.0\n"
           "            related[start:start + c.shape[0]] = far & (d2 <= eps2)"),
    Mutant("related_exact_strict", "initial state: the exact boundary ‖x0 − Px̂‖_M = ε refused", "framework/stages.py",
           "        related[k] = squared_distance_exact(x0, centers[k], P, M) <= eps2_q",
           "        related[k] = squared_distance_exact(x0, centers[k], P, M) < eps2_q"),
    Mutant("cache_key_without_source", "content keys without the package's source digest (old code's entries hit)",
           "framework/cache.py", "__version__, package_digest(), *(fingerprint", "__version__, *(fingerprint"),
    Mutant("export_slope_no_h_guard", "ctrl.py: the sin slope divides by h = fe/2 also when it is 0",
           "export/runtime.py", "((_sin(h) / h) if h != 0.0 else 1.0)", "(_sin(h) / h)"),
    Mutant("export_c_slope_no_h_guard", "controller.c: the sin slope divides by h = fe/2 also when it is 0",
           "templates/controller.c.j2", "(h != 0.0 ? sin(h) / h : 1.0)", "(sin(h) / h)"),
    Mutant("export_digest_skips_policy", "export: the tables' digest leaves the policy out", "export/runtime.py",
           'if name == "certificate":', 'if name in ("certificate", "policy"):'),
]

#: Not copied: besides the bulky folders, numba's caches (``*.nbi``, ``*.nbc``): every mutant changes
#: the package's digest, which makes all of them stale anyway (``repro.base.numba_cache``; numba alone
#: checks a kernel against its own file, and a mutant of a function that another module's kernel
#: inlines would run unmutated and survive).
IGNORE = shutil.ignore_patterns(".venv", ".git", "outputs", "multirun", "mlruns", "mlflow.db", ".cache",
                                ".pytest_cache", ".hypothesis", "build", "dist", "*.egg-info", "reports",
                                "*.nbi", "*.nbc")


def make_copy(dest: Path) -> Path:
    """The working tree (sources, tests, configs) copied to ``dest``; numba caches kept
    (copy2 keeps mtimes, so caches of unmutated files stay valid)."""
    shutil.copytree(ROOT, dest, ignore=IGNORE, copy_function=shutil.copy2, symlinks=True)
    return dest


def apply(copy: Path, m: Mutant) -> bool:
    path = copy / "src" / "repro" / m.file
    text = path.read_text()
    if text.count(m.old) != 1:
        return False
    path.write_text(text.replace(m.old, m.new))
    return True


def run_tests(copy: Path, files: list[str], first_failure: bool, timeout: float) -> tuple[str, list[str], float]:
    env = dict(os.environ, PYTHONPATH=str(copy / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
               REPRO_CACHE_DIR=str(copy / ".cache"), MLFLOW_TRACKING_URI=f"sqlite:///{copy / 'mlflow.db'}")
    env.pop("CI", None)
    where = subprocess.run([sys.executable, "-c", "import repro; print(repro.__file__)"], cwd=copy, env=env,
                           capture_output=True, text=True, check=True).stdout.strip()
    if not where.startswith(str(copy)):
        raise RuntimeError(f"the copy imports repro from {where}, not from {copy}")
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfE", "--no-header", *files]
    if first_failure:
        cmd.insert(4, "-x")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", [], time.perf_counter() - t0
    dt = time.perf_counter() - t0
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, flags=re.M)
    status = "pass" if proc.returncode == 0 else ("killed" if failed or proc.returncode == 1 else
                                                  f"error (exit {proc.returncode})")
    return status, failed, dt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="*", help="names of the mutants to run")
    ap.add_argument("--all-failures", action="store_true", help="run every fast test per mutant (no -x)")
    ap.add_argument("--tests", nargs="*", default=FAST_TESTS, help="test files (default: the fast ones)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per test run")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--skip-baseline", action="store_true", help="do not run the unmutated copy first")
    args = ap.parse_args(argv)
    if args.list:
        for m in MUTANTS:
            print(f"{m.name:26s} {'required' if m.required else 'extra   '}  {m.what}")
        return 0
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    rows = []
    ok = True
    with tempfile.TemporaryDirectory(prefix="repro-mutants-") as tmp:
        if not args.skip_baseline:
            status, failed, dt = run_tests(make_copy(Path(tmp) / "baseline"), args.tests, True, args.timeout)
            print(f"unmutated copy: {status} ({dt:.0f} s){'  ' + failed[0] if failed else ''}", flush=True)
            if status != "pass":
                print("the unmutated copy fails: fix that first", file=sys.stderr)
                return 1
        for m in chosen:
            copy = make_copy(Path(tmp) / m.name)
            if not apply(copy, m):
                status, failed, dt = "NOT APPLICABLE", [], 0.0
            else:
                status, failed, dt = run_tests(copy, args.tests, not args.all_failures, args.timeout)
            shutil.rmtree(copy, ignore_errors=True)
            verdict = {"killed": "killed", "pass": "SURVIVED"}.get(status, status)
            if m.required and verdict != "killed":
                ok = False
            rows.append((m, verdict, failed, dt))
            print(f"{m.name:26s} {verdict:9s} {dt:5.0f} s  {failed[0] if failed else ''}", flush=True)
    print()
    print("| mutant | class | verdict | killed by |")
    print("|---|---|---|---|")
    for m, verdict, failed, _ in rows:
        shown = ", ".join(f"`{f}`" for f in failed[:4]) + (f" (+{len(failed) - 4})" if len(failed) > 4 else "")
        print(f"| {m.name} | {m.what}{'' if m.required else ' (extra)'} | {verdict} | {shown or '—'} |")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
