"""The memory guard reads the cgroup limit (issue 34): a SLURM ``--mem`` job or a container's
``--memory`` caps a run far below the host's free RAM, and the OOM killer enforces it.  In a
1.2 GB cgroup a grid estimated at 10.7 GiB was not refused, and the run was killed."""

from __future__ import annotations

from pathlib import Path

import pytest

import repro.core.resources as resources
from repro.core.resources import CGROUP_UNLIMITED, available_memory_gib, cgroup_available_bytes
from repro.errors import ReproError

GB = 10 ** 9


def tree(tmp_path: Path, proc: str, files: dict[str, str]) -> tuple[Path, Path]:
    root = tmp_path / "cgroup"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text + "\n")
    (tmp_path / "proc_cgroup").write_text(proc)
    return tmp_path / "proc_cgroup", root


def test_v2_limit_of_the_own_cgroup(tmp_path):
    proc, root = tree(tmp_path, "0::/job/step\n", {"job/step/memory.max": str(2 * GB),
                                                    "job/step/memory.current": str(GB // 2)})
    assert cgroup_available_bytes(proc, root) == 2 * GB - GB // 2


def test_v2_limit_set_on_an_ancestor_and_max_below_it(tmp_path):
    """SLURM sets the job's limit on the job's folder; the step below says ``max``."""
    proc, root = tree(tmp_path, "0::/job/step\n", {"job/memory.max": str(12 * GB // 10),
                                                    "job/memory.current": str(GB // 10),
                                                    "job/step/memory.max": "max",
                                                    "job/step/memory.current": str(GB // 20)})
    assert cgroup_available_bytes(proc, root) == 12 * GB // 10 - GB // 10


def test_v1_memory_controller_and_its_unlimited_value(tmp_path):
    proc, root = tree(tmp_path, "4:memory:/docker/abc\n1:cpu:/\n",
                      {"memory/docker/abc/memory.limit_in_bytes": str(GB),
                       "memory/docker/abc/memory.usage_in_bytes": str(GB // 4),
                       "memory/memory.limit_in_bytes": str(9223372036854771712)})
    assert cgroup_available_bytes(proc, root) == GB - GB // 4
    proc, root = tree(tmp_path / "free", "4:memory:/\n", {"memory/memory.limit_in_bytes": str(CGROUP_UNLIMITED)})
    assert cgroup_available_bytes(proc, root) is None


def test_a_container_sees_its_own_cgroup_as_the_root(tmp_path):
    """Inside a cgroup namespace /proc/self/cgroup says ``0::/`` and the limit is at the mount."""
    proc, root = tree(tmp_path, "0::/\n", {"memory.max": str(GB), "memory.current": "0"})
    assert cgroup_available_bytes(proc, root) == GB


def test_no_cgroup_information_means_no_cap(tmp_path):
    assert cgroup_available_bytes(tmp_path / "missing", tmp_path) is None
    proc, root = tree(tmp_path, "0::/a\n", {"a/memory.max": "garbage"})
    assert cgroup_available_bytes(proc, root) is None


def test_the_run_budget_is_capped_by_the_cgroup(monkeypatch):
    monkeypatch.setattr(resources, "cgroup_available_bytes", lambda *a, **k: 12 * GB // 10)
    assert available_memory_gib() == pytest.approx(1.2e9 / 2 ** 30)
    import repro

    with pytest.raises(ReproError, match="max_memory_gib") as err:
        repro.Problem.from_experiment("quadrotor_psi3", overrides=["tracking=none",
                                                                   "abstraction.eta=[0.01,0.01]"])   # ~3 GiB: fine on the host
    assert err.value.key is not None
