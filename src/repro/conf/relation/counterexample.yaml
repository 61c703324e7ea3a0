# M = 1, K = 0, R̃ = 1, δ = 0.3; ε = c·|R − R̂_r| + η/2 with c = √χ²⁻¹₁(0.7) = 1.036433: γ̃ = 1.0760691
# (κ_min = 0), so this ε verifies at zero tolerance. Per step the relation holds with probability 0.7
# over ς — unconditionally; conditioned on x̂′ (Assumption 5.2) it is 0 for the cells reached by |ς| > c.
defaults:
  - base_relation
  - _self_

source: counterexample
M: [[1.0]]
K: [[0.0]]
epsilon: 1.0760691
delta: 0.3
R_tilde: [[1.0]]
R_r: [[1.0]]
