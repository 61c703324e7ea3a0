# A user's own model: a double integrator sampled at Δt = 0.1 s, with a constant adversary
# acceleration w and independent noise on both axes (R diagonal: the abstraction is exact).
name: double_integrator
A: [[1.0, 0.1], [0.0, 1.0]]
B: [[0.005], [0.1]]
C: [[1.0, 0.0]]
D: [[0.0025], [0.05]]
E: null
F: null
R: [[0.02, 0.0], [0.0, 0.03]]
nonlinearity: zero
U: {lo: [-1.0], hi: [1.0]}
W: {lo: [-0.2], hi: [0.2]}
