"""Issue 26, part 3: the HTML report, read in a real headless browser, and n-D value plots through x̂0.

The report is built from two small real runs (the quadrotor ψ3 at H = 3 and the counterexample
to Assumption 5.2: a figure of each kind, the soundness section) and two fixture records: a 4-D
grid (slices through x̂0 and the marginals of the guarantee) and a cross-check whose long cells
must wrap.  Chromium (Debian's package, driven by playwright) renders it at 1280 px.
"""

from __future__ import annotations

import copy
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from markupsafe import escape

from repro.framework.config import compose_experiment
from repro.plots import plot_values, slice_through
from repro.report.html import claims_display, mlflow_link, percent, percent_value
from repro.report.paper import build_report
from repro.tasks.runner import run as run_experiment

CHROMIUM = os.environ.get("REPRO_CHROMIUM", "/usr/bin/chromium")
#: The launch flags for a closed network (no background connections, no sandbox as root).
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
RUNS = {"quadrotor_psi3": ["spec.horizon=3", "validation.n_runs=300", "validation.latency_steps=10", "executor.backend=serial"],
        "counterexample_assumption_5_2": ["spec.horizon=5", "validation.n_runs=300", "validation.latency_steps=10", "executor.backend=serial"]}


def cs4d_record(run_dir: Path, template: dict) -> dict:
    """A 4-D fixture run: values with a known maximum away from the middle of the later axes."""
    centers = [np.linspace(19.05, 20.95, 10), np.linspace(19.05, 20.95, 10), np.linspace(30.1, 35.9, 30),
               np.linspace(30.1, 35.9, 30)]
    mesh = np.meshgrid(*centers, indexing="ij")
    V = np.exp(-((mesh[0] - 20) ** 2 + (mesh[1] - 20) ** 2) / 0.3 - ((mesh[2] - 33.3) ** 2 + (mesh[3] - 33.1) ** 2) / 2)
    values = {"V": np.stack([V, 0.5 * V]), "V_phi": np.zeros(2), "Q": np.array(["ok", "bad"]),
              **{f"centers_{k}": c for k, c in enumerate(centers)}}
    run_dir.mkdir(parents=True)
    np.savez(run_dir / "values.npz", **values)
    res = copy.deepcopy(template)
    x0_hat = [20.05, 19.95, float(centers[2][16]), float(centers[3][15])]
    res.update(experiment="cs4d", spec="stay_box", problem="satisfaction", x0=[20.0, 20.0, 33.0, 33.0],
               x0_hat=x0_hat, q0_bar="ok", guarantee=float(V[5, 4, 16, 15]), guarantee_best=float(V.max()),
               x0_hat_best=[c[int(i)] for c, i in zip(centers, np.unravel_index(V.argmax(), V.shape))])
    res.pop("empirical", None)
    res.pop("guarantee_paper_operator", None)
    return {"results": res, "run_dir": str(run_dir), "run_id": "c" * 32, "experiment_id": "7"}


def cross_check_record() -> dict:
    return {"results": {"experiment": "game_check_psi9", "solver": "paynt 0.5.0 (payntbind.synthesis.model_check_smg, "
                        "stormpy 2.0.0) with_a_very_long_unbreakable_identifier_that_must_wrap_inside_its_cell",
                        "spec": "psi9", "problem": "violation", "epsilon": 0.2911, "grid": {"shape": [14, 10]},
                        "states": 2241, "choices": 24001, "transitions": 460737, "horizon": 3600,
                        "max_abs_diff": 9.77e-15, "seconds_ours": 0.19, "seconds_solver": 1.39},
            "run_dir": None}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    work = tmp_path_factory.mktemp("report")
    records = {}
    for i, (name, overrides) in enumerate(RUNS.items()):
        cfg = compose_experiment(name, ["tracking=none", *overrides])
        out = work / "runs" / name
        records[name] = {"results": run_experiment(cfg, out), "run_dir": str(out), "run_id": f"{i}" * 32,
                         "experiment_id": "1"}
    records["cs4d"] = cs4d_record(work / "runs" / "cs4d", records["quadrotor_psi3"]["results"])
    records["game_check_psi9"] = cross_check_record()
    paths = build_report(records, work / "reports")
    return paths, records


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.headings: list[str] = []
        self._in_h = False

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        self._in_h = tag in ("h2", "h3")
        if self._in_h:
            self.headings.append("")

    def handle_endtag(self, tag):
        if tag in ("h2", "h3"):
            self._in_h = False

    def handle_data(self, data):
        if self._in_h:
            self.headings[-1] += data


def parse(html: str) -> _Collect:
    p = _Collect()
    p.feed(html)
    return p


def test_percent_columns_hold_percentages(report):
    paths, records = report
    md = paths["md"].read_text()
    row = next(line for line in md.splitlines() if line.startswith("| T4.psi3.Pf |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    g = records["quadrotor_psi3"]["results"]["guarantee"]
    assert "(%)" in cells[1] and cells[3] == "98.750" and cells[4] == percent_value(g)
    assert cells[5] == "approx ± 0.1"                                   # percentage points
    assert "P_f (%, sound)" in md and "| 0.9875 |" not in md


def test_claims_display_keeps_the_checks_on_fractions(report):
    import pandas as pd

    table = pd.DataFrame([{"id": "a", "paper": 0.9926, "reproduced": 0.99261, "check": "approx ± 0.001",
                           "unit": "%", "status": "pass"},
                          {"id": "b", "paper": 101, "reproduced": 101.0, "check": "approx ± 0", "unit": "",
                           "status": "pass"}])
    shown = claims_display(table)
    assert list(shown["paper"]) == ["99.260", 101] and list(shown["check"]) == ["approx ± 0.1", "approx ± 0"]
    assert "unit" not in shown and table.loc[0, "paper"] == 0.9926
    assert percent(None) == "—" and percent(1.2e-9) == "1.20e-07 %" and percent(1) == "100.000 %"


def test_page_structure_summary_first_sections_and_links(report):
    paths, records = report
    html = paths["html"].read_text()
    page = parse(html)
    assert page.headings[0] == "Summary" and page.headings.index("Summary") < page.headings.index(
        "Claims: the paper against the reproduction") < page.headings.index("Experiments") < page.headings.index(
        "Soundness findings")
    first_table = next(a for t, a in page.tags if t == "table")
    assert first_table.get("class") == "summary"
    summary = html[html.index('<table class="summary">'):html.index("</table>")]
    assert "<th>experiment</th><th>guarantee P_f (%)</th><th>paper P_f (%)</th><th>status</th>" in summary
    g = records["quadrotor_psi3"]["results"]["guarantee"]
    assert f">{percent_value(g)}</td><td class=\"num\">98.750</td>" in summary and "status-FAIL" in summary
    # the soundness findings have their own section, with the counterexample's numbers
    sound = html[html.index('<section id="soundness">'):html.index("</section>", html.index('<section id="soundness">'))]
    assert "Assumption 5.2" in sound and "Relations used" in sound
    # the sections that come as Markdown render their tables (a header with "|" once broke one)
    for title in ("Cross-checks of the engine", "Memory: the paper's dense kernel against what we store",
                  "Relations used"):
        part = html[html.index(str(escape(title)) + "</h"):]
        assert part.index("<table>") < part.index("</section>") and "| ---" not in part[:part.index("</section>")]
    assert "<th>max |diff|</th>" in html and '<td class="num">0.2911</td>' in html
    # MLflow links
    assert 'href="http://127.0.0.1:5000/#/experiments/1/runs/' + "0" * 32 + '"' in html
    assert mlflow_link({"run_id": "ab", "experiment_id": "3"}, ui="http://mlflow.example:5000/") == \
        "http://mlflow.example:5000/#/experiments/3/runs/ab"
    assert mlflow_link({"run_id": None}) is None
    # every experiment's figures sit in its card, next to its numbers
    for exp, n_figs in (("quadrotor_psi3", 3), ("counterexample_assumption_5_2", 3), ("cs4d", 3)):
        card = html[html.index(f'<div class="card" id="exp-{exp.replace("_", "-")}">'):]
        card = card[:card.index('<div class="card"', 10) if '<div class="card"' in card[10:] else len(card)]
        assert card.count("<img ") == n_figs, exp
        assert card.index('<table class="facts">') < card.index("<img ")
    for tag, attrs in page.tags:
        if tag == "img":
            assert (paths["html"].parent / attrs["src"]).stat().st_size > 1000, attrs["src"]


def test_values_of_a_4d_grid_slice_through_x0_hat_with_marginals(report):
    paths, records = report
    figs = paths["html"].parent / "figures"
    assert (figs / "cs4d_values.png").exists() and (figs / "cs4d_values_marginals.png").exists()
    assert not (figs / "quadrotor_psi3_values_marginals.png").exists()          # 2-D: the heatmap is the whole grid
    with np.load(Path(records["cs4d"]["run_dir"]) / "values.npz") as data:
        V = data["V"]
        centers = [data[f"centers_{k}"] for k in range(4)]
    at = records["cs4d"]["results"]["x0_hat"]
    sliced, fixed, text = slice_through(V, centers, at)
    assert fixed == (16, 15) and sliced.shape == (2, 10, 10)
    assert text == f"x̂₃ = {centers[2][16]:.4g}, x̂₄ = {centers[3][15]:.4g}"
    assert sliced[0, 5, 4] == records["cs4d"]["results"]["guarantee"]            # the guarantee is on the slice
    fig = plot_values(V, ["ok", "bad"], centers, at=at)
    assert "slice at x̂₃ = 33.3, x̂₄ = 33.1" in fig._suptitle.get_text().replace("\n", " ")
    fig = plot_values(V, ["ok", "bad"], centers)                                  # no point: the middle, named
    assert "slice at x̂₃ = " in fig._suptitle.get_text()
    import matplotlib.pyplot as plt
    plt.close("all")


# ----------------------------------------------------------------------------- the browser
def browser():
    """Debian's chromium driven by playwright (no browser download); skips where there is none."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        if os.environ.get("CI"):
            pytest.fail(f"CI: no Chromium at {CHROMIUM}; .ci/run installs Debian's chromium (apt-get install chromium)")
        pytest.skip(f"no headless browser here: Debian's chromium is not installed at {CHROMIUM} "
                    "(apt-get install chromium, or set REPRO_CHROMIUM)")
    return sync_api


CHECKS = """() => {
  const width = window.innerWidth;
  const over = [];
  for (const el of document.querySelectorAll('body *')) {
    const r = el.getBoundingClientRect();
    if (r.width > 0 && r.right > width + 0.5) over.push(el.tagName + '.' + el.className + ' right=' + r.right);
  }
  const imgs = Array.from(document.images).map(i => ({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0,
                                                       shown: i.getBoundingClientRect().width}));
  const tables = Array.from(document.querySelectorAll('table')).map(t => ({cls: t.className, rows: t.rows.length,
      visible: t.getBoundingClientRect().height > 0, fits: t.scrollWidth <= t.parentElement.clientWidth + 0.5,
      head: (t.closest('.card, section') || {}).id || ''}));
  return {scrollWidth: document.documentElement.scrollWidth, clientWidth: document.documentElement.clientWidth,
          width: width, over: over, imgs: imgs, tables: tables};
}"""


def test_report_in_headless_chromium_fits_1280px_loads_every_image_and_table(report, tmp_path):
    sync_api = browser()
    paths, _ = report
    html = paths["html"].read_text()
    expected_tables = html.count("<table")
    expected_imgs = html.count("<img ")
    with sync_api.sync_playwright() as pw:
        chrome = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = chrome.new_page(viewport={"width": 1280, "height": 900})
            page.goto(paths["html"].resolve().as_uri(), wait_until="load")
            got = page.evaluate(CHECKS)
            page.screenshot(path=str(tmp_path / "first_screen.png"))
        finally:
            chrome.close()
    assert got["width"] == 1280
    assert got["scrollWidth"] <= got["clientWidth"], f"the page is {got['scrollWidth']} px wide"
    assert got["over"] == [], got["over"][:10]
    assert len(got["imgs"]) == expected_imgs >= 8
    assert all(i["ok"] and i["shown"] > 50 for i in got["imgs"]), [i for i in got["imgs"] if not i["ok"]]
    assert len(got["tables"]) == expected_tables
    assert all(t["visible"] and t["fits"] and t["rows"] >= 2 for t in got["tables"]), \
        [t for t in got["tables"] if not (t["visible"] and t["fits"])]
    classes = [t["cls"] for t in got["tables"]]
    assert classes[0] == "summary" and classes.count("facts") == 4 and classes.count("claims") >= 5
    assert {t["head"] for t in got["tables"]} >= {"summary", "claims", "soundness"}
    assert (tmp_path / "first_screen.png").stat().st_size > 10_000


def test_a_new_report_section_is_one_function_and_one_entry(report, tmp_path, monkeypatch):
    """The sections after the claims come from one list (repro.report.paper.SECTIONS): a function
    added there appears in the Markdown and on the page, where its entry says."""
    import repro.report.paper as paper

    def _hello(records, out):
        return ["## Hello section", "", f"{len(records)} records.", ""]

    monkeypatch.setattr(paper, "SECTIONS", paper.SECTIONS + (paper.ReportSection("hello", _hello, "more"),))
    _, records = report
    paths = build_report(records, tmp_path / "reports")
    md = paths["md"].read_text()
    assert f"## Hello section\n\n{len(records)} records." in md
    assert md.index("## Relations used") < md.index("## Hello section") < md.index("## Figures")
    assert "Hello section" in parse(paths["html"].read_text()).headings
