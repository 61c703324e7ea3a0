# Section 4.3 (running example continued): P and the imposed reduced matrices.
# Ĉ_r = CP and F̂_r = FP, G, Q, S are computed from (4.4)-(4.8); R̂_r from (4.17) once M is known.
defaults:
  - base_reduction
  - _self_

P: [[0.6199], [0.4443], [0.6219]]
A_r: [[0.55]]
E_r: [[0.32]]
B_r: [[1.0]]
D_r: [[1.0]]
U_r: {lo: [-1.5], hi: [1.5]}
W_r: {lo: [-0.5], hi: [0.5]}
