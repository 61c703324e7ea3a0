# Monte Carlo validation of the refined controller (Section 6, Table 4). The defaults (10⁵ runs, the
# uniform adversary, seed 0, blocks of 1000 realisations, 100 kept samples, ...) are the schema's:
# repro.base.schemas.ValidationSchema. Adversaries: uniform | lo | hi | extremes | worst_case | greedy.
defaults:
  - base_validation
  - _self_

chunk_size: 10000   # realisations per task (whole stream blocks); it does not change the results
