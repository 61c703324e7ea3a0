# The Bellman operator of Section 5; the problem kind (satisfaction/violation) comes from the spec.
store_adversary: true   # keep λ*_k(x̂, q, û) (needed by validation.adversary=worst_case)
save_policy: true       # write policy.npz (ρ_k and λ*_k) in the run directory
