# The Bellman operator of Section 5; the problem kind (satisfaction/violation) comes from the spec.
# operator: sound (max(0, ΣVT̂ − δ) / min(1, ΣVT̂ + δ): a bound under Theorem 4.5 alone) or paper
# ((1 − δ)ΣVT̂ (+ δ), eqs. (5.9)/(5.17): valid under Assumption 5.2 only); identical when δ = 0.
defaults:
  - base_synthesis
  - _self_
