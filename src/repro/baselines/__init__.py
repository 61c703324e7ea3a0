"""Baselines the paper compares against (Section 6.3 and 6.4)."""

from repro.baselines.grid_bound import (
    GridBound,
    dense_kernel_memory_gib,
    global_lipschitz_bound,
    global_lipschitz_constant,
    grid_bound,
    grid_bound_table,
    per_dimension_bound,
    required_eta,
)
from repro.baselines.haesaert import HAESAERT, HaesaertResult, haesaert_operator

__all__ = [
    "GridBound",
    "dense_kernel_memory_gib",
    "global_lipschitz_bound",
    "global_lipschitz_constant",
    "grid_bound",
    "grid_bound_table",
    "per_dimension_bound",
    "required_eta",
    "HAESAERT",
    "HaesaertResult",
    "haesaert_operator",
]
