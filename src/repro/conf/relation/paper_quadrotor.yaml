# The relation the paper publishes for the quadrotor (Section 6.2), as printed.
source: paper_quadrotor
M: [[1.7699, 0.5494], [0.5494, 0.3920]]
K: [[-0.4294, -0.2773]]
L: null
epsilon: 0.2911
delta: 0.0
kappa: null
R_tilde: [[1.0]]
u_prime: {lo: [-0.12], hi: [0.12]}
M_tilde: 1.0
eps_tilde: null        # null: the covering radius of Ŵ in W (R_w exact); the paper uses 0.05
allow_unverified: false   # true: run on with a relation that does not verify (value_unverified, no guarantee)
