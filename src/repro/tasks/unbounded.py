"""Unbounded horizons (``spec.horizon: inf``): interval iteration over the sound Bellman step.

The benchmarks of the ARCH-COMP stochastic category (patrol robot, package delivery) and the
tools compared with (IMPaCT, IntervalMDP.jl, SySCoRe) ask for properties over an unbounded
horizon, stopped at a convergence threshold.  What can be certified:

- **Satisfaction** (reach, co-safe LTLf).  Every finite iterate L_n = F^n(1_F) of the sound
  robust-satisfaction operator F is, by the proof in :mod:`repro.core.synthesis`, a lower bound on
  the probability of reaching F *within n steps* under the Markov policy of those n steps, hence
  on the unbounded property.  So the run may stop at any n and certify L_n, whatever δ.  The
  sequence is nondecreasing (F is monotone and F(1_F) ≥ 1_F), so it converges.  With δ > 0 each
  step costs up to δ, so the limit is below the δ = 0 limit by up to (expected steps to F)·δ.
- **Violation** (safety).  The lower iterates are lower bounds of the violation probability:
  useless as a certificate.  An upper bound needs iteration from above: U_0 = 1 on the live
  states; by monotonicity U_n ≥ the abstract least fixed point for every n.  With δ > 0 the
  sound violation operator adds δ at every step, so over an unbounded horizon its only fixed
  point reachable from above is typically 1: nothing can be certified, and it is refused.

:func:`interval_iteration` runs both sequences side by side (interval iteration) and returns
both and their gap; :func:`resolve_horizon` turns ``spec.horizon: inf`` into the finite horizon
m at which the lower iterate moved by less than ``spec.convergence`` (``spec.max_horizon`` at
most), so the rest of the run is the ordinary finite-horizon pipeline on H = m and its
guarantee is L_m.  The step is the same as :func:`repro.core.synthesis.synthesize`'s sound
operator (same ``Abstraction.expect``, the same Q′_ε extreme, φ and dropped mass as failure),
written here with numpy reductions over (û, ŵ) so that the kernels are not touched; the run
then recomputes L_m with :func:`~repro.core.synthesis.synthesize` and records the largest difference.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from repro.base.schemas import SpecSchema
from repro.core.abstraction import Abstraction
from repro.core.synthesis import neighbourhood_extreme
from repro.errors import ConfigError
from repro.framework.build import RunConfig, run_config
from repro.spec.automata import Spec


def is_unbounded(horizon: Any) -> bool:
    """True for ``inf`` (the string, as YAML gives it, or the float)."""
    if isinstance(horizon, str):
        return horizon.strip().lower() in ("inf", ".inf", "infinity")
    return isinstance(horizon, float) and math.isinf(horizon) and horizon > 0


@dataclass(frozen=True)
class IntervalIteration:
    """Both sides of the interval iteration after ``steps`` Bellman steps.

    Attributes
    ----------
    lower, upper
        L_n and U_n on the cells, shape ``(|Q|, n_cells)``.
    steps
        n, the number of Bellman steps taken.
    last_change
        max |L_n − L_{n−1}| (the stopping criterion of IMPaCT, IntervalMDP.jl and SySCoRe).
    gap
        max (U_n − L_n) over the cells and live DFA states.
    converged
        ``last_change ≤ threshold`` was reached before ``max_steps``.
    seconds
        Wall time.
    """

    lower: np.ndarray
    upper: np.ndarray
    steps: int
    last_change: float
    gap: float
    converged: bool
    seconds: float


def _step(abstraction: Abstraction, V: np.ndarray, nbh_live: np.ndarray, live_idx: np.ndarray,
          satisfaction: bool, offset: float, tail: float, v_phi_live: np.ndarray, down: bool) -> np.ndarray:
    """One sound Bellman step on the live DFA states (the operator of :mod:`repro.core.synthesis`).

    ``offset`` includes the rounding charge of Σ V T̂ (towards the side of the iterate: ``down``
    for the lower sequence, up for the upper one), and the final addition is rounded that way too.
    """
    V_eff = neighbourhood_extreme(V, nbh_live, minimise=satisfaction)      # (L, n_x)
    E = abstraction.expect(V_eff, v_phi_live)                              # (L, n_x, n_u, n_w)
    if tail:
        E += tail
    inner = E.min(axis=3) if satisfaction else E.max(axis=3)
    best = inner.max(axis=2) if satisfaction else inner.min(axis=2)
    out = V.copy()
    out[live_idx] = np.clip(np.nextafter(best + offset, -np.inf if down else np.inf), 0.0, 1.0)
    return out


def interval_iteration(abstraction: Abstraction, spec: Spec, epsilon: float, delta: float, *,
                       threshold: float = SpecSchema.convergence, max_steps: int = SpecSchema.max_horizon
                       ) -> IntervalIteration:
    """Iterate the sound operator from below (V_0 = 1_F) and from above (1 on live states).

    Stops when the lower iterate moves by at most ``threshold`` (max norm) or after ``max_steps``.

    Raises
    ------
    ConfigError
        For violation with δ > 0 (``relation.delta``): see the module docstring.
    """
    satisfaction = spec.problem == "satisfaction"
    if not satisfaction and delta > 0:
        raise ConfigError(f"an unbounded worst-case violation with δ = {delta} cannot be certified: the sound "
                          "operator adds δ at every step, so the bound from above tends to 1",
                          key="relation.delta", fix="use δ = 0 (P = I, R̂ = R) or a finite spec.horizon")
    t0 = time.perf_counter()
    dfa = spec.dfa
    nbh = spec.neighbourhood(abstraction.game.output(abstraction.centers), epsilon)
    accepting = dfa.accepting_mask()
    live = dfa.can_reach_accepting() & ~accepting
    live_idx = np.flatnonzero(live)
    nbh_live = nbh[:, live_idx, :]
    fail = 0.0 if satisfaction else 1.0
    tail = 0.0 if satisfaction else float(abstraction.dropped_mass_bound)
    rounding = float(abstraction.rounding_bound)
    # the lower sequence charges δ and the rounding of Σ V T̂ exactly as synthesize's sound operator;
    # the upper one (an over-approximation, for the gap) charges δ and adds the rounding
    charge = float(np.nextafter(float(delta) + rounding, np.inf))
    lo_offset = -charge if satisfaction else charge
    hi_offset = float(np.nextafter((-float(delta) if satisfaction else float(delta)) + rounding, np.inf))
    v_phi_live = np.full(live_idx.size, fail)
    n_x = abstraction.grid.size
    lower = np.repeat(accepting[:, None].astype(float), n_x, axis=1)
    upper = lower.copy()
    upper[live_idx] = 1.0
    change, steps = math.inf, 0
    while steps < max_steps and change > threshold and live_idx.size:
        new_lower = _step(abstraction, lower, nbh_live, live_idx, satisfaction, lo_offset, tail, v_phi_live,
                          down=satisfaction)
        upper = _step(abstraction, upper, nbh_live, live_idx, satisfaction, hi_offset, tail, v_phi_live, down=False)
        change = float(np.max(np.abs(new_lower - lower)))
        lower = new_lower
        steps += 1
    if not live_idx.size:
        change = 0.0
    gap = float(np.max(upper - lower)) if live_idx.size else 0.0
    return IntervalIteration(lower=lower, upper=upper, steps=steps, last_change=change, gap=gap,
                             converged=change <= threshold, seconds=time.perf_counter() - t0)


def unbounded_settings(spec: SpecSchema) -> tuple[float, int]:
    """``spec.convergence`` and ``spec.max_horizon``, checked."""
    threshold = float(spec.convergence)
    max_steps = int(spec.max_horizon)
    if not 0 < threshold < 1:
        raise ConfigError(f"spec.convergence = {threshold} is not in (0, 1)", key="spec.convergence",
                          fix="use a threshold such as 1e-6")
    if max_steps < 1:
        raise ConfigError(f"spec.max_horizon = {max_steps} is not a positive integer", key="spec.max_horizon")
    return threshold, max_steps


def resolve_horizon(cfg: RunConfig | Mapping) -> tuple[RunConfig, dict[str, Any] | None]:
    """Replace ``spec.horizon: inf`` by the horizon at which the lower iterate converged.

    Returns the run to do (a copy with ``spec.horizon = m``) and the ``unbounded`` record of
    ``results.json``: ``steps`` (m), ``threshold``, ``last_change``, ``converged``, ``gap_max``
    (max over cells of U_m − L_m), ``gap_at_x0`` (at x̂0's cell, when x̂0 is known before the
    synthesis: P = I or ``initial.x0_hat`` given), ``lower_at_x0``, ``upper_at_x0``, ``seconds``; the
    DFA state of those three is q̄0 = τ(q0, L(h(x0))) with the letter decided exactly
    (:func:`repro.framework.stages.initial_dfa_state`).  A run with a finite horizon is returned unchanged with None.
    """
    from repro.framework.stages import build_setup, initial_dfa_state, label_epsilon

    run = run_config(cfg)
    if not is_unbounded(run.spec.horizon):
        return run, None
    threshold, max_steps = unbounded_settings(run.spec)
    if str(run.spec.problem) != "satisfaction":
        delta = float(run.relation.delta or 0.0)
        raise ConfigError("spec.horizon: inf is supported for problem: satisfaction only"
                          + (f" (and violation with δ = {delta} > 0 can never be certified)" if delta > 0 else
                             "; the violation bound needs the iteration from above and a stationary policy, "
                             "which the controller does not play yet"),
                          key="spec.horizon", fix="use a finite horizon for safety properties")
    setup = build_setup(run.with_groups(spec={"horizon": 1}))
    it = interval_iteration(setup.abstraction, setup.spec, label_epsilon(setup.relation), setup.relation.delta,
                            threshold=threshold, max_steps=max_steps)
    record: dict[str, Any] = {"steps": it.steps, "threshold": threshold, "max_horizon": max_steps,
                              "last_change": it.last_change, "converged": it.converged,
                              "gap_max": it.gap, "seconds": round(it.seconds, 4),
                              "gap_at_x0": None, "lower_at_x0": None, "upper_at_x0": None}
    x0, x0_hat = run.initial.x0, run.initial.x0_hat
    point = x0_hat if x0_hat is not None else (x0 if setup.reduction.is_identity else None)
    if point is not None:
        cell = int(setup.abstraction.grid.locate(np.asarray(point, float)[None, :])[0])
        if cell >= 0:
            q = initial_dfa_state(np.asarray(x0, float), setup.game, setup.spec)    # L(h(x0)) decided exactly
            record.update(lower_at_x0=float(it.lower[q, cell]), upper_at_x0=float(it.upper[q, cell]),
                          gap_at_x0=float(it.upper[q, cell] - it.lower[q, cell]))
    record["_lower"] = it.lower          # for the consistency check of the run; not written
    return run.with_groups(spec={"horizon": max(1, it.steps)}), record


def check_against(record: dict[str, Any], V: np.ndarray) -> dict[str, Any]:
    """Drop the stored lower iterate from ``record`` and add ``max_diff_synthesize`` = max |L_m − V|."""
    lower = record.pop("_lower", None)
    if lower is not None and np.shape(lower) == np.shape(V):
        record["max_diff_synthesize"] = float(np.max(np.abs(lower - V)))
    return record


def summary_line(record: Mapping[str, Any]) -> str:
    """One line for the run summary."""
    at = "" if record.get("gap_at_x0") is None else (
        f", at x̂0 [{record['lower_at_x0']:.6f}, {record['upper_at_x0']:.6f}] (gap {record['gap_at_x0']:.3g})")
    return (f"unbounded horizon: stopped after {record['steps']} steps (last change {record['last_change']:.3g}, "
            f"threshold {record['threshold']:.3g}, {'converged' if record['converged'] else 'NOT converged'}); "
            f"interval iteration gap max {record['gap_max']:.3g}{at}")
