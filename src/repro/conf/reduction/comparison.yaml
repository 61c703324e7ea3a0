# Section 6.4: P and the imposed reduced matrices (no adversary).
defaults:
  - base_reduction
  - _self_

P: [[0.5], [0.4], [0.5]]
A_r: [[0.62]]
B_r: [[1.0]]
U_r: {lo: [-3.0], hi: [3.0]}
W_r: {lo: [0.0], hi: [0.0]}
