# The zones on the safe box itself (outside it the property is already violated), the walls over ±5σ
# of their noise around the operating point (x3, x4) ≈ (33, 33); 50 × 50 × 10 × 10 cells (ε = 0.104:
# the zones' cells set about half of γ3 = ‖Pβ‖_M, the walls' the other half; 80 × 80 gives ε = 0.082
# and P_f ≥ 95.2 % for 7× the time).
defaults:
  - base_abstraction
  - _self_

region: {lo: [19.5, 19.5, 31.0, 31.5], hi: [20.5, 20.5, 35.0, 34.5]}
eta: [0.02, 0.02, 0.4, 0.3]
u: {lo: [15.75], hi: [21.25], eta: [0.5]}
