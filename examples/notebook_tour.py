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
import repro
from repro.core.models import Box

# %% [markdown]
# ## The game: x⁺ = 0.9 x + u + w + 0.1 ς with an adversary w ∈ [−0.05, 0.05]

# %%
game = repro.Game(A=[[0.9]], B=[[1.0]], C=[[1.0]], D=[[1.0]], E=[0.0], F=[0.0], R=[[0.1]],
                  U=Box([-1.0], [1.0]), W=Box([-0.05], [0.05]), name="tour")

# %% [markdown]
# ## The property: reach [−0.2, 0.2] within 6 steps without leaving [−1.4, 1.4]

# %%
spec = repro.Spec.from_config({
    "name": "reach", "problem": "satisfaction", "horizon": 6, "states": ["q0", "done", "trap"],
    "initial": "q0", "accepting": ["done"],
    "labels": {"lane": ["[-1.4, -0.2)", "(0.2, 1.4]"], "goal": "[-0.2, 0.2]", "out": "else"},
    "transitions": {"q0": {"lane": "q0", "goal": "done", "out": "trap"}, "done": "done", "trap": "trap"}})

# %% [markdown]
# ## The problem in one call: the grids, Û′ (the inputs the controller may use), Ŵ; the abstraction
# ## and the relation (Algorithm 1) are built and verified — exactly — before any heavy work

# %%
problem = repro.Problem(game, spec, grid=dict(region=([-1.5], [1.5]), eta=0.05),
                        inputs=dict(step=0.1, u_prime=([-0.5], [0.5])), disturbances=dict(step=0.05),
                        x0=[1.0], eps_range=(0.01, 0.5))
print(problem.describe())                     # sizes, memory estimate, ε and the relation's margins

# %% [markdown]
# ## Solve, read the certificate, simulate

# %%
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

# %% [markdown]
# ## The same run from the command line
# `problem.to_config(folder)` writes the YAML files (model, spec, abstraction, the relation as found,
# experiment) that give this run: `python -m repro --config-dir <folder> experiment=<name>`.

# %%
import tempfile  # noqa: E402

folder = tempfile.mkdtemp()
print("python -m repro --config-dir", folder, "experiment=" + problem.to_config(folder).stem)
