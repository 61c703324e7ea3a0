# The smallest game on which the paper's (1 − δ) operator is not a bound (issue 10, shared in
# reports/paper_reproduction.md): x⁺ = u + 0.01 ς, y = x, U = [−1, 1], no adversary.
defaults:
  - base_model
  - _self_

name: counterexample
A: [[0.0]]
B: [[1.0]]
C: [[1.0]]
D: [[0.0]]
E: null
F: null
R: [[0.01]]
nonlinearity: zero
U: {lo: [-1.0], hi: [1.0]}
W: {lo: [0.0], hi: [0.0]}
