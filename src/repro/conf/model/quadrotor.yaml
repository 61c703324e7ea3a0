# Quadrotor tracking a ground vehicle (Section 6.2, after Kamgarpour et al. 2011):
# Δt = 0.05 s, g = 9.8: A = [[1, Δt], [0, 1]], B = [Δt²g/2; Δt g], D = [Δt²/2; Δt], R = 0.4 Δt I.
defaults:
  - base_model
  - _self_

name: quadrotor
A: [[1.0, 0.05], [0.0, 1.0]]
B: [[0.01225], [0.49]]
C: [[1.0, 0.0]]
D: [[0.00125], [0.05]]
E: null
F: null
R: [[0.02, 0.0], [0.0, 0.02]]
nonlinearity: zero
U: {lo: [-0.25], hi: [0.25]}
W: {lo: [-0.6], hi: [0.6]}
