# Grid [−6, 6] with η = 0.1; Û′ = {0} (the single centre of [−0.05, 0.05]); Ŵ = W = {0}.
defaults:
  - base_abstraction
  - _self_

region: {lo: [-6.0], hi: [6.0]}
eta: [0.1]
u: {lo: [-0.05], hi: [0.05], eta: [0.1]}
