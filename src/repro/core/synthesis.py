"""The Bellman operators of Section 5 on the product D̂ ⊗ A, and a sound variant.

:func:`synthesize` is the one backward induction of the package; the operator is an object of
:mod:`repro.core.operators` that supplies the per-step transform and the value convention (the
Haesaert–Soudjani baseline, :data:`repro.baselines.haesaert.HAESAERT`, runs here too).  Ours are
two operators (``operator``), both over the live DFA states q ∉ F from which F
can still be reached; V_n(·, q) = 1 for q ∈ F and V_0 = 1_F.

``"sound"`` (the default)::

    robust satisfaction   V_{n+1}(x̂, q) = max_û min_ŵ max(0, Σ_x̂' V_n(x̂', q̲(x̂', q)) T̂(x̂' | x̂, û, ŵ) − δ)
    worst-case violation  V_{n+1}(x̂, q) = min_û max_ŵ min(1, Σ_x̂' V_n(x̂', q̄(x̂', q)) T̂(x̂' | x̂, û, ŵ) + δ)

``"paper"`` (eqs. (5.9)–(5.11) and (5.17)–(5.19), valid under Assumption 5.2)::

    robust satisfaction   V_{n+1}(x̂, q) = max_û min_ŵ (1 − δ) Σ_x̂' V_n(x̂', q̲(x̂', q)) T̂(x̂' | x̂, û, ŵ)
    worst-case violation  V_{n+1}(x̂, q) = min_û max_ŵ [(1 − δ) Σ_x̂' V_n(x̂', q̄(x̂', q)) T̂(x̂' | x̂, û, ŵ) + δ]

with q̲ = argmin and q̄ = argmax of V_n(x̂', ·) over Q'_ε(x̂', q).  The two coincide
when δ = 0.  In both, leaving the region (the absorbing state φ) is failure,
whatever letter φ carries: the mass T̂(φ | ·) counts 0 in satisfaction and 1 in
violation, and the band mass the kernel drops (below its tolerance) counts as
violation too.  DFA states from which F cannot be reached ("dead" states) have
value 0 exactly; the paper operator's violation recursion gives them
1 − (1 − δ)^n, which it keeps for reproduction.

Why the sound operator is a bound (proof with the unconditional δ only)
-----------------------------------------------------------------------
Let the refined controller C̃_ρ (Definition 5.1) run on the concrete game with
any strategy of Player II.  Its memory holds x̂ (coupled to x through the shared
noise ς, Section 3) and the concrete DFA state q.  Let S_n be the probability of
reaching F within n more steps from the current history.  Claim: if
(x, x̂) ∈ R and x̂ ≠ φ then S_n ≥ V_n(x̂, q).  It holds for n = 0
(V_0 = 1_F), for q ∈ F (S = 1) and for dead q (V = 0).  For live q, let
û = ρ(x̂, q), u = ν(x, x̂, û), w the move of Player II and ŵ = Π_w(w), so
(w, ŵ) ∈ R_w.  Conditioned on the history and w,

1. S_{n+1} ≥ E[1_{R'} 1_{x̂'≠φ} V_n(x̂', q')] by the induction hypothesis, where R' is
   the event (x', x̂') ∈ R and q' = τ(q, L(C x'));
2. on R', ‖C x' − ĥ(x̂')‖ = ‖C(x' − P x̂')‖ ≤ ‖x' − P x̂'‖_M ≤ ε because M ⪰ CᵀC and
   Ĉ_r = CP, so q' ∈ Q'_ε(x̂', q) and V_n(x̂', q') ≥ V_n(x̂', q̲(x̂', q));
3. since 0 ≤ V_n ≤ 1, E[1_{R'} f] ≥ E[f] − P(not R') for f = 1_{x̂'≠φ} V_n(x̂', q̲);
4. the abstract successor of the coupling has the marginal T̂(· | x̂, û, ŵ), so
   E[f] ≥ Σ_x̂' V_n(x̂', q̲) T̂(x̂' | x̂, û, ŵ) (the φ mass and the dropped band mass count 0);
5. Theorem 4.5 gives P(not R') ≤ δ over the fresh noise ς, for every (x, x̂) ∈ R and
   (w, ŵ) ∈ R_w — the unconditional statement, not Assumption 5.2's conditional one.

Hence S_{n+1} ≥ max(0, Σ V_n T̂ − δ) ≥ max(0, min_ŵ Σ V_n T̂ − δ) for the input the
policy plays, which is the operator evaluated at ρ (``policy=``) and, maximised
over û, the sound optimal value.  At time 0 the controller starts in
q̄0 = τ(q0, L(h(x0))) with (x0, x̂0) ∈ R, so P(sat) ≥ V_H(x̂0, q̄0).  The violation
case is symmetric: P(viol within n+1) ≤ E[1_{R'} V_n(x̂', q') + 1_{not R'}] ≤
Σ V_n(x̂', q̄) T̂ + T̂(φ) + (dropped mass) + δ, capped at 1.

The paper's operator instead needs Assumption 5.2, P{(x', x̂') ∈ R | x̂'} ≥ 1 − δ
for every x̂'.  With shared noise and R̂_r invertible, x̂' determines ς, so that
conditional probability is 0 or 1 and the assumption fails whenever δ > 0 (see the
counterexample in ``tests/test_soundness.py``).  With δ = 0 the two operators are
identical, so the paper's operator is then covered by the proof above.

Ties: the truncation at 0 (at 1) can tie several inputs; the input is chosen by the
untruncated value (the truncation is monotone, so that choice is also optimal), first
index on exact ties, as ``numpy.argmax`` does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numba
import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from repro.base.immutable import deep_frozen, sealed_array
from repro.base.progress import progress_enabled
from repro.base.schemas import SynthesisSchema
from repro.core.abstraction import Abstraction
from repro.core.operators import BellmanOperator, ProductFacts, operator_named
from repro.errors import ConfigError, DimensionError
from repro.spec.automata import Spec


@dataclass(kw_only=True, frozen=True)
class OperatorResult:
    """What every Bellman operator of the package returns (ours and the baselines).

    Attributes
    ----------
    V
        V_H on the grid cells, shape ``(|Q|, n_cells)``.
    V_phi
        V_H at φ (the absorbing state outside the region), shape ``(|Q|,)``.
    policy
        ρ_k(x̂, q) as indices into Û′, shape ``(H, |Q|, n_cells)``: the input applied at time k.
    epsilon, delta
        The relation's ε and δ used by the operator.
    seconds
        Wall time of the value iteration.
    meta
        Operator-specific facts (live and dead DFA states, the dropped tail bound, …).

    A result is read-only: its arrays (those of subclasses too) cannot be written and ``meta``
    cannot be changed, so that a guarantee read from it is the one computed.
    """

    V: np.ndarray
    V_phi: np.ndarray
    policy: np.ndarray
    epsilon: float
    delta: float
    seconds: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                object.__setattr__(self, f.name, sealed_array(value))
        object.__setattr__(self, "meta", deep_frozen(dict(self.meta)))

    @property
    def horizon(self) -> int:
        """H."""
        return int(self.policy.shape[0])

    def value_at(self, cell: int, q: int) -> float:
        """V_H(x̂, q) for a cell index (−1 for φ)."""
        return float(self.V_phi[q] if cell < 0 else self.V[q, cell])


@dataclass(kw_only=True, frozen=True)
class SynthesisResult(OperatorResult):
    """Value functions, the Markov policy and the worst-case adversary of :func:`synthesize`.

    Attributes (besides :class:`OperatorResult`'s)
    ----------------------------------------------
    problem
        ``"satisfaction"`` or ``"violation"``.
    adversary
        λ*_k(x̂, q, û) as indices into Ŵ, shape ``(H, |Q|, n_cells, |Û′|)``, or None.
    operator
        The operator's name: ``"sound"`` or ``"paper"`` (see the module docstring), or another
        :class:`~repro.core.operators.BellmanOperator`'s (``"haesaert"``).
    evaluated
        True when a given policy was evaluated instead of optimised.
    """

    problem: str
    adversary: np.ndarray | None
    operator: str = "sound"
    evaluated: bool = False

    def guarantee(self, value: float) -> float:
        """Probability of satisfying the property implied by an operator value."""
        return value if self.problem == "satisfaction" else 1.0 - value


@numba.njit(parallel=True, cache=True)
def _saddle(E, tail, scale, offset, maximise, outward, fixed_u, V_out, u_out, w_out):  # pragma: no cover - compiled
    """One Bellman step's Stackelberg saddle over (û, ŵ) for every (q, x̂), fused in one parallel pass.

    With e = E + ``tail`` (the dropped band mass, added entry by entry; skipped when 0):
    ``w_out[q, x, u]`` = Player II's reply (argmin over ŵ of e when ``maximise``, robust
    satisfaction, else argmax), ``u_out[q, x]`` = the best input by the *untruncated* value
    (max over û of the reply's e, else min; ties to the first index, as ``numpy.argmax``), or
    ``fixed_u[q, x]`` when ``fixed_u`` is not empty (a policy evaluated); then

        V_out[q, x] = clip(round_safe(scale · e* + offset), 0, 1)

    where round_safe moves one ulp towards the safe side (down for satisfaction, up for
    violation) when ``outward`` (:class:`~repro.core.operators.StepTransform`), and clip is
    ``numpy.clip``'s max(·, 0) then min(·, 1).  Every
    value is the one the separate numpy passes (``E += tail``, the saddle with scale 1 and offset
    0, ``scale · V + offset``, ``nextafter``, ``clip``) computed, operation by operation.
    """
    L, n_x, n_u, n_w = E.shape
    evaluate = fixed_u.shape[0] > 0
    add_tail = tail != 0.0
    safe = -np.inf if maximise else np.inf
    for idx in numba.prange(L * n_x):
        q = idx // n_x
        x = idx % n_x
        best = -np.inf if maximise else np.inf
        best_u = 0
        for u in range(n_u):
            worst = E[q, x, u, 0]
            if add_tail:
                worst = worst + tail
            worst_w = 0
            for w in range(1, n_w):
                v = E[q, x, u, w]
                if add_tail:
                    v = v + tail
                if (v < worst) if maximise else (v > worst):
                    worst = v
                    worst_w = w
            w_out[q, x, u] = worst_w
            if evaluate:
                if u == fixed_u[q, x]:
                    best = worst
                    best_u = u
            elif (worst > best) if maximise else (worst < best):
                best = worst
                best_u = u
        val = scale * best + offset
        if outward:
            val = np.nextafter(val, safe)
        val = val if val > 0.0 else 0.0
        V_out[q, x] = val if val < 1.0 else 1.0
        u_out[q, x] = best_u


class _ThreadChoice:
    """The thread count of the compiled kernels, chosen by measuring Bellman steps (issue 25).

    On a shared machine a parallel region waits for its slowest thread, and a thread that shares
    its core with another process runs at half speed or less, so ``n`` threads can be several
    times slower than one (ψ1 beside one busy process: 29 s against 7.4 s).  The results do not
    depend on the thread count (every output entry is computed by one thread in a fixed order),
    so the count is free to change between steps.  Steps 0–1 run with one thread and steps 2–3
    with ``n``; then the faster setting runs, and the other is tried again (a *probe*, two steps)
    after 32, 64, 128, … steps (the interval doubles while the choice stands, up to 1024, and
    restarts at 32 when it flips), or at once when the steps take 1.25× the other setting's
    time, so that a load that comes or goes is followed.  The first step after a change of
    setting is not timed (the OpenMP workers wake up, or still spin, then); a setting's time is
    the mean of its last :attr:`SAMPLES` timed steps (a parallel step on a shared machine varies
    by several times from one step to the next), and ``n`` threads are chosen only when they
    are faster than :attr:`MARGIN` × one thread's time: in doubt, one thread.  A probe with ``n``
    threads on a contended machine costs several one-thread steps (ψ1 beside a busy process and
    other load: ~30 ms against ~4 ms), hence the few probes.  With one thread configured, or
    fewer than :attr:`MIN_HORIZON` steps (where probes would cost more than they can save),
    nothing changes.
    """

    #: Horizons below this run with the configured thread count throughout.
    MIN_HORIZON = 20
    #: The first and the largest interval between two probes of the setting not in use.
    FIRST_INTERVAL, MAX_INTERVAL = 32, 1024
    #: Timed steps per setting whose mean is its time; n threads need a time below MARGIN × one thread's.
    SAMPLES, MARGIN = 3, 0.9

    def __init__(self, horizon: int):
        self.n = int(numba.get_num_threads())
        self.active = self.n > 1 and horizon >= self.MIN_HORIZON
        self.times: dict[int, list[float]] = {self.n: [], 1: []}
        self.queue = [1, 1, self.n, self.n] if self.active else []   # the settings of the next steps
        self.decide_after = len(self.queue) - 1                      # decide at the end of this step
        self.best = self.n
        self.interval = self.FIRST_INTERVAL
        self.next_probe = self.decide_after + self.interval
        self.step = 0
        self.current = self.n
        self.changed = True
        self.t0 = 0.0
        self.clock = time.perf_counter

    def start(self) -> None:
        """Before a step: set the thread count this step runs with."""
        if not self.active:
            return
        if not self.queue and self.step >= self.next_probe:
            other = 1 if self.best != 1 else self.n
            self.queue = [other, other]
            self.decide_after = self.step + 1
        want = self.queue.pop(0) if self.queue else self.best
        self.changed = want != self.current
        if self.changed:
            numba.set_num_threads(want)
            self.current = want
        self.t0 = self.clock()

    def stop(self) -> None:
        """After a step: record its wall time and update the choice."""
        if not self.active:
            return
        dt = self.clock() - self.t0
        if self.step > 0 and not self.changed:
            kept = self.times[self.current]
            kept.append(dt)
            del kept[:-self.SAMPLES]
        if self.step == self.decide_after:
            old = self.best
            self.best = self.n if self._time(self.n) < self.MARGIN * self._time(1) else 1
            if self.step > 3:
                self.interval = (self.FIRST_INTERVAL if self.best != old
                                 else min(2 * self.interval, self.MAX_INTERVAL))
            self.next_probe = self.step + 1 + self.interval
        elif not self.queue:
            other = 1 if self.current != 1 else self.n
            if self._time(self.current) > 1.25 * self._time(other):   # the load changed: probe now
                self.next_probe = self.step + 1
        self.step += 1

    def _time(self, setting: int) -> float:
        kept = self.times[setting]
        return sum(kept) / len(kept) if kept else np.inf

    def close(self) -> None:
        """Restore the configured thread count."""
        if self.active and self.current != self.n:
            numba.set_num_threads(self.n)
            self.current = self.n


def neighbourhood_extreme(V: np.ndarray, nbh: np.ndarray, minimise: bool) -> np.ndarray:
    """min (q̲) or max (q̄) over q' ∈ Q'_ε(x̂', q) of V(x̂', q').

    Parameters
    ----------
    V
        Values on the cells, shape ``(|Q|, n_cells)``.
    nbh
        Q'_ε as a mask ``(n_cells, n_rows, |Q|)`` (rows: the current states q of interest).
    minimise
        True for robust satisfaction (eq. (5.11)), False for worst-case violation (5.19).

    Returns
    -------
    numpy.ndarray
        Shape ``(n_rows, n_cells)``.
    """
    V = np.ascontiguousarray(V, dtype=float)
    nbh = np.ascontiguousarray(nbh, dtype=np.bool_)
    out = np.empty((nbh.shape[1], nbh.shape[0]))
    _nbh_extreme(V, nbh, bool(minimise), out)       # one compiled pass (it was np.where, then min)
    return out


@numba.njit(cache=True)
def _nbh_extreme(V, nbh, minimise, out):  # pragma: no cover - compiled
    """out[r, x] = min (max) of V[q', x] over the q' with nbh[x, r, q'] (±inf when there is none)."""
    n_x, n_rows, nq = nbh.shape
    for x in range(n_x):
        for r in range(n_rows):
            best = np.inf if minimise else -np.inf
            for q in range(nq):
                if nbh[x, r, q]:
                    v = V[q, x]
                    if (v < best) if minimise else (v > best):
                        best = v
            out[r, x] = best


def checked_policy(policy: np.ndarray, shape: tuple[int, int, int], n_inputs: int) -> np.ndarray:
    """A Markov policy ρ to evaluate, as an array, after checking its shape and its input indices.

    Parameters
    ----------
    policy
        ρ_k(x̂, q) as indices into Û′.
    shape
        ``(H, |Q|, n_cells)``.
    n_inputs
        |Û′|.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    DimensionError
        A wrong shape or an index outside [0, |Û′|).
    """
    policy = np.asarray(policy)
    if policy.shape != tuple(shape):
        raise DimensionError(f"the policy to evaluate has shape {policy.shape}, expected "
                             f"{tuple(shape)}", key="synthesis")
    if policy.size and (policy.min() < 0 or policy.max() >= n_inputs):
        raise DimensionError(f"the policy to evaluate has input indices outside [0, {n_inputs})",
                             key="synthesis")
    return policy


def _neighbourhood(abstraction: Abstraction, spec: Spec, epsilon: float,
                   charges_rounding: bool) -> tuple[np.ndarray, float]:
    """Q'_ε as a mask ``(n_cells, |Q|, |Q|)``, and the rounding of the outputs ŷ it charged.

    Q'_ε holds every letter within ε of the exact output ĥ(x̂): an operator that charges rounding
    widens ε by the rounding of ŷ = ĥ(x̂) (0 mostly), rounded up."""
    y_hat = abstraction.game.output(abstraction.centers)
    y_err = abstraction.game.output_rounding(abstraction.centers) if charges_rounding else 0.0
    eps_nbh = float(epsilon) if y_err == 0.0 else float(np.nextafter(float(epsilon) + y_err, np.inf))
    return spec.neighbourhood(y_hat, eps_nbh), y_err


def _product_facts(spec: Spec, n_cells: int) -> ProductFacts:
    """F, the live states, φ's successors and the problem kind of the DFA, for the value convention."""
    dfa = spec.dfa
    accepting = dfa.accepting_mask()
    return ProductFacts(accepting=accepting, live=dfa.can_reach_accepting() & ~accepting,
                        sink_next=np.asarray(dfa.delta[:, spec.sink_letter]),
                        satisfaction=spec.problem == "satisfaction", n_cells=n_cells)


def _nearest_zero(points: np.ndarray) -> int:
    return int(np.argmin(np.linalg.norm(points, axis=1)))


def index_dtypes(n_u: int, n_w: int) -> tuple[type, type]:
    """The integer dtypes of the policy (indices into Û′, ``n_u`` inputs) and of λ* (indices into Ŵ, ``n_w``).

    The smallest that hold every index, so that the tables of a long horizon stay small; the
    Monte Carlo kernel is compiled for these dtypes (:mod:`repro.core.precompile` needs them
    before the synthesis has run).
    """
    return (np.int16 if n_u < 2**15 else np.int32), (np.int8 if n_w < 2**7 else np.int16)


def check_rounding_charge(rounding: float, steps: int, share: float = SynthesisSchema.max_rounding_share) -> None:
    """Refuse a certificate whose rounding charge would take more than ``share`` of the probability.

    The sound operator subtracts (adds) the per-step bound ``rounding`` of the float error of
    Σ V T̂ (:attr:`~repro.core.abstraction.Abstraction.rounding_bound`) at each of ``steps`` steps.
    When steps·rounding exceeds ``share`` (``synthesis.max_rounding_share``), the float arithmetic
    cannot resolve this problem well enough for a certificate worth having: the run is refused
    rather than certifying something useless without a word.

    Raises
    ------
    ConfigError
        ``synthesis.max_rounding_share`` outside (0, 1], or a charge above it.
    """
    share = float(share)
    if not (math.isfinite(share) and 0.0 < share <= 1.0):
        raise ConfigError(f"synthesis.max_rounding_share = {share} is not in (0, 1]", key="synthesis.max_rounding_share",
                          fix="give the largest share of the probability the rounding charge may take, e.g. 0.01")
    total = float(rounding) * int(steps)
    if not total <= share:
        raise ConfigError(
            f"the floating-point error of the Bellman sums is bounded by {float(rounding):.3g} per step, "
            f"{total:.3g} over {int(steps)} steps: more than the share {share:g} of the probability that "
            "synthesis.max_rounding_share allows (the means, or the Gaussian masses at this σ, cannot be "
            "computed accurately enough in double precision for a certificate)",
            key="synthesis.max_rounding_share",
            fix="make the noise wider relative to the model's terms (σ against |F x̂|, the number of inputs), "
                "rescale the model, or raise synthesis.max_rounding_share if a weaker certificate will do")


def synthesize(abstraction: Abstraction, spec: Spec, epsilon: float, delta: float, *,
               operator: str | BellmanOperator = "sound", policy: np.ndarray | None = None,
               store_adversary: bool = True, progress: bool | None = None,
               max_rounding_share: float = SynthesisSchema.max_rounding_share) -> SynthesisResult:
    """Run the robust-satisfaction or worst-case-violation operator for H steps.

    Parameters
    ----------
    abstraction
        The finite abstraction D̂ (grid, Û′, Ŵ and its transition operator).
    spec
        The property (A, H) with its labelling and problem kind.
    epsilon, delta
        ε of the relation (it sizes Q'_ε) and δ.
    operator
        A :class:`~repro.core.operators.BellmanOperator` or its name: ``"sound"`` (default; a
        bound under Theorem 4.5 alone) or ``"paper"`` (eqs. (5.9)/(5.17), valid under
        Assumption 5.2); see the module docstring and :mod:`repro.core.operators`.  An object
        brings its own value convention (:data:`repro.baselines.haesaert.HAESAERT`).
    policy
        A Markov policy ρ, shape ``(H, |Q|, n_cells)`` (indices into Û′), to *evaluate*
        against the worst-case Player II instead of optimising over û.
    store_adversary
        Keep the table λ*_k(x̂, q, û) (|Q|·n_cells·|Û′| entries per step).
    progress
        Show a progress bar; default: only on an interactive terminal outside CI.
    max_rounding_share
        ``synthesis.max_rounding_share``: an operator that charges the rounding of Σ V T̂ refuses a
        problem whose charge over the horizon exceeds this (:func:`check_rounding_charge`).

    Returns
    -------
    SynthesisResult

    Raises
    ------
    ConfigError
        δ outside [0, 1) (``relation.delta``), or a problem kind the operator is not defined for
        (``spec.problem``).
    DimensionError
        A policy to evaluate of the wrong shape or with indices outside Û′ (:func:`checked_policy`).

    Examples
    --------
    The counterexample to Assumption 5.2 (``experiment=counterexample_assumption_5_2``):

    >>> from repro.framework.testing import counterexample
    >>> game, reduction, relation, abstraction, spec = counterexample()
    >>> cell = int(abstraction.grid.locate([0.0])[0])
    >>> round(float(synthesize(abstraction, spec, relation.epsilon, relation.delta, operator="paper").V[0, cell]), 4)
    0.1842
    >>> float(synthesize(abstraction, spec, relation.epsilon, relation.delta).V[0, cell])
    0.0
    """
    op = operator_named(operator)
    if not 0.0 <= float(delta) < 1.0:
        raise ConfigError(f"δ = {delta} is not in [0, 1)", key="relation.delta")
    if spec.problem not in op.problems:
        raise ConfigError(f"the {op.name} operator is defined for {' and '.join(op.problems)} problems, and "
                          f"{spec.name} is a {spec.problem} problem", key="spec.problem")
    t0 = time.perf_counter()
    dfa = spec.dfa
    nq, n_x, H = dfa.n_states, abstraction.grid.size, spec.horizon
    n_u, n_w = abstraction.u_hat.shape[0], abstraction.w_hat.shape[0]
    satisfaction = spec.problem == "satisfaction"
    if policy is not None:
        policy = checked_policy(policy, (H, nq, n_x), n_u)

    nbh, y_err = _neighbourhood(abstraction, spec, epsilon, op.charges_rounding)   # (n_x, q, q')
    product = _product_facts(spec, n_x)
    rows = op.updated_states(product)                   # the DFA states each step computes
    nbh_rows = nbh[:, rows, :]                          # (n_x, R, q')

    # the kernel's dropped tail mass is violation
    tail = 0.0 if satisfaction else float(abstraction.dropped_mass_bound)
    rounding = float(abstraction.rounding_bound) if op.charges_rounding else 0.0
    if op.charges_rounding:
        check_rounding_charge(rounding, H, max_rounding_share)
    step = op.transform(float(delta), rounding, satisfaction)     # V ← clip(scale·E* + offset, 0, 1)
    scale, offset = step.scale, step.offset

    V, V_phi = op.initial_values(product)
    u_dtype, w_dtype = index_dtypes(n_u, n_w)
    out_policy = (policy.astype(u_dtype) if policy is not None else
                  np.full((H, nq, n_x), _nearest_zero(abstraction.u_hat), dtype=u_dtype))
    adversary = np.zeros((H, nq, n_x, n_u), dtype=w_dtype) if store_adversary else None
    V_rows = np.empty((rows.size, n_x))
    no_policy = np.zeros((0, 0), dtype=np.int64)
    u_star = np.empty((rows.size, n_x), dtype=np.int64)
    w_star = np.empty((rows.size, n_x, n_u), dtype=np.int64)
    dead_value = 0.0

    show = progress_enabled() if progress is None else progress
    threads = _ThreadChoice(H)
    # BLAS threads spin after each call and starve the compiled kernels: one is enough here.
    with threadpool_limits(limits=1, user_api="blas"):
        try:
            for n in tqdm(range(H), desc=f"Bellman {spec.name}", disable=not show, leave=False):
                threads.start()
                k = H - n - 1
                dead_value = op.dead_value(dead_value, delta, satisfaction)
                w_phi = None
                if rows.size:
                    W, w_phi = op.values_before_step(V, V_phi, product, rows)
                    V_eff = neighbourhood_extreme(W, nbh_rows, minimise=satisfaction)   # (R, n_x)
                    E = abstraction.expect(V_eff, w_phi)                               # (R, n_x, n_u, n_w)
                    # + the dropped tail, the saddle (ρ's input when evaluating), scale and offset, the
                    # rounding of that addition towards the safe side (step.outward), clip to [0, 1]: one pass
                    fixed = (no_policy if policy is None
                             else np.ascontiguousarray(policy[k, rows], dtype=np.int64))
                    _saddle(E, tail, scale, offset, satisfaction, step.outward, fixed, V_rows, u_star, w_star)
                    if policy is None:
                        out_policy[k, rows] = u_star
                    if adversary is not None:
                        adversary[k, rows] = w_star
                V, V_phi = op.values_after_step(V_rows, V, V_phi, w_phi, product, rows, dead_value, step)
                threads.stop()
        finally:
            threads.close()

    for table in (V, V_phi, out_policy, adversary):     # ours alone: sealed in place, not copied
        if table is not None and table.base is None:
            table.setflags(write=False)
    return SynthesisResult(problem=spec.problem, V=V, V_phi=V_phi, policy=out_policy,
                           adversary=adversary, epsilon=float(epsilon), delta=float(delta),
                           operator=op.name, evaluated=policy is not None,
                           seconds=time.perf_counter() - t0,
                           meta={"live_states": [dfa.states[i] for i in np.flatnonzero(product.live)],
                                 "dead_states": [dfa.states[i] for i in np.flatnonzero(product.dead)],
                                 "dropped_mass_bound": tail,
                                 "rounding_bound_per_step": rounding,
                                 "output_rounding": y_err,
                                 "kernel_band_entries": int(abstraction.kernel.band_entries),
                                 "kernel_seconds": float(getattr(abstraction, "kernel_seconds", 0.0))})
