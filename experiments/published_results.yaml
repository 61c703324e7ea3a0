# Published results of the ARCH-COMP stochastic-category benchmarks, one row per (benchmark, variant, tool).
# Every number carries its source: repository@commit file and line, or paper and table. `variant` names the
# model as that tool defines it (see conf/model/arch_*.yaml); rows of different variants are never compared.
# bound_kind: "max over x0" = the tool reports the best bound over a set of initial states; "at x0" = at one state.
# Read by repro.report.benchmarks; a row without `source` is refused.
rows:
  # --- BAS 4-D (CS1) ---------------------------------------------------------------------------------------------
  - benchmark: bas4d
    variant: arch19_std
    tool: SReachTools
    bound: 0.997836616555987
    bound_kind: "max over x0 (x3 = x4 = 20 slice)"
    horizon: 6
    states: null
    time_s: 2.436839
    memory_gib: null
    hardware: "AWS server, GUROBI (CPU not stated)"
    source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 3 (model: code/buildingAutomationSystem4D.m lines 9-46; hardware: README.md lines 12-16)"
    note: "chance-constrained open-loop underapproximation at prob_thresh 0.8"
  - benchmark: bas4d
    variant: impact_var
    tool: IMPaCT
    bound: null
    bound_kind: "not published"
    horizon: 10
    states: 1225
    time_s: 6.891
    memory_gib: 0.0447
    hardware: "2 × AMD EPYC 7702 (64 cores each), 2 TB RAM"
    source: "IMPaCT QEST+FORMATS'24 paper (Kiguli/IMPaCT@d10670a IMPaCT-Paper_QEST+FORMATS_Sep24.pdf) Table 1 row 4D BAS and caption (T̂min 0.89 + T̂max 1.33 + Âmin 0.004 + Âmax 0.007 s abstraction, 4.66 s synthesis for 10 steps; T̂ 48.02 MB); hardware: IMPaCT-Paper_arXiv_21Feb24.pdf Sec. 8"
    note: "no probability published; the infinite horizon took 6.37 h (GLPK) or 3 038 s (sorted); IMPaCT's box [19, 21]² × [30, 36]², η = (0.5, 0.5, 1, 1), u ∈ {17, 18, 19, 20}"
  # --- BAS 7-D (CS2) ---------------------------------------------------------------------------------------------
  - benchmark: bas7d
    variant: sreachtools_mat
    tool: SReachTools
    bound: 0.9999
    bound_kind: "max over x0 (x2..x7 = 20 slice)"
    horizon: 6
    states: null
    time_s: 1.32726
    memory_gib: null
    hardware: "AWS server, GUROBI (CPU not stated)"
    source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 4 (model: data/case2_bas.mat, zero-mean noise, code/buildingAutomationSystem7D.m lines 10-44)"
    note: "0.9999 is SReachTools' cap 1 − 1e-4"
  - benchmark: bas7d
    variant: impact_shifted_no_input
    tool: IMPaCT
    bound: null
    bound_kind: "not published"
    horizon: inf
    states: 107163
    time_s: null
    memory_gib: 85.58
    hardware: "2 × AMD EPYC 7702 (64 cores each), 2 TB RAM"
    source: "IMPaCT QEST+FORMATS'24 paper Table 1 row 7D BAS (T̂min 1.47 h, T̂max 2.03 h, 91.9 GB; synthesis > 24 h); model: arXiv 21Feb24 Sec. 8.4 (x ∈ [-0.5, 0.5]⁷, no input, verification)"
    note: "abstraction 3.5 h, synthesis did not finish in 24 h; 91.9 GB = 85.6 GiB"
  # --- integrator chain (SReachTools, exact-time reach-avoid, H = 5) ----------------------------------------------
  - {benchmark: integrator_chain, variant: n2, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 5.115686, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 8", note: "0.9999 is SReachTools' cap"}
  - {benchmark: integrator_chain, variant: n3, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 6.270253, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 9", note: ""}
  - {benchmark: integrator_chain, variant: n4, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 6.868885, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 11", note: ""}
  - {benchmark: integrator_chain, variant: n5, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 6.947207, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 12", note: ""}
  - {benchmark: integrator_chain, variant: n10, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 16.42669, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 6", note: ""}
  - {benchmark: integrator_chain, variant: n20, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 25.764165, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 7", note: ""}
  - {benchmark: integrator_chain, variant: n40, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 51.236173, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 10", note: ""}
  - {benchmark: integrator_chain, variant: n100, tool: SReachTools, bound: 0.9999, bound_kind: "max over x0 (x3.. = 0 slice)", horizon: 5, states: null, time_s: 228.825224, memory_gib: null, hardware: "AWS server, GUROBI (CPU not stated)", source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 5", note: ""}
  # --- anaesthesia -----------------------------------------------------------------------------------------------
  - benchmark: anaesthesia
    variant: sreachtools_rank1_noise
    tool: SReachTools
    bound: 0.9999
    bound_kind: "max over x0"
    horizon: 10
    states: null
    time_s: 7.867528
    memory_gib: null
    hardware: "AWS server, GUROBI (CPU not stated)"
    source: "sreachtools/ARCH2020@19b4546 code/matfiles/results/table.csv line 2 (model: code/automatedAnesthesiaDelivery3D.m lines 17-44: noise B·w, w ~ N(0, 5))"
    note: "a rank-1 noise covariance: a different variant from the fully automated one we run (variance 1e-3 on every axis)"
  # --- package delivery --------------------------------------------------------------------------------------------
  - benchmark: package_delivery
    variant: syscore
    tool: SySCoRe
    bound: null
    bound_kind: "not published"
    horizon: inf
    states: 160000
    time_s: 10.0
    memory_gib: null
    hardware: "not stated"
    source: "BirgitVanHuijgevoort/SySCoRe-software@1e29eb0 Tutorials/PackageDelivery.m line 8 ('Expected runtime = approx 10 seconds'), lines 107-109 (400 × 400 cells, 3 inputs per axis), line 124 (ε = 0.075), line 133 (threshold 1e-6)"
    note: "the tutorial prints no probability; 'approx 10 s' is its own estimate"
  # --- patrol robot ------------------------------------------------------------------------------------------------
  - benchmark: patrol_robot
    variant: impact_2d_robot
    tool: IMPaCT
    bound: null
    bound_kind: "not published"
    horizon: inf
    states: 1681
    time_s: 21351.3
    memory_gib: 90.52
    hardware: "2 × AMD EPYC 7702 (64 cores each), 2 TB RAM"
    source: "IMPaCT QEST+FORMATS'24 paper Table 1 row '2D Robot R − A, |Ŵ| = 11' (T̂ 227 + 675 s, R̂ 7.46 + 22.0 s, Â 21.2 + 22.6 s, synthesis 5.66 h GLPK; T̂ 97.2 GB); model: arXiv 21Feb24 Sec. 8.1"
    note: "IMPaCT's 2-D robot with a scalar disturbance on both axes: a different variant from ArchCompStochasticModels.jl's"
