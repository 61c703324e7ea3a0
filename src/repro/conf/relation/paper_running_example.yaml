# The relation the paper publishes for the running example (Section 4.3), as printed (4 digits).
defaults:
  - base_relation
  - _self_

source: paper_running_example
M: [[0.0132, 0.0082, 0.0146],
    [0.0082, 0.0110, 0.0074],
    [0.0146, 0.0074, 0.0188]]
K: [[-0.1163, -0.0355, -0.0999],
    [-0.0367, -0.0499, -0.0514],
    [0.0222, -0.0215, 0.0125]]
L: [[-0.0450, -0.0824, -0.0200],
    [-0.0682, -0.0761, -0.0573],
    [0.0524, 0.0666, 0.0378]]
epsilon: 0.1509
R_tilde: [[0.0422], [0.0213], [0.0562]]
R_r: [[0.8256]]
