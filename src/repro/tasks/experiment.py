"""One run of an experiment, from a composed config to its outputs (the Python API and the CLI).

The tasks of one experiment (dispatched by :data:`repro.tasks.runner.TASKS`): ``synthesis`` (the method:
:mod:`repro.framework.stages`'s stages, the Monte Carlo, ``results.json``, ``values.npz``, ``policy.npz`` —
their keys are documented in docs/experiments.md and are a public contract), the comparisons of
Sections 6.3 and 6.4 and the cross-checks.  ``task=paper`` (every experiment, then the report)
is the command line's (:mod:`repro.tasks.runner`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from repro.core.abstraction import Abstraction
from repro.core.synthesis import SynthesisResult
from repro.framework.build import RunConfig, build_objects, initial_points, run_config
from repro.framework.io import RunOutput, json_bytes, npz_bytes
from repro.framework.provenance import environment
from repro.framework.stages import (
    Certificate,
    InitialState,
    Setup,
    Timer,
    build_setup,
    empirical_record,
    initial_cells,
    initial_state,
    memory_gib,
    monte_carlo_validation,
    peak_rss_gib,
    precompile_monte_carlo,
    synthesis_stage,
    unreduced_memory_gib,
    unreduced_sizes,
)
from repro.spec.automata import Spec
from repro.spec.dfa_ops import dfa_record, to_dot
from repro.tasks.unbounded import check_against, resolve_horizon
from repro.tasks.unbounded import summary_line as unbounded_summary_line


def run_synthesis(cfg: RunConfig | Mapping, out_dir: Path | str | None = None) -> dict[str, Any]:
    """The method on one run (``task: synthesis``); see :func:`repro.tasks.runner.run`."""
    timer = Timer()
    run, unbounded = resolve_horizon(run_config(cfg))   # spec.horizon: inf → the converged horizon
    built = build_objects(run)
    setup = build_setup(built, timer=timer)
    game, reduction, spec, relation, abstraction = (
        setup.game, setup.reduction, setup.spec, setup.relation, setup.abstraction)
    hits = dict(setup.cache_hits)
    x0, x0_hat = initial_points(run.initial)
    initial_cells(x0, x0_hat, game, abstraction, reduction, relation, spec)    # refuse before the work
    with precompile_monte_carlo(run, setup) as warm:   # a first run: the Monte Carlo kernels compile meanwhile
        with timer.stage("synthesis"):
            cert = synthesis_stage(setup, run.synthesis, run.cache, hits)
        result = cert.result
        with timer.stage("initial"):
            init = initial_state(x0, x0_hat, game, abstraction, reduction, relation, spec, cert.sound)
        mc = None
        if run.validation.enabled:
            with timer.stage("validation"):
                warm.wait()
                mc = monte_carlo_validation(run, game, reduction, abstraction, spec, relation, result, init)
    results = results_record(run, setup, cert, init, timer)
    results["cache_hits"] = hits
    if unbounded is not None:
        results["unbounded"] = check_against(unbounded, cert.sound.V)
    unreduced = run.plain.get("unreduced")
    if unreduced:
        results["memory_gib"]["dense_kernel_unreduced"] = unreduced_memory_gib(unreduced)
        results["sizes"]["unreduced"] = unreduced_sizes(unreduced)
    if mc is not None:
        results["empirical"] = empirical_record(mc, results.get("guarantee"))
    if out_dir is not None:
        write_outputs(Path(out_dir), results, abstraction, spec, result, save_policy=bool(run.synthesis.save_policy),
                      V_sound=None if cert.sound is result else cert.sound, mc=mc)
    return results



def comparison_task(name: str) -> Callable[[Mapping, Path | None], dict[str, Any]]:
    """The task ``name`` of :mod:`repro.tasks.comparisons` (Sections 6.3 and 6.4), imported when run."""
    def run(cfg: Mapping, out_dir: Path | None) -> dict[str, Any]:
        from repro.tasks import comparisons
        return getattr(comparisons, f"run_{name}")(cfg, out_dir)
    return run


def check_task(name: str) -> Callable[[Mapping, Path | None], dict[str, Any]]:
    """The cross-check task ``name`` of :mod:`repro.tasks.check_tasks`, imported when run."""
    def run(cfg: Mapping, out_dir: Path | None) -> dict[str, Any]:
        from repro.tasks import check_tasks
        return getattr(check_tasks, f"run_{name}")(cfg, out_dir)
    return run


def results_record(run: RunConfig, setup: Setup, cert: Certificate, init: InitialState,
                   timer: Timer) -> dict[str, Any]:
    """The ``results.json`` record (docs/experiments.md, "What a run writes", has every key)."""
    abstraction, spec, relation = setup.abstraction, setup.spec, setup.relation
    result, sound = cert.result, cert.sound
    centers = abstraction.centers
    sizes = {"states": abstraction.n_states, "inputs": int(abstraction.u_hat.shape[0]),
             "inputs_all": int(abstraction.u_hat_all.shape[0]),
             "adversary_inputs": int(abstraction.w_hat.shape[0]),
             "dfa_states": spec.dfa.n_states, "dfa_letters": len(spec.dfa.letters), "horizon": spec.horizon,
             "kernel_band_entries": int(result.meta.get("kernel_band_entries") or abstraction.kernel.band_entries),
             "policy_entries": int(result.policy.size),
             "adversary_entries": 0 if result.adversary is None else int(result.adversary.size)}
    memory = memory_gib(abstraction, spec)
    memory["peak_rss"] = peak_rss_gib()
    rel = relation.summary()
    if relation.search is not None:
        rel["search"] = relation.search
    if setup.repair is not None:
        rel["repair"] = setup.repair
    guarantee = sound.guarantee(init.value)
    best = sound.guarantee(init.best_value)
    projection = None if init.projection_value is None else sound.guarantee(init.projection_value)
    record: dict[str, Any] = {
        "experiment": run.name,
        "spec": spec.name,
        "problem": spec.problem,
        "x0": init.x0.tolist(),
        "x0_hat": init.x0_hat.tolist(),
        "q0_bar": spec.dfa.states[init.q0_bar],
        "epsilon": float(relation.epsilon),
        "delta": float(relation.delta),
        "operator": {"synthesis": result.operator,
                     "guarantee": "sound" if sound is result else "sound at the paper operator's policy"},
        "value": init.value,
        "guarantee": guarantee,
        "guarantee_best": best,
        "x0_hat_best": centers[init.best_cell].tolist(),
        "x0_hat_projection": None if init.projection_cell < 0 else centers[init.projection_cell].tolist(),
        "guarantee_projection": projection,
        "related_cells": init.related_cells,
        "sizes": sizes,
        "memory_gib": memory,
        "timings_s": {**{k: round(v, 4) for k, v in timer.seconds.items()},
                      "kernel": round(float(abstraction.kernel_seconds), 4)},
        "relation": rel,
        "dfa": dfa_record(spec),
        "environment": environment(),
    }
    if cert.paper is not None:
        record["guarantee_paper_operator"] = cert.paper.guarantee(float(cert.paper.V[init.q0_bar, init.cell]))
    if not setup.verified:
        record["value_unverified"] = guarantee
        for key in ("value", "guarantee", "guarantee_best", "guarantee_projection", "guarantee_paper_operator"):
            if key in record:
                record[key] = None
    return record


def write_outputs(out_dir: Path, results: Mapping, abstraction: Abstraction, spec: Spec,
                  result: SynthesisResult, save_policy: bool = True,
                  V_sound: SynthesisResult | None = None, mc=None) -> None:
    """Write results.json, values.npz, policy.npz (optional) and the trajectory figure as one set.

    Each file is written atomically and ``manifest.json`` (their checksums) last
    (:class:`repro.framework.io.RunOutput`): an interrupted or failed write leaves no set that
    looks complete.  ``V_sound``: the sound certificate when it differs from ``result``
    (stored as ``V_sound`` and ``V_sound_phi`` in values.npz); ``mc``: the Monte Carlo,
    whose sample trajectories are drawn to ``trajectories.png``.
    """
    grid = abstraction.grid
    arrays = {"V": result.V.reshape(spec.dfa.n_states, *grid.shape), "V_phi": result.V_phi,
              "Q": np.array(spec.dfa.states)}
    if V_sound is not None:
        arrays["V_sound"] = V_sound.V.reshape(spec.dfa.n_states, *grid.shape)
        arrays["V_sound_phi"] = V_sound.V_phi
    for k in range(grid.dim):
        arrays[f"centers_{k}"] = grid.centers_along(k)
    with RunOutput(Path(out_dir)) as out:
        out.write("values.npz", npz_bytes(arrays))
        if save_policy:
            extra = {} if result.adversary is None else {"adversary": result.adversary}
            out.write("policy.npz", npz_bytes(dict(policy=result.policy, u_hat=abstraction.u_hat,
                                                   w_hat=abstraction.w_hat, **extra), compressed=True))
        if mc is not None:
            from repro.plots import plot_trajectories
            out.save_figure("trajectories.png", lambda path: plot_trajectories(
                mc, spec, path, title=f"{results['experiment']}: {spec.name}"))
        if "dfa" in results:
            out.write("dfa.dot", to_dot(results["dfa"], spec.name).encode())
        out.write("results.json", json_bytes(results))


def dfa_summary_lines(results: Mapping) -> list[str]:
    """The automaton's size (and its formula) for the run summary."""
    dfa = results.get("dfa")
    if not dfa:
        return []
    source = f", from the formula {dfa['formula']!r}" if dfa.get("formula") else ""
    return [f"DFA: {len(dfa['states'])} states, {len(dfa['letters'])} letters"
            f"{' (minimal)' if dfa.get('minimal') else ' (not minimal)'}, F = {dfa['accepts']}{source}"]


def summary_lines(results: Mapping) -> list[str]:
    """A short human summary of a run."""
    kind = "satisfaction lower bound" if results["problem"] == "satisfaction" else "violation upper bound"
    rel = results["relation"]
    ver = rel.get("verification") or {}
    repair = rel.get("repair")
    lines = [
        f"experiment {results['experiment']}: spec {results['spec']} ({results['problem']}), "
        f"H = {results['sizes']['horizon']}, |X̂| = {results['sizes']['states']}, "
        f"|Û′| = {results['sizes']['inputs']}, |Ŵ| = {results['sizes']['adversary_inputs']}",
        f"relation {rel['source']}: ε = {results['epsilon']:.6g}, δ = {results['delta']:.4g}, "
        f"verified at zero tolerance: {ver.get('valid')}",
    ]
    if repair and repair.get("repaired"):
        lines.append(f"  repaired (as printed it fails {', '.join(repair['printed_failed'])}): "
                     f"M × {repair['M_scale']:.6g} + {repair['M_shift']:.3g}·I, "
                     f"ε {repair['epsilon_printed']:.6g} → {repair['epsilon']:.6g}")
    lines += [f"  note: {n}" for n in ver.get("notes") or []]
    lines += dfa_summary_lines(results)
    if results.get("unbounded"):
        lines.append(unbounded_summary_line(results["unbounded"]))
    lines.append(f"x0 = {results['x0']}, x̂0 = {np.round(results['x0_hat'], 6).tolist()}, q̄0 = {results['q0_bar']}")
    op = results.get("operator") or {}
    if results.get("guarantee") is None:
        lines.append(f"NO GUARANTEE: the relation does not verify; {kind} it would give: "
                     f"{100 * results.get('value_unverified', float('nan')):.3f} % (value_unverified)")
    else:
        lines.append(
            f"{kind}: {results['value']:.6f}  →  P_f ≥ {100 * results['guarantee']:.3f} %  "
            f"[{op.get('guarantee', 'sound')}]  (a controller started at the best related x̂0 "
            f"{np.round(results['x0_hat_best'], 6).tolist()} instead: {100 * results['guarantee_best']:.3f} %)")
        if results.get("guarantee_paper_operator") is not None:
            lines.append(f"paper's operator (5.9)/(5.17), valid under Assumption 5.2 only: "
                         f"{100 * results['guarantee_paper_operator']:.3f} %  (policy from the "
                         f"{op.get('synthesis')} operator)")
    lines += [
        f"memory as the paper counts it: kernel {results['memory_gib']['dense_kernel']:.4g} GiB, "
        f"policy {results['memory_gib']['policy']:.4g} GiB; peak RSS {results['memory_gib']['peak_rss']:.3f} GiB",
        "timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in results["timings_s"].items()),
    ]
    if "empirical" in results:
        e = results["empirical"]
        lines.append(f"Monte Carlo ({e['n_runs']} runs, adversary {e['adversary']}): P_e = {100 * e['p']:.3f} % "
                     f"[{100 * e['ci_low']:.3f}, {100 * e['ci_high']:.3f}] (99 % CI)"
                     + ("  CONTRADICTS THE GUARANTEE" if e.get("contradicts_guarantee") else ""))
    return lines
