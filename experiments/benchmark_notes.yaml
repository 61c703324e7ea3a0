# Measured notes on our rows of reports/benchmarks.md: why a row falls short, what closes the gap, and what it
# costs.  Each note carries the command that measured it (`measured_by`); a note on a (benchmark, variant) this
# suite does not run becomes a row "not run".  Read by repro.report.benchmarks.load_notes.
notes:
  - benchmark: bas4d
    variant: arch19_std
    note: >-
      The gap to SReachTools' 0.99784 is the ε-shrinkage of the safe box.  On the 50 × 50 × 10 × 10 grid with Û′
      in steps of 0.5 (ε = 0.1038) the certified bound is 0.9332 at x0 and 0.9831 over the cells; the same
      abstraction and policy search with the labels shrunk by ε/2 would give 0.9777 / 0.9956, by 0 (no
      shrinkage) 0.9969 / 0.9995, so the shrinkage costs 0.064 at x0 and 0.016 over the cells.  A finer grid closes
      it only slowly: zones at 80 × 80 cells give ε = 0.0822, 0.9507 / 0.9888 (640 001 states, 104 s, the run's
      own estimate 10.1 GiB); Û′ in steps of 0.25 gives ε = 0.1036, 0.9400 / 0.9850 (17.8 s), which this suite
      uses; a narrower Û′ [16.75, 20.25] lowers it (0.9306); walls at 20 × 20 cells (10⁶ states × 11 inputs) are
      refused by the memory guard (12.5 GiB).  Reaching 0.9978 over the cells needs ε ≈ 0.04, i.e. γ3 (the cells'
      share) about 2.6× smaller on every axis: ~45× the cells.
    measured_by: >-
      python benchmarks/bench_benchmark_gaps.py bas4d_arch19 --variant "abstraction.eta=[0.0125,0.0125,0.4,0.3]"
      --variant "abstraction.u.eta=[0.25]" --variant "abstraction.u={lo:[16.75],hi:[20.25],eta:[0.5]}"
      --variant "abstraction.eta=[0.02,0.02,0.2,0.15]" (this machine, before the suite switched to u.eta 0.25)
  - benchmark: bas4d
    variant: impact_var
    note: >-
      Bound 0: IMPaCT's box constrains all four coordinates (C = I, so M ⪰ I) and ε = 3.34 exceeds every
      half-width of [19, 21]² × [30, 36]² (1, 1, 3, 3), so the shrunk box is empty.  IMPaCT publishes no
      probability for this row, so there is nothing to close against.
    measured_by: python -m repro experiment=benchmarks/bas4d_impact (results.json epsilon)
  - benchmark: bas7d
    variant: sreachtools_mat
    note: >-
      Reduction 7 → 3 (x̂ = zone 1's air, its symmetric wall, x7; Remark 4.1 exact), δ = 1e-9, ε = 0.2688: κ =
      0.9636 leaves 1 − √κ = 0.0184 (the building's thermal modes, eigenvalues 0.946 … 0.984, admit no faster
      contraction), so ε = γ̃/0.0184 with γ̃ = 0.00494 = γ3 0.00450 (the cells) + γ1 0.00031 (the input's share in
      zone 2) + γ2 0.00013 (the noise outside im P).  Certified 0.99997 ≥ SReachTools' 0.9999 at the slice point
      x = (20, …, 20) (x̂0 the related cell at x1 = 20.17), in about 35 s against their 1.33 s; the 6 δ lost over
      the horizon is 6e-9.  Cells of 0.005 on x1 (58 801 states) give ε = 0.3625 and 0.628 at x0: the grid is
      what sets the bound.  IMPaCT's 7-D row is another variant (no input, noise on all 7 axes): 107 163 states,
      91.9 GB and more than 24 h there; 117 601 states and a 2.9 GiB peak here.
    measured_by: >-
      python benchmarks/bench_benchmark_gaps.py bas7d_sreachtools --variant "abstraction.eta=[0.005,0.1,0.1]";
      results.json relation.search.gamma of experiment=benchmarks/bas7d_sreachtools
  - benchmark: integrator_chain
    variant: n3
    note: >-
      No relation for ε ≤ 8 (the target's half-width): C = I, so M ⪰ I and the noise (σ = 0.1) of the directions
      outside im P costs γ2 ≥ √χ²₃⁻¹(1 − δ)·0.1; the input |u| ≤ 1 enters the chain through τ³/6 = 1.7e-4 …
      τ = 0.1, so a contraction fast enough needs a gain the input bound forbids.  The smallest ε any SDP
      solution on a (κ, ε) grid supports is 25.3 reduced to ŝ = 1 and 12.2 to ŝ = 2, while those solutions stay
      input-feasible only up to ε = 0.55.
    measured_by: python benchmarks/bench_benchmark_gaps.py --chain 3
  - benchmark: integrator_chain
    variant: n5
    note: >-
      No relation: the smallest ε an SDP solution supports is 162 (ŝ = 1) and 107 (ŝ = 2), against the target's
      half-width 8 (γ2 = 8.2 and 5.3 alone; see n3 for why).
    measured_by: python benchmarks/bench_benchmark_gaps.py --chain 5
  - benchmark: integrator_chain
    variant: n10
    note: >-
      Not run: Algorithm 1 has no solution on the grid for ŝ = 1, and for ŝ = 2 the smallest ε supported is 1.2e5
      (γ2 = 68); the experiment itself would not get that far, because the specification's letters for a 10-D
      output are the 9¹⁰ elementary boxes of the atoms (repro.spec.automata), beyond memory.
    measured_by: python benchmarks/bench_benchmark_gaps.py --chain 10
  - benchmark: anaesthesia
    variant: fully_automated
    note: >-
      No relation for ε ≤ 2 (25 SDPs).  The slowest mode of A (eigenvalue 0.99898) is almost uncontrollable
      (B3 = 1e-5), so the contraction κ ≥ ρ(A + BK)² stays near 1 for any gain the input bound admits and
      ε = γ̃/(1 − √κ) is large (an inference from the model, not a measured κ).
    measured_by: python -m repro experiment=benchmarks/anaesthesia_fully_automated (the refusal) and the eigenvalues of conf/model/arch_anaesthesia.yaml
