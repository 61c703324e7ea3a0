# P = I, but the abstraction is far noisier than the system: R̂_r = 1 ≠ R = 0.01.
defaults:
  - base_reduction
  - _self_

P: [[1.0]]
R_r: [[1.0]]
