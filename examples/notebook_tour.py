# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # A tour of `repro` from a notebook
#
# Open this file in Jupyter with jupytext (`jupytext --to notebook examples/notebook_tour.py`) or run
# it as a script. It builds a small game of its own, finds a relation with Algorithm 1, solves the
# robust-satisfaction problem with the sound operator, and checks the certificate by Monte Carlo.

# %%
import numpy as np

import repro
from repro.abstraction import Abstraction, UniformGrid, input_points
from repro.models import Box
from repro.reduction import identity_reduction

# %% [markdown]
# ## The game: x⁺ = 0.9 x + u + w + 0.1 ς with an adversary w ∈ [−0.05, 0.05]

# %%
game = repro.Game(A=[[0.9]], B=[[1.0]], C=[[1.0]], D=[[1.0]], E=[0.0], F=[0.0], R=[[0.1]],
                  U=Box([-1.0], [1.0]), W=Box([-0.05], [0.05]), name="tour")
grid = UniformGrid(Box([-1.5], [1.5]), [0.05])
u_hat = input_points(Box([-0.5], [0.5]), 0.1, "u")          # Û′: the inputs the controller may use
w_hat = input_points(game.W, 0.05, "w")                     # Ŵ
abstraction = Abstraction(game, grid, u_hat, w_hat)

# %% [markdown]
# ## The property: reach [−0.2, 0.2] within 6 steps without leaving [−1.4, 1.4]

# %%
spec = repro.Spec.from_config({
    "name": "reach", "problem": "satisfaction", "horizon": 6, "states": ["q0", "done", "trap"],
    "initial": "q0", "accepting": ["done"],
    "labels": {"lane": ["[-1.4, -0.2)", "(0.2, 1.4]"], "goal": "[-0.2, 0.2]", "out": "else"},
    "transitions": {"q0": {"lane": "q0", "goal": "done", "out": "trap"}, "done": "done", "trap": "trap"}})

# %% [markdown]
# ## The relation (Algorithm 1), verified at zero tolerance

# %%
relation = repro.find_relation(game, identity_reduction(game), eta=grid.eta, delta=0.0, eps_range=[0.01, 0.5],
                               u_prime_points=u_hat, w_hat_points=w_hat, x_hat_points=abstraction.centers,
                               n_kappa=8, n_refine=4)
print("ε =", round(relation.epsilon, 4), "valid:", relation.verification["valid"])

# %% [markdown]
# ## Solve, read the certificate, simulate

# %%
problem = repro.Problem(game=game, spec=spec, abstraction=abstraction, relation=relation, x0=np.array([1.0]))
solution = problem.solve()
guarantee = solution.guarantee_at([1.0])
mc = solution.simulate(x0=[1.0], n_runs=5_000, adversary="worst_case", seed=0, executor="serial")
print(f"P_f ≥ {100 * guarantee:.2f} %;  P_e = {100 * mc.p:.2f} % [{100 * mc.ci_low:.2f}, {100 * mc.ci_high:.2f}]")
assert mc.ci_high >= guarantee, "a Monte Carlo interval below a guarantee is a bug report"

# %%
values = solution.to_xarray()                 # DataArray (q, x1)
values.sel(q="q0").to_series().describe()

# %%
mc.to_pandas().head()                         # per step: first hits, first exits, unrelated pairs
