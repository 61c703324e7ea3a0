# SDP solver of Algorithm 1 (Corollary 4.6): Clarabel, the default (interior point, accurate).
defaults:
  - base_solver
  - _self_
