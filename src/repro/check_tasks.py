"""The cross-check task ``task=game_check`` (issue 16).

``python -m repro experiment=quadrotor_psi3 task=game_check 'abstraction.eta=[0.1,0.1]'``
builds the run's setup (model, reduction, spec, relation, abstraction; the relation's
ε is used whether or not it verifies on the check's grid, ``relation_verified`` says which),
then the turn-based stochastic game of :mod:`repro.game_check` sparsely from the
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
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from .errors import ConfigError
from .game_check import DEFAULT_ATOL, check_game, require_paynt
from .io import RunOutput, json_bytes
from .pipeline import Timer, _plain, build_setup, peak_rss_gib


def _refuse_delta(delta: float) -> None:
    if delta > 0:
        raise ConfigError(
            f"the game check covers δ = 0 only, the relation has δ = {delta:g}: with δ > 0 the sound "
            "operator takes δ off every step (max(0, · − δ)), which is not a bounded-reachability "
            "objective of the game", key="relation.delta",
            fix="run the check with relation.delta=0 (the δ = 0 operator is what it checks)")


def game_check_record(cfg: Mapping) -> dict[str, Any]:
    """Run the check for a composed config and return the ``game_check.json`` record."""
    require_paynt()
    _refuse_delta(float((cfg.get("relation") or {}).get("delta") or 0.0))
    check_cfg = dict(cfg.get("check") or {})
    atol = float(check_cfg.get("atol", DEFAULT_ATOL))
    tolerance = float(check_cfg.get("drop_below", 0.0))
    timer = Timer()
    # the check compares two solvers of the same operator; it certifies nothing, so the
    # relation's ε is used whether or not the relation verifies on this grid (recorded below)
    setup = build_setup(cfg, timer=timer, require_verified=False)
    _refuse_delta(float(setup.relation.delta))
    check = check_game(setup.abstraction, setup.spec, setup.relation.epsilon, tolerance=tolerance)
    record = {"experiment": str(cfg.get("name") or "custom"), "spec": setup.spec.name,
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
    """The one-line verdict printed by the task."""
    word = "AGREE" if record["agree"] else "DISAGREE"
    return (f"game_check {record['experiment']} ({record['spec']}, {record['problem']}, "
            f"ε = {record['epsilon']:.4g}, δ = 0): {word}: {record['solver'].split(' (')[0]} and the engine "
            f"differ by at most {record['max_abs_diff']:.2e} (tolerance {record['atol']:.0e}); game "
            f"{record['states']} states, {record['choices']} choices, {record['transitions']} transitions, "
            f"F<={record['horizon']}; engine {record['seconds_ours']:.2f} s, paynt {record['seconds_solver']:.2f} s")


def run_game_check(cfg: Any, out_dir: Path | None) -> dict[str, Any]:
    """The ``game_check`` task: write ``game_check.json`` and return the run's record."""
    cfg = _plain(cfg)
    record = game_check_record(cfg)
    if out_dir is not None:
        with RunOutput(Path(out_dir)) as out:
            out.write("game_check.json", json_bytes(record))
    metrics = {f"game_check.{k}": float(record[k]) for k in
               ("max_abs_diff", "seconds_ours", "seconds_solver", "states", "choices", "transitions")}
    return {**record, "summary": [record["verdict"]], "metrics": metrics}
