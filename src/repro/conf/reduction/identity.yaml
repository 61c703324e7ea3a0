# No model-order reduction: P = I, Â_r = A, B̂_r = B, R̂_r = R, G = Q = S = 0.
defaults:
  - base_reduction
  - _self_

P: null
