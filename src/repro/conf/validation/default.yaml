# Monte Carlo validation of the refined controller (Section 6, Table 4).
enabled: true
n_runs: 100000
# uniform | lo | hi | extremes | worst_case | greedy (see repro.validation)
adversary: uniform
seed: 0
# realisations per task (rounded up to whole stream blocks); null = about 4 tasks per worker
chunk_size: 10000
# realisations per random stream block: fixes the streams (chunk_size does not)
block_size: 1000
# sample trajectories kept for the plots
n_samples: 100
# length of the single-trajectory run that times one control step
latency_steps: 1000
