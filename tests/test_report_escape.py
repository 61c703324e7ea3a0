"""Issue 34: the report escapes every user-supplied string and writes only inside its folder.

An experiment name, ``relation.source``, a spec, letter and DFA state names, a claim's id, table,
what and note hold hostile strings (an ``<img onerror>``, a ``<script>``, a ``javascript:`` link, a
table's ``|``, backticks).  The HTML report, opened in headless Chromium (Debian's, through
playwright, as in ``tests/test_report_html.py``), runs none of them and holds no tag from them;
the Markdown holds none either.  Experiments named with an absolute path or ``..`` write their
figures inside ``--out``, a symlink planted where the report writes is refused, and a claim whose
experiment name holds a quote is looked up in MLflow without a traceback.
"""

from __future__ import annotations

import os
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from repro.report.paper import build_report, records_from_mlflow

IMG = '<img src=x onerror="window.__pwned=(window.__pwned||0)+1">'
SCRIPT = "<script>window.__pwned=(window.__pwned||0)+1</script>"
LINK = "[click](javascript:window.__pwned=1)"
HOSTILE = (IMG, SCRIPT, LINK)
EXP = f"exp {IMG}"
EXP2 = f"two `tick` | pipe {SCRIPT} it's"
#: A tiny valid PNG (1x1), the run's "trajectories.png".
PNG = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                    "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082")


def _dfa(tag: str) -> dict:
    good, bad = f"ok {tag}", f"bad {IMG}"
    return {"states": [good, bad], "initial": good, "accepting": [good],
            "letters": {f"lane(|y|>0.1) {SCRIPT}": ["[0, 1]"], f"else {IMG}": ["rest"]},
            "sink_letter": f"else {IMG}",
            "transitions": {good: {f"lane(|y|>0.1) {SCRIPT}": good, f"else {IMG}": bad},
                            bad: {f"lane(|y|>0.1) {SCRIPT}": bad, f"else {IMG}": bad}},
            "minimal": True, "formula": f"G `a` {IMG}", "accepts": f"good prefixes {LINK}"}


def _record(run_dir: Path, name: str, *, figures: bool = True) -> dict:
    """A synthesis run's record whose every string is hostile (a values grid and a trajectory figure)."""
    run_dir.mkdir(parents=True)
    if figures:
        centers = [np.linspace(0, 1, 6), np.linspace(0, 1, 5)]
        V = np.random.default_rng(0).random((2, 6, 5))
        np.savez(run_dir / "values.npz", V=V, Q=np.array([f"ok {name}", f"bad {IMG}"]),
                 **{f"centers_{k}": c for k, c in enumerate(centers)})
        (run_dir / "trajectories.png").write_bytes(PNG)
    res = {"experiment": name, "spec": f"spec {IMG}", "problem": "satisfaction",
           "sizes": {"horizon": 3, "states": 31, "inputs": 2, "adversary_inputs": 1, "kernel_band_entries": 100},
           "x0": [0.5, 0.5], "x0_hat": [0.6, 0.5], "q0_bar": f"ok {name}",
           "relation": {"source": f"{SCRIPT} {LINK} {IMG}", "epsilon": 0.1,
                        "verification": {"valid": True, "margins": {f"m {IMG}": 0.01}}, "repair": None},
           "epsilon": 0.1, "delta": 0.0, "guarantee": 0.9, "guarantee_best": 0.95, "x0_hat_best": [0.4, 0.5],
           "operator": {"synthesis": f"sound {SCRIPT}"},
           "empirical": {"p": 0.95, "ci_low": 0.9, "ci_high": 0.99, "n_runs": 100, "adversary": f"adv {IMG}"},
           "memory_gib": {"dense_kernel": 0.1, "peak_rss": 0.2}, "timings_s": {"synthesis": 1.0},
           "dfa": _dfa(name)}
    return {"results": res, "run_dir": str(run_dir), "run_id": f"run{IMG}", "experiment_id": f"1{SCRIPT}"}


def _claims() -> list[dict]:
    return [{"id": f"C1 {IMG}", "experiment": EXP, "paper": 0.9, "check": "at_least", "tolerance": 0.0,
             "path": "guarantee", "table": f"Table {SCRIPT}", "what": f"P {LINK}", "note": f"note {IMG}",
             "unit": "%"},
            {"id": f"C2 {SCRIPT}", "experiment": EXP2, "paper": 0.99, "check": "approx", "tolerance": 0.001,
             "path": "guarantee", "table": f"Table {SCRIPT}", "what": f"P {IMG}", "note": f"fails {SCRIPT}"}]


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    work = tmp_path_factory.mktemp("hostile")
    records = {EXP: _record(work / "runs" / "one", EXP), EXP2: _record(work / "runs" / "two", EXP2, figures=False)}
    records[f"check {IMG}"] = {"results": {"experiment": "x", "solver": f"paynt {SCRIPT}", "spec": f"s {IMG}",
                                           "problem": "violation", "epsilon": 0.2, "grid": {"shape": [3, 4]},
                                           "states": 5, "choices": 6, "transitions": 7, "horizon": 3,
                                           "max_abs_diff": 1e-15, "seconds_ours": 0.1, "seconds_solver": 0.2},
                               "run_dir": None}
    paths = build_report(records, work / "reports", name=f"report {IMG}", claims=_claims())
    return paths


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def assert_no_hostile_markup(html: str) -> None:
    """No script, no ``on*`` attribute, no ``javascript:`` link and no image but the report's figures."""
    parser = _Tags()
    parser.feed(html)
    assert "<img src=x" not in html and "<script" not in html.lower()
    for tag, attrs in parser.tags:
        assert tag != "script"
        assert not [a for a in attrs if a.startswith("on")], (tag, attrs)
        assert not str(attrs.get("href") or "").lower().startswith("javascript"), (tag, attrs)
        if tag == "img":
            assert str(attrs.get("src")).startswith("figures/"), attrs


def assert_no_raw_markdown(text: str) -> None:
    """No raw tag, and no link or image whose brackets are not escaped, with a target from the data."""
    assert "<img" not in text and "<script" not in text
    assert not re.search(r"(?<!\\)\]\(javascript", text) and not re.search(r"(?<!\\)`tick", text)


# ----------------------------------------------------------------------------- the escaping helper
def test_md_escape_leaves_no_tag_link_code_or_cell_break():
    from repro.report.safe import md_escape

    text = md_escape(f"{IMG} {SCRIPT} {LINK} `code` a|b &amp; \\", cell=True)
    assert "<" not in text and ">" not in text and "&amp;amp;" in text
    assert "\\[click\\]" in text and "\\`code\\`" in text and "a\\|b" in text and text.endswith("\\\\")
    assert md_escape("line\nbreak", cell=True) == "line break"
    assert md_escape("quadrotor_psi3 P_f (%)") == "quadrotor_psi3 P_f (%)"      # plain names stay as they are


def test_md_code_is_a_span_only_for_harmless_text():
    from repro.report.safe import md_code

    assert md_code("safe U goal") == "`safe U goal`"
    assert md_code(f"G `a` {IMG}") == "G \\`a\\` &lt;img src=x onerror=\"window.__pwned=(window.__pwned||0)+1\"&gt;"


def test_md_escape_renders_as_the_text_itself():
    import markdown

    from repro.report.safe import md_escape

    for raw in (*HOSTILE, "a|b", "`x`", "&lt;b&gt;", "back\\slash"):
        body = f"| col |\n|---|\n| {md_escape(raw, cell=True)} |\n\npara {md_escape(raw)}"
        html = markdown.markdown(body, extensions=["tables"])
        assert_no_hostile_markup(html)
        parser = _Text()
        parser.feed(html)
        assert parser.text.count(raw) == 2, (raw, html)


class _Text(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.text = ""

    def handle_data(self, data):
        self.text += data


def test_markdown_report_holds_no_raw_tag_or_link(hostile):
    text = hostile["md"].read_text()
    assert_no_raw_markdown(text)
    assert "&lt;img src=x onerror=" in text and "\\[click\\](javascript" in text                         # shown, escaped
    import markdown

    assert_no_hostile_markup(markdown.markdown(text, extensions=["tables"]))


def test_benchmarks_markdown_escapes_its_rows(tmp_path):
    from repro.report.benchmarks import build_benchmarks_report

    published = tmp_path / "published.yaml"
    published.write_text("rows:\n- {benchmark: 'b <img src=x onerror=alert(1)>', variant: 'v [x](javascript:y)',"
                         " tool: 't `c`', source: 's <script>alert(1)</script>', bound: 0.5}\n")
    paths = build_benchmarks_report({}, tmp_path / "out", name="../bench", published=str(published),
                                    notes=str(tmp_path / "none.yaml"))
    assert_no_raw_markdown(paths["md"].read_text())
    assert paths["md"].parent == tmp_path / "out" and all(p.is_relative_to(tmp_path / "out")
                                                          for p in (tmp_path / "out").rglob("*"))
    assert not (tmp_path / "bench.md").exists()


# ----------------------------------------------------------------------------- the HTML page
def test_html_report_holds_no_raw_tag(hostile):
    html = hostile["html"].read_text()
    assert_no_hostile_markup(html)
    for section in ("Relations used", "Memory: the paper", "Cross-checks of the engine"):
        assert section in html
    assert html.count("&lt;img src=x onerror=") >= 10                 # every name is shown, as text


def test_html_report_in_headless_chromium_runs_no_script(hostile):
    from test_report_html import CHROMIUM, CHROMIUM_ARGS, browser

    sync_api = browser()
    dialogs: list[str] = []
    with sync_api.sync_playwright() as pw:
        chrome = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = chrome.new_page(viewport={"width": 1280, "height": 900})
            page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
            page.goto(hostile["html"].resolve().as_uri(), wait_until="load")
            page.wait_for_timeout(300)
            got = page.evaluate("""() => ({
                pwned: window.__pwned === undefined ? null : window.__pwned,
                scripts: document.querySelectorAll('script').length,
                handlers: Array.from(document.querySelectorAll('*')).filter(
                    el => Array.from(el.attributes).some(a => a.name.startsWith('on'))).length,
                js_links: document.querySelectorAll('a[href^="javascript" i]').length,
                foreign_imgs: Array.from(document.images).map(i => i.getAttribute('src'))
                                   .filter(s => !s.startsWith('figures/')),
                text: document.body.innerText})""")
        finally:
            chrome.close()
    assert got["pwned"] is None and dialogs == []
    assert got["scripts"] == 0 and got["handlers"] == 0 and got["js_links"] == 0 and got["foreign_imgs"] == []
    for raw in (IMG, SCRIPT, LINK):
        assert raw in got["text"], raw                               # the names are shown as they are


# ----------------------------------------------------------------------------- files stay in --out
def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def test_experiment_named_with_an_absolute_path_or_dotdot_writes_inside_out(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    absolute = str(outside / "evil")
    runs = tmp_path / "runs"
    records = {absolute: _record(runs / "a", absolute), "../../dotdot": _record(runs / "b", "../../dotdot"),
               "sub/dir": _record(runs / "c", "sub/dir")}
    claims = [{"id": "c", "experiment": absolute, "paper": 0.5, "check": "at_least", "path": "guarantee"}]
    before = _files(tmp_path)
    out = tmp_path / "deep" / "er" / "reports"
    paths = build_report(records, out, name="../../named", claims=claims)
    new = _files(tmp_path) - before
    assert new and all(p.is_relative_to(out) for p in new), sorted(map(str, new - _files(out)))
    assert _files(outside) == set() and paths["md"].parent == out and paths["html"].parent == out
    figs = {p.name for p in (out / "figures").iterdir()}
    assert len([f for f in figs if f.endswith("_trajectories.png")]) == 3
    assert len([f for f in figs if f.endswith("_values.png")]) == 3 and len([f for f in figs if f.endswith(".dot")]) == 3
    html = paths["html"].read_text()
    for tag in _parse(html):
        if tag[0] == "img":
            assert (out / tag[1]["src"]).is_file(), tag               # every figure the page shows is there


def _parse(html: str) -> list[tuple[str, dict]]:
    p = _Tags()
    p.feed(html)
    return p.tags


def test_a_symlink_where_the_report_writes_is_refused(tmp_path):
    from repro.framework.io import OutputError

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    records = {"exp": _record(tmp_path / "runs" / "a", "exp")}
    claims = [{"id": "c", "experiment": "exp", "paper": 0.5, "check": "at_least", "path": "guarantee"}]
    out = tmp_path / "reports"
    (out / "figures").mkdir(parents=True)
    os.symlink(victim, out / "figures" / "exp_trajectories.png")
    with pytest.raises(OutputError, match="symlink") as err:
        build_report(records, out, claims=claims)
    assert err.value.key == "report.dir" and "exp_trajectories.png" in str(err.value)
    assert victim.read_text() == "precious" and (out / "figures" / "exp_trajectories.png").is_symlink()


def test_a_link_planted_at_a_figures_temporary_name_is_not_written_through(tmp_path):
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"precious")
    records = {"exp": _record(tmp_path / "runs" / "a", "exp")}
    claims = [{"id": "c", "experiment": "exp", "paper": 0.5, "check": "at_least", "path": "guarantee"}]
    out = tmp_path / "reports"
    (out / "figures").mkdir(parents=True)
    for name in ("exp_values.png", "exp_dfa.png"):                    # the fixed temporary names of before
        os.symlink(victim, out / "figures" / f".{name}.tmp.png")
    build_report(records, out, claims=claims)
    assert victim.read_bytes() == b"precious"
    assert (out / "figures" / "exp_values.png").stat().st_size > 1000


# ----------------------------------------------------------------------------- MLflow
def test_a_claim_whose_experiment_holds_quotes_is_looked_up_without_a_traceback(tmp_path, monkeypatch):
    import mlflow

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setenv("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = mlflow.tracking.MlflowClient(tracking_uri=uri)
    exp_id = client.create_experiment("repro", artifact_location=(tmp_path / "artifacts").as_uri())
    names = ["it's", 'both \' and "', 'double "quoted"']
    ids = {}
    for name in [*names, "other"]:
        run = client.create_run(exp_id, tags={"repro.experiment": name, "repro.run_dir": str(tmp_path / "gone")})
        client.set_terminated(run.info.run_id, "FINISHED")
        ids[name] = run.info.run_id
    problems: dict[str, str] = {}
    records = records_from_mlflow([*names, "missing"], tracking={"uri": uri, "experiment": "repro"},
                                  problems=problems)
    assert records == {}
    assert set(problems) == set(names)                               # each run found (its folder is gone)
    for name in names:
        assert ids[name] in problems[name] and ids["other"] not in problems[name]
