"""``reports/benchmarks.md`` and ``.csv``: our ARCH-COMP runs side by side with the published results.

One row per (benchmark, variant, tool).  Our rows come from the child runs of ``task=benchmarks``
(:mod:`repro.tasks.runner`); the published rows from ``experiments/published_results.yaml``, each with
its source (a row without one is refused).  Rows are compared only within the same (benchmark, variant):
the verdict of our row says whether its bound reaches the best published bound of that variant and whether
its time beats the fastest published time, naming the hardware (ours: this 2-core machine).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from repro.errors import ConfigError
from repro.report.safe import file_stem, md_escape, md_link, write

#: The columns of ``benchmarks.csv`` (the issue's, then ours).
COLUMNS = ("benchmark", "variant", "tool", "bound", "bound_kind", "horizon", "states", "time_s", "memory_gib",
           "hardware", "source", "epsilon", "delta", "reduction_dim", "bound_max_x0", "mc_p", "mc_ci_low",
           "mc_ci_high", "mc_adversary", "contradicts_guarantee", "verdict", "note")
#: Our hardware, as the report names it.
HARDWARE = "this project's machine: 2 cores (AMD EPYC, shared), 24 GiB"
#: The experiment of each benchmark run: (benchmark, variant) and what the variant is.
VARIANTS: dict[str, tuple[str, str]] = {
    "bas4d_arch19": ("bas4d", "arch19_std"),
    "bas4d_impact": ("bas4d", "impact_var"),
    "bas7d_sreachtools": ("bas7d", "sreachtools_mat"),
    "integrator_chain_2": ("integrator_chain", "n2"),
    "integrator_chain_3": ("integrator_chain", "n3"),
    "integrator_chain_5": ("integrator_chain", "n5"),
    "package_delivery_archcomp": ("package_delivery", "archcomp"),
    "package_delivery_syscore": ("package_delivery", "syscore"),
    "patrol_robot_disturbance": ("patrol_robot", "archcomp_disturbance"),
    "anaesthesia_fully_automated": ("anaesthesia", "fully_automated"),
}


def default_published_path() -> Path:
    """``experiments/published_results.yaml`` of the source tree (beside ``src/``)."""
    return Path(__file__).resolve().parents[3] / "experiments" / "published_results.yaml"


def default_notes_path() -> Path:
    """``experiments/benchmark_notes.yaml`` of the source tree: measured shortfalls of our rows."""
    return Path(__file__).resolve().parents[3] / "experiments" / "benchmark_notes.yaml"


def load_notes(path: Path | str | None = None) -> list[dict[str, Any]]:
    """The measured notes of our rows, each checked to name its benchmark, variant, note and ``measured_by``.

    A note explains a shortfall with a measurement (what closes it, what it costs); ``measured_by`` names the
    command that reproduces the numbers.  A missing file is no notes.
    """
    path = Path(path) if path else default_notes_path()
    if not path.is_file():
        return []
    rows = list((yaml.safe_load(path.read_text()) or {}).get("notes") or [])
    for i, row in enumerate(rows):
        missing = [k for k in ("benchmark", "variant", "note", "measured_by") if not row.get(k)]
        if missing:
            raise ConfigError(f"note {i} of {path} has no {missing}", key="report.notes",
                              fix="every note needs its benchmark, variant, the note and the command that measured it")
    return rows


def attach_notes(rows: list[dict[str, Any]], notes: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Append each note to our row of its (benchmark, variant); a note without one becomes a "not run" row."""
    extra = []
    for n in notes:
        text = f"{n['note']} (measured: {n['measured_by']})"
        ours = [r for r in rows if r["tool"] == "repro" and r["benchmark"] == n["benchmark"]
                and r["variant"] == n["variant"]]
        for r in ours:
            r["note"] = "; ".join(t for t in (r.get("note"), text) if t)
        if not ours:
            row = {k: None for k in COLUMNS}
            row.update(benchmark=n["benchmark"], variant=n["variant"], tool="repro", hardware=HARDWARE,
                       source="not run by this suite (see the note)", verdict="not run", note=text)
            extra.append(row)
    return rows + extra


def load_published(path: Path | str | None = None) -> list[dict[str, Any]]:
    """The published rows, each checked to name its benchmark, variant, tool and source."""
    path = Path(path) if path else default_published_path()
    if not path.is_file():
        raise ConfigError(f"the published results {path} do not exist", key="report.published",
                          fix="give the path of experiments/published_results.yaml")
    rows = list((yaml.safe_load(path.read_text()) or {}).get("rows") or [])
    for i, row in enumerate(rows):
        missing = [k for k in ("benchmark", "variant", "tool", "source") if not row.get(k)]
        if missing:
            raise ConfigError(f"published row {i} of {path} has no {missing}", key="report.published",
                              fix="every published number needs its benchmark, variant, tool and source")
    return rows


def _max_over_cells(run_dir: str | None, q0: str | None, problem: str) -> float | None:
    """max over the abstract cells of the certified bound from DFA state q̄0 (values.npz), or None."""
    if not run_dir or q0 is None:
        return None
    path = Path(run_dir) / "values.npz"
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        names = [str(q) for q in data["Q"]]
        if q0 not in names:
            return None
        V = np.asarray(data["V"][names.index(q0)], float)
    best = float(V.max()) if problem == "satisfaction" else 1.0 - float(V.min())
    return best


def our_row(name: str, record: Mapping[str, Any]) -> dict[str, Any]:
    """The row of one child run (or of a refused one: no bound, the refusal as its note)."""
    benchmark, variant = VARIANTS.get(name, (name, record.get("experiment") or name))
    row: dict[str, Any] = {k: None for k in COLUMNS}
    row.update(benchmark=benchmark, variant=variant, tool="repro", hardware=HARDWARE,
               source=f"experiment={record.get('experiment') or name}")
    res = record.get("results")
    if not res:
        row.update(note=f"no certificate: {record.get('error')}", time_s=round(float(record.get("wall_s") or 0), 2),
                   bound_kind="at x0")
        return row
    sizes, timings = res.get("sizes") or {}, res.get("timings_s") or {}
    unb = res.get("unbounded")
    cert_time = float(record.get("wall_s") or 0.0) - float(timings.get("validation") or 0.0)
    emp = res.get("empirical") or {}
    row.update(bound=res.get("guarantee"), bound_kind="at x0 = " + str(res.get("x0")),
               horizon=(f"inf (stopped at {unb['steps']})" if unb else sizes.get("horizon")),
               states=sizes.get("states"), time_s=round(cert_time, 2),
               memory_gib=round(float((res.get("memory_gib") or {}).get("peak_rss") or 0.0), 3),
               epsilon=res.get("epsilon"), delta=res.get("delta"), reduction_dim=len(res.get("x0_hat") or []),
               bound_max_x0=_max_over_cells(record.get("run_dir"), res.get("q0_bar"), res.get("problem", "")),
               mc_p=emp.get("p"), mc_ci_low=emp.get("ci_low"), mc_ci_high=emp.get("ci_high"),
               mc_adversary=emp.get("adversary"), contradicts_guarantee=emp.get("contradicts_guarantee"),
               source=f"experiment={record.get('experiment') or name} (this suite's child run, results.json)")
    notes = []
    if unb:
        notes.append(f"interval iteration: {unb['steps']} steps, gap max {unb['gap_max']:.3g}"
                     + ("" if unb.get("gap_at_x0") is None else f", at x0 {unb['gap_at_x0']:.3g}")
                     + ("" if unb.get("converged") else " (NOT converged)"))
    row["note"] = "; ".join(notes)
    return row


def verdicts(rows: list[dict[str, Any]]) -> None:
    """Fill the verdict of our rows against the published rows of the same benchmark and variant."""
    for row in rows:
        if row["tool"] != "repro":
            continue
        same = [r for r in rows if r["tool"] != "repro" and r["benchmark"] == row["benchmark"]
                and r["variant"] == row["variant"]]
        if row.get("verdict") == "not run":
            continue
        if row["bound"] is None:
            row["verdict"] = "no certificate"
            continue
        if not same:
            row["verdict"] = "no published result for this variant"
            continue
        parts = []
        bounds = [float(r["bound"]) for r in same if r.get("bound") is not None]
        if bounds:
            best = max(bounds)
            ours = row["bound"] if row.get("bound_max_x0") is None or "max" not in str(
                next(r for r in same if r.get("bound") is not None and float(r["bound"]) == best)["bound_kind"]) \
                else row["bound_max_x0"]
            parts.append(f"bound {'≥' if ours >= best else '<'} best published {best:.6g}"
                         + (" (ours: max over x0, as theirs)" if ours is not row["bound"] else ""))
        else:
            parts.append("no published bound")
        times = [float(r["time_s"]) for r in same if r.get("time_s") is not None]
        if times:
            fastest = min(times)
            parts.append(f"time {'<' if row['time_s'] < fastest else '≥'} fastest published {fastest:.4g} s "
                         "(other hardware)")
        row["verdict"] = "; ".join(parts)


def falls_short(row: Mapping[str, Any]) -> bool:
    """Our row misses the goal: no certificate (or not run), a bound of 0, a bound below the best published
    one, or a time not below the fastest published one."""
    if row.get("tool") != "repro":
        return False
    verdict = str(row.get("verdict"))
    return (row.get("bound") is None or float(row["bound"]) <= 0.0 or "bound < best" in verdict
            or "time ≥ fastest" in verdict)


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as CSV with :data:`COLUMNS` (empty cells for missing values)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in COLUMNS})
    return buf.getvalue()


def markdown_text(rows: Sequence[Mapping[str, Any]], figures: Mapping[str, str], total_s: float | None) -> str:
    """The report: one table per benchmark, the plots, and the closing note of what falls short."""
    lines = ["# ARCH-COMP stochastic benchmarks: repro beside the published tools", "",
             "Generated by `python -m repro experiment=benchmarks` (repro.tasks.runner, repro.report.benchmarks). "
             "Our rows: the child runs of this suite, cold cache unless stated, on " + HARDWARE + ". "
             "Published rows: experiments/published_results.yaml, each with its source. Rows are compared only "
             "within the same benchmark *and variant* (the variants are named in conf/model/arch_*.yaml). "
             "`bound` is a certified lower bound on the probability that the property holds (ours: at the run's x0; "
             "`bound_max_x0`: the best over the abstract cells, comparable with tools that report a maximum "
             "over initial states). `time_s` (ours) is the run's wall time without the Monte Carlo; memory is the "
             "peak RSS of the suite's process up to that run (an upper bound of the run's own). "
             "Notes on our rows that explain a shortfall with a measurement come from "
             "experiments/benchmark_notes.yaml, each with the command that measured it; a note on a variant this "
             "suite does not run is a row \"not run\".", ""]
    if total_s is not None:
        lines += [f"Total wall time of the suite (all child runs, Monte Carlo included): {total_s:.1f} s.", ""]
    cols = ("variant", "tool", "bound", "bound_kind", "horizon", "states", "time_s", "memory_gib", "epsilon",
            "bound_max_x0", "mc_p", "mc_ci_low", "mc_ci_high", "verdict", "hardware", "source", "note")
    for bench in dict.fromkeys(r["benchmark"] for r in rows):
        lines += [f"## {md_escape(bench)}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in rows:
            if r["benchmark"] == bench:
                lines.append("| " + " | ".join(md_escape(_fmt(r.get(c)).replace("|", "/"), cell=True) for c in cols)
                             + " |")
        if bench in figures:
            lines += ["", f"![{md_escape(bench)}]({md_link(figures[bench])})"]
        lines.append("")
    short = [r for r in rows if falls_short(r)]
    lines += ["## Where we fall short", ""]
    lines += [f"- {md_escape(r['benchmark'])} / {md_escape(r['variant'])}: {md_escape(r['verdict'])}"
              + ("" if r.get("epsilon") is None else
                 f" (ε = {float(r['epsilon']):.4g}: every label box is shrunk by ε on each side for the guarantee)")
              + (f" — {md_escape(r['note'])}" if r.get("note") else "") for r in short] or ["- nowhere among the rows with a published number"]
    bad = [r for r in rows if r["tool"] == "repro" and r.get("contradicts_guarantee")]
    lines += ["", "Monte Carlo: " + ("CONTRADICTIONS in " + ", ".join(md_escape(r["variant"]) for r in bad) if bad else
                                   "no run has ci_high < bound (no contradiction).")]
    return "\n".join(lines) + "\n"


def plot_family(rows: Sequence[Mapping[str, Any]], bench: str, path: Path) -> bool:
    """Bound and time against the number of states, ours beside the published points (one figure)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [r for r in rows if r["benchmark"] == bench]
    if not pts:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for r in pts:
        x = r.get("states") or 1
        label = f"{r['tool']} ({r['variant']})"
        marker = "o" if r["tool"] == "repro" else "s"
        if r.get("bound") is not None:
            axes[0].scatter([x], [float(r["bound"])], marker=marker, label=label)
        if r.get("time_s") is not None:
            axes[1].scatter([x], [float(r["time_s"])], marker=marker, label=label)
    axes[0].set(xscale="log", xlabel="abstract states (1 if not published)", ylabel="certified bound",
                title=f"{bench}: bound")
    axes[1].set(xscale="log", yscale="log", xlabel="abstract states (1 if not published)", ylabel="time [s]",
                title=f"{bench}: time (different hardware)")
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write(path.parent, path, buf.getvalue())
    return True


def build_benchmarks_report(records: Mapping[str, Mapping[str, Any]], out_dir: Path, name: str = "benchmarks", *,
                            published: str | None = None, total_s: float | None = None,
                            notes: str | None = None) -> dict[str, Path]:
    """Write ``<out_dir>/<name>.md``, ``.csv`` and one figure per benchmark under ``<out_dir>/figures``.

    ``published`` and ``notes``: the published rows and our measured notes (default: the files of
    ``experiments/``).
    """
    rows = attach_notes([our_row(n, rec) for n, rec in records.items()], load_notes(notes))
    rows += [{**{k: None for k in COLUMNS}, **{k: v for k, v in r.items() if k in COLUMNS}}
             for r in load_published(published)]
    order = list(dict.fromkeys([r["benchmark"] for r in rows]))
    rows.sort(key=lambda r: (order.index(r["benchmark"]), str(r["variant"]), r["tool"] != "repro"))
    verdicts(rows)
    out_dir = Path(out_dir)
    figures: dict[str, str] = {}
    for bench in order:
        fig = out_dir / "figures" / f"{file_stem(name)}_{file_stem(bench)}.png"
        if plot_family(rows, bench, fig):
            figures[bench] = f"figures/{fig.name}"
    md, csv_path = out_dir / f"{file_stem(name)}.md", out_dir / f"{file_stem(name)}.csv"
    out_dir.mkdir(parents=True, exist_ok=True)
    write(out_dir, csv_path, csv_text(rows).encode())
    write(out_dir, md, markdown_text(rows, figures, total_s).encode())
    return {"md": md, "csv": csv_path}
