"""Memory and work estimates, checked before any heavy allocation.

A run is refused (exit 2, with the estimate and the keys to change) when its estimated
peak memory exceeds ``resources.max_memory_gib`` (default: 70 % of the RAM available when
the run starts) or its Monte Carlo exceeds ``resources.max_mc_steps`` realisation-steps
(``validation.n_runs`` × H; the default 1e10 is about 40 minutes of the 2-core machine the
benchmarks ran on, 27 s per 1.2e8 steps for ψ1).

The estimate counts, at 8 bytes per double: the successor means and their rest terms
(|X̂|·|Û′|·|Ŵ|·s, twice), the band tables of the kernel (at most one band of every axis per
mean), the expectation of one Bellman step (live DFA states · |X̂|·|Û′|·|Ŵ|), the value
functions, the policy (2 bytes) and adversary (1 byte) tables of all H steps, and the
Monte Carlo's buffers of one stream block (its noise H·B·d and uniform samples H·B·p).
It is an upper bound of what the engine allocates at its peak, not an exact figure.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from repro.base.schemas import ResourcesSchema
from repro.errors import ReproError

GIB = 2.0 ** 30

#: Default fraction of the available RAM a run may plan to use.
MEMORY_FRACTION = 0.7
#: Default Monte Carlo budget in realisation-steps (n_runs × H): the schema's.
MAX_MC_STEPS = ResourcesSchema.max_mc_steps


class ResourceError(ReproError, ValueError):
    """A run whose estimated memory or work exceeds the configured budget."""


#: A cgroup memory limit at or above this many bytes means "no limit" (v1 writes 2⁶³ rounded to pages).
CGROUP_UNLIMITED = 2 ** 60


def _read_int(path: Path) -> int | None:
    """The integer in a cgroup file, or None (missing, unreadable, ``max``, not a number)."""
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _cgroup_dirs(proc_cgroup: Path, root: Path) -> list[tuple[Path, str, str]]:
    """The memory cgroup folders of this process and of each ancestor, with the names of their limit
    and usage files: ``(folder, limit file, usage file)`` for v2 (``0::/path``) and v1 (``N:memory:/path``).

    The folder is looked for at ``root/<path>`` and, as inside a container whose cgroup namespace
    shows its own cgroup as ``/``, at the mount itself."""
    try:
        lines = proc_cgroup.read_text().splitlines()
    except OSError:
        return []
    out: list[tuple[Path, str, str]] = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, rel = parts
        if controllers == "":
            mounts, files = [root, root / "unified"], ("memory.max", "memory.current")
        elif "memory" in controllers.split(","):
            mounts, files = [root / "memory"], ("memory.limit_in_bytes", "memory.usage_in_bytes")
        else:
            continue
        rel_path = Path(rel.lstrip("/"))
        for mount in mounts:
            here = mount / rel_path
            while True:
                out.append((here, *files))
                if here == mount or here.parent == here:
                    break
                here = here.parent
    return out


def cgroup_available_bytes(proc_cgroup: Path | str = "/proc/self/cgroup",
                           root: Path | str = "/sys/fs/cgroup") -> int | None:
    """The memory this process's cgroups (v1 and v2, the own one and every ancestor) still allow, in
    bytes: the smallest limit − usage over the levels that set a limit; None when none does.

    A SLURM ``--mem`` job, a container's ``--memory`` or a systemd slice caps what a run may use
    far below the host's free RAM, and the kernel's OOM killer enforces it."""
    free = None
    for folder, limit_name, usage_name in _cgroup_dirs(Path(proc_cgroup), Path(root)):
        limit = _read_int(folder / limit_name)
        if limit is None or limit >= CGROUP_UNLIMITED:
            continue
        usage = _read_int(folder / usage_name) or 0
        left = max(0, limit - usage)
        free = left if free is None else min(free, left)
    return free


def available_memory_gib() -> float:
    """RAM available to a new allocation, in GiB: the host's (psutil, else /proc/meminfo, else sysconf),
    capped by what the process's memory cgroups still allow (:func:`cgroup_available_bytes`)."""
    host = _host_available_gib()
    capped = cgroup_available_bytes()
    return host if capped is None else min(host, capped / GIB)


def _host_available_gib() -> float:
    try:
        import psutil
        return psutil.virtual_memory().available / GIB
    except Exception:  # noqa: BLE001 - psutil missing or unusable: fall back
        pass
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024 / GIB
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / GIB


@dataclass(frozen=True)
class Budget:
    """The limits of a run (the ``resources`` config block)."""

    max_memory_gib: float
    max_mc_steps: float


@dataclass(frozen=True)
class Sizes:
    """The sizes that drive memory: cells, inputs, adversary inputs, state dimension, DFA, horizon."""

    cells: int
    inputs: int
    adversary_inputs: int
    state_dim: int
    dfa_states: int
    live_states: int
    horizon: int
    band_widths: tuple[int, ...] = field(default=())
    noise_dim: int = 1
    adversary_dim: int = 1


def estimate_gib(sizes: Sizes, *, store_adversary: bool = True, block_size: int = 1000,
                 with_monte_carlo: bool = True) -> dict[str, float]:
    """Estimated peak memory per part, in GiB (see the module docstring); ``total`` sums them."""
    n_means = float(sizes.cells) * sizes.inputs * sizes.adversary_inputs
    parts = {
        "means": 2.0 * n_means * sizes.state_dim * 8,
        "kernel_bands": n_means * float(sum(sizes.band_widths) or sizes.state_dim) * 8,
        "bellman_step": 2.0 * max(sizes.live_states, 1) * n_means * 8,
        "values": 3.0 * sizes.dfa_states * sizes.cells * 8,
        "policy": float(sizes.horizon) * sizes.dfa_states * sizes.cells * 2,
        "adversary": float(sizes.horizon) * sizes.dfa_states * sizes.cells * sizes.inputs
        if store_adversary else 0.0,
        "monte_carlo_block": float(sizes.horizon) * block_size * (sizes.noise_dim + sizes.adversary_dim) * 8
        if with_monte_carlo else 0.0,
    }
    out = {k: v / GIB for k, v in parts.items()}
    out["total"] = sum(out.values())
    return out


def check_memory(sizes: Sizes, budget: Budget, **kw) -> dict[str, float]:
    """Refuse a run whose estimate exceeds the budget; return the estimate otherwise.

    Raises
    ------
    ResourceError
        With the estimate, its largest parts and the keys that change them.
    """
    est = estimate_gib(sizes, **kw)
    if est["total"] > budget.max_memory_gib:
        top = sorted(((v, k) for k, v in est.items() if k != "total"), reverse=True)[:3]
        parts = ", ".join(f"{k} {v:.3g} GiB" for v, k in top)
        raise ResourceError(
            f"this run would need about {est['total']:.3g} GiB ({parts}) for {sizes.cells} cells × "
            f"{sizes.inputs} inputs × {sizes.adversary_inputs} adversary inputs, {sizes.dfa_states} DFA states "
            f"and H = {sizes.horizon}, more than resources.max_memory_gib = {budget.max_memory_gib:.3g} GiB",
            key="resources.max_memory_gib",
            fix="coarsen abstraction.eta, shrink abstraction.region or abstraction.u_prime, shorten spec.horizon, "
                "set synthesis.store_adversary=false, or raise resources.max_memory_gib")
    return est


def check_monte_carlo(n_runs: int, horizon: int, budget: Budget) -> None:
    """Refuse a Monte Carlo of more than ``max_mc_steps`` realisation-steps."""
    steps = float(n_runs) * float(horizon)
    if steps > budget.max_mc_steps:
        raise ResourceError(
            f"the Monte Carlo would simulate {n_runs:.3g} runs × H = {horizon} = {steps:.3g} steps, more than "
            f"resources.max_mc_steps = {budget.max_mc_steps:.3g} (about 40 minutes per 1e10 on 2 cores)",
            key="validation.n_runs", fix="lower validation.n_runs, or raise resources.max_mc_steps")
