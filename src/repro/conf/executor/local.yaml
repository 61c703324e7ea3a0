# Monte Carlo chunks on this machine: threads of this process by default (the compiled kernel
# releases the GIL), or joblib's loky process pool with backend: loky.
defaults:
  - base_executor
  - _self_
