# Algorithm 1 (repro.relation.find_relation): a relation found by the SDP of Corollary 4.6 and
# verified independently. δ, Û′ (abstraction.u_prime) and the ε range belong to the experiment;
# the other settings are the schema's (repro.base.schemas.RelationSchema: chi2_reading sqrt, κ grid of
# 20 points refined twice by 10, eps_tol 1e-3; R_r: the M-orthogonal projection of eq. (4.17)).
defaults:
  - base_relation
  - _self_

source: sdp
eps_range: [0.01, 1.0]   # searched for the smallest ε (experiments give the paper's range)
