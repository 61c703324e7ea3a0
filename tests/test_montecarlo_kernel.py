"""The compiled Monte Carlo kernel reproduces the pinned kernel of 0fd880c bit for bit (issue 25).

``tests/reference_montecarlo.py`` is the block kernel as it was before the time-outer rewrite
(one realisation after another).  Both run here on the same stream blocks, for every Player II
strategy, on systems whose runs reach F, leave the region (φ), breach the relation and apply
inputs outside U, and every output array (first-hit and φ times, faults, the per-step breach
counts, the kept trajectories) must be equal exactly — not to a tolerance.
"""

import numpy as np
import pytest

import reference_montecarlo as ref
from repro.core import controller as ctl
from repro.core.abstraction import Abstraction, UniformGrid, input_points
from repro.core.controller import ADVERSARY_CODES, RefinedController
from repro.core.models import Box, Game
from repro.core.synthesis import synthesize
from repro.core.validation import block_streams
from repro.relation import Relation
from repro.spec.automata import Spec

REACH = dict(name="reach", problem="satisfaction", states=["q0", "q1"], initial="q0",
             accepting=["q1"], labels={"t": "[-0.2,0.2]", "o": "else"}, sink_letter="o",
             transitions={"q0": {"t": "q1", "o": "q0"}, "q1": "q1"})
#: A safety property (violation problem): Player II's greedy choice matters (with REACH every
#: state can still reach F, no letter is bad, and the greedy adversary always plays its first candidate).
AVOID = dict(name="avoid", problem="violation", states=["ok", "bad"], initial="ok", accepting=["bad"],
             labels={"safe": "[-0.45, 0.45]", "out": "else"}, sink_letter="out",
             transitions={"ok": {"safe": "ok", "out": "bad"}, "bad": "bad"})
FIELDS = ("hit_time", "faults", "phi_time", "breach_count", "new_breach", "related_count",
          "keep_y", "keep_u", "keep_cell", "keep_q")


def _controller(nonlinearity: str, H: int, spec: dict = REACH, D=((0.0,), (0.1,))) -> RefinedController:
    """A 2-D game with φ, Player II and a narrow U, synthesised on a coarse grid (λ* stored)."""
    g, ab, spec, rel = _problem(nonlinearity, H, spec, D)
    syn = synthesize(ab, spec, rel.epsilon, rel.delta, store_adversary=True, progress=False)
    return RefinedController(g, ab, spec, rel, syn)


def _problem(nonlinearity: str, H: int, spec: dict = REACH, D=((0.0,), (0.1,))):
    """The game, abstraction, spec and relation of :func:`_controller` (nothing synthesised)."""
    g = Game(A=[[1.0, 0.1], [-0.2, 0.9]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=np.array(D),
             E=[[0.0], [0.3]], F=[[1.0, 0.5]], R=np.array([[0.06, 0.0], [0.0, 0.05]]),
             U=Box([-0.3], [0.3]), W=Box([-0.5], [0.5]), nonlinearity=nonlinearity)
    ab = Abstraction(game=g, grid=UniformGrid(Box([-0.8, -0.8], [0.8, 0.8]), [0.1, 0.1]),
                     u_hat=input_points(Box([-0.4], [0.4]), [0.1], "u"),
                     w_hat=input_points(g.W, [0.25], "w"))
    spec = Spec.from_config(dict(spec, horizon=H))
    rel = Relation(M=np.array([[2.0, 0.3], [0.3, 1.0]]), K=np.array([[-0.4, -0.3]]),
                   L=np.array([[0.2, 0.1]]) if nonlinearity != "zero" else None, epsilon=0.08, delta=0.0)
    return g, ab, spec, rel


def _run(kernel, sim, x0, cell0, noise, wu, first, n_keep):
    """``sim.run`` with the module's block kernel replaced by ``kernel``.

    ``sim.run`` passes the greedy tables only to the greedy adversary (None otherwise: the kernel
    is compiled without that code); the pinned kernel reads them in every mode and gets them always.
    """
    saved = ctl._simulate_block_kernel
    if kernel is not saved:
        pinned = kernel

        def kernel(*args):
            args = list(args)
            args[15] = sim.greedy if args[15] is None else args[15]
            return pinned(*args)
    ctl._simulate_block_kernel = kernel
    try:
        return sim.run(x0, cell0, noise, wu, first_index=first, n_keep=n_keep)
    finally:
        ctl._simulate_block_kernel = saved


@pytest.fixture(scope="module", params=["sin", "tanh", "zero"])
def controller(request):
    return _controller(request.param, H=30)


@pytest.mark.parametrize("adversary", sorted(set(ADVERSARY_CODES)))
def test_kernel_bit_identical_to_pinned_kernel(controller, adversary):
    c = controller
    sim = c.simulator(adversary)
    H, nb, first = c.horizon, 300, 1001
    seen = dict(hits=0, phi=0, breaches=0, faults=0)
    for x0, block in (([0.55, -0.3], 3), ([0.0, 0.1], 4), ([-0.7, 0.65], 5)):
        x0 = np.array(x0)
        rng = block_streams(7, block)
        noise = rng.standard_normal((H, nb, 2))
        wu = rng.random((H, nb, 1))
        new = _run(ctl._simulate_block_kernel, sim, x0, c.initial_cell(x0), noise, wu, first, first + 120)
        old = _run(ref._simulate_block_kernel, sim, x0, c.initial_cell(x0), noise, wu, first, first + 120)
        for f in FIELDS:
            a, b = getattr(new, f), getattr(old, f)
            assert a.dtype == b.dtype and a.shape == b.shape, f
            assert np.array_equal(a, b), f"{adversary}: {f} differs from the pinned kernel"
            assert a.tobytes() == b.tobytes(), f              # the floats bit for bit (signed zeros too)
        seen["hits"] += int((new.hit_time > 0).sum())
        seen["phi"] += int((new.phi_time >= 0).sum())
        seen["breaches"] += int(new.new_breach.sum())
        seen["faults"] += int(new.faults.sum())
    assert all(v > 0 for v in seen.values()), seen       # every branch of the kernel was exercised


def test_greedy_kernel_bit_identical_where_the_choice_matters():
    """The greedy adversary on a safety property: the fast choice (bounds, skipped candidates) in the kernel
    against the pinned kernel's full scan, on runs whose choices differ from one step to the next."""
    c = _controller("tanh", H=25, spec=AVOID, D=((0.1,), (0.1,)))      # w moves the output y = x1
    sim = c.simulator("greedy")
    assert int(sim.greedy.bad_n.max()) > 0
    H, nb = c.horizon, 400
    differs = []
    for x0, block in (([0.3, -0.2], 6), ([0.0, 0.1], 7), ([-0.4, 0.3], 8)):
        x0 = np.array(x0)
        rng = block_streams(11, block)
        noise = rng.standard_normal((H, nb, 2))
        new = _run(ctl._simulate_block_kernel, sim, x0, c.initial_cell(x0), noise, None, 0, nb)
        old = _run(ref._simulate_block_kernel, sim, x0, c.initial_cell(x0), noise, None, 0, nb)
        for f in FIELDS:
            assert getattr(new, f).tobytes() == getattr(old, f).tobytes(), f
        lo = c.simulator("lo").run(x0, c.initial_cell(x0), noise, None, 0, nb)     # the first candidate, always
        differs.append(lo.keep_y.tobytes() != new.keep_y.tobytes())
    assert any(differs)                    # the greedy moves are not all the first candidate's


def test_only_the_greedy_adversary_gets_the_greedy_tables(controller):
    """The kernel is specialised on ``greedy is None``: every other adversary runs a kernel compiled
    without the greedy code (half the compile time, and a tighter loop), the greedy one gets its tables."""
    from numba import types

    seen = {}
    for adversary in ("uniform", "greedy"):
        sim = controller.simulator(adversary)
        x0 = np.array([0.1, 0.0])
        saved = ctl._simulate_block_kernel

        def spy(*args, adversary=adversary):
            seen[adversary] = args[15]
            return saved(*args)
        ctl._simulate_block_kernel = spy
        try:
            sim.run(x0, controller.initial_cell(x0), np.zeros((controller.horizon, 3, 2)), None, n_keep=0)
        finally:
            ctl._simulate_block_kernel = saved
    assert seen["uniform"] is None and seen["greedy"] is not None
    kinds = {isinstance(sig[15], types.NoneType) for sig in ctl._simulate_block_kernel.signatures}
    assert kinds == {True, False}
