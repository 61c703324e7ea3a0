"""The Monte Carlo kernels compiled in a child process during the synthesis (repro.core.precompile).

The child only helps if it compiles the very signatures the run's Monte Carlo then calls: they
are computed on a controller with a stand-in policy before the synthesis has run, and checked
here against the calls the Monte Carlo makes with the real synthesis (fresh, and loaded from
the result cache), for every adversary.  A child started on an empty numba cache must fill it
so that the run's process loads the kernels instead of compiling them.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from repro.core import controller as ctl
from repro.core.precompile import Precompile, is_cached, monte_carlo_jobs
from repro.core.validation import STRONG_ADVERSARIES, monte_carlo
from repro.framework.cache import cached, content_key
from test_montecarlo_kernel import AVOID, _controller

SRC = Path(__file__).resolve().parents[1] / "src"


def _jobs(c, adversaries=STRONG_ADVERSARIES, latency=True):
    return monte_carlo_jobs(c.game, c.abstraction, c.spec, c.relation, None, adversaries,
                            store_adversary=True, latency=latency)


def _calls(monkeypatch, c, synthesis, adversaries=STRONG_ADVERSARIES):
    """The (kernel, signature) pairs the Monte Carlo calls for each adversary, with the latency step."""
    block, step = ctl._simulate_block_kernel, ctl._step_kernel
    seen = []

    def block_spy(*args):
        seen.append(("block", tuple(block.typeof_pyval(a) for a in args)))
        return block(*args)

    def step_spy(*args):
        seen.append(("step", tuple(step.typeof_pyval(a) for a in args)))
        u, tab = args[15], args[12]
        seen.append(("input_fault", tuple(ctl._input_fault.typeof_pyval(a) for a in (u, tab.u_lo, tab.u_hi))))
        return step(*args)

    monkeypatch.setattr(ctl, "_simulate_block_kernel", block_spy)
    monkeypatch.setattr(ctl, "_step_kernel", step_spy)
    try:
        for adversary in adversaries:
            monte_carlo(c.game, c.abstraction, c.spec, c.relation, synthesis, None, [0.1, -0.1], n_runs=20,
                        block_size=10, adversary=adversary, executor="serial", latency_steps=3, n_samples=2)
    finally:
        monkeypatch.undo()
    return seen


@pytest.mark.parametrize("D", [((0.0,), (0.1,)), ((0.0,), (0.0,))], ids=["player-II", "no-player-II"])
def test_the_stand_in_compiles_exactly_what_the_monte_carlo_calls(monkeypatch, D):
    c = _controller("sin", 5, AVOID, D=D)
    jobs = _jobs(c)
    calls = _calls(monkeypatch, c, c.synthesis)
    assert set(calls) == set(jobs)
    assert len(set(jobs)) == len(jobs)
    # uniform, extremes and worst_case share one kernel; greedy has its own (the greedy tables)
    assert sum(name == "block" for name, _ in jobs) == (2 if c.game.has_adversary else 1)


def test_a_synthesis_from_the_result_cache_calls_the_same_kernels(monkeypatch, tmp_path):
    c = _controller("tanh", 4, AVOID)
    cfg = {"enabled": True, "dir": str(tmp_path)}
    key = content_key("test-precompile", 1)
    first, hit = cached("synthesis", key, lambda: c.synthesis, cfg, kind="SynthesisResult")
    loaded, hit = cached("synthesis", key, lambda: pytest.fail("the entry was stored"), cfg, kind="SynthesisResult")
    assert hit
    assert set(_calls(monkeypatch, c, loaded, ["uniform", "greedy"])) == set(_jobs(c, ["uniform", "greedy"]))


def test_no_child_when_the_cache_holds_every_kernel(monkeypatch):
    c = _controller("zero", 3, AVOID)
    _calls(monkeypatch, c, c.synthesis, ["uniform"])          # compiled or loaded in this process
    jobs = _jobs(c, ["uniform"])
    assert all(is_cached(*job) for job in jobs)
    with Precompile.start(jobs) as warm:
        assert warm.process is None and not warm.wait()


CHILD_RUN = """
    import numpy as np
    from repro.core import controller as ctl
    from repro.core.precompile import Precompile, _StandIn, is_cached, monte_carlo_jobs
    from repro.core.synthesis import index_dtypes
    from test_montecarlo_kernel import AVOID, _problem
    g, ab, spec, rel = _problem("sin", 3, AVOID)     # no synthesis: its kernels would compile here too
    u_dtype, _ = index_dtypes(ab.u_hat.shape[0], ab.w_hat.shape[0])
    policy = np.zeros((3, spec.dfa.n_states, ab.grid.size), u_dtype)
    c = ctl.RefinedController(g, ab, spec, rel, _StandIn(policy=policy, adversary=None))
    jobs = monte_carlo_jobs(g, ab, spec, rel, None, ["uniform"], store_adversary=False, latency=False)
    assert not any(is_cached(*job) for job in jobs), "the cache folder was not empty"
    with Precompile.start(jobs) as warm:
        assert warm.process is not None
        assert warm.wait(), "the child failed"
    assert all(is_cached(*job) for job in jobs)
    sim = c.simulator("uniform")
    x0 = np.array([0.1, -0.1])
    sim.run(x0, c.initial_cell(x0), np.zeros((3, 4, c.game.d)), np.full((3, 4, c.game.p), 0.5))
    kernel = ctl._simulate_block_kernel
    print("misses", sum(kernel.stats.cache_misses.values()), "hits", sum(kernel.stats.cache_hits.values()))
"""


def test_a_child_fills_an_empty_cache_and_the_run_loads_from_it(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               PYTHONPATH=os.pathsep.join([str(SRC), str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(CHILD_RUN)], env=env, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-4:] == ["misses", "0", "hits", "1"], out.stdout


def test_the_child_never_imports_from_the_working_directory(tmp_path, monkeypatch):
    """A ``repro/`` planted in the working directory is not what the child imports (``-P``, and the
    parent's package first on its path): its code never runs (issue 34)."""
    import repro.core.precompile as pre

    marker = tmp_path / "planted_code_ran"
    plant = tmp_path / "cwd" / "repro"
    (plant / "core").mkdir(parents=True)
    code = f"open({str(marker)!r}, 'w').write('ran')\n"
    for f in (plant / "__init__.py", plant / "core" / "__init__.py", plant / "core" / "precompile.py"):
        f.write_text(code)
    monkeypatch.chdir(tmp_path / "cwd")
    monkeypatch.setattr(pre, "is_cached", lambda *job: False)
    with Precompile.start([("no_such_kernel", ())]) as child:
        assert child.process is not None
        assert not child.wait(60)                 # the job fails in the child: the run compiles it itself
    assert not marker.exists()


def test_a_stopped_child_is_given_up_at_once_with_a_warning():
    """SIGSTOP (or a frozen NFS home) made the run wait 600 s without a word (issue 34)."""
    import signal
    import time

    proc = subprocess.Popen(["sleep", "60"])
    try:
        os.kill(proc.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        with pytest.warns(RuntimeWarning, match="is stopped"):
            assert Precompile(jobs=[("block", ())], process=proc).wait(600) is False
        assert time.monotonic() - t0 < 30
        assert proc.poll() is not None            # killed, not left behind
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
