# Section 6.4: the reduced (1-D) comparison system: X_rs = [-15,15], cells 0.15; 48 input cells on [-3,3]; no adversary.
defaults:
  - base_abstraction
  - _self_

region: {lo: [-15.0], hi: [15.0]}
eta: [0.15]
u: {lo: [-3.0], hi: [3.0], eta: [0.125]}
w: null
