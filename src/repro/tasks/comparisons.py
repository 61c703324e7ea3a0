"""The comparison experiments of Sections 6.3 and 6.4.

``run_compare_grid_bound(cfg, out_dir)`` (Section 6.3, Table 5)
    For ψ1, ψ2, ψ3 of the quadrotor: the grid-based error bound e of the compared
    works (per-dimension bound, and the global-Lipschitz one), the grid that would
    give e = 1 and its dense-kernel memory; for ψ1 and ψ2 the grid-based controller of
    the compared works — the plain max–min (min–max) dynamic programme, i.e. our
    :func:`~repro.core.synthesis.synthesize` with ε = 0 and δ = 0 on the *same* abstraction
    (same grid, same Û′, same Ŵ, no relation in the operator) — its value p̂ at the
    paper's initial cell and its formal interval [p̂ − e, p̂ + e] ∩ [0, 1], next to our
    guarantee (Table 4, the paper's relation), and the empirical satisfaction
    probability of both controllers by Monte Carlo.

    *Refinement of the grid-based controller.*  Both controllers are run through the
    same refined controller C̃ (:class:`~repro.core.controller.RefinedController`): the
    abstract state follows the coupling of Section 3 and the concrete input is
    ν(x, x̂, û) = K(x − P x̂) + Q x̂ + R̃ û with the paper's relation (its K, M, ε); only the
    policy ρ differs (the DP policy instead of ours).  Without the interface gain K the
    coupled abstract state drifts away from x (A has a double eigenvalue 1), so
    there is no sensible "ε = 0" refinement; ε enters the controller only through its
    relation-breach statistics.

``run_compare_haesaert(cfg, out_dir)`` (Section 6.4, Figure 9)
    Our robust-satisfaction lower bound V̄_H(x̂0, q̄0) and the Haesaert–Soudjani lower
    bound S(x̂0) (:func:`~repro.baselines.haesaert.haesaert_operator`, same
    abstraction and kernel) for x0 = [5; 5; x̃] on a grid of x̃, with
    x̂0 = Π_x((PᵀMP)⁻¹PᵀM x0) and q̄0 = τ(q0, L(C x0)); the best related x̂0 is
    reported as well (for both operators).

Both write ``comparison.csv``, ``results.json`` (and ``comparison.png`` for the
Haesaert comparison) into ``out_dir`` and return a dict with ``summary`` lines.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from repro.baselines.grid_bound import grid_bound
from repro.baselines.haesaert import haesaert_operator
from repro.core.abstraction import independent_noise_sigma
from repro.core.synthesis import synthesize
from repro.errors import ConfigError, InitialStateError
from repro.framework.build import RunConfig, compose_run, initial_points, run_config
from repro.framework.io import RunOutput, json_bytes
from repro.framework.stages import (
    Setup,
    Timer,
    _plain,
    build_setup,
    initial_state,
    label_epsilon,
    monte_carlo_validation,
    peak_rss_gib,
)
from repro.relation import Relation

__all__ = ["Setup", "build_setup", "experiment_groups", "run_compare_grid_bound",
           "run_compare_haesaert", "GRID_BOUND_COLUMNS", "HAESAERT_COLUMNS"]

#: Columns of the Section 6.3 table (``comparison.csv`` of ``compare_grid_bound``).
GRID_BOUND_COLUMNS = ("property", "e", "e_global", "eta_required_1", "eta_required_2",
                      "memory_gib_required", "p_hat", "grid_lower", "grid_upper", "ours",
                      "p_emp_grid", "p_emp_ours")
#: Columns of the Section 6.4 curve (``comparison.csv`` of ``compare_haesaert``).
HAESAERT_COLUMNS = ("x_tilde", "ours", "haesaert", "sound", "y0", "ours_best", "haesaert_best",
                    "sound_best", "x0_hat", "q0_bar", "related_cells")


# --------------------------------------------------------------------------- configs
def experiment_groups(name: str) -> RunConfig:
    """The run config of ``experiment=<name>`` (Hydra composition, inside or outside an app; validated once)."""
    return compose_run(name)


def _csv_bytes(columns, rows) -> bytes:
    fh = io.StringIO(newline="")
    writer = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(row.get(k)) for k in columns})
    return fh.getvalue().encode()


def _csv_value(v: Any) -> Any:
    if v is None:
        return "nan"
    if isinstance(v, (float, np.floating)):
        return "nan" if not math.isfinite(float(v)) else repr(float(v))
    if isinstance(v, np.ndarray):
        return json.dumps(v.tolist())
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return v


def _verified(relation: Relation) -> Any:
    return (relation.verification or {}).get("valid")


# --------------------------------------------------------------------------- Section 6.4
def _x_tilde_grid(cmp_cfg: Mapping) -> np.ndarray:
    xt = cmp_cfg.get("x_tilde") or {}
    if isinstance(xt, (list, tuple)):
        return np.asarray(xt, float)
    n = int(xt.get("n", 101))
    if n < 1:
        raise ConfigError(f"comparison.x_tilde.n must be positive, got {n}", key="comparison.x_tilde.n")
    return np.linspace(float(xt.get("lo", -5.0)), float(xt.get("hi", 5.0)), n)


def run_compare_haesaert(cfg: Any, out_dir: Path | None = None) -> dict[str, Any]:
    """Section 6.4 / Figure 9: our lower bound against the Haesaert–Soudjani one.

    Config: the usual groups (``model=comparison``, ``reduction=comparison``,
    ``spec=psi_prime``, ``abstraction=comparison``, ``relation=paper_comparison`` or
    ``sdp``) and ``comparison.x0_prefix`` (default [5, 5]), ``comparison.x_tilde``
    (``{lo, hi, n}`` or a list; default −5, 5, 101).

    Returns
    -------
    dict
        ``rows`` (one per x̃, keys :data:`HAESAERT_COLUMNS`), ``gap`` (min/mean/max of
        ours − haesaert at Π_x's cell, and at the best related cells), timings, the
        relation and ``summary``.
    """
    run = run_config(_plain(cfg))
    timer = Timer()
    cmp_cfg = run.plain.get("comparison") or {}
    with timer.stage("relation"):
        st = build_setup(run)
    spec, ab, rel = st.spec, st.abstraction, st.relation
    if spec.problem != "satisfaction":
        raise ConfigError("the Haesaert comparison needs a satisfaction (co-safe) property",
                          key="spec.problem", fix="use spec=psi_prime")
    with timer.stage("abstraction"):
        _ = ab.kernel
    with timer.stage("synthesis_ours"):
        ours = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper", store_adversary=False,
                          progress=False)
    with timer.stage("synthesis_sound"):
        sound = synthesize(ab, spec, label_epsilon(rel), rel.delta, operator="sound", store_adversary=False,
                           progress=False, max_rounding_share=float(run.synthesis.max_rounding_share))
    with timer.stage("synthesis_haesaert"):
        hs = haesaert_operator(ab, spec, rel.epsilon, rel.delta)

    prefix = np.asarray(cmp_cfg.get("x0_prefix", [5.0, 5.0]), float)
    xs = _x_tilde_grid(cmp_cfg)
    rows = []
    centers = ab.centers
    with timer.stage("initial"):
        for xt in xs:
            x0 = np.concatenate([prefix, [xt]])
            y0 = float(np.ravel(st.game.output(x0))[0])
            row: dict[str, Any] = {"x_tilde": float(xt), "y0": y0}
            try:
                init = initial_state(x0, None, st.game, ab, st.reduction, rel, spec, ours)
            except InitialStateError as err:
                row.update(ours=math.nan, haesaert=math.nan, sound=math.nan, ours_best=math.nan,
                           haesaert_best=math.nan, sound_best=math.nan,
                           x0_hat=None, q0_bar=None, related_cells=0, error=str(err))
                rows.append(row)
                continue
            dist = rel.distance(x0[None, :], centers @ st.reduction.P.T)
            related = np.flatnonzero(dist <= rel.epsilon)
            sound_q = sound.V[init.q0_bar]
            row.update(ours=init.value, haesaert=float(hs.S[init.cell]), sound=float(sound_q[init.cell]),
                       ours_best=init.best_value, haesaert_best=float(hs.S[related].max()),
                       sound_best=float(sound_q[related].max()),
                       x0_hat=float(centers[init.cell, 0]) if centers.shape[1] == 1 else centers[init.cell],
                       q0_bar=spec.dfa.states[init.q0_bar], related_cells=init.related_cells)
            rows.append(row)

    ours_v = np.array([r["ours"] for r in rows], float)
    hs_v = np.array([r["haesaert"] for r in rows], float)
    ok = np.isfinite(ours_v) & np.isfinite(hs_v)
    sound_v = np.array([r["sound"] for r in rows], float)
    gap = _stats(ours_v[ok] - hs_v[ok])
    sound_gap = _stats(sound_v[ok] - hs_v[ok])
    gap_best = _stats(np.array([r["ours_best"] - r["haesaert_best"] for r in rows], float)[ok])
    # the inequality of Lemma 5.5 / Corollary 5.6 at every abstract state, not just along x̃
    from repro.baselines.haesaert import effective_values
    nbh = spec.neighbourhood(ab.game.output(centers), rel.epsilon)
    ours_S, _ = effective_values(ours.V, ours.V_phi, nbh, spec.dfa.accepting_mask(),
                                 np.asarray(spec.dfa.delta[:, spec.sink_letter]))
    min_state_gap = float((ours_S - hs.S_all).min())

    record: dict[str, Any] = {
        "experiment": run.name if run.plain.get("name") else "compare_haesaert",
        "task": "compare_haesaert",
        "spec": spec.name, "horizon": spec.horizon,
        "epsilon": float(rel.epsilon), "delta": float(rel.delta),
        "relation": {**rel.summary(), **({"repair": st.repair} if st.repair is not None else {})},
        "sizes": {"states": ab.n_states, "inputs": int(ab.u_hat.shape[0]),
                  "adversary_inputs": int(ab.w_hat.shape[0]), "x_tilde_points": int(xs.size),
                  "evaluated_points": int(ok.sum())},
        "operators": {"ours": "paper (eq. (5.9), valid under Assumption 5.2)",
                      "sound": "sound (max(0, ΣVT̂ − δ), Theorem 4.5 alone)",
                      "haesaert": "Haesaert & Soudjani (2021) eq. (42)"},
        "gap": gap, "gap_best": gap_best, "gap_sound_haesaert": sound_gap,
        "min_gap_all_states": min_state_gap,
        "ours_ge_haesaert_everywhere": bool(np.all(ours_v[ok] >= hs_v[ok] - 1e-12)) and min_state_gap >= -1e-12,
        "timings_s": {k: round(v, 4) for k, v in timer.seconds.items()},
        "peak_rss_gib": peak_rss_gib(),
        "rows": rows,
    }
    record["summary"] = _haesaert_summary(record)
    if out_dir is not None:
        with RunOutput(Path(out_dir)) as out:
            out.write("comparison.csv", _csv_bytes(HAESAERT_COLUMNS, rows))
            out.save_figure("comparison.png", lambda path: _plot_haesaert(rows, path, record))
            out.write("results.json", json_bytes(record))
    return record


def _stats(v: np.ndarray) -> dict[str, float]:
    if v.size == 0:
        return {"min": math.nan, "mean": math.nan, "max": math.nan}
    return {"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}


def _haesaert_summary(rec: Mapping) -> list[str]:
    g, gb = rec["gap"], rec["gap_best"]
    rel = rec["relation"]
    rows = [r for r in rec["rows"] if math.isfinite(r["ours"])]
    lines = [
        f"experiment {rec['experiment']}: {rec['spec']}, H = {rec['horizon']}, |X̂| = {rec['sizes']['states']}, "
        f"|Û′| = {rec['sizes']['inputs']}; relation {rel['source']}: ε = {rec['epsilon']:.4g}, "
        f"δ = {rec['delta']:.4g}, verified: {(rel.get('verification') or {}).get('valid')}",
        *([f"  repaired (as printed it fails {', '.join(rel['repair']['printed_failed'])}): "
           f"M × {rel['repair']['M_scale']:.6g} + {rel['repair']['M_shift']:.3g}·I, "
           f"ε {rel['repair']['epsilon_printed']:.6g} → {rel['repair']['epsilon']:.6g}"]
          if (rel.get("repair") or {}).get("repaired") else []),
        f"x0 = [5; 5; x̃], {rec['sizes']['x_tilde_points']} points of x̃ "
        f"({rec['sizes']['evaluated_points']} with a related Π_x cell)",
    ]
    if rows:
        lo, hi = rows[0], rows[-1]
        lines.append(f"x̃ = {lo['x_tilde']:+.2f}: ours {lo['ours']:.4f}, Haesaert {lo['haesaert']:.4f};  "
                     f"x̃ = {hi['x_tilde']:+.2f}: ours {hi['ours']:.4f}, Haesaert {hi['haesaert']:.4f}")
    lines += [
        f"gap ours − Haesaert at Π_x's cell: min {g['min']:.4g}, mean {g['mean']:.4g}, max {g['max']:.4g}",
        f"gap at the best related cells:     min {gb['min']:.4g}, mean {gb['mean']:.4g}, max {gb['max']:.4g}",
        f"sound operator − Haesaert at Π_x's cell: min {rec['gap_sound_haesaert']['min']:.4g}, "
        f"max {rec['gap_sound_haesaert']['max']:.4g} (the paper's operator needs Assumption 5.2, "
        "which fails for δ > 0; the sound one does not)",
        f"ours ≥ Haesaert at every x̃ and every abstract state (min gap {rec['min_gap_all_states']:.3g}): "
        f"{rec['ours_ge_haesaert_everywhere']}",
        "timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in rec["timings_s"].items()),
    ]
    return lines


def _plot_haesaert(rows, path: Path, rec: Mapping) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([r["x_tilde"] for r in rows])
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.plot(x, [r["ours"] for r in rows], "-", color="tab:blue",
            label="paper's operator (5.9), needs Assumption 5.2")
    ax.plot(x, [r["haesaert"] for r in rows], "--", color="tab:red", label="Haesaert & Soudjani, eq. (42)")
    ax.plot(x, [r["sound"] for r in rows], ":", color="tab:green", lw=2,
            label="sound operator max(0, ΣVT̂ − δ)")
    ax.set_xlabel(r"$\tilde{x}$  ($x_0 = [5; 5; \tilde{x}]$)")
    ax.set_ylabel("lower bound on P(ψ′)")
    ax.set_title(f"{rec['spec']}, H = {rec['horizon']}, ε = {rec['epsilon']:.4g}, δ = {rec['delta']:.3g}")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


# --------------------------------------------------------------------------- Section 6.3
def _nan_row() -> dict[str, float]:
    return {k: math.nan for k in ("p_hat", "grid_lower", "grid_upper", "ours", "p_emp_grid", "p_emp_ours")}


def run_compare_grid_bound(cfg: Any, out_dir: Path | None = None) -> dict[str, Any]:
    """Section 6.3 / Table 5: the grid-based error bound and the grid-based controller.

    Config keys (``comparison``): ``properties`` (property → experiment name, default
    ψ1/ψ2/ψ3 → ``quadrotor_psi1..3``), ``controllers`` (properties for which the
    controllers are synthesised and simulated, default ψ1 and ψ2: the compared
    works cannot do ψ3), ``eta`` (grid size of e, default (0.02, 0.02)), ``target``
    (e of the required grid, 1), ``horizon`` (null: each property's own H; an integer
    shortens every run, for quick checks — e then uses it too), ``monte_carlo``
    (true).  ``validation`` and ``executor`` are the usual groups
    (``validation.n_runs``, default 1e5).

    Returns
    -------
    dict
        ``rows`` (keys :data:`GRID_BOUND_COLUMNS` plus details), timings and ``summary``.
    """
    run = run_config(_plain(cfg))
    timer = Timer()
    cmp_cfg = run.plain.get("comparison") or {}
    props = cmp_cfg.get("properties") or {"psi1": "quadrotor_psi1", "psi2": "quadrotor_psi2",
                                          "psi3": "quadrotor_psi3"}
    controllers = set(cmp_cfg.get("controllers", ["psi1", "psi2"]) or [])
    target = float(cmp_cfg.get("target", 1.0))
    h_override = cmp_cfg.get("horizon")
    val = run.validation
    do_mc = bool(cmp_cfg.get("monte_carlo", True)) and bool(val.enabled)
    adversary = str(val.adversary)

    rows = []
    for prop, exp_name in props.items():
        erun = experiment_groups(str(exp_name))
        if h_override is not None:
            erun = erun.with_groups(spec={"horizon": int(h_override)})
        with timer.stage(f"{prop}.setup"):
            st = build_setup(erun)
        game, spec, ab = st.game, st.spec, st.abstraction
        sigma = independent_noise_sigma(game.R)
        lengths = ab.grid.box.hi - ab.grid.box.lo
        eta = np.asarray(cmp_cfg.get("eta") or ab.grid.eta, float)
        n_inputs = int(ab.u_hat_all.shape[0] * ab.w_hat.shape[0])
        gb = grid_bound(game.A, sigma, lengths, eta, spec.horizon, n_inputs, target)
        row: dict[str, Any] = {"property": prop, "experiment": str(exp_name), "horizon": spec.horizon,
                               "e": gb.e, "e_global": gb.e_global,
                               "eta_required_1": gb.eta_required[0],
                               "eta_required_2": gb.eta_required[1] if len(gb.eta_required) > 1 else math.nan,
                               "memory_gib_required": gb.memory_gib_required, **_nan_row()}
        if prop in controllers:
            row.update(_controllers(prop, erun, st, gb.e, do_mc, run, adversary, timer))
        rows.append(row)

    record: dict[str, Any] = {
        "experiment": run.name if run.plain.get("name") else "compare_grid_bound",
        "task": "compare_grid_bound",
        "eta": list(map(float, np.asarray(cmp_cfg.get("eta") or [math.nan]))),
        "target": target,
        "monte_carlo": do_mc,
        "n_runs": int(val.n_runs) if do_mc else 0,
        "adversary": adversary,
        "grid_controller_refinement": "RefinedController with the paper's relation (K, M, ε) and the "
                                      "DP policy (ε = 0, δ = 0 synthesis on the same abstraction)",
        "rows": rows,
        "timings_s": {k: round(v, 4) for k, v in timer.seconds.items()},
        "peak_rss_gib": peak_rss_gib(),
    }
    record["summary"] = _grid_summary(record)
    if out_dir is not None:
        with RunOutput(Path(out_dir)) as out:
            out.write("comparison.csv", _csv_bytes(GRID_BOUND_COLUMNS, rows))
            out.write("results.json", json_bytes(record))
    return record


def _controllers(prop: str, erun: RunConfig, st: Setup, e: float, do_mc: bool, mc_run: RunConfig,
                 adversary: str, timer: Timer) -> dict[str, Any]:
    """Our controller and the grid-based (DP) one for one property: values and Monte Carlo
    (``mc_run``: the comparison's run, whose ``validation`` and ``executor`` groups drive it)."""
    game, spec, ab, rel = st.game, st.spec, st.abstraction, st.relation
    keep_adv = adversary in ("worst_case", "greedy")
    with timer.stage(f"{prop}.abstraction"):
        _ = ab.kernel
    with timer.stage(f"{prop}.synthesis_ours"):
        ours = synthesize(ab, spec, label_epsilon(rel), rel.delta, store_adversary=keep_adv, progress=False,
                          max_rounding_share=float(erun.synthesis.max_rounding_share))
    with timer.stage(f"{prop}.synthesis_grid"):
        dp = synthesize(ab, spec, 0.0, 0.0, operator="paper", store_adversary=keep_adv, progress=False)  # plain DP
    x0, x0_hat = initial_points(erun.initial)
    init = initial_state(x0, x0_hat, game, ab, st.reduction, rel, spec, ours)
    p_hat = dp.guarantee(float(dp.V[init.q0_bar, init.cell]))
    out: dict[str, Any] = {
        "p_hat": p_hat, "grid_lower": max(0.0, p_hat - e), "grid_upper": min(1.0, p_hat + e),
        "ours": ours.guarantee(init.value), "ours_best": ours.guarantee(init.best_value),
        "x0": x0.tolist(), "x0_hat": init.x0_hat.tolist(), "q0_bar": spec.dfa.states[init.q0_bar],
        "epsilon": float(rel.epsilon), "delta": float(rel.delta),
    }
    if do_mc:
        with timer.stage(f"{prop}.monte_carlo_ours"):
            mc_ours = monte_carlo_validation(mc_run, game, st.reduction, ab, spec, rel, ours, init)
        with timer.stage(f"{prop}.monte_carlo_grid"):
            mc_grid = monte_carlo_validation(mc_run, game, st.reduction, ab, spec, rel, dp, init)
        s_o, s_g = mc_ours.summary(), mc_grid.summary()
        out.update(p_emp_ours=s_o["p"], p_emp_grid=s_g["p"], mc_ours=s_o, mc_grid=s_g)
    return out


def _fmt(v: Any, spec: str = ".4g") -> str:
    try:
        return "nan" if not math.isfinite(float(v)) else format(float(v), spec)
    except (TypeError, ValueError):
        return str(v)


def _grid_summary(rec: Mapping) -> list[str]:
    lines = [f"experiment {rec['experiment']}: grid-based baseline (Section 6.3), e at η = {rec['eta']}, "
             f"Monte Carlo {rec['n_runs']} runs ({rec['adversary']} adversary)" if rec["monte_carlo"]
             else f"experiment {rec['experiment']}: grid-based baseline (Section 6.3), e at η = {rec['eta']}, "
                  "no Monte Carlo"]
    for r in rec["rows"]:
        lines.append(
            f"{r['property']} (H = {r['horizon']}): e = {_fmt(r['e'])}, e_global = {_fmt(r['e_global'])}, "
            f"η for e = 1: ({_fmt(r['eta_required_1'])}, {_fmt(r['eta_required_2'])}), "
            f"memory {_fmt(r['memory_gib_required'])} GiB")
        if math.isfinite(r["p_hat"]):
            lines.append(
                f"    grid-based p̂ = {r['p_hat']:.6f} → formal [{r['grid_lower']:.4g}, {r['grid_upper']:.4g}]; "
                f"ours ≥ {r['ours']:.6f}; empirical: grid {_fmt(r['p_emp_grid'], '.5f')}, "
                f"ours {_fmt(r['p_emp_ours'], '.5f')}")
    lines.append("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in rec["timings_s"].items()))
    return lines
