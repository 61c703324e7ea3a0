"""Fuzzing of the three parsers that read user text before any work (issue 22): the config guard
(YAML files under ``--config-dir``), Hydra's override grammar (through the guard) and the LTLf
parser and translation.  Every input, random or adversarial, must end in success or a
``ReproError`` (exit 2 on the command line): never another exception, never a hang (each
example has a deadline of seconds, while the bounded inputs take milliseconds), and never a file
written anywhere.  Under ``CI`` hypothesis is derandomised (tests/conftest.py).
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from repro.errors import ReproError
from repro.framework.configguard import check_argv

#: Per example: far above what a bounded input takes (milliseconds), far below a hang.
DEADLINE = datetime.timedelta(seconds=10)
FUZZ = settings(max_examples=50, deadline=DEADLINE, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                               HealthCheck.too_slow])
#: The same for the costlier structured cases (alias bombs, long chains).
FEW = settings(FUZZ, max_examples=20)

#: Pieces of YAML that matter to the guard and the YAML reader: anchors and aliases, flow and block
#: collections, tags, keys Hydra runs, interpolations, package headers.
YAML_PIECES = ["&a ", "*a", "&b ", "*b", "[", "]", "{", "}", ", ", ": ", "- ", "\n", "  ", "'", '"', "#", "!!str ",
               "!!python/object:os.system ", "<<: ", "? ", "|\n", ">\n", "---\n", "...\n", "\t", "\\", "%YAML 1.2\n",
               "hydra", "callbacks", "job_logging", "handlers", "class", "()", "_target_", "filename", "output_subdir",
               "ext://os.system", "${oc.decode:'{a: 1}'}", "${oc.env:HOME}", "${x}", "${hydra.runtime.output_dir}/a",
               "# @package _global_\n", "# @package hydra.job\n", "defaults", "@hydra.job.env_set", "../", "1e308",
               "nan", "~", "x", "0", "é", "\x00", "\u2028"]
#: Pieces of overrides: Hydra's grammar (sweeps, lists, dicts, quoting, functions, interpolations).
OVERRIDE_PIECES = ["a", "model.A", "hydra.job_logging.handlers.file.filename", "hydra.output_subdir", "+", "++", "~",
                   "=", "@", "/", ".", ",", "[", "]", "{", "}", ":", "'", '"', "\\", " ", "${", "}", "oc.decode:",
                   "oc.env:HOME", "_target_", "range(1,3)", "choice(a,b)", "interval(0,1)", "glob(*)", "null",
                   "true", "1e308", "-1", "../", "/abs", "ext://sys.stdout", "é", "\t", "\x00"]
#: Tokens of the LTLf grammar, and some that are not.
LTL_PIECES = ["safe", "goal", "other", "true", "false", "!", "X", "N", "F", "G", "U", "R", "&", "|", "->", "<->",
              "(", ")", "[", "]", ",", "0", "3", "12", "F[0,3]", "G[1,2]", " ", "\n", "X X X", "é", "$", "99999999999"]


def _text(pieces, max_size):
    return st.lists(st.one_of(st.sampled_from(pieces), st.text(max_size=4)), max_size=max_size).map("".join)


def _files_under(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


@pytest.fixture
def sandbox(tmp_path, monkeypatch):
    """A working directory of its own: nothing may appear outside the files the test writes."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@FUZZ
@given(text=st.one_of(_text(YAML_PIECES, 60), st.text(max_size=200)))
def test_config_guard_on_random_yaml(sandbox, text):
    folder = sandbox / "conf" / "experiment"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "fuzz.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    before = _files_under(sandbox)
    try:
        found = check_argv(["--config-dir", str(sandbox / "conf"), "experiment=fuzz"], env={})
    except ReproError as err:
        assert err.describe() and err.fix
    else:
        assert found == []                 # only what the opt-in let through is returned
    assert _files_under(sandbox) == before


@FEW
@given(levels=st.integers(1, 12), width=st.integers(1, 12), nest=st.integers(0, 400))
def test_config_guard_on_adversarial_yaml(sandbox, levels, width, nest):
    """Alias bombs and deep nesting of every size: refused or read, within the deadline."""
    lines = ["l0: &l0 [x]"] + [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]" for i in range(1, levels)]
    lines.append("deep: " + "[" * nest + "]" * nest)
    folder = sandbox / "conf" / "model"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "bomb.yaml").write_text("\n".join(lines) + "\n")
    try:
        check_argv(["--config-dir", str(sandbox / "conf")], env={})
    except ReproError as err:
        assert str(folder / "bomb.yaml") in err.describe()


@FUZZ
@given(overrides=st.lists(st.one_of(_text(OVERRIDE_PIECES, 30), st.text(max_size=60)), min_size=1, max_size=3))
def test_override_parser_on_random_text(sandbox, overrides):
    before = _files_under(sandbox)
    try:
        check_argv(overrides, env={})
    except ReproError as err:
        assert err.describe() and err.fix
    assert _files_under(sandbox) == before


@FUZZ
@given(depth=st.integers(0, 3000), kind=st.sampled_from(["[", "{a:", "(", "${"]))
def test_override_parser_on_deep_nesting(depth, kind):
    closing = {"[": "]", "{a:": "}", "(": ")", "${": "}"}[kind]
    try:
        check_argv(["model.A=" + kind * depth + "1" + closing * depth], env={})
    except ReproError as err:
        assert err.key == "model.A"


ATOMS = {"safe": "[-1, 1]", "goal": "[-0.2, 0.2]", "other": "[0.5, 2]"}


@FUZZ
@given(text=st.one_of(_text(LTL_PIECES, 40), st.text(max_size=80)))
def test_ltlf_parser_on_random_text(text):
    from repro.spec.ltlf import parse

    try:
        parse(text, ATOMS)
    except ReproError as err:
        assert err.key == "spec.formula" and err.fix


def _formulas(depth: int):
    atom = st.sampled_from(["safe", "goal", "other", "true", "false"])

    def grow(inner):
        unary = st.tuples(st.sampled_from(["!", "X ", "N ", "F ", "G ", "F[0,3] ", "G[1,2] "]), inner).map("".join)
        binary = st.tuples(inner, st.sampled_from([" & ", " | ", " -> ", " <-> ", " U ", " R "]), inner).map(
            lambda t: f"({t[0]}{t[1]}{t[2]})")
        return unary | binary

    return st.recursive(atom, grow, max_leaves=depth)


@FUZZ
@given(formula=_formulas(12), problem=st.sampled_from(["satisfaction", "violation"]))
def test_ltlf_translation_of_random_formulas(formula, problem):
    """Well-formed formulas: a Spec, or a refusal (trivial, not closed under extension, too big)."""
    from repro.spec.ltlf import spec_from_formula

    try:
        spec = spec_from_formula({"horizon": 5, "atoms": ATOMS, "formula": formula}, 1, problem)
    except ReproError as err:
        assert err.key in ("spec.formula", "spec.problem") and err.fix
    else:
        assert spec.dfa.n_states >= 2


@FEW
@given(n=st.integers(1, 25) | st.integers(101, 6000), op=st.sampled_from([" & ", " | ", " U ", " <-> ", "X ", "! ", "N "]))
def test_ltlf_long_chains(n, op):
    """Chains short and long (the issue's 600 X and 5000 &): a Spec or a refusal naming spec.formula.
    (Chains of 26–100 X or N are translated within the work budget, in seconds: tests/test_bad_input.py.)"""
    from repro.spec.ltlf import spec_from_formula

    text = (op.strip() + " ") * n + "goal" if op.strip() in ("X", "!", "N") else op.join(["safe"] * n) + " & F goal"
    try:
        spec_from_formula({"horizon": 5, "atoms": ATOMS, "formula": text}, 1, "satisfaction")
    except ReproError as err:
        assert err.key in ("spec.formula", "spec.problem")


def test_fuzz_leaves_the_environment_alone():
    """The fuzzed guard reads the opt-in from the ``env`` it is given, never from os.environ."""
    assert os.environ.get("REPRO_ALLOW_CONFIG_CODE", "") in ("", "0")
