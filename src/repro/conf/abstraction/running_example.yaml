# Table 2, ψ: the reduced (1-D) running example: X_rs = [-12,12], cells 0.24; Û step 0.06 on [-1.5,1.5]; Ŵ step 0.1 on [-0.5,0.5].
defaults:
  - base_abstraction
  - _self_

region: {lo: [-12.0], hi: [12.0]}
eta: [0.24]
u: {lo: [-1.5], hi: [1.5], eta: [0.06]}
w: {lo: [-0.5], hi: [0.5], eta: [0.1]}
