# The relation the paper publishes for the quadrotor (Section 6.2), as printed.
defaults:
  - base_relation
  - _self_

source: paper_quadrotor
M: [[1.7699, 0.5494], [0.5494, 0.3920]]
K: [[-0.4294, -0.2773]]
epsilon: 0.2911
R_tilde: [[1.0]]
