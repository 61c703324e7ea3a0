"""Repairing a relation printed to a few digits: the smallest change that verifies."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from repro.relation.exact import ceil_bits
from repro.relation.linalg import _sym
from repro.relation.record import Relation

#: The repair scan of :func:`repair_relation` (sizes of change t, 100 per decade).
REPAIR_GRID = np.concatenate([[0.0], np.geomspace(1e-8, 1e-1, 701)])
#: Largest changes of M, the size of printing precision: M·(1 + t) with t ≤ 1e-2, M + t·I with
#: t ≤ 0.1·max|M_ij|.  ε is raised as far as needed (to the smallest ε the candidate supports):
#: the relation's M, K, L then hold for this grid and these inputs with that ε.
REPAIR_MAX_SCALE, REPAIR_MAX_SHIFT = 1e-2, 0.1
#: Relative margin by which ε is raised above the smallest ε a candidate supports: it covers the
#: certified κ of the exact verifier (≤ 2⁻³¹ above the float one) with room to spare.
REPAIR_EPS_MARGIN = 1e-8


def repair_relation(relation: Relation, verify, *, grid: np.ndarray = REPAIR_GRID
                    ) -> tuple[Relation, dict[str, Any]]:
    """The smallest change that makes a relation printed to a few digits verify at zero tolerance.

    Candidates, in order of the size of the change t (scanned, not bisected: validity
    is not monotone in t): M·(1 + t) when the printed M is positive definite, M + t·I
    when it is not (t > −λ_min(M)); for each, the printed ε, else the smallest ε the
    candidate supports (``epsilon_min`` of the verifier, times 1 + 1e-8, rounded up to 32
    significant bits) when that is larger.  ε is never lowered; raising it is reported (``epsilon_printed`` → ``epsilon``).
    M is changed only by the size of printing precision (:data:`REPAIR_MAX_SCALE`,
    :data:`REPAIR_MAX_SHIFT` relative to max|M_ij|): an M that needs more is not a
    rounding of a valid one.

    Parameters
    ----------
    relation
        The printed relation.
    verify
        ``verify(relation) -> dict`` (:func:`verify_relation` with the run's arrays).

    Returns
    -------
    (Relation, dict)
        The repaired (or, if nothing verifies, the printed) relation with its
        ``verification``, and the record ``{printed_valid, printed_failed, printed_margins,
        epsilon_printed, epsilon, M_scale, M_shift, repaired}``.
    """
    M0 = np.asarray(relation.M, float)
    eps0 = float(relation.epsilon)
    printed = verify(relation)
    record: dict[str, Any] = {"printed_valid": bool(printed["valid"]), "printed_failed": list(printed["failed"]),
                              "printed_margins": {k: float(v) for k, v in printed["margins"].items()},
                              "epsilon_printed": eps0, "epsilon": eps0, "M_scale": 1.0, "M_shift": 0.0,
                              "repaired": False}
    if printed["valid"]:
        return replace(relation, verification=printed), record
    lam = float(np.linalg.eigvalsh(_sym(M0))[0])
    shift = not lam > 0
    unit = float(np.max(np.abs(M0))) if shift else 1.0
    limit = REPAIR_MAX_SHIFT if shift else REPAIR_MAX_SCALE
    closest: dict[str, Any] | None = None     # the candidate that fails the fewest conditions
    for t_rel in grid[grid <= limit]:
        t = t_rel * unit
        if shift and not t > -lam:
            continue
        M_t = M0 + t * np.eye(M0.shape[0]) if shift else M0 * (1.0 + t)
        cand = replace(relation, M=M_t)
        ver = verify(cand)
        if not ver["valid"]:
            need = ver.get("epsilon_min")
            if need is not None and np.isfinite(need) and need * (1 + REPAIR_EPS_MARGIN) > eps0:
                # rounded up to 32 significant bits: the same ε on every machine
                cand = replace(cand, epsilon=ceil_bits(float(need * (1 + REPAIR_EPS_MARGIN))))
                ver = verify(cand)
            if not ver["valid"]:
                if closest is None or len(ver["failed"]) < len(closest["failed"]):
                    closest = {"failed": list(ver["failed"]), "epsilon": float(cand.epsilon), "t": float(t),
                               "margins": {k: float(ver["margins"][k]) for k in ver["failed"]}}
                continue
        record.update(epsilon=float(cand.epsilon), M_scale=1.0 if shift else float(1.0 + t),
                      M_shift=float(t) if shift else 0.0, repaired=True)
        return replace(cand, verification=ver), record
    record["closest_attempt"] = closest
    return replace(relation, verification=printed), record
