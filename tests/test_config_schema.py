"""Typed configs: the schemas are the one home of the defaults, validation returns the merged
config, renamed keys keep their old spelling for one release (with a FutureWarning), and the
experiment (not the relation group) owns Û′, δ and the ε range, so that ``relation=sdp`` runs
on every paper experiment as it is.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from pathlib import Path

import pytest

from repro.base.schemas import GROUPS, RelationSchema, ValidationSchema, read
from repro.errors import ConfigError
from repro.framework.build import abstraction_from_config, game_from_config, reduction_from_config, relation_from_config
from repro.framework.config import compose_experiment, validate

ROOT = Path(__file__).resolve().parents[1]
PAPER_EXPERIMENTS = ["running_example_psi", "quadrotor_psi1", "quadrotor_psi2", "quadrotor_psi3",
                     "compare_haesaert"]


def test_validate_fills_every_default_from_the_schema():
    cfg = compose_experiment("quadrotor_psi1")
    for group, schema in GROUPS.items():
        if cfg.get(group) is None:
            continue
        names = {f.name for f in dataclasses.fields(schema)}
        assert names <= set(cfg[group]), f"{group} misses {sorted(names - set(cfg[group]))}"
    assert cfg["validation"]["n_runs"] == ValidationSchema.n_runs
    assert cfg["relation"]["n_kappa"] == RelationSchema.n_kappa


def test_read_gives_the_schema_defaults_and_the_given_values():
    v = read(ValidationSchema, {"n_runs": 7})
    assert (v.n_runs, v.block_size, v.adversary) == (7, ValidationSchema.block_size, "uniform")
    assert read(ValidationSchema, None) == ValidationSchema()
    with pytest.raises(ConfigError, match=r"validation\.n_rnus"):
        read(ValidationSchema, {"n_rnus": 7}, key="validation")


@pytest.mark.parametrize("old,new,value", [
    ("relation.chi2_radius", "relation.chi2_reading", "literal"),
    ("relation.u_prime", "abstraction.u_prime", {"lo": [-0.08], "hi": [0.08]}),
    ("spec.phi_letter", "spec.sink_letter", "p3"),
])
def test_a_deprecated_key_moves_to_its_new_home_with_a_warning(old, new, value):
    cfg = compose_experiment("quadrotor_psi1")
    group, key = old.split(".")
    cfg[group][key] = value
    with pytest.warns(FutureWarning, match=re.escape(f"{old} is deprecated: use {new}")):
        out = validate(cfg)
    new_group, new_key = new.split(".")
    assert out[new_group][new_key] == value
    assert out[group][key] is None


def test_the_deprecated_key_is_read_by_the_run_as_the_new_one():
    """chi2_radius=literal and chi2_reading=literal give the same relation check."""
    from repro.framework.stages import build_setup

    new = compose_experiment("quadrotor_psi1", ["relation.chi2_reading=literal"])
    old = compose_experiment("quadrotor_psi1")
    old["relation"]["chi2_radius"] = "literal"
    with pytest.warns(FutureWarning):
        old = validate(old)
    assert old["relation"] == new["relation"]
    assert build_setup(old).relation.verification == build_setup(new).relation.verification


def test_shipped_configs_use_no_deprecated_key():
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        for path in sorted((ROOT / "src" / "repro" / "conf" / "experiment").glob("*.yaml")):
            compose_experiment(path.stem)


def test_a_wrong_type_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"validation\.n_runs"):
        compose_experiment("quadrotor_psi1", ["validation.n_runs=many"])


def test_defaults_have_one_home():
    """No schema default is written again as a literal fallback (``cfg.get("n_runs", 100_000)``)."""
    import ast

    defaults: dict[str, list] = {}
    for schema in GROUPS.values():
        for f in dataclasses.fields(schema):
            if f.default is not dataclasses.MISSING:
                defaults.setdefault(f.name, []).append(f.default)
    # keys of nodes that are not schema groups
    not_a_group = {("runner.py", "enabled")}          # report.enabled
    pattern = re.compile(r'\.get\("([A-Za-z_0-9]+)", ([^()\[\]{}]+?)\)')
    hits = []
    for path in (ROOT / "src" / "repro").rglob("*.py"):
        if path.name == "schemas.py":
            continue
        for m in pattern.finditer(path.read_text()):
            key, literal = m.group(1), m.group(2)
            try:
                value = ast.literal_eval(literal)
            except (ValueError, SyntaxError):
                continue                                # a name: the schema's attribute or a constant
            if key in defaults and value in defaults[key] and (path.name, key) not in not_a_group:
                hits.append(f"{path.name}: {m.group(0)}")
    assert hits == []


@pytest.mark.parametrize("name", PAPER_EXPERIMENTS)
def test_relation_sdp_runs_on_every_paper_experiment(name, tmp_path):
    """Algorithm 1 finds a relation that verifies with the experiment's Û′, δ and ε range."""
    from repro.framework.stages import build_setup

    cfg = compose_experiment(name, ["relation=sdp", f"cache.dir={tmp_path}"])
    setup = build_setup(cfg)
    rel = setup.relation
    assert rel.source == "sdp"
    assert rel.verification["valid"], rel.verification
    lo, hi = cfg["relation"]["eps_range"]
    assert rel.search["eps_range"] == [lo, hi] and 0 < rel.epsilon <= hi   # the certified ε may lie below lo
    assert rel.search["below_eps_min"] == (rel.epsilon < lo)
    assert rel.delta == cfg["relation"]["delta"]
    assert rel.u_prime is not None and rel.u_prime.lo.tolist() == cfg["abstraction"]["u_prime"]["lo"]


@pytest.mark.parametrize("group,typo", [("model", "nonlinarity"), ("spec", "horizn"), ("abstraction", "etaa"),
                                        ("relation", "epsilom"), ("reduction", "P_r")])
def test_a_typo_in_a_mapping_given_from_python_is_refused(group, typo):
    """From Python, a misspelt key would silently give another system: it is refused, named."""
    
    
    from repro.framework.build import spec_from_config
    from repro.framework.testing import paper_config
    

    cfg = paper_config("running_example_psi")
    cfg[group][typo] = 1
    game = game_from_config(cfg["model"]) if group != "model" else None
    build = {"model": lambda: game_from_config(cfg["model"]),
             "spec": lambda: spec_from_config(cfg["spec"]),
             "abstraction": lambda: abstraction_from_config(game, cfg["abstraction"]),
             "relation": lambda: relation_from_config(cfg["relation"]),
             "reduction": lambda: reduction_from_config(game, cfg["reduction"])}[group]
    with pytest.raises(ConfigError, match=re.escape(f"{group}.{typo}")):
        build()


def test_the_command_line_warns_of_a_deprecated_key_once(tmp_path):
    import os
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "repro", "experiment=counterexample_assumption_5_2",
                           "relation.chi2_radius=sqrt", "validation.enabled=false", "tracking.enabled=false",
                           f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env=dict(os.environ, REPRO_CACHE_DIR=str(tmp_path / "cache")))
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("relation.chi2_radius is deprecated") == 1, proc.stderr
