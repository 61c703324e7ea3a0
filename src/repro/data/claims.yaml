# The paper's claims that the framework reproduces, as data.
#   experiment: the run that produces the value
#   path:       dotted key into that run's results.json  — or —
#   csv/row/column: a cell of a CSV the run writes (row: {column: value} selects the row)
#   paper:      the value the paper prints (a fraction for probabilities)
#   unit:       "%": shown in the report as a percentage (values and tolerance ×100; the check reads fractions)
#   check:      approx (|x − paper| ≤ tolerance), at_least (x ≥ paper − tolerance),
#               at_most (x ≤ paper + tolerance), rel (|x/paper − 1| ≤ tolerance),
#               digits (x rounded to `digits` significant digits prints as the paper does)
#   note:       what is known about a disagreement (shown in the report)
claims:
  # ---- Table 2: construction of the abstractions ------------------------------------------
  - {id: T2.psi.states,  table: Table 2, what: "|X̂| for ψ", experiment: running_example_psi, path: sizes.states, paper: 101, check: approx, tolerance: 0}
  - {id: T2.psi1.states, table: Table 2, what: "|X̂| for ψ1", experiment: quadrotor_psi1, path: sizes.states, paper: 3501, check: approx, tolerance: 0}
  - {id: T2.psi2.states, table: Table 2, what: "|X̂| for ψ2", experiment: quadrotor_psi2, path: sizes.states, paper: 7501, check: approx, tolerance: 0}
  - {id: T2.psi3.states, table: Table 2, what: "|X̂| for ψ3", experiment: quadrotor_psi3, path: sizes.states, paper: 4401, check: approx, tolerance: 0}
  - {id: T2.psi.kernel,  table: Table 2, what: "dense kernel memory ψ (GB)", experiment: running_example_psi, path: memory_gib.dense_kernel, paper: 1.9e-2, check: rel, tolerance: 0.03}
  - {id: T2.psi1.kernel, table: Table 2, what: "dense kernel memory ψ1 (GB)", experiment: quadrotor_psi1, path: memory_gib.dense_kernel, paper: 7.13, check: approx, tolerance: 0.01,
     note: "3501² · 13 · 12 · 4 B = 7.123 GiB; the paper prints 7.13 (ψ2 and ψ3 agree to the printed digits)."}
  - {id: T2.psi2.kernel, table: Table 2, what: "dense kernel memory ψ2 (GB)", experiment: quadrotor_psi2, path: memory_gib.dense_kernel, paper: 32.70, check: approx, tolerance: 0.005}
  - {id: T2.psi3.kernel, table: Table 2, what: "dense kernel memory ψ3 (GB)", experiment: quadrotor_psi3, path: memory_gib.dense_kernel, paper: 11.26, check: approx, tolerance: 0.005}
  - {id: T2.psi.policy,  table: Table 2, what: "policy memory ψ (GB)", experiment: running_example_psi, path: memory_gib.policy, paper: 3.01e-5, check: rel, tolerance: 0.005}
  - {id: T2.psi1.policy, table: Table 2, what: "policy memory ψ1 (GB)", experiment: quadrotor_psi1, path: memory_gib.policy, paper: 3.13e-2, check: rel, tolerance: 0.005}
  - {id: T2.psi2.policy, table: Table 2, what: "policy memory ψ2 (GB)", experiment: quadrotor_psi2, path: memory_gib.policy, paper: 8.38e-3, check: rel, tolerance: 0.005}
  - {id: T2.psi3.policy, table: Table 2, what: "policy memory ψ3 (GB)", experiment: quadrotor_psi3, path: memory_gib.policy, paper: 3.93e-3, check: rel, tolerance: 0.005}
  - {id: S61.unreduced,  table: Section 6.1, what: "kernel memory without reduction (GB)", experiment: running_example_psi, path: memory_gib.dense_kernel_unreduced, paper: 4.65e9, check: rel, tolerance: 0.005}
  # ---- Table 4: formal guarantees and simulation -------------------------------------------
  - {id: T4.psi.Pf,  table: Table 4, what: "P_f for ψ (%)", experiment: running_example_psi, unit: "%", path: guarantee, paper: 0.9990, check: at_least, tolerance: 0.001,
     note: "The paper prints 1 − δ. Its own worst-case-violation operator adds δ at each of the H = 20 steps and gives P_f ≥ 98.019 % = (1 − δ)^20, but it needs Assumption 5.2, which fails for δ > 0 (experiment counterexample_assumption_5_2). The sound operator min(1, ΣVT̂ + δ) certifies P_f ≥ 98.000 % = 1 − 20δ. With Algorithm 1 and δ = 1e-9 the guarantee is 99.999998 % (README)."}
  - {id: T4.psi.Pf_paper_operator, table: Table 4, what: "P_f for ψ, paper's operator (5.17) (%)", experiment: running_example_psi, unit: "%", path: guarantee_paper_operator, paper: 0.9990, check: at_least, tolerance: 0.001,
     note: "Not a guarantee: the paper's (1 − δ) operator is valid only under Assumption 5.2. It gives (1 − δ)^20 = 98.019 %, not the printed 1 − δ."}
  - {id: T4.psi1.Pf, table: Table 4, what: "P_f for ψ1 (%)", experiment: quadrotor_psi1, unit: "%", path: guarantee, paper: 0.9926, check: approx, tolerance: 0.001}
  - {id: T4.psi2.Pf, table: Table 4, what: "P_f for ψ2 (%)", experiment: quadrotor_psi2, unit: "%", path: guarantee, paper: 0.9477, check: approx, tolerance: 0.001}
  - {id: T4.psi3.Pf, table: Table 4, what: "P_f for ψ3 (%)", experiment: quadrotor_psi3, unit: "%", path: guarantee, paper: 0.9875, check: approx, tolerance: 0.001}
  - {id: T4.psi.Pe,  table: Table 4, what: "P_e for ψ (%)", experiment: running_example_psi, unit: "%", path: empirical.p, paper: 1.0, check: approx, tolerance: 0.0}
  - {id: T4.psi1.Pe, table: Table 4, what: "P_e for ψ1 (%)", experiment: quadrotor_psi1, unit: "%", path: empirical.p, paper: 1.0, check: approx, tolerance: 0.0}
  - {id: T4.psi2.Pe, table: Table 4, what: "P_e for ψ2 (%)", experiment: quadrotor_psi2, unit: "%", path: empirical.p, paper: 1.0, check: approx, tolerance: 0.0}
  - {id: T4.psi3.Pe, table: Table 4, what: "P_e for ψ3 (%)", experiment: quadrotor_psi3, unit: "%", path: empirical.p, paper: 1.0, check: approx, tolerance: 0.0}
  # ---- Table 5 and Section 6.3: grid-based error bounds ------------------------------------
  - {id: S63.psi1.e, table: Section 6.3, what: "e for ψ1", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi1}, column: e, paper: 3.586e4, check: digits, digits: 4}
  - {id: S63.psi2.e, table: Section 6.3, what: "e for ψ2", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi2}, column: e, paper: 4.356e3, check: digits, digits: 4,
     note: "e(ψ2) = 4355.47 rounds to 4.355e3; see T5.psi2.eta1 for why the printed ψ2 row is inconsistent with the paper's ψ1 and ψ3 rows."}
  - {id: S63.psi3.e, table: Section 6.3, what: "e for ψ3", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi3}, column: e, paper: 1.345e3, check: digits, digits: 4}
  - {id: T5.psi1.eta1, table: Table 5, what: "required η1 ψ1 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi1}, column: eta_required_1, scale: 1.0e6, paper: 0.492, check: approx, tolerance: 0.0005}
  - {id: T5.psi1.eta2, table: Table 5, what: "required η2 ψ1 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi1}, column: eta_required_2, scale: 1.0e6, paper: 0.644, check: approx, tolerance: 0.0005}
  - {id: T5.psi2.eta1, table: Table 5, what: "required η1 ψ2 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi2}, column: eta_required_1, scale: 1.0e6, paper: 4.132, check: approx, tolerance: 0.0005,
     note: "η1 depends only on N, σ and L1, so η1(ψ2) = 8.4 η1(ψ1) = (8.4/26.25) η1(ψ3) exactly; the paper's own ψ3 digits pin it to [4.13264, 4.13296], which rounds to 4.133. The printed ψ2 row is off by about 7e-5 relative (also e = 4355.5 → 4.355e3 printed 4.356e3)."}
  - {id: T5.psi2.eta2, table: Table 5, what: "required η2 ψ2 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi2}, column: eta_required_2, scale: 1.0e6, paper: 5.166, check: approx, tolerance: 0.0005}
  - {id: T5.psi3.eta1, table: Table 5, what: "required η1 ψ3 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi3}, column: eta_required_1, scale: 1.0e6, paper: 12.915, check: approx, tolerance: 0.0005}
  - {id: T5.psi3.eta2, table: Table 5, what: "required η2 ψ3 (1e-6)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi3}, column: eta_required_2, scale: 1.0e6, paper: 17.512, check: approx, tolerance: 0.0005}
  - {id: T5.psi1.mem, table: Table 5, what: "required memory ψ1 (GB)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi1}, column: memory_gib_required, paper: 2.184e19, check: digits, digits: 4}
  - {id: T5.psi2.mem, table: Table 5, what: "required memory ψ2 (GB)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi2}, column: memory_gib_required, paper: 2.207e16, check: digits, digits: 4}
  - {id: T5.psi3.mem, table: Table 5, what: "required memory ψ3 (GB)", experiment: compare_grid_bound, csv: comparison.csv, row: {property: psi3}, column: memory_gib_required, paper: 6.768e13, check: digits, digits: 4}
  # ---- Figure 9: our operator is less conservative than Haesaert's -------------------------
  - {id: F9.gap, table: Figure 9, what: "min over x̃ of (ours − Haesaert)", experiment: compare_haesaert, csv: comparison.csv, reduce: min_gap, paper: 0.0, check: at_least, tolerance: 0.0}
