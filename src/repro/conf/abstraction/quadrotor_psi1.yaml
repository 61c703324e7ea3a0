# Table 2, ψ1: X_rs = [-0.7,0.7]×[-0.5,0.5], cells (0.02, 0.02); Û step 0.02 on [-0.25,0.25]; Ŵ step 0.1.
defaults:
  - base_abstraction
  - _self_

region: {lo: [-0.7, -0.5], hi: [0.7, 0.5]}
eta: [0.02, 0.02]
u: {lo: [-0.25], hi: [0.25], eta: [0.02]}
w: {lo: [-0.6], hi: [0.6], eta: [0.1]}
