# Settings of Algorithm 1 (repro.relation.find_relation). δ and eps_range are per system;
# these defaults are the quadrotor's (δ = 0, [0.05, 0.4]).
delta: 0.0
eps_range: [0.05, 0.4]
eps_tol: 1.0e-3
solver: null            # null: the solver group (solver=clarabel | solver=scs)
chi2_radius: sqrt       # sqrt: c = sqrt(chi2.ppf(1-δ, d)) (correct); literal: c = chi2.ppf(1-δ, d) as printed
M_tilde: 1.0
eps_tilde: null        # null: the covering radius of Ŵ in W (R_w exact); the paper uses 0.05
kappa_grid: null        # null: n_kappa points uniformly inside (0, 1), then n_refine around the best
n_kappa: 20
n_refine: 10
R_r: optimal            # optimal: eq. (4.17) with the found M; reduction: the reduction's R̂_r
u_prime: null           # Û′ as a box {lo, hi}; null keeps all of Û
allow_unverified: false   # true: run on with a relation that does not verify (value_unverified, no guarantee)
