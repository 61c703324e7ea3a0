"""Monte Carlo validation of a refined controller (Section 6, Table 4).

N realisations of the closed loop D ⟷ C̃_ρ over the horizon H, with Player II
playing one of the strategies below.  The property is checked on the concrete
output trace through the DFA: a realisation *hits* when q(k) ∈ F for some
k ≤ H.  P_e is the empirical probability of satisfying the property: the hit
frequency for ``satisfaction`` specs, one minus it for ``violation`` specs,
with a 99 % Clopper–Pearson interval.

Reproducibility
---------------
Realisations are grouped in *stream blocks* of ``block_size`` consecutive
realisations (default 1000).  Block b draws its noise (and Player II's uniform
samples) from ``SeedSequence(seed, spawn_key=(b,))`` — the b-th child of
``SeedSequence(seed).spawn`` — as arrays ``(H, B, d)`` then ``(H, B, p)``.  A
task (chunk) is a run of whole blocks, so the results are bit-identical
whatever the chunk size, the number of workers or the backend (loky, dask);
they change only with ``seed``, ``n_runs`` and ``block_size``.

Player II strategies (``adversary``)
------------------------------------
``uniform``     w(k) i.i.d. uniform in W (the paper's setting);
``lo``, ``hi``  constant w = W.lo, resp. W.hi;
``extremes``    constant extremes, alternating by realisation: even realisations
                play W.lo, odd ones W.hi (the summary also reports each half);
``worst_case``  the abstract λ* table: w(k) = Ŵ[λ*_k(x̂, q, û)] (held while x̂ = φ);
``greedy``      one-step risk maximisation (scalar outputs): among Ŵ and the
                vertices of W, the w maximising P{L(C x(k+1)) leads to a bad DFA
                state | x(k), u(k)} under the Gaussian noise (bad = F for
                violation, states from which F is unreachable for satisfaction);
                ties, e.g. when every risk underflows, go to the w whose predicted
                output is nearest to the bad set.
A game without adversary (W = {0}) ignores the strategy.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.stats import beta

from .controller import RefinedController, BlockSimulator
from .errors import ConfigError, InitialStateError
from .executors import check_executor  # noqa: F401 - the executor group's pre-work check

#: Default number of realisations per stream block.
BLOCK_SIZE = 1000

#: Number of sample trajectories kept for plots.
N_SAMPLES = 100

#: The keys of :meth:`MonteCarloResult.summary` (a public contract: results.json ``empirical``).
SUMMARY_KEYS = ("p", "ci_low", "ci_high", "n_runs", "adversary", "breaches_per_step",
                "input_faults", "step_latency_ms")


def clopper_pearson(k: int, n: int, level: float = 0.99) -> tuple[float, float]:
    """Exact two-sided Clopper–Pearson interval for k successes out of n."""
    if n <= 0:
        return 0.0, 1.0
    alpha = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return lo, hi


def block_streams(seed: int, block: int) -> np.random.Generator:
    """The generator of stream block ``block``: child ``block`` of ``SeedSequence(seed)``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(block),))))


def _run_chunk(sim: BlockSimulator, x0: np.ndarray, cell0: int, blocks: Sequence[int], n_runs: int,
               block_size: int, horizon: int, seed: int, n_keep: int) -> dict[str, Any]:
    """Run the stream blocks ``blocks`` and return their merged statistics."""
    s, m, p, d, qd = sim.dims
    hit, faults, phi = [], [], []
    breach = np.zeros(horizon + 1, np.int64)
    new = np.zeros(horizon, np.int64)
    rel = np.zeros(horizon, np.int64)
    keep: dict[str, list] = {"y": [], "u": [], "cell": [], "q": []}
    t0 = time.perf_counter()
    for b in blocks:
        first = b * block_size
        nb = min(block_size, n_runs - first)
        rng = block_streams(seed, b)
        noise = rng.standard_normal((horizon, nb, d))
        w_unif = rng.random((horizon, nb, p)) if sim.mode == 1 else None
        r = sim.run(x0, cell0, noise, w_unif, first_index=first, n_keep=n_keep)
        hit.append(r.hit_time.astype(np.int32))
        faults.append(r.faults.astype(np.int32))
        phi.append(r.phi_time.astype(np.int32))
        breach += r.breach_count
        new += r.new_breach
        rel += r.related_count
        if r.keep_y.shape[0]:
            keep["y"].append(r.keep_y)
            keep["u"].append(r.keep_u)
            keep["cell"].append(r.keep_cell)
            keep["q"].append(r.keep_q)
    return dict(blocks=list(blocks), hit=np.concatenate(hit), faults=np.concatenate(faults),
                phi=np.concatenate(phi), breach=breach, new=new, rel=rel, keep=keep,
                seconds=time.perf_counter() - t0)


@dataclass
class MonteCarloResult:
    """Outcome of :func:`monte_carlo`.

    Attributes
    ----------
    hit_time
        Per realisation, the first k ≤ H with q(k) ∈ F, or −1 (shape (N,)).
    faults
        Per realisation, the number of steps with u ∉ U.
    phi_time
        Per realisation, the first k with x̂(k) = φ, or −1.
    breach_count
        Per time k, realisations with (x(k), x̂(k)) ∉ R (shape (H+1,)).
    new_breach, related_count
        Per transition k → k+1, realisations that start related and end unrelated / start related.
    samples
        The first ``N_SAMPLES`` trajectories: ``y`` (n, H+1, q), ``u`` (n, H, m), ``cell`` and ``q`` (n, H+1).
    """

    problem: str
    adversary: str
    n_runs: int
    horizon: int
    seed: int
    block_size: int
    epsilon: float
    delta: float
    hit_time: np.ndarray
    faults: np.ndarray
    phi_time: np.ndarray
    breach_count: np.ndarray
    new_breach: np.ndarray
    related_count: np.ndarray
    samples: dict[str, np.ndarray]
    step_latency_ms: float | None = None
    wall_seconds: float = 0.0
    executor: str = "loky"
    n_jobs: int = 1
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def hits(self) -> int:
        """Realisations whose DFA run reached F within H steps."""
        return int(np.count_nonzero(self.hit_time >= 0))

    @property
    def successes(self) -> int:
        """Realisations satisfying the property."""
        return self.hits if self.problem == "satisfaction" else self.n_runs - self.hits

    @property
    def p(self) -> float:
        """P_e, the empirical probability of satisfying the property."""
        return self.successes / self.n_runs

    def interval(self, level: float = 0.99) -> tuple[float, float]:
        """Clopper–Pearson interval of P_e."""
        return clopper_pearson(self.successes, self.n_runs, level)

    @property
    def breaches_per_step(self) -> float:
        """Empirical P{(x', x̂') ∉ R | (x, x̂) ∈ R} per step, to compare with δ.

        Only steps taken while the property is undecided (F not reached yet) count:
        afterwards the controller is idle.  An exit of x̂ to φ is not a breach (the
        operators count φ as failure); ``details()["realisations_reaching_phi"]`` has those.
        """
        n = int(self.related_count.sum())
        return float(self.new_breach.sum()) / n if n else 0.0

    @property
    def breach_fraction(self) -> float:
        """Fraction of all (realisation, time) pairs with (x, x̂) ∉ R."""
        return float(self.breach_count.sum()) / (self.n_runs * (self.horizon + 1))

    @property
    def input_faults(self) -> int:
        """Control steps (over all realisations) whose input left U."""
        return int(self.faults.sum(dtype=np.int64))

    def summary(self) -> dict[str, Any]:
        """``{p, ci_low, ci_high, n_runs, adversary, breaches_per_step, input_faults, step_latency_ms}``."""
        lo, hi = self.interval()
        return {"p": float(self.p), "ci_low": lo, "ci_high": hi, "n_runs": int(self.n_runs),
                "adversary": self.adversary, "breaches_per_step": self.breaches_per_step,
                "input_faults": self.input_faults,
                "step_latency_ms": None if self.step_latency_ms is None else float(self.step_latency_ms)}

    def details(self) -> dict[str, Any]:
        """More than the contract: δ, breach fraction, φ entries, realisations with faults, timing."""
        out = {"delta": self.delta, "epsilon": self.epsilon, "breach_fraction": self.breach_fraction,
               "related_at_start": bool(self.breach_count[0] == 0),
               "realisations_with_faults": int(np.count_nonzero(self.faults)),
               "realisations_reaching_phi": int(np.count_nonzero(self.phi_time >= 0)),
               "seed": self.seed, "block_size": self.block_size, "horizon": self.horizon,
               "wall_seconds": self.wall_seconds, "executor": self.executor, "n_jobs": self.n_jobs,
               **self.meta}
        if self.adversary == "extremes":
            idx = np.arange(self.n_runs)
            for name, sel in (("lo", idx % 2 == 0), ("hi", idx % 2 == 1)):
                n = int(sel.sum())
                h = int(np.count_nonzero(self.hit_time[sel] >= 0))
                k = h if self.problem == "satisfaction" else n - h
                out[f"p_{name}"] = k / n if n else None
        return out


def _chunks(n_blocks: int, blocks_per_chunk: int) -> list[list[int]]:
    return [list(range(i, min(i + blocks_per_chunk, n_blocks)))
            for i in range(0, n_blocks, blocks_per_chunk)]


def _effective_jobs(n_jobs: int | None) -> int:
    cpus = os.cpu_count() or 1
    if n_jobs is None or n_jobs == 0:
        return 1
    return max(1, cpus + 1 + n_jobs) if n_jobs < 0 else int(n_jobs)


def measure_latency(controller: RefinedController, x0, cell0: int, *, steps: int = 1000,
                    seed: int = 0) -> float:
    """Median wall time (ms) of :meth:`RefinedController.step` along one closed-loop trajectory.

    Player II plays w = 0 clipped into W (its centre), the noise is drawn from a
    stream of its own; the first call (compilation) is excluded.
    """
    game = controller.game
    H = min(int(steps), controller.policy.shape[0])
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(2**32 - 1,))))
    w = 0.5 * (game.W.lo + game.W.hi)
    controller.reset(x0, cell0)
    x = np.asarray(x0, float)
    u = controller.step(x)                           # warm-up and k = 0
    lat = []
    for _ in range(1, H):
        x = game.step(x, u, w, rng.standard_normal(game.d))
        u = controller.step(x, w)
        lat.append(controller.latencies[-1])
    return float(np.median(lat) * 1e3) if lat else float(controller.latencies[-1] * 1e3)


def monte_carlo(game, abstraction, spec, relation, synthesis, reduction_like=None, x0=None,
                x0_hat_cell: int | None = None, *, n_runs: int = 100_000, adversary: str = "uniform",
                seed: int = 0, executor: str = "loky", n_jobs: int | None = -1,
                chunk_size: int | None = None, address: str | None = None, client=None,
                block_size: int = BLOCK_SIZE, n_samples: int = N_SAMPLES,
                n_workers: int = 2, latency_steps: int = 1000,
                controller: RefinedController | None = None) -> MonteCarloResult:
    """Estimate the probability that C̃_ρ enforces the property on the concrete game.

    Parameters
    ----------
    game, abstraction, spec, relation, synthesis
        The concrete game, the finite abstraction, the property, the relation and the
        synthesised policy (see :class:`~repro.controller.RefinedController`).
    reduction_like
        Anything with ``P``, ``G``, ``Q`` (a ``Reduction``) or None for P = I.
    x0
        Initial concrete state.
    x0_hat_cell
        Cell of x̂0; default: the cell of (PᵀMP)⁻¹PᵀM x0 (Remark 4.3).
    n_runs, adversary, seed
        Number of realisations, Player II's strategy (module docstring), master seed.
    executor
        ``"loky"`` (processes on this machine, via joblib), ``"threads"``, ``"serial"`` or
        ``"dask"`` (a dask.distributed cluster: ``client``, else ``address``, else a
        LocalCluster of ``n_workers`` on 127.0.0.1).
    n_jobs
        joblib workers for loky/threads (−1 = all cores).
    chunk_size
        Realisations per task, rounded up to whole stream blocks; default: about four
        tasks per worker.  It does not change the results.
    block_size
        Realisations per stream block (it *does* fix the random streams).
    latency_steps
        Length of the single-trajectory run timing :meth:`RefinedController.step`
        (0 to skip).

    Returns
    -------
    MonteCarloResult
    """
    t_start = time.perf_counter()
    if x0 is None:
        raise InitialStateError("monte_carlo needs the initial state x0", key="initial.x0")
    n_runs = int(n_runs)
    if n_runs < 1:
        raise ConfigError(f"n_runs must be positive, got {n_runs}", key="validation.n_runs")
    block_size = int(block_size)
    if block_size < 1:
        raise ConfigError(f"block_size must be positive, got {block_size}", key="validation.block_size")
    ctrl = controller or RefinedController(game, abstraction, spec, relation, synthesis, reduction_like)
    x0 = np.ascontiguousarray(x0, float).reshape(game.s)
    cell0 = ctrl.initial_cell(x0) if x0_hat_cell is None else int(x0_hat_cell)
    if cell0 < 0 or cell0 >= abstraction.grid.size:
        raise InitialStateError(f"x̂0 cell {cell0} is not a cell of the grid", key="initial.x0_hat")
    sim = ctrl.simulator(adversary)
    H = int(spec.horizon)
    n_blocks = math.ceil(n_runs / block_size)
    backend = str(executor).lower()
    workers = n_workers if backend == "dask" else _effective_jobs(n_jobs)
    if chunk_size is None:
        per_chunk = max(1, math.ceil(n_blocks / (4 * max(workers, 1))))
    else:
        per_chunk = max(1, math.ceil(int(chunk_size) / block_size))
    chunks = _chunks(n_blocks, per_chunk)
    args = (x0, cell0)
    kw = dict(n_runs=n_runs, block_size=block_size, horizon=H, seed=int(seed), n_keep=int(n_samples))

    from tqdm.auto import tqdm

    from .synthesis import progress_enabled
    bar = dict(total=len(chunks), desc=f"Monte Carlo {n_runs} runs", disable=not progress_enabled(), leave=False)
    if backend in ("serial",) or (backend in ("loky", "threads") and workers == 1):
        parts = [_run_chunk(sim, *args, c, **kw) for c in tqdm(chunks, **bar)]
    elif backend in ("loky", "threads"):
        from joblib import Parallel, delayed
        parts = list(tqdm(Parallel(n_jobs=workers, backend="loky" if backend == "loky" else "threading",
                                   return_as="generator")(
            delayed(_run_chunk)(sim, *args, c, **kw) for c in chunks), **bar))
    elif backend == "dask":
        parts = _run_dask(sim, args, chunks, kw, client=client, address=address, n_workers=n_workers)
    else:
        raise ConfigError(f"unknown executor {executor!r}", key="executor.backend",
                          fix="use loky, threads, serial or dask")
    parts = sorted(parts, key=lambda r: r["blocks"][0])

    keep = {k: [a for part in parts for a in part["keep"][k]] for k in ("y", "u", "cell", "q")}
    samples = {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in keep.items()}
    res = MonteCarloResult(
        problem=spec.problem, adversary=adversary, n_runs=n_runs, horizon=H, seed=int(seed),
        block_size=block_size, epsilon=float(relation.epsilon), delta=float(relation.delta),
        hit_time=np.concatenate([p["hit"] for p in parts]),
        faults=np.concatenate([p["faults"] for p in parts]),
        phi_time=np.concatenate([p["phi"] for p in parts]),
        breach_count=sum(p["breach"] for p in parts), new_breach=sum(p["new"] for p in parts),
        related_count=sum(p["rel"] for p in parts), samples=samples,
        executor=backend, n_jobs=workers,
        meta={"x0": x0.tolist(), "x0_hat_cell": cell0, "n_chunks": len(chunks),
              "simulation_seconds": float(sum(p["seconds"] for p in parts))})
    if latency_steps:
        res.step_latency_ms = measure_latency(ctrl, x0, cell0, steps=latency_steps, seed=seed)
    res.wall_seconds = time.perf_counter() - t_start
    return res


def _run_dask(sim, args, chunks, kw, *, client=None, address=None, n_workers=2):
    """Run the chunks on a dask.distributed cluster with ``client.map``.

    A remote ``address`` is checked and connected within
    :data:`repro.executors.DASK_CONNECT_TIMEOUT_S` (:func:`repro.executors.connect_client`).
    """
    from dask.distributed import Client, LocalCluster

    from .executors import connect_client
    own_client = own_cluster = None
    if client is None:
        if address:
            client = own_client = connect_client(str(address).strip())
        else:
            own_cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=False,
                                       protocol="tcp://", host="127.0.0.1",
                                       dashboard_address=None)
            client = own_client = Client(own_cluster)
    try:
        sim_f = client.scatter(sim, broadcast=True)
        futures = [client.submit(_run_chunk, sim_f, *args, c, pure=False, **kw) for c in chunks]
        return client.gather(futures)
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
