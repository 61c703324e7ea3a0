"""Reports that set the paper's claims beside the reproduction, with pass or fail.

    python -m repro.report [--name paper_reproduction] [--out reports]

reads the latest finished tracked run of every experiment named in the claims
(``src/repro/data/claims.yaml``) from MLflow and writes ``<out>/<name>.md`` and
``.html`` with Tables 2, 4 and 5 (paper vs reproduction), the trajectory
figures (Figures 5/6), value-function heatmaps per DFA state, Figure 9, the
memory comparison and every claim that fails or finding that disagrees.
``experiment=paper`` calls :func:`build_report` directly after its runs.

Every file is written atomically (a temporary name, then a rename), so a report that fails
half-way (a full disk, a file-size limit) leaves the previous one intact.  A tracked run whose
files no longer match their manifest (edited by hand, a file missing) is named with the fault;
when the run's MLflow artifacts are intact, the report reads them instead.  A claims file that
is missing or malformed is refused (exit 2), naming ``--claims``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd
import yaml
from scipy.stats import norm

from repro.errors import ConfigError, ReproError
from repro.framework.io import OutputError, manifest_problems, read_run
from repro.report.html import Figure, claims_display, percent_value, report_page
from repro.report.safe import file_stem, md_code, md_escape, md_link, save_figure, write

PACKAGE_CLAIMS = Path(__file__).parents[1] / "data" / "claims.yaml"
#: DFAs with more states are listed in the report (with their DOT file) but not drawn.
MAX_DRAWN_STATES = 30


def claims_path() -> Path:
    """The paper's claims: ``src/repro/data/claims.yaml``, shipped in the package (their one home)."""
    return PACKAGE_CLAIMS


#: What each claim must give (besides ``path`` or ``csv``), and the checks :func:`check` knows.
CLAIM_KEYS = ("id", "experiment", "paper", "check")
CHECKS = ("approx", "rel", "at_least", "at_most", "digits")


def _is_number(value: Any) -> bool:
    """A claim's number: an int or float, or text that reads as one (YAML 1.1 reads ``4.65e9`` as text)."""
    if isinstance(value, bool):
        return False
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


def load_claims(path: Path | None = None) -> list[dict[str, Any]]:
    """The claims as a list of mappings.

    Raises
    ------
    ConfigError
        Naming ``--claims``: a file that is missing, unreadable or malformed YAML, or claims
        without ``id``, ``experiment``, ``paper``, ``check`` and ``path``/``csv``, or with an
        unknown check.
    """
    path = Path(path or claims_path())
    fix = (f"give --claims a YAML file with a list 'claims:' of {{{', '.join(CLAIM_KEYS)}, path or csv}} "
           f"(the default is the package's {PACKAGE_CLAIMS})")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"the claims file {path} does not exist", key="--claims", fix=fix) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the claims file {path}: {exc}", key="--claims", fix=fix) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ConfigError(f"malformed YAML in the claims file {path}{where}: {problem}", key="--claims",
                          fix=fix) from None
    claims = data.get("claims") if isinstance(data, dict) else None
    if not isinstance(claims, list):
        raise ConfigError(f"the claims file {path} has no list 'claims'", key="--claims", fix=fix)
    for i, c in enumerate(claims):
        missing = [k for k in CLAIM_KEYS if not isinstance(c, dict) or k not in c]
        if not missing and "path" not in c and "csv" not in c:
            missing = ["path or csv"]
        bad = (f"claim #{i} misses {missing}" if missing else
               f"claim {c['id']!r} has the unknown check {c['check']!r}" if c["check"] not in CHECKS else
               f"claim {c['id']!r} has a paper value {c['paper']!r} that is no number"
               if not _is_number(c["paper"]) else None)
        if bad is None and c["check"] == "digits" and not isinstance(c.get("digits"), int):
            bad = f"claim {c['id']!r} checks digits but gives no whole number 'digits'"
        if bad:
            raise ConfigError(f"the claims file {path}: {bad}", key="--claims",
                              fix=f"each claim needs {', '.join(CLAIM_KEYS)} and path or csv; check is one of "
                                  f"{list(CHECKS)}")
    return list(claims)


def _dig(d: Mapping, dotted: str) -> Any:
    cur: Any = d
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def claim_value(claim: Mapping, record: Mapping | None) -> float | None:
    """The reproduced value of a claim from a run record (results and run directory)."""
    if record is None:
        return None
    if "path" in claim:
        v = _dig(record["results"], claim["path"])
        return None if v is None else float(v)
    run_dir = record.get("run_dir")
    if not run_dir or not (Path(run_dir) / claim["csv"]).exists():
        return None
    df = pd.read_csv(Path(run_dir) / claim["csv"])
    if claim.get("reduce") == "min_gap":
        return float((df["ours"] - df["haesaert"]).min())
    for col, val in (claim.get("row") or {}).items():
        df = df[df[col].astype(str) == str(val)]
    if df.empty:
        return None
    return float(df.iloc[0][claim["column"]]) * float(claim.get("scale", 1.0))


def check(claim: Mapping, value: float | None) -> bool | None:
    """Whether the reproduced value supports the claim (None: not reproduced)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    paper, tol, kind = float(claim["paper"]), float(claim.get("tolerance", 0.0)), claim["check"]
    if kind == "approx":
        return abs(value - paper) <= tol + 1e-12 * max(1.0, abs(paper))
    if kind == "rel":
        return abs(value / paper - 1.0) <= tol
    if kind == "at_least":
        return value >= paper - tol
    if kind == "at_most":
        return value <= paper + tol
    if kind == "digits":
        d = int(claim["digits"]) - 1
        return f"{value:.{d}e}" == f"{paper:.{d}e}"
    raise ValueError(f"unknown check {kind!r} in claim {claim.get('id')}")


def evaluate(claims: list[Mapping], records: Mapping[str, Mapping]) -> pd.DataFrame:
    """One row per claim: paper value, reproduced value, pass/fail."""
    rows = []
    for c in claims:
        value = claim_value(c, records.get(c["experiment"]))
        ok = check(c, value)
        rows.append({"id": c["id"], "where": c.get("table", ""), "what": c.get("what", ""),
                     "experiment": c["experiment"], "paper": c["paper"], "reproduced": value,
                     "check": (f"{c['digits']} digits" if c["check"] == "digits"
                               else f"{c['check']} ± {c.get('tolerance', 0)}"),
                     "note": c.get("note", ""), "unit": c.get("unit", ""),
                     "status": "not run" if ok is None else ("pass" if ok else "FAIL")})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------

def _heatmaps(run_dir: Path, name: str, out: Path, results: Mapping | None = None) -> list[Path]:
    """The value plots of a run: per DFA state, through x̂0; for n > 2 also the guarantee's marginals.

    The sound values (``V_sound`` when the policy is the paper operator's) are drawn, since the
    guarantee reads them.  For n > 2 the heatmaps are the slice through x̂0 (its later
    coordinates in the title) and a second figure shows the 1-D marginals (min, mean, max over
    the other axes) and the 2-D mean of the guarantee from q̄0 over the whole region.
    """
    vals = run_dir / "values.npz"
    if not vals.exists():
        return []
    from repro.plots import plot_guarantee_marginals, plot_values

    results = results or {}
    with np.load(vals, allow_pickle=False) as data:
        sound = "V_sound" in data
        V = data["V_sound"] if sound else data["V"]
        Q = [str(q) for q in data["Q"]]
        centers = [data[f"centers_{k}"] for k in range(V.ndim - 1)]
    at = results.get("x0_hat")
    at = None if at is None or len(at) != V.ndim - 1 else np.asarray(at, float)
    stem = file_stem(name)
    path = out / f"{stem}_values.png"
    title = ("V_H per DFA state" + (" (sound operator, at the paper's policy)" if sound else "")
             + ("; worst-case violation: the guarantee is 1 − V_H" if results.get("problem") == "violation" else "")
             + (", x̂0 marked" if at is not None else ""))
    save_figure(out, path, lambda tmp: plot_values(V, Q, centers, tmp, at=at, title=title))
    paths = [path]
    q0 = results.get("q0_bar")
    if V.ndim - 1 > 2 and q0 in Q:
        G = V[Q.index(q0)]
        G = G if results.get("problem") != "violation" else 1.0 - G
        marg = out / f"{stem}_values_marginals.png"
        marg_title = f"the guarantee from q̄0 = {q0} over the region: min, mean, max (x̂0 marked)"
        save_figure(out, marg, lambda tmp: plot_guarantee_marginals(G, centers, tmp, at=at, title=marg_title))
        paths.append(marg)
    return paths


def _relations_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """The relations used, and how each published one was repaired to verify at zero tolerance."""
    rows = []
    for exp, rec in records.items():
        rel = (rec["results"].get("relation") or {})
        rep = rel.get("repair")
        ver = rel.get("verification") or {}
        if not rel:
            continue
        rows.append({"experiment": exp, "source": rel.get("source"),
                     "valid as printed": None if rep is None else rep["printed_valid"],
                     "fails as printed": None if rep is None else ", ".join(rep["printed_failed"]) or "—",
                     "M scale": None if rep is None else rep["M_scale"],
                     "M shift": None if rep is None else rep["M_shift"],
                     "ε printed": None if rep is None else rep["epsilon_printed"],
                     "ε used": rel.get("epsilon"), "verified (zero tolerance)": ver.get("valid"),
                     "min margin": min(ver.get("margins", {0: math.nan}).values())})
    if not rows:
        return []
    return ["## Relations used", "",
            "A published relation that fails the verifier as printed is repaired with the smallest change "
            "of printing size that verifies at zero tolerance (M·(1 + t), or M + t·I when the printed M is "
            "indefinite, and ε raised only if needed; scanned, since validity is not monotone in t).", "",
            _md_table(pd.DataFrame(rows)), ""]


def _soundness_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """The counterexample to Assumption 5.2, with the numbers of its run."""
    rec = records.get("counterexample_assumption_5_2")
    if rec is None:
        return []
    r = rec["results"]
    emp = r.get("empirical") or {}
    lines = ["## Soundness: the paper's (1 − δ) operators need Assumption 5.2", "",
             "Theorem 4.5 proves P{(x′, x̂′) ∈ R} ≥ 1 − δ over the shared noise; the proofs of (5.9) and "
             "(5.17) use the conditional P{(x′, x̂′) ∈ R | x̂′} ≥ 1 − δ (Assumption 5.2). With shared noise "
             "and an invertible R̂_r, x̂′ determines ς, so that conditional probability is 0 or 1 and the "
             "assumption fails whenever δ > 0. Every guarantee in this report comes from the sound operator "
             "max(0, ΣVT̂ − δ) (violation: min(1, ΣVT̂ + δ)), whose proof needs Theorem 4.5 only; the paper's "
             "operator is reported beside it as `guarantee_paper_operator`.", "",
             f"Counterexample (`experiment=counterexample_assumption_5_2`): x⁺ = u + 0.01ς, R̂_r = 1, "
             f"δ = {r['delta']:g}, ε = {r['epsilon']:.5g} (verified: "
             f"{(r['relation'].get('verification') or {}).get('valid')}), reach [0.2, 5] within "
             f"{r['sizes']['horizon']} steps from x0 = {r['x0']}:", "",
             "| quantity | value |", "|---|---|",
             f"| paper's operator (5.9) | {100 * (r.get('guarantee_paper_operator') or float('nan')):.3f} % |",
             f"| sound operator at the same policy (`guarantee`) | {100 * r['guarantee']:.3g} % |",
             f"| truth, at most H·Q(0.2/0.01) (union over the steps) | "
             f"{100 * r['sizes']['horizon'] * float(norm.sf(20.0)):.2g} % |"]
    if emp:
        lines.append(f"| Monte Carlo, {emp['n_runs']} runs | {100 * emp['p']:.3f} % "
                     f"[{100 * emp['ci_low']:.3f}, {100 * emp['ci_high']:.3f}] (99 % CI) |")
    return lines + [""]


def _dfa_section(records: Mapping[str, Mapping], figs: Path,
                 figures: dict[str, list[Figure]] | None = None) -> list[str]:
    """Each experiment's automaton: its size, formula, DOT text and a drawing (networkx + matplotlib).

    The drawings are added to ``figures`` (experiment → its figures) when given.
    """
    from repro.plots import draw_dfa
    from repro.spec.dfa_ops import to_dot

    lines: list[str] = []
    for exp, rec in records.items():
        dfa = rec["results"].get("dfa")
        if not dfa:
            continue
        if not lines:
            lines = ["## Specifications: the DFAs", ""]
        spec = rec["results"].get("spec", exp)
        dot = write(figs, figs / f"{file_stem(exp)}_dfa.dot", to_dot(dfa, str(spec)).encode())
        formula = f", from the formula {md_code(dfa['formula'])}" if dfa.get("formula") else ""
        lines += [f"### {md_escape(exp)}: {md_escape(spec)}", "",
                  f"{len(dfa['states'])} states{' (minimal)' if dfa.get('minimal') else ''}, "
                  f"{len(dfa['letters'])} letters, F = {md_escape(dfa['accepts'])}{formula} "
                  f"([DOT](figures/{md_link(dot.name)})).", ""]
        if len(dfa["states"]) <= MAX_DRAWN_STATES:
            png = figs / f"{file_stem(exp)}_dfa.png"
            title = f"{spec}: {dfa.get('formula') or 'hand-written DFA'}"
            save_figure(figs, png, lambda tmp: draw_dfa(dfa, tmp, title=title))
            lines += [f"![{md_escape(exp)} DFA](figures/{md_link(png.name)})", ""]
            if figures is not None:
                figures.setdefault(exp, []).append(Figure(f"the DFA of {spec}", f"figures/{png.name}"))
        else:
            lines += ["(Too many states to draw legibly; the DOT file has them all.)", ""]
    return lines


#: ARCH-COMP19 stochastic category, Table 10 (CS1BAS, the 4-D building): the published rows, for comparison.
ARCH19_CS1BAS = [("FAUST²", "2940", "≥ 0.80"), ("StocHy", "0.43", "≥ 0.99"), ("SReachTools", "0.86–20.6", "—")]


def _beyond_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """Beyond the paper: the ARCH-COMP19 CS1BAS benchmark beside the published rows of its Table 10."""
    rec = records.get("arch_cs1bas")
    if rec is None:
        return []
    r = rec["results"]
    emp = r.get("empirical") or {}
    t = r.get("timings_s") or {}
    ours = f"{t.get('relation', 0) + t.get('synthesis', 0):.1f}"
    rows = [f"| repro (this run, sound operator, P = I, δ = 0, ε = {r['epsilon']:.4g}) | {ours} | "
            f"≥ {r['guarantee']:.4f} at x̂0 of x0 (a controller started at the best related x̂0 instead: {r['guarantee_best']:.4f}) |"]
    rows += [f"| {tool} (ARCH-COMP19, Table 10, their machine) | {sec} | {bound} |" for tool, sec, bound in ARCH19_CS1BAS]
    lines = ["## Beyond the paper: ARCH-COMP19 CS1BAS (4-D building automation)", "",
             f"Keep both zones in [19.5, 20.5]² for {r['sizes']['horizon']} steps from x0 = {r['x0']} "
             f"(`experiment=arch_cs1bas`, {r['sizes']['states'] - 1} cells, |Û′| = {r['sizes']['inputs']}). "
             "The published rows are a comparison, not targets: other machines, other abstractions, and the "
             "tools' bounds mean different things (FAUST² and StocHy bound the abstraction error a priori, "
             "SReachTools works on the Gaussian model without a grid).", "",
             "| tool | seconds | lower bound on P(safe) |", "|---|---|---|", *rows, ""]
    if emp:
        lines += [f"Monte Carlo of the refined controller, {emp['n_runs']} runs: P_e = {100 * emp['p']:.3f} % "
                  f"[{100 * emp['ci_low']:.3f}, {100 * emp['ci_high']:.3f}] (99 % CI), above the bound.", ""]
    return lines


def _cross_checks_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """Storm (MDP case) and paynt (game case) against the engine: sizes, max difference, both times."""
    rows = []
    for exp, rec in records.items():
        r = rec["results"]
        if "solver" not in r or "max_abs_diff" not in r:
            continue
        rows.append({"check": exp, "solver": r["solver"], "case": f"{r['spec']} ({r['problem']}), ε = {r['epsilon']:.4g}",
                     "grid": "×".join(str(n) for n in (r.get("grid") or {}).get("shape", [])),
                     "states": r["states"], "choices": r["choices"], "transitions": r["transitions"],
                     "bound": f"F<={r['horizon']}", "max |diff|": r["max_abs_diff"],
                     "ours (s)": r["seconds_ours"], "solver (s)": r["seconds_solver"]})
    if not rows:
        return []
    return ["## Cross-checks of the engine", "",
            "paynt solves the turn-based game of the robust operator (adversary and Q′_ε, δ = 0); Storm the MDP "
            "special case (Ŵ = {0}, ε = δ = 0). Both products are built sparsely from the engine's own band rule "
            "(docs/cross-checks.md).", "", _md_table(pd.DataFrame(rows)), ""]


def _scaling_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """The engine's scaling with dimension (benchmarks/bench_scaling.py), if it has been run."""
    fig = out / "figures" / "scaling.png"
    table = out / "scaling.md"
    if not fig.exists():
        return []
    lines = ["## Scaling of the engine with dimension", "",
             "`python benchmarks/bench_scaling.py`: time per Bellman step and peak memory of 2-D to 5-D linear "
             "games against |X̂|·|Û′|·|Ŵ|.", "", "![scaling](figures/scaling.png)", ""]
    if table.exists():
        lines += [table.read_text().strip(), ""]
    return lines


def _memory_section(records: Mapping[str, Mapping], out: Path) -> list[str]:
    """The paper's dense kernel against the band entries stored, with peak memory and synthesis time."""
    mem = []
    for exp, rec in records.items():
        r = rec["results"]
        if "memory_gib" not in r:
            continue
        m, s = r["memory_gib"], r["sizes"]
        mem.append({"experiment": exp, "dense kernel (GiB, paper's count)": m["dense_kernel"],
                    "band entries stored": s.get("kernel_band_entries"),
                    "band memory (GiB, 8 B)": (s.get("kernel_band_entries") or 0) * 8 / 2**30,
                    "peak RSS (GiB)": m.get("peak_rss"), "synthesis (s)": r["timings_s"].get("synthesis")})
    if not mem:
        return []
    return ["## Memory: the paper's dense kernel against what we store", "", _md_table(pd.DataFrame(mem)), ""]


@dataclass(frozen=True)
class ReportSection:
    """A section of the report after the claims and the guarantees.

    ``build(records, out)`` returns its Markdown lines ([] when the records have nothing for it);
    ``page`` is where the HTML page shows it (``soundness``: beside the claims; ``more``: below).
    """

    name: str
    build: Callable[[Mapping[str, Mapping], Path], list[str]]
    page: str


#: The report's sections, in order: a new section is one function and one entry here.
SECTIONS: tuple[ReportSection, ...] = (
    ReportSection("relations", _relations_section, "soundness"),
    ReportSection("soundness", _soundness_section, "soundness"),
    ReportSection("beyond the paper", _beyond_section, "more"),
    ReportSection("cross-checks", _cross_checks_section, "more"),
    ReportSection("scaling", _scaling_section, "more"),
    ReportSection("memory", _memory_section, "more"),
)


def _copy(src: Path, folder: Path, dst: Path) -> Path | None:
    if not src.exists():
        return None
    return write(folder, dst, src.read_bytes())


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.4g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"
    return str(x)


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(md_escape(c, cell=True) for c in cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(md_escape(_fmt(row[c]), cell=True) for c in cols) + " |")
    return "\n".join(lines)


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(Path(__file__).parent), "rev-parse", "--short", "HEAD"],
                              capture_output=True,
                              text=True, check=True).stdout.strip()
    except Exception:  # noqa: BLE001 - not a git checkout
        return "unknown"


def build_report(records: Mapping[str, Mapping], out: Path, name: str = "paper_reproduction",
                 claims: list[Mapping] | None = None) -> dict[str, Path]:
    """Write ``<out>/<name>.md`` and ``.html`` (figures under ``<out>/figures``), each file atomically.

    Raises
    ------
    OutputError
        When a file cannot be written (full disk, a file-size limit, no permission), naming it;
        the files of an earlier report stay intact.
    """
    try:
        return _build_report(records, Path(out), name, claims)
    except OutputError:
        raise
    except OSError as exc:
        where = getattr(exc, "filename", None) or out
        what = "the disk is full" if getattr(exc, "errno", None) == 28 else (exc.strerror or str(exc))
        raise OutputError(f"cannot write the report file {where}: {what}; the files of an earlier report are "
                          "intact (each file is written to a temporary name and renamed)", key="report.dir",
                          fix="free disk space or raise the file-size limit, or write elsewhere "
                              "(report.dir, or --out of python -m repro.report)") from None


def _build_report(records: Mapping[str, Mapping], out: Path, name: str,
                  claims: list[Mapping] | None) -> dict[str, Path]:
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    claims = list(claims or load_claims())
    table = evaluate(claims, records)
    n_pass = int((table.status == "pass").sum())
    n_fail = int((table.status == "FAIL").sum())
    n_skip = int((table.status == "not run").sum())
    generated, commit = _dt.datetime.now().isoformat(timespec="seconds"), _git_commit()
    stem = file_stem(name)
    md = [f"# Paper reproduction: {md_escape(name)}", "",
          f"Generated {generated} from commit `{commit}` "
          f"by `python -m repro experiment=paper` / `python -m repro.report`.", "",
          f"**{n_pass} claims pass, {n_fail} fail, {n_skip} not run** "
          f"(of {len(table)}; the claims are data in `src/repro/data/claims.yaml`).", ""]
    for where in dict.fromkeys(table["where"]):
        part = claims_display(table[table["where"] == where]).drop(columns=["where", "note"])
        md += [f"## {md_escape(where)}", "", _md_table(part), ""]

    md += ["## Guarantees in detail", ""]
    rows = []
    for exp, rec in records.items():
        r = rec["results"]
        if "guarantee" not in r:
            continue
        emp = r.get("empirical") or {}
        ver = (r.get("relation") or {}).get("verification") or {}
        rows.append({"experiment": exp, "x0": r["x0"], "x̂0": np.round(r["x0_hat"], 6).tolist(),
                     "q̄0": r["q0_bar"],
                     "ε": r["epsilon"], "δ": r["delta"], "relation valid": ver.get("valid"),
                     "policy of": (r.get("operator") or {}).get("synthesis"),
                     "P_f (%, sound)": percent_value(r["guarantee"]),
                     "P_f (%), paper operator (Assumption 5.2)": percent_value(r.get("guarantee_paper_operator")),
                     "P_f (%) if started at the best x̂0": percent_value(r["guarantee_best"]),
                     "best x̂0": np.round(r.get("x0_hat_best") or [], 6).tolist(),
                     "P_e (%)": percent_value(emp.get("p")), "P_e 99% CI (%)": None if not emp else
                     f"[{percent_value(emp['ci_low'])}, {percent_value(emp['ci_high'])}]",
                     "ms/step": emp.get("step_latency_ms")})
    if rows:
        md += [_md_table(pd.DataFrame(rows)), ""]

    sections = [(section, section.build(records, out)) for section in SECTIONS]
    for _, lines in sections:
        md += lines
    soundness_md = [lines for section, lines in sections if section.page == "soundness"]
    more_md = [lines for section, lines in sections if section.page == "more"]

    dfa_figures: dict[str, list[Figure]] = {}
    md += _dfa_section(records, figs, dfa_figures)
    md += ["## Figures", ""]
    figures: dict[str, list[Figure]] = {}
    for exp, rec in records.items():
        run_dir = Path(rec["run_dir"]) if rec.get("run_dir") else None
        if run_dir is None:
            continue
        mine = figures.setdefault(exp, [])
        t = _copy(run_dir / "trajectories.png", figs, figs / f"{file_stem(exp)}_trajectories.png")
        if t is not None:
            md += [f"### {md_escape(exp)}: closed-loop outputs (Figures 5/6)", "",
                   f"![{md_escape(exp)}](figures/{md_link(t.name)})", ""]
            mine.append(Figure("closed-loop outputs (Figures 5/6)", f"figures/{t.name}"))
        for h in _heatmaps(run_dir, exp, figs, rec["results"]):
            what = ("marginals of the guarantee over the region" if h.stem.endswith("marginals")
                    else "value functions per DFA state, through x̂0")
            md += [f"### {md_escape(exp)}: {what}", "", f"![{md_escape(exp)} values](figures/{md_link(h.name)})", ""]
            mine.append(Figure(what, f"figures/{h.name}"))
        c = _copy(run_dir / "comparison.png", figs, figs / f"{file_stem(exp)}_comparison.png")
        if c is not None:
            md += [f"### {md_escape(exp)} (Figure 9 / Section 6.3)", "",
                   f"![{md_escape(exp)}](figures/{md_link(c.name)})", ""]
            mine.append(Figure("Figure 9 / Section 6.3", f"figures/{c.name}"))
        if (run_dir / "comparison.csv").exists():
            df = pd.read_csv(run_dir / "comparison.csv")
            if len(df) <= 12:
                md += [_md_table(df), ""]
            else:
                gap = (df["ours"] - df["haesaert"]) if {"ours", "haesaert"} <= set(df) else None
                if gap is not None:
                    md += [f"Gap ours − Haesaert over {len(df)} points: min {gap.min():.4g}, "
                           f"mean {gap.mean():.4g}, max {gap.max():.4g}.", ""]

    failed = table[table.status == "FAIL"]
    md += ["## Where the paper and the computation disagree", ""]
    if failed.empty:
        md += ["No claim fails.", ""]
    else:
        for _, row in claims_display(failed).iterrows():
            md.append(f"- **{md_escape(row['id'])}** ({md_escape(row['where'])}, {md_escape(row['what'])}): "
                      f"paper {md_escape(_fmt(row['paper']))}, reproduced {md_escape(_fmt(row['reproduced']))}. "
                      f"{md_escape(row['note'])}".rstrip())
    for _, row in table[(table.status == "pass") & (table.note != "")].iterrows():
        md.append(f"- {md_escape(row['id'])} passes within its tolerance, but: {md_escape(row['note'])}")
        md.append("")
    findings = sorted(Path("reports").glob("findings_*.md")) if Path("reports").exists() else []
    for f in findings:
        md.append(f"- See [{md_escape(f.name)}]({md_link(f.name)}) for the findings of that stage.")
    md.append("")

    text = "\n".join(md)
    md_path = write(out, out / f"{stem}.md", text.encode())
    html = report_page(name=name, records=records, table=table, claims=claims,
                       figures={e: figures.get(e, []) + dfa_figures.get(e, []) for e in records},
                       generated=generated, commit=commit, soundness_md=soundness_md, more_md=more_md,
                       findings=[f.name for f in findings])
    html_path = write(out, out / f"{stem}.html", html.encode())
    write(out, out / f"{stem}.claims.csv", table.to_csv(index=False).encode())
    return {"md": md_path, "html": html_path}


def _mlflow_string(value: str) -> str | None:
    """``value`` as a string literal of an MLflow filter (which has no escapes): in single quotes, or in
    double quotes when it holds a single quote; None when it holds both."""
    if "'" not in value:
        return f"'{value}'"
    if '"' not in value:
        return f'"{value}"'
    return None


def _latest_finished_run(client: Any, experiment_id: str, name: str) -> Any:
    """The latest finished run whose tag ``repro.experiment`` is ``name`` (None if there is none).

    The name is quoted for the filter string; a name holding both quotes is matched here, page by
    page over the finished runs, newest first.
    """
    literal = _mlflow_string(str(name))
    order = ["attributes.start_time DESC"]
    if literal is not None:
        runs = client.search_runs([experiment_id],
                                  filter_string=f"tags.`repro.experiment` = {literal} and attributes.status = 'FINISHED'",
                                  order_by=order, max_results=1)
        return runs[0] if runs else None
    token = None
    while True:
        page = client.search_runs([experiment_id], filter_string="attributes.status = 'FINISHED'", order_by=order,
                                  max_results=1000, page_token=token)
        for run in page:
            if run.data.tags.get("repro.experiment") == name:
                return run
        token = getattr(page, "token", None)
        if not token:
            return None


def records_from_mlflow(experiments: list[str], tracking: Mapping | None = None,
                        problems: dict[str, str] | None = None) -> dict[str, dict]:
    """The latest finished tracked run of each experiment: its results and run directory.

    A run directory whose files do not match its manifest (edited by hand, a file missing) is
    not read; the run's MLflow artifact copy is read instead when it is intact.

    Parameters
    ----------
    problems
        Filled with experiment → why its run was not used (the run, the folder, the faults).

    Raises
    ------
    ReproError
        When the tracking server does not answer (:func:`repro.framework.tracking.probe_server`).
    """
    import mlflow

    from repro.framework.tracking import DEFAULT_EXPERIMENT, tracking_uri, use_store

    problems = {} if problems is None else problems
    use_store(tracking_uri(tracking))
    client = mlflow.tracking.MlflowClient()
    exp = client.get_experiment_by_name(str((tracking or {}).get("experiment") or DEFAULT_EXPERIMENT))
    if exp is None:
        return {}
    records: dict[str, dict] = {}
    for name in experiments:
        run = _latest_finished_run(client, exp.experiment_id, name)
        if run is None:
            continue
        run_dir = Path(run.data.tags.get("repro.run_dir", ""))
        faults = manifest_problems(run_dir) if run.data.tags.get("repro.run_dir") else ["the run names no folder"]
        results = read_run(run_dir) if not faults else None
        source = run_dir
        if results is None:
            copy = Path(tempfile.mkdtemp(prefix=f"repro-{file_stem(name)}-"))
            try:
                client.download_artifacts(run.info.run_id, "", str(copy))
                copy_faults = manifest_problems(copy)
            except Exception as exc:  # noqa: BLE001 - a run without (readable) artifacts
                copy_faults = [f"its artifacts cannot be downloaded ({type(exc).__name__}: {exc})"]
            results = read_run(copy) if not copy_faults else None
            source = copy
            where = f"run {run.info.run_id} of {name} ({run_dir})"
            if results is None:
                problems[name] = (f"{where}: {'; '.join(faults)}; its MLflow artifact copy is no better: "
                                  f"{'; '.join(copy_faults)}")
                continue
            if faults != ["the run names no folder"] and run_dir.exists():
                warnings.warn(f"{where}: {'; '.join(faults)}; reading its intact MLflow artifact copy instead",
                              UserWarning, stacklevel=2)
        records[name] = {"results": results, "run_dir": str(source), "run_id": run.info.run_id}
    return records


def main(argv: list[str] | None = None) -> int:
    """``python -m repro.report``: exit 0 on success, 2 with a message for a user's error."""
    parser = argparse.ArgumentParser(description="Write the paper-vs-reproduction report from tracked runs.")
    parser.add_argument("--name", default="paper_reproduction")
    parser.add_argument("--out", default="reports")
    parser.add_argument("--claims", default=None, help="claims file (default: the package's data/claims.yaml)")
    args = parser.parse_args(argv)
    import os

    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")   # no progress bars in the messages
    try:
        from repro.base.environment import check_environment

        check_environment()
        claims = load_claims(Path(args.claims) if args.claims else None)
        names = list(dict.fromkeys(c["experiment"] for c in claims))
        problems: dict[str, str] = {}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            records = records_from_mlflow(names, problems=problems)
        for w in caught:
            print(f"repro.report: warning: {w.message}", file=sys.stderr)
        for name, why in problems.items() if records else ():
            print(f"repro.report: warning: {why}; {name} is reported as not run", file=sys.stderr)
        if not records:
            from repro.framework.tracking import tracking_uri

            why = (f"none of the tracked runs can be read: {'; '.join(problems.values())}" if problems
                   else f"no finished tracked run of {names} in {tracking_uri()}")
            raise ConfigError(why, key="MLFLOW_TRACKING_URI",
                              fix="run `python -m repro experiment=paper` first" if not problems else
                              "run those experiments again (their files changed after the run)")
        paths = build_report(records, Path(args.out), args.name, claims)
    except ReproError as err:
        print(f"repro.report: error: {err.describe()}", file=sys.stderr)
        return 2
    print(f"wrote {paths['md']} and {paths['html']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
