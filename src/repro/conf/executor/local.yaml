# Monte Carlo chunks on this machine through joblib's loky process pool.
backend: loky
n_jobs: -1
