# The relation the paper publishes for the comparison system (Section 6.4), as printed (4 digits).
# Linear game: no L. No adversary, so M_tilde / eps_tilde play no role (D = 0).
defaults:
  - base_relation
  - _self_

source: paper_comparison
M: [[0.0107, 0.0106, 0.0108],
    [0.0106, 0.0105, 0.0106],
    [0.0108, 0.0106, 0.0108]]
K: [[-0.3225, -0.1899, -0.3033],
    [0.2199, 0.2355, 0.2094],
    [-0.0441, -0.1894, -0.0532]]
epsilon: 0.2466
R_tilde: [[0.0369], [0.0172], [0.0340]]
R_r: [[0.9939]]
