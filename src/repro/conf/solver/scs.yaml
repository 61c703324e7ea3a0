# SDP solver of Algorithm 1: SCS (first order; 30-100x slower here, same relations).
defaults:
  - base_solver
  - _self_

name: SCS
