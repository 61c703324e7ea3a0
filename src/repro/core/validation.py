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

Player II's strategies (``adversary``: uniform, lo, hi, extremes, worst_case, greedy) are
described in :mod:`repro.core.adversaries`.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.special import betaincinv

from repro.base.schemas import ExecutorSchema, ValidationSchema
from repro.core.controller import ADVERSARY_CODES, BlockSimulator, RefinedController
from repro.core.executors import check_executor
from repro.errors import ConfigError, ExecutorError, InitialStateError

#: Default number of realisations per stream block (the schema's).
BLOCK_SIZE = ValidationSchema.block_size

#: Number of sample trajectories kept for plots (the schema's).
N_SAMPLES = ValidationSchema.n_samples

#: The keys of :meth:`MonteCarloResult.summary` (a public contract: results.json ``empirical``).
SUMMARY_KEYS = ("p", "ci_low", "ci_high", "n_runs", "adversary", "breaches_per_step",
                "input_faults", "step_latency_ms")


def whole_number(key: str, value: Any, least: int, name: str | None = None) -> int:
    """``value`` as an int ≥ ``least`` (an integral float such as ``2e5`` is accepted).

    Parameters
    ----------
    key
        The config key (``validation.seed``) named in the error.
    name
        The Python argument (``seed``) when the value came from the API.

    Raises
    ------
    ConfigError
        For a bool, a non-number, a fraction or a number below ``least``.
    """
    what = key if name is None else f"{name} ({key})"
    fix = f"give {name or key} a whole number ≥ {least}"
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError
        number = int(value)
        exact = number == float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{what} = {value!r} is not an integer", key=key, fix=fix) from None
    if not exact or number < least:
        raise ConfigError(f"{what} = {value!r} must be an integer ≥ {least}", key=key, fix=fix)
    return number


def check_settings(val: ValidationSchema, ex: ExecutorSchema, *, store_adversary: bool = True) -> None:
    """The ``validation`` and ``executor`` settings, checked before any synthesis.

    Raises
    ------
    ConfigError
        Naming the key: counts that are not positive integers, an unknown adversary or
        executor, ``worst_case`` without the λ* table.
    """
    whole_number("validation.n_runs", val.n_runs, 1)
    whole_number("validation.block_size", val.block_size, 1)
    whole_number("validation.n_samples", val.n_samples, 0)
    whole_number("validation.latency_steps", val.latency_steps, 0)
    whole_number("validation.seed", val.seed, 0)
    if val.chunk_size is not None:
        whole_number("validation.chunk_size", val.chunk_size, 1)
    adversary = str(val.adversary)
    if adversary == ALL_ADVERSARIES:
        pass
    elif adversary not in ADVERSARY_CODES:
        raise ConfigError(f"unknown adversary {adversary!r}", key="validation.adversary",
                          fix=f"use one of {sorted(set(ADVERSARY_CODES) - {'none'})}")
    if adversary == "worst_case" and not store_adversary:
        raise ConfigError("the worst_case adversary plays the synthesis' λ* table, which is not stored",
                          key="validation.adversary", fix="set synthesis.store_adversary=true or pick another adversary")
    check_executor(ex)


#: ``validation.adversary=all``: each of :data:`STRONG_ADVERSARIES` in turn, the smallest P_e kept.
ALL_ADVERSARIES = "all"
#: The adversaries ``all`` runs, in order (``worst_case`` only when λ* is stored).
STRONG_ADVERSARIES = ("uniform", "extremes", "worst_case", "greedy")


def strong_adversaries(store_adversary: bool) -> tuple[str, ...]:
    """The adversaries ``validation.adversary=all`` plays, in order: ``worst_case`` only when λ* is stored."""
    return tuple(a for a in STRONG_ADVERSARIES if store_adversary or a != "worst_case")


def strongest_adversary(run, store_adversary: bool) -> "MonteCarloResult":
    """Run the Monte Carlo against every adversary of :data:`STRONG_ADVERSARIES` and keep the strongest.

    ``run(adversary) -> MonteCarloResult``.  The result is the one with the smallest P_e (the first
    on ties); ``meta["per_adversary"]`` holds every adversary's P_e and 99 % interval, and
    ``meta["adversaries_skipped"]`` those that could not run (``worst_case`` without λ*).
    """
    tried: dict[str, dict[str, float]] = {}
    best = None
    played = strong_adversaries(store_adversary)
    skipped = [name for name in STRONG_ADVERSARIES if name not in played]
    for name in played:
        res = run(name)
        lo, hi = res.interval()
        tried[name] = {"p": float(res.p), "ci_low": lo, "ci_high": hi}
        if best is None or res.p < best.p:
            best = res
    best.meta["per_adversary"] = tried
    best.meta["adversaries_skipped"] = skipped
    return best


def clopper_pearson(k: int, n: int, level: float = 0.99) -> tuple[float, float]:
    """Exact two-sided Clopper–Pearson interval for k successes out of n."""
    if n <= 0:
        return 0.0, 1.0
    alpha = 1.0 - level
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha / 2))          # Beta quantiles
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - alpha / 2))
    return lo, hi


def block_streams(seed: int, block: int) -> np.random.Generator:
    """The generator of stream block ``block``: child ``block`` of ``SeedSequence(seed)``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(block),))))


def _block_digest(r) -> str:
    """SHA-256 of a block's per-realisation outcomes (first hit time, faults, first φ time)."""
    h = hashlib.sha256()
    for a in (r.hit_time, r.faults, r.phi_time):
        h.update(np.ascontiguousarray(a, dtype=np.int64).tobytes())
    return h.hexdigest()


@dataclass
class BlockStats:
    """The counts of a run of stream blocks: what leaves a worker (bounded memory, any ``n_runs``).

    ``hit_hist[k]`` / ``phi_hist[k]``: realisations that first reached F / left the region at
    step k ≤ H (last bin: never); ``hits_parity``/``runs_parity``: by even/odd global index;
    faults; breach counts per step; one outcome digest per block; the kept sample trajectories.
    :meth:`of` builds the statistics of one block, :meth:`concat` merges them (in block order).
    """

    blocks: list[int]
    hit_hist: np.ndarray
    phi_hist: np.ndarray
    hits_parity: np.ndarray
    runs_parity: np.ndarray
    faults_total: int
    faulty: int
    breach: np.ndarray
    new: np.ndarray
    rel: np.ndarray
    digests: list[tuple[int, str]]
    keep: dict[str, list]
    seconds: float = 0.0

    @classmethod
    def of(cls, block: int, first: int, r, horizon: int) -> "BlockStats":
        """The statistics of one simulated block ``r`` (a :class:`~repro.core.controller.BlockResult`)."""
        nb = r.hit_time.shape[0]
        parity = (first + np.arange(nb)) % 2
        keep = {"y": [], "u": [], "cell": [], "q": []}
        if r.keep_y.shape[0]:
            keep = {"y": [r.keep_y], "u": [r.keep_u], "cell": [r.keep_cell], "q": [r.keep_q]}
        return cls(blocks=[int(block)],
                   hit_hist=np.bincount(np.where(r.hit_time >= 0, r.hit_time, horizon + 1), minlength=horizon + 2),
                   phi_hist=np.bincount(np.where(r.phi_time >= 0, r.phi_time, horizon + 1), minlength=horizon + 2),
                   hits_parity=np.bincount(parity[r.hit_time >= 0], minlength=2),
                   runs_parity=np.bincount(parity, minlength=2),
                   faults_total=int(r.faults.sum(dtype=np.int64)), faulty=int(np.count_nonzero(r.faults)),
                   breach=r.breach_count.copy(), new=r.new_breach.copy(), rel=r.related_count.copy(),
                   digests=[(int(block), _block_digest(r))], keep=keep)

    @classmethod
    def concat(cls, parts: Sequence["BlockStats"]) -> "BlockStats":
        """Merge statistics of disjoint runs of blocks (sorted by their first block)."""
        parts = sorted(parts, key=lambda p: p.blocks[0])
        return cls(blocks=[b for p in parts for b in p.blocks],
                   hit_hist=sum(p.hit_hist for p in parts), phi_hist=sum(p.phi_hist for p in parts),
                   hits_parity=sum(p.hits_parity for p in parts), runs_parity=sum(p.runs_parity for p in parts),
                   faults_total=int(sum(p.faults_total for p in parts)), faulty=int(sum(p.faulty for p in parts)),
                   breach=sum(p.breach for p in parts), new=sum(p.new for p in parts), rel=sum(p.rel for p in parts),
                   digests=sorted(d for p in parts for d in p.digests),
                   keep={k: [a for p in parts for a in p.keep[k]] for k in ("y", "u", "cell", "q")},
                   seconds=float(sum(p.seconds for p in parts)))

    @property
    def digest(self) -> str:
        """SHA-256 over the per-block digests in block order."""
        return hashlib.sha256("".join(d for _, d in sorted(self.digests)).encode()).hexdigest()


def _run_chunk(sim: BlockSimulator, x0: np.ndarray, cell0: int, blocks: Sequence[int], n_runs: int,
               block_size: int, horizon: int, seed: int, n_keep: int) -> BlockStats:
    """Run the stream blocks ``blocks`` and return their merged :class:`BlockStats`.

    Only counts leave a block, so a chunk's memory is bounded by one block whatever
    ``n_runs`` is; the kept sample trajectories are the first ``n_keep`` realisations.
    """
    s, m, p, d, qd = sim.dims
    t0 = time.perf_counter()
    stats = []
    for b in blocks:
        first = b * block_size
        nb = min(block_size, n_runs - first)
        rng = block_streams(seed, b)
        noise = rng.standard_normal((horizon, nb, d))
        w_unif = rng.random((horizon, nb, p)) if sim.mode == 1 else None
        r = sim.run(x0, cell0, noise, w_unif, first_index=first, n_keep=n_keep)
        stats.append(BlockStats.of(b, first, r, horizon))
    out = BlockStats.concat(stats)
    out.seconds = time.perf_counter() - t0
    return out


@dataclass
class MonteCarloResult:
    """Outcome of :func:`monte_carlo`: counts, never one entry per realisation.

    Attributes
    ----------
    hit_histogram
        ``[k]`` for k ≤ H: realisations whose DFA run first reached F at step k; ``[H + 1]``:
        realisations that never did (shape (H + 2,)).
    phi_histogram
        The same for the first time x̂ left the region (φ).
    hits_by_parity, runs_by_parity
        Hits and realisations with even / odd global index (the two halves of ``extremes``).
    faults_total, realisations_with_faults
        Control steps with u ∉ U, and realisations with at least one.
    breach_count
        Per time k, realisations with (x(k), x̂(k)) ∉ R (shape (H+1,)).
    new_breach, related_count
        Per transition k → k+1, realisations that start related and end unrelated / start related.
    outcome_digest
        SHA-256 over the per-block digests of every realisation's outcome, in block order: equal
        digests mean bit-identical outcomes (whatever the chunking, workers or backend).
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
    hit_histogram: np.ndarray
    phi_histogram: np.ndarray
    hits_by_parity: np.ndarray
    runs_by_parity: np.ndarray
    faults_total: int
    realisations_with_faults: int
    breach_count: np.ndarray
    new_breach: np.ndarray
    related_count: np.ndarray
    outcome_digest: str
    samples: dict[str, np.ndarray]
    step_latency_ms: float | None = None
    wall_seconds: float = 0.0
    executor: str = "loky"
    n_jobs: int = 1
    meta: dict[str, Any] = field(default_factory=dict)
    guarantee: float | None = None
    _spec: Any = field(default=None, repr=False, compare=False)

    @property
    def contradicts_guarantee(self) -> bool | None:
        """True when the 99 % interval of P_e lies entirely below ``guarantee`` (a bug report, never
        noise); None when no guarantee was given to compare with."""
        if self.guarantee is None:
            return None
        return bool(self.interval()[1] < float(self.guarantee))

    @property
    def hits(self) -> int:
        """Realisations whose DFA run reached F within H steps."""
        return int(self.hit_histogram[:-1].sum())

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
    def ci_low(self) -> float:
        """Lower end of the 99 % Clopper–Pearson interval of P_e."""
        return self.interval()[0]

    @property
    def ci_high(self) -> float:
        """Upper end of the 99 % Clopper–Pearson interval of P_e."""
        return self.interval()[1]

    def to_pandas(self):
        """Per time step k: realisations first reaching F, first leaving the region, unrelated (x, x̂).

        A ``pandas.DataFrame`` indexed by k = 0..H with columns ``first_hit``, ``first_exit``,
        ``unrelated`` and ``still_undecided`` (realisations that have not reached F by k);
        ``.attrs`` holds the summary.
        """
        import pandas as pd

        H = self.horizon
        first_hit = self.hit_histogram[:H + 1]
        df = pd.DataFrame({"first_hit": first_hit, "first_exit": self.phi_histogram[:H + 1],
                           "unrelated": self.breach_count,
                           "still_undecided": self.n_runs - np.cumsum(first_hit)},
                          index=pd.RangeIndex(H + 1, name="k"))
        df.attrs.update(self.summary())
        return df

    def plot(self, path=None, **kw):
        """The kept sample output trajectories (a phase plot for 2-D outputs); returns the figure."""
        from repro.plots import plot_trajectories

        if self._spec is None:
            raise ValueError("this result does not know its property; use repro.plots.plot_trajectories")
        return plot_trajectories(self, self._spec, path, **kw)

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
        return int(self.faults_total)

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
               "realisations_with_faults": int(self.realisations_with_faults),
               "realisations_reaching_phi": int(self.phi_histogram[:-1].sum()),
               "seed": self.seed, "block_size": self.block_size, "horizon": self.horizon,
               "wall_seconds": self.wall_seconds, "executor": self.executor, "n_jobs": self.n_jobs,
               "outcome_digest": self.outcome_digest, **self.meta}
        if self.adversary == "extremes":
            for name, i in (("lo", 0), ("hi", 1)):
                n = int(self.runs_by_parity[i])
                h = int(self.hits_by_parity[i])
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
                x0_hat_cell: int | None = None, *, n_runs: int = ValidationSchema.n_runs,
                adversary: str = ValidationSchema.adversary, seed: int = ValidationSchema.seed,
                executor: str = ExecutorSchema.backend, n_jobs: int | None = ExecutorSchema.n_jobs,
                chunk_size: int | None = None, address: str | None = None, client=None,
                block_size: int = BLOCK_SIZE, n_samples: int = N_SAMPLES,
                n_workers: int = ExecutorSchema.n_workers, latency_steps: int = ValidationSchema.latency_steps,
                controller: RefinedController | None = None) -> MonteCarloResult:
    """Estimate the probability that C̃_ρ enforces the property on the concrete game.

    Parameters
    ----------
    game, abstraction, spec, relation, synthesis
        The concrete game, the finite abstraction, the property, the relation and the
        synthesised policy (see :class:`~repro.core.controller.RefinedController`).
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

    Examples
    --------
    >>> from repro.core.synthesis import synthesize
    >>> from repro.framework.testing import counterexample
    >>> game, red, rel, ab, spec = counterexample(horizon=5)
    >>> res = synthesize(ab, spec, rel.epsilon, rel.delta, operator="paper")
    >>> mc = monte_carlo(game, ab, spec, rel, res, red, [0.0], n_runs=2000, executor="serial", latency_steps=0)
    >>> mc.hits, round(mc.ci_high, 4)                 # the paper's 18 %: not one run reaches the goal
    (0, 0.0026)
    """
    t_start = time.perf_counter()
    if x0 is None:
        raise InitialStateError("monte_carlo needs the initial state x0", key="initial.x0",
                                fix="give x0 (initial.x0 in a config)")
    n_runs = whole_number("validation.n_runs", n_runs, 1, "n_runs")
    block_size = whole_number("validation.block_size", block_size, 1, "block_size")
    seed = whole_number("validation.seed", seed, 0, "seed")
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

    from repro.base.progress import progress_enabled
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
    st = BlockStats.concat(parts)
    samples = {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in st.keep.items()}
    res = MonteCarloResult(
        problem=spec.problem, adversary=adversary, n_runs=n_runs, horizon=H, seed=int(seed),
        block_size=block_size, epsilon=float(relation.epsilon), delta=float(relation.delta),
        hit_histogram=st.hit_hist, phi_histogram=st.phi_hist, hits_by_parity=st.hits_parity,
        runs_by_parity=st.runs_parity, faults_total=st.faults_total, realisations_with_faults=st.faulty,
        breach_count=st.breach, new_breach=st.new, related_count=st.rel, outcome_digest=st.digest,
        samples=samples,
        executor=backend, n_jobs=workers, _spec=spec,
        meta={"x0": x0.tolist(), "x0_hat_cell": cell0, "n_chunks": len(chunks),
              "simulation_seconds": st.seconds})
    if latency_steps:
        res.step_latency_ms = measure_latency(ctrl, x0, cell0, steps=latency_steps, seed=seed)
    res.wall_seconds = time.perf_counter() - t_start
    return res


#: Rounds of resubmitting the Monte Carlo chunks a Dask cluster lost (a worker or the scheduler gone).
DASK_RETRIES = 2


def _cluster_fault(exc: BaseException) -> bool:
    """Whether a chunk's failure is the cluster's (cancelled, killed worker, lost connection), not the chunk's."""
    from concurrent.futures import CancelledError

    from distributed.scheduler import KilledWorker

    return isinstance(exc, (CancelledError, KilledWorker, OSError, TimeoutError))


def _fault_text(exc: BaseException) -> str:
    try:
        text = " ".join(str(exc).split())[:200]
    except Exception:  # noqa: BLE001 - an exception whose text cannot be built
        text = ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _workers_left(client) -> int:
    try:
        return len(client.scheduler_info().get("workers") or {})
    except Exception:  # noqa: BLE001 - a scheduler that is gone has no workers
        return 0


def _describe_chunks(chunks: Sequence[Sequence[int]], lost: Sequence[int]) -> str:
    parts = [f"#{i} (blocks {chunks[i][0]}–{chunks[i][-1]})" for i in lost[:8]]
    return ", ".join(parts) + (f" and {len(lost) - 8} more" if len(lost) > 8 else "")


def gather_chunks(client, sim, args, chunks: Sequence[Sequence[int]], kw: Mapping[str, Any], *,
                  retries: int = DASK_RETRIES, where: str = "the Dask cluster",
                  key: str = "executor.backend") -> list[BlockStats]:
    """Run every chunk on ``client`` and return their statistics, in chunk order.

    A chunk lost to the cluster (its worker killed, the scheduler gone: a cancelled future,
    ``KilledWorker``, a closed connection) is resubmitted on the workers that remain, up to
    ``retries`` times, with a warning naming the lost chunks.  The results do not depend on
    which worker runs a chunk (its streams are fixed by its blocks).

    Raises
    ------
    ExecutorError
        When chunks are still lost after the retries or no worker remains: naming the chunks,
        the fault and ``key``; nothing of the Monte Carlo is returned (so nothing is written).
    """
    results: dict[int, BlockStats] = {}
    todo = list(range(len(chunks)))
    for attempt in range(retries + 1):
        lost: dict[int, BaseException] = {}
        try:
            sim_f = client.scatter(sim, broadcast=True)
            futures = {i: client.submit(_run_chunk, sim_f, *args, chunks[i], pure=False, **kw) for i in todo}
        except Exception as exc:  # noqa: BLE001 - filtered: only the cluster's faults are retried
            if not _cluster_fault(exc):
                raise
            lost = dict.fromkeys(todo, exc)
        else:
            for i, fut in futures.items():
                try:
                    results[i] = fut.result()
                except Exception as exc:  # noqa: BLE001 - filtered as above
                    if not _cluster_fault(exc):
                        raise
                    lost[i] = exc
        if not lost:
            return [results[i] for i in range(len(chunks))]
        todo = sorted(lost)
        reason = _fault_text(lost[todo[0]])
        workers = _workers_left(client)
        if attempt < retries and workers > 0:
            warnings.warn(f"{where} lost {len(todo)} of {len(chunks)} Monte Carlo chunks "
                          f"({_describe_chunks(chunks, todo)}; {reason}); retrying them on the {workers} "
                          f"remaining worker(s)", RuntimeWarning, stacklevel=2)
            continue
        why = "no worker remains" if workers == 0 else f"still lost after {retries} retries"
        raise ExecutorError(
            f"{where} lost {len(todo)} of {len(chunks)} Monte Carlo chunks ({_describe_chunks(chunks, todo)}; "
            f"{reason}) and {why}: the Monte Carlo is incomplete, so no result is written", key=key,
            fix="restart the scheduler and workers and run again (cached stages are reused, only the Monte "
                "Carlo reruns), or run it on this machine with executor=loky")
    raise AssertionError("unreachable")  # pragma: no cover


def _run_dask(sim, args, chunks, kw, *, client=None, address=None, n_workers=2):
    """Run the chunks on a dask.distributed cluster (:func:`gather_chunks`).

    A remote ``address`` is checked and connected within ``REPRO_DASK_TIMEOUT`` seconds
    (:func:`repro.core.executors.connect_client`).
    """
    from dask.distributed import Client, LocalCluster

    from repro.core.executors import connect_client
    own_client = own_cluster = None
    if client is None:
        if address:
            client = own_client = connect_client(str(address).strip())
        else:
            own_cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=False,
                                       protocol="tcp://", host="127.0.0.1",
                                       dashboard_address=None)
            client = own_client = Client(own_cluster)
    where = f"the Dask scheduler at {address}" if address else "the Dask cluster"
    try:
        return gather_chunks(client, sim, args, chunks, kw, where=where,
                             key="executor.address" if address else "executor.backend")
    finally:
        import contextlib

        with contextlib.suppress(Exception):        # a scheduler that is gone must not hide the error
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()
