"""The HTML report: a jinja2 template (``templates/report.html.j2``) over the runs and the claims.

:func:`repro.report.paper.build_report` writes the Markdown and calls :func:`report_page` with the same
records, the evaluated claims, the figures it drew and the Markdown of the sections that are
tables only.  The page opens with a summary (experiment, guarantee, paper value, status), then
the claims, then one card per experiment with its numbers (with units) beside its figures and a
link to its MLflow run, then the soundness findings in their own section.  Every table fits a
1280 px window (long cells wrap); ``tests/test_report_html.py`` checks that in Chromium.

The MLflow links point at ``$REPRO_MLFLOW_UI`` (default :data:`MLFLOW_UI`, where
``mlflow ui --backend-store-uri sqlite:///mlflow.db`` serves).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence
from urllib.parse import quote

import numpy as np
import pandas as pd

from repro.base import environment

#: Where ``mlflow ui`` serves by default; ``REPRO_MLFLOW_UI`` overrides it.
MLFLOW_UI = "http://127.0.0.1:5000"


# ----------------------------------------------------------------------------- numbers with units
def number(x: Any) -> str:
    """A plain number: 4 significant digits, scientific below 1e-3; ``—`` for None/NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return f"{x:.4g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.3e}"
    return str(x)


def percent_value(p: Any) -> str:
    """A probability as a percentage without the sign: ``0.9926`` → ``99.260``; ``—`` for None/NaN."""
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "—"
    v = 100.0 * float(p)
    return f"{v:.3f}" if v == 0 or abs(v) >= 1e-3 else f"{v:.2e}"


def percent(p: Any) -> str:
    """A probability as a percentage with its sign: ``0.9926`` → ``99.260 %``."""
    text = percent_value(p)
    return text if text == "—" else f"{text} %"


def with_unit(x: Any, unit: str, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits and its unit (``5.109 s``, ``0.6761 GiB``)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{float(x):.{digits}g} {unit}"


def claims_display(table: pd.DataFrame) -> pd.DataFrame:
    """The claims table as shown: rows whose claim has ``unit: "%"`` in percent (values and tolerance).

    The checks run on the fractions (``evaluate``); only the display changes.  The ``unit``
    column is dropped.
    """
    shown = table.copy()
    if "unit" not in shown:
        return shown
    pct_rows = shown["unit"].astype(str) == "%"
    for col in ("paper", "reproduced"):
        shown[col] = shown[col].astype(object)
        shown.loc[pct_rows, col] = [percent_value(v) for v in shown.loc[pct_rows, col]]
    shown.loc[pct_rows, "check"] = [_percent_check(c) for c in shown.loc[pct_rows, "check"]]
    return shown.drop(columns=["unit"])


def _percent_check(check: str) -> str:
    """``at_least ± 0.001`` → ``at_least ± 0.1`` (percentage points)."""
    kind, sep, tol = str(check).partition(" ± ")
    if not sep:
        return check
    try:
        return f"{kind} ± {100 * float(tol):.6g}"
    except ValueError:
        return check


# ----------------------------------------------------------------------------- what the page shows
@dataclass
class Figure:
    """One figure of an experiment: caption and path relative to the report."""

    caption: str
    src: str


@dataclass
class Card:
    """One experiment: its numbers, its figures, its run."""

    name: str
    anchor: str
    title: str
    facts: list[tuple[str, str]]
    figures: list[Figure]
    run_link: str | None = None
    run_id: str | None = None
    tables: list[dict[str, Any]] = field(default_factory=list)


def mlflow_link(record: Mapping, ui: str | None = None) -> str | None:
    """The MLflow UI page of a record's run (None for an untracked run).

    The experiment id is the record's ``experiment_id``, else looked up in the tracking store;
    when the store cannot be read the link goes to the experiments page.
    """
    run_id = record.get("run_id")
    if not run_id:
        return None
    ui = (ui or environment.url("REPRO_MLFLOW_UI") or MLFLOW_UI).rstrip("/")
    exp_id = record.get("experiment_id")
    if exp_id is None:
        try:
            import mlflow

            exp_id = mlflow.tracking.MlflowClient().get_run(run_id).info.experiment_id
        except Exception:  # noqa: BLE001 - the link is a convenience, never a failure
            return f"{ui}/#/experiments"
    return f"{ui}/#/experiments/{quote(str(exp_id), safe='')}/runs/{quote(str(run_id), safe='')}"


def _claims_of(table: pd.DataFrame, exp: str) -> pd.DataFrame:
    return table[table["experiment"] == exp]


def summary_rows(table: pd.DataFrame, records: Mapping[str, Mapping], claims: Sequence[Mapping],
                 links: Mapping[str, str | None]) -> list[dict[str, Any]]:
    """One row per experiment: guarantee, the paper's value of it, the status, the claims, the run."""
    by_id = {c["id"]: c for c in claims}
    names = list(records) + [e for e in dict.fromkeys(table["experiment"]) if e not in records]
    rows = []
    for exp in names:
        r = (records.get(exp) or {}).get("results") or {}
        mine = _claims_of(table, exp)
        g_claims = mine[[by_id.get(i, {}).get("path") == "guarantee" for i in mine["id"]]]
        if "guarantee" in r and r.get("guarantee") is None:
            guarantee = "none: the relation does not verify"
        else:
            guarantee = percent_value(r.get("guarantee")) if "guarantee" in r else "—"
        paper = percent_value(g_claims.iloc[0]["paper"]) if len(g_claims) else "—"
        if len(g_claims):
            status = str(g_claims.iloc[0]["status"])
        elif len(mine):
            status = ("FAIL" if (mine["status"] == "FAIL").any() else
                      "not run" if (mine["status"] == "not run").all() else "pass")
        else:
            status = "no claim" if r else "not run"
        n_pass = int((mine["status"] == "pass").sum())
        rows.append({"experiment": exp, "guarantee": guarantee, "paper": paper, "status": status,
                     "claims": f"{n_pass} of {len(mine)} pass" if len(mine) else "—",
                     "link": links.get(exp), "anchor": _anchor(exp) if exp in records else None})
    return rows


def _anchor(name: str) -> str:
    return "exp-" + "".join(ch if ch.isalnum() else "-" for ch in name)


def _vec(v, digits: int = 6) -> str:
    return "—" if v is None else "(" + ", ".join(f"{float(x):.{digits}g}" for x in np.ravel(v)) + ")"


def synthesis_facts(r: Mapping) -> list[tuple[str, str]]:
    """The numbers of one synthesis run, with their units."""
    sizes, emp, t = r.get("sizes") or {}, r.get("empirical") or {}, r.get("timings_s") or {}
    rel = r.get("relation") or {}
    ver = rel.get("verification") or {}
    kind = "satisfaction (F = good prefixes)" if r.get("problem") == "satisfaction" else "violation (F = bad prefixes)"
    facts = [("spec", f"{r.get('spec')}: {kind}, H = {sizes.get('horizon')}"),
             ("abstraction", f"|X̂| = {sizes.get('states')}, |Û′| = {sizes.get('inputs')}, "
                             f"|Ŵ| = {sizes.get('adversary_inputs')}"),
             ("x0 → x̂0, q̄0", f"{_vec(r.get('x0'))} → {_vec(r.get('x0_hat'))}, {r.get('q0_bar')}"),
             ("relation", f"{rel.get('source')}: ε = {number(r.get('epsilon'))}, δ = {number(r.get('delta'))}, "
                          f"verified: {ver.get('valid')}")]
    if r.get("guarantee") is None:
        facts.append(("P_f", "no guarantee: the relation does not verify "
                             f"(value_unverified {percent(r.get('value_unverified'))})"))
    else:
        facts.append(("P_f (sound)", f"≥ {percent(r.get('guarantee'))}"))
        if r.get("guarantee_paper_operator") is not None:
            facts.append(("P_f, paper's operator", f"{percent(r['guarantee_paper_operator'])} "
                                                   "(valid under Assumption 5.2 only)"))
        facts.append(("P_f, best related x̂0", f"{percent(r.get('guarantee_best'))} at {_vec(r.get('x0_hat_best'))}"))
    if emp:
        facts.append(("P_e (Monte Carlo)", f"{percent(emp.get('p'))} [{percent_value(emp.get('ci_low'))}, "
                                           f"{percent_value(emp.get('ci_high'))}] % (99 % CI), "
                                           f"{emp.get('n_runs')} runs, adversary {emp.get('adversary')}"))
        if emp.get("step_latency_ms") is not None:
            facts.append(("controller step", with_unit(emp["step_latency_ms"], "ms")))
    mem = r.get("memory_gib") or {}
    if mem:
        facts.append(("memory", f"dense kernel {with_unit(mem.get('dense_kernel'), 'GiB')} (paper's count), "
                                f"peak RSS {with_unit(mem.get('peak_rss'), 'GiB')}"))
    if t:
        facts.append(("time", ", ".join(f"{k} {with_unit(v, 's', 3)}" for k, v in t.items() if v)))
    return facts


def other_facts(r: Mapping) -> list[tuple[str, str]]:
    """The scalar results of a task that is not a synthesis (comparisons, cross-checks)."""
    facts = []
    for key, v in r.items():
        if key in ("experiment", "summary", "metrics") or isinstance(v, (Mapping, list)):
            continue
        unit = " s" if key.startswith("seconds") else " GiB" if key.endswith("_gib") else ""
        facts.append((key, number(v) + unit if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)))
    return facts


def experiment_cards(records: Mapping[str, Mapping], figures: Mapping[str, Sequence[Figure]],
                     links: Mapping[str, str | None]) -> list[Card]:
    """One card per run: numbers beside figures, and the comparison table where there is one."""
    cards = []
    for exp, rec in records.items():
        r = rec.get("results") or {}
        facts = synthesis_facts(r) if "sizes" in r and "x0" in r else other_facts(r)
        card = Card(name=exp, anchor=_anchor(exp), title=f"{exp}" + (f": {r['spec']}" if r.get("spec") else ""), facts=facts,
                    figures=list(figures.get(exp, [])), run_link=links.get(exp), run_id=rec.get("run_id"))
        run_dir = Path(rec["run_dir"]) if rec.get("run_dir") else None
        if run_dir is not None and (run_dir / "comparison.csv").exists():
            df = pd.read_csv(run_dir / "comparison.csv")
            if len(df) <= 12:
                card.tables.append(_table(df))
        cards.append(card)
    return cards


def _table(df: pd.DataFrame, formats: Mapping[str, Any] | None = None) -> dict[str, Any]:
    formats = dict(formats or {})
    cols = list(df.columns)
    rows = [[(formats.get(c) or number)(row[c]) for c in cols] for _, row in df.iterrows()]
    return {"columns": cols, "rows": rows}


def claim_tables(table: pd.DataFrame) -> list[dict[str, Any]]:
    """The claims grouped by where the paper states them, in the display units."""
    shown = claims_display(table)
    out = []
    for where in dict.fromkeys(shown["where"]):
        part = shown[shown["where"] == where].drop(columns=["where", "note"])
        t = _table(part)
        t["title"] = where
        t["status_col"] = list(part.columns).index("status")
        out.append(t)
    return out


def disagreements(table: pd.DataFrame) -> list[dict[str, str]]:
    """Every failed claim, with its note, in the display units."""
    shown = claims_display(table)
    return [{"id": row["id"], "where": row["where"], "what": row["what"], "paper": number(row["paper"]),
             "reproduced": number(row["reproduced"]), "note": str(row["note"] or "")}
            for _, row in shown[shown["status"] == "FAIL"].iterrows()]


def markdown_section(lines: Sequence[str]) -> dict[str, str] | None:
    """A Markdown section (``## title`` then the body) as ``{title, html}``; None when empty."""
    import markdown

    lines = list(lines)
    if not lines:
        return None
    title = lines[0].lstrip("#").strip() if lines[0].startswith("#") else ""
    body = "\n".join(lines[1:] if title else lines)
    html = markdown.markdown(body.replace("\n#", "\n###"), extensions=["tables"])
    return {"title": title, "html": _CELL.sub(_cell, html)}


#: A table cell of the Markdown sections' HTML.
_CELL = re.compile(r"<td>(.*?)</td>", re.S)
#: A cell that holds numbers only (kept on one line).
_NUMERIC = re.compile(r"^[\s\d.,eE+\-−–%\[\]()≥≤]+$")


def _cell(match: re.Match) -> str:
    text = match.group(1)
    if _NUMERIC.match(text) and any(ch.isdigit() for ch in text):
        return f'<td class="num">{text}</td>'
    return f"<td>{break_opportunities(text)}</td>"


def break_opportunities(text: str) -> str:
    """HTML text with a line-break opportunity (``<wbr>``) after each ``_``, ``/`` and ``.`` outside tags."""
    parts = re.split(r"(<[^>]*>)", text)
    return "".join(p if p.startswith("<") else re.sub(r"(_|/|(?<!\d)\.(?!\d|\s|$))", r"\1<wbr>", p) for p in parts)


# ----------------------------------------------------------------------------- the page
def render_html(context: Mapping[str, Any]) -> str:
    """The report page from ``templates/report.html.j2``, autoescaped.

    The Markdown sections are inserted as HTML: their user-supplied strings are escaped where the
    Markdown is made (:func:`repro.report.safe.md_escape`).
    """
    import jinja2
    import markupsafe

    env = jinja2.Environment(loader=jinja2.PackageLoader("repro", "templates"),
                             autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["wbr"] = lambda s: markupsafe.Markup(break_opportunities(str(markupsafe.escape(s))))
    return env.get_template("report.html.j2").render(**context)


def report_page(*, name: str, records: Mapping[str, Mapping], table: pd.DataFrame,
               claims: Sequence[Mapping], figures: Mapping[str, Sequence[Figure]], generated: str, commit: str,
               soundness_md: Sequence[Sequence[str]] = (), more_md: Sequence[Sequence[str]] = (),
               findings: Sequence[str] = ()) -> str:
    """The HTML text of the report (the caller writes it); see the module docstring.

    Parameters
    ----------
    records
        Experiment → ``{results, run_dir, run_id?}``.
    table
        :func:`repro.report.paper.evaluate` of the claims.
    figures
        Experiment → its figures (paths relative to the report).
    soundness_md, more_md
        Markdown sections (``## title`` first) for the soundness findings and for the rest.
    findings
        Names of the findings files beside the report.
    """
    links = {exp: mlflow_link(rec) for exp, rec in records.items()}
    counts = {k: int((table["status"] == k).sum()) for k in ("pass", "FAIL", "not run")}
    context = dict(
        name=name, generated=generated, commit=commit, counts=counts, n_claims=len(table),
        summary=summary_rows(table, records, claims, links), claim_tables=claim_tables(table),
        cards=experiment_cards(records, figures, links),
        soundness=[s for s in (markdown_section(m) for m in soundness_md) if s],
        more=[s for s in (markdown_section(m) for m in more_md) if s],
        disagreements=disagreements(table),
        noted=[{"id": row["id"], "note": row["note"]} for _, row in
               table[(table["status"] == "pass") & (table["note"] != "")].iterrows()],
        findings=list(findings),
    )
    return render_html(context)
