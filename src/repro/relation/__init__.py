"""The (ε,δ)-approximate probabilistic relation of Section 4 (eq. (4.9)).

    R = {(x, x̂) : (x − P x̂)ᵀ M (x − P x̂) ≤ ε²}

A :class:`Relation` carries everything the synthesis and the controller need:
M, the interface gains K and L, ε, δ, κ, R̃ and the restricted input set Û′.

The package establishes and checks relations:

* :func:`gamma_terms` — γ0…γ4 of Definition 4.2, exactly (closed forms and
  maxima over finite sets / box vertices);
* :func:`input_constraint_alphas` — the polytope (4.19)-(4.21) of Theorem 4.5;
* :class:`RelationSDP` — the log-det SDP of Corollary 4.6 (cvxpy, Clarabel or SCS);
* :func:`find_relation` — Algorithm 1 with a κ grid and a bisection on ε,
  returning a strictly valid, verified relation;
* :func:`verify_relation` — an independent check of Theorems 4.3 and 4.5 whose accept/reject
  decision is exact (rational and ball arithmetic, :mod:`repro.relation.exact`);
* :func:`check_stabilisable` — Corollary 4.4 (PBH test);
* published relations are read from config by :func:`repro.framework.build.relation_from_config`.

Why the search is a bisection on ε for each κ, and how each SDP solution becomes the
smallest ε it supports: see the notes of :mod:`repro.relation.search`.
"""

from __future__ import annotations

from repro.relation.constraints import (
                          box_halfspaces,
                          constraint_polytope,
                          input_constraint_alphas,
                          input_feasible_epsilon,
                          interface_offsets,
                          remove_redundant,
)
from repro.relation.gamma import cell_vertices, closed_loop, gamma_terms, is_nonlinear, slope_values
from repro.relation.noise import CHI2_READINGS, chi2_radius, covering_radius, effective_eps_tilde
from repro.relation.record import Relation, check_relation_numbers
from repro.relation.repair import REPAIR_GRID, repair_relation
from repro.relation.sdp import SDP_STATUSES, RelationSDP, SDPResult, check_stabilisable, is_stabilisable
from repro.relation.search import SAFETY, certify, contraction_kappas, default_kappa_grid, epsilon_grid, find_relation
from repro.relation.verify import reduction_residuals, verify_relation

__all__ = ["CHI2_READINGS", "REPAIR_GRID", "SAFETY", "SDP_STATUSES", "Relation", "RelationSDP", "SDPResult",
           "box_halfspaces", "cell_vertices", "certify", "check_relation_numbers", "check_stabilisable",
           "chi2_radius", "closed_loop", "constraint_polytope", "contraction_kappas", "covering_radius",
           "default_kappa_grid", "effective_eps_tilde", "epsilon_grid", "find_relation", "gamma_terms", "input_constraint_alphas",
           "input_feasible_epsilon", "interface_offsets", "is_nonlinear", "is_stabilisable",
           "reduction_residuals", "remove_redundant", "repair_relation", "slope_values", "verify_relation"]
