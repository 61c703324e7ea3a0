# Monte Carlo chunks on this machine through joblib's loky process pool.
defaults:
  - base_executor
  - _self_
