"""The cross-check tasks ``task=game_check`` (issue 16) and ``task=storm_check`` (the MDP case).

``python -m repro experiment=quadrotor_psi3 task=game_check 'abstraction.eta=[0.1,0.1]'``
builds the run's setup (model, reduction, spec, relation, abstraction; the relation's
ε is used whether or not it verifies on the check's grid, ``relation_verified`` says which),
then the turn-based stochastic game of :mod:`repro.crosscheck.game_check` sparsely from the
band rule, asks paynt for its value at every state, runs our engine with the same
ε and δ = 0, and writes ``game_check.json`` into the run directory:

======================  =====================================================================
key                     meaning
======================  =====================================================================
``solver``              the game solver and its version
``formula``             the property checked, ``<<0>> Pmax=? [F<=3H "goal"]`` (or ``Pmin``)
``states``              states of the game (Player I, Player II, chooser, sink)
``choices``             choices (rows of the transition matrix)
``transitions``         non-zero transition probabilities
``horizon``             the bound 3H of ``F<=3H`` (``bellman_horizon`` is H)
``max_abs_diff``        max |V_paynt − V_engine| over all product states (x̂, q) and φ
``seconds_ours``        the engine's synthesis
``seconds_solver``      paynt's model checking
``seconds_product``     building the sparse game; ``seconds_storm_build``: handing it to stormpy
``agree``, ``atol``     whether max_abs_diff ≤ atol (``check.atol``, default 1e-9)
``interior_states``     product states whose engine value lies strictly inside (0, 1)
======================  =====================================================================

plus the experiment, spec, problem, ε, δ, the grid sizes and ``check.drop_below``.

``python -m repro experiment=quadrotor_psi3 task=storm_check 'model.W={lo:[0.0],hi:[0.0]}'`` checks the
MDP special case (Ŵ a single point, ε = 0, δ = 0) with Storm on the product MDP built sparsely
from the band rule, and writes ``storm_check.json`` with the same keys (``solver`` is Storm).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from repro.crosscheck.game_check import check_game, require_paynt
from repro.errors import ConfigError
from repro.framework.build import RunConfig, run_config
from repro.framework.io import RunOutput, json_bytes
from repro.framework.stages import Timer, _plain, build_setup, peak_rss_gib


def _refuse_delta(delta: float) -> None:
    if delta > 0:
        raise ConfigError(
            f"the game check covers δ = 0 only, the relation has δ = {delta:g}: with δ > 0 the sound "
            "operator takes δ off every step (max(0, · − δ)), which is not a bounded-reachability "
            "objective of the game", key="relation.delta",
            fix="run the check with relation.delta=0 (the δ = 0 operator is what it checks)")


def game_check_record(cfg: RunConfig | Mapping) -> dict[str, Any]:
    """Run the check for a run and return the ``game_check.json`` record."""
    require_paynt()
    run = run_config(cfg)
    _refuse_delta(float(run.relation.delta or 0.0))
    atol, tolerance = float(run.check.atol), float(run.check.drop_below)
    timer = Timer()
    # the check compares two solvers of the same operator; it certifies nothing, so the
    # relation's ε is used whether or not the relation verifies on this grid (recorded below)
    setup = build_setup(run, timer=timer, require_verified=False)
    _refuse_delta(float(setup.relation.delta))
    check = check_game(setup.abstraction, setup.spec, setup.relation.epsilon, tolerance=tolerance)
    record = {"experiment": run.name, "spec": setup.spec.name,
              "problem": setup.spec.problem, "epsilon": float(setup.relation.epsilon),
              "delta": float(setup.relation.delta), "relation_verified": setup.verified, **check.summary(),
              "agree": check.agrees(atol), "atol": atol,
              "grid": {"cells": int(setup.abstraction.grid.size),
                       "shape": list(setup.abstraction.grid.shape),
                       "inputs": int(setup.abstraction.u_hat.shape[0]),
                       "adversary_inputs": int(setup.abstraction.w_hat.shape[0]),
                       "dfa_states": setup.spec.dfa.n_states},
              "timings_s": {k: round(v, 4) for k, v in timer.seconds.items()},
              "peak_rss_gib": peak_rss_gib()}
    record["verdict"] = verdict(record)
    return record


def verdict(record: Mapping[str, Any]) -> str:
    """The one-line verdict printed by a check task."""
    word = "AGREE" if record["agree"] else "DISAGREE"
    solver = record["solver"].split(" (")[0]
    task, model = ("storm_check", "MDP") if solver.startswith("Storm") else ("game_check", "game")
    return (f"{task} {record['experiment']} ({record['spec']}, {record['problem']}, "
            f"ε = {record['epsilon']:.4g}, δ = 0): {word}: {solver} and the engine "
            f"differ by at most {record['max_abs_diff']:.2e} (tolerance {record['atol']:.0e}); {model} "
            f"{record['states']} states, {record['choices']} choices, {record['transitions']} transitions, "
            f"F<={record['horizon']}; engine {record['seconds_ours']:.2f} s, {solver} {record['seconds_solver']:.2f} s")


def _check_run(task: str, record: dict[str, Any], out_dir: Path | None) -> dict[str, Any]:
    """Write ``<task>.json`` and return the run's record with its summary and metrics."""
    if out_dir is not None:
        with RunOutput(Path(out_dir)) as out:
            out.write(f"{task}.json", json_bytes(record))
    metrics = {f"{task}.{k}": float(record[k]) for k in
               ("max_abs_diff", "seconds_ours", "seconds_solver", "states", "choices", "transitions")}
    return {**record, "summary": [record["verdict"]], "metrics": metrics}


def run_game_check(cfg: Any, out_dir: Path | None) -> dict[str, Any]:
    """The ``game_check`` task: write ``game_check.json`` and return the run's record."""
    return _check_run("game_check", game_check_record(_plain(cfg)), out_dir)


def storm_check_record(cfg: RunConfig | Mapping) -> dict[str, Any]:
    """Storm's bounded reachability on the product MDP against the engine at ε = 0, δ = 0."""
    import stormpy

    from repro.core.synthesis import synthesize
    from repro.crosscheck.game_check import max_abs_diff
    from repro.crosscheck.product import ProductValues
    from repro.crosscheck.storm_check import storm_run

    rc = run_config(cfg)
    atol, tolerance = float(rc.check.atol), float(rc.check.drop_below)
    timer = Timer()
    setup = build_setup(rc, timer=timer, require_verified=False)
    ab, spec = setup.abstraction, setup.spec
    if ab.w_hat.shape[0] != 1:
        raise ConfigError(f"the Storm check covers the MDP case only, the abstraction has |Ŵ| = {ab.w_hat.shape[0]}",
                          key="abstraction.w", fix="give model.W={lo:[0.0],hi:[0.0]} and abstraction.w={lo:[0.0],hi:[0.0]} "
                              "(Storm solves MDPs, not games)")
    run = storm_run(ab, spec, tolerance=tolerance)
    # the engine's plain recursion: at δ = 0 the paper operator is it, without the sound operator's
    # rounding charge (Storm computes in floating point too)
    ours = synthesize(ab, spec, 0.0, 0.0, operator="paper", store_adversary=False, progress=False)
    diff = max_abs_diff(run.values, ProductValues(ours.V, ours.V_phi))
    record = {"experiment": rc.name, "spec": spec.name, "problem": spec.problem,
              "epsilon": 0.0, "delta": 0.0, "solver": f"Storm (stormpy {stormpy.__version__})",
              "formula": f'{"Pmax" if spec.problem == "satisfaction" else "Pmin"}=? [F<={run.horizon} "goal"]',
              "states": run.states, "choices": run.choices, "transitions": run.transitions, "horizon": run.horizon,
              "max_abs_diff": diff, "seconds_ours": ours.seconds, "seconds_solver": run.seconds_solve,
              "seconds_product": run.seconds_product, "seconds_storm_build": run.seconds_storm_build,
              "drop_below": tolerance, "agree": bool(diff <= max(atol, 100 * tolerance)), "atol": atol,
              "grid": {"cells": int(ab.grid.size), "shape": list(ab.grid.shape), "inputs": int(ab.u_hat.shape[0]),
                       "adversary_inputs": 1, "dfa_states": spec.dfa.n_states},
              "timings_s": {k: round(v, 4) for k, v in timer.seconds.items()}, "peak_rss_gib": peak_rss_gib()}
    record["verdict"] = verdict(record)
    return record


def run_storm_check(cfg: Any, out_dir: Path | None) -> dict[str, Any]:
    """The ``storm_check`` task: write ``storm_check.json`` and return the run's record."""
    return _check_run("storm_check", storm_check_record(_plain(cfg)), out_dir)
