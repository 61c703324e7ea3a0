"""The game class of the paper (Section 4, eq. (4.1)), with an optional affine term c.

    x(k+1) = A x(k) + B u(k) + E φ(F x(k)) + D w(k) + R ς(k) + c,
    y(k)   = C x(k),

with ς(k) i.i.d. standard normal in R^d, a scalar nonlinearity φ whose slopes
lie in [b_lo, b_hi], a compact input box U of Player I and a compact box W of
Player II.  W = {0} (a box with lo = hi = 0) means there is no adversary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable

import numpy as np

from repro.errors import ConfigError, DimensionError


@dataclass(frozen=True)
class Nonlinearity:
    """A scalar nonlinearity φ of the games x⁺ = Ax + Bu + Eφ(Fx) + Dw + Rς, with what each layer needs.

    Parameters
    ----------
    name
        The name a config gives (``model.nonlinearity``).
    fn
        φ elementwise on numpy arrays (:meth:`Game.mean`).
    slope
        Global bounds [b_lo, b_hi] of the slopes (φ(c) − φ(d))/(c − d) (eq. (4.3)).
    sup
        An upper bound of |φ| over the reals (the rounding bound of the kernel and γ5 of the verifier
        use min(sup, |F x|)); every registered φ has φ(0) = 0 and slopes in [−1, 1], so |φ(z)| ≤ |z|.
    code
        The code of φ in the compiled kernels (:func:`repro.core.controller._phi`, ``_slope``) and in
        the exported controllers (:mod:`repro.export.runtime`, ``templates/controller.c.j2``); each
        compiled copy is pinned to ``fn`` by ``tests/test_nonlinearity_registry.py``.
    arb
        The method of a python-flint ``arb`` ball that evaluates φ (None: φ ≡ 0), for the exact verifier.
    float_rel
        The float model of ``fn`` that the rounding bound of the kernel rests on: for every float z,
        |fn(z) − φ(z)| ≤ float_rel·u·|φ(z)| + 2⁻¹⁰⁷⁴ (u = 2⁻⁵³).  numpy's sin and tanh are within 1u and
        1.6u of φ on this machine's SIMD code paths (tests/test_rounding.py checks the model against
        arb on random arguments from 1e-300 to 1e18); 8 (four ulps, the accuracy numpy's vectorised
        float64 functions promise) leaves room for other CPUs.
    """

    name: str
    fn: Callable[[np.ndarray], np.ndarray]
    slope: tuple[float, float]
    sup: float
    code: int
    arb: str | None
    float_rel: float = 0.0


#: The nonlinearities known by name: the one registry (a new φ is one entry here, its compiled
#: twin in the kernels' ``_phi``/``_slope`` and the exported controllers, and a row of the registry test).
NONLINEARITIES: dict[str, Nonlinearity] = {n.name: n for n in (
    Nonlinearity("zero", lambda z: np.zeros_like(np.asarray(z, dtype=float)), (0.0, 0.0), 0.0, 0, None),
    Nonlinearity("sin", np.sin, (-1.0, 1.0), 1.0, 1, "sin", float_rel=8.0),
    Nonlinearity("tanh", np.tanh, (0.0, 1.0), 1.0, 2, "tanh", float_rel=8.0),
)}


@dataclass(frozen=True)
class Box:
    """A compact axis-aligned box ``{z : lo <= z <= hi}``.

    Parameters
    ----------
    lo, hi
        Lower and upper corners, of equal length, with ``lo <= hi``.
    """

    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        lo = np.atleast_1d(np.asarray(self.lo, dtype=float))
        hi = np.atleast_1d(np.asarray(self.hi, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 1:
            raise DimensionError(f"box corners have shapes {lo.shape} and {hi.shape}",
                                 fix="give lo and hi as vectors of the same length")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError(f"box has a non-finite corner: lo={lo.tolist()}, hi={hi.tolist()}",
                              fix="every box (inputs, region) must be compact: give finite corners")
        if np.any(lo > hi):
            raise ConfigError(f"box has lo > hi: lo={lo.tolist()}, hi={hi.tolist()}",
                              fix="swap the corners")
        object.__setattr__(self, "lo", frozen(lo))
        object.__setattr__(self, "hi", frozen(hi))

    @property
    def dim(self) -> int:
        """Dimension of the box."""
        return self.lo.size

    @property
    def is_point(self) -> bool:
        """True when the box is a single point (for example W = {0})."""
        return bool(np.all(self.lo == self.hi))

    def contains(self, z: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Elementwise membership of the points ``z`` (last axis = coordinates)."""
        z = np.asarray(z, dtype=float)
        return np.all((z >= self.lo - tol) & (z <= self.hi + tol), axis=-1)

    def vertices(self) -> np.ndarray:
        """All 2**dim corners, shape ``(2**dim, dim)`` (duplicates removed)."""
        grids = np.meshgrid(*[np.unique([a, b]) for a, b in zip(self.lo, self.hi)],
                            indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=-1)


#: The largest magnitude of a model matrix entry: products and Gram matrices of entries beyond it
#: (the reduction's least squares, the kernel's means) overflow double precision.
MAX_ENTRY = 1e100


def config_matrix(value, name: str, rows: int | None = None, cols: int | None = None,
                  key: str | None = None) -> np.ndarray:
    """A matrix from a config value, never reshaped silently.

    Accepted: a nested list (2-D) of the expected shape; a scalar for a 1 × 1 matrix; a flat
    list only where its orientation is forced — a column of ``rows`` entries when the
    column count may be 1, or a row of ``cols`` entries when the row count may be 1.
    ``rows``/``cols`` None mean "any".

    Raises
    ------
    ConfigError
        For a non-numeric or non-finite entry, or one beyond ±:data:`MAX_ENTRY`.
    DimensionError
        For any other shape, naming the key and the expected shape.
    """
    key = key or f"model.{name}"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} is not a numeric matrix: {value!r}", key=key,
                          fix="give it as a nested list of numbers, e.g. [[1.0, 0.0], [0.0, 1.0]]") from None
    want = f"({rows if rows is not None else '*'}, {cols if cols is not None else '*'})"
    if arr.ndim == 0 and rows in (None, 1) and cols in (None, 1):
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        if rows is not None and arr.size == rows and cols in (None, 1):
            arr = arr.reshape(rows, 1)
        elif cols is not None and arr.size == cols and rows in (None, 1):
            arr = arr.reshape(1, cols)
        else:
            raise DimensionError(f"{name} is a flat list of {arr.size} numbers; expected shape {want}",
                                 key=key, fix="write the matrix as a nested list of rows")
    if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise DimensionError(f"{name} has shape {arr.shape}, expected {want}", key=key,
                             fix="check the dimensions of the model matrices")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0].tolist()
        raise ConfigError(f"{name} has non-finite entries ({name}{bad} = {arr[tuple(bad)]})", key=key,
                          fix=f"give {key} finite numbers (no nan, inf)")
    if np.any(np.abs(arr) > MAX_ENTRY):
        bad = np.argwhere(np.abs(arr) > MAX_ENTRY)[0].tolist()
        raise ConfigError(f"{name}{bad} = {arr[tuple(bad)]:g} is beyond ±{MAX_ENTRY:g}: products of such entries "
                          "overflow double precision", key=key,
                          fix="rescale the model (other units for states and inputs) so that its entries are "
                              f"below {MAX_ENTRY:g} in magnitude")
    return arr


def _matrix(value, name: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    return frozen(config_matrix(value, name, rows, cols))


def _sqrt_above(value: Fraction) -> float:
    """The smallest float ≥ √value (value ≥ 0 rational)."""
    if value == 0:
        return 0.0
    s = math.sqrt(float(value))
    while Fraction(s) ** 2 < value:
        s = math.nextafter(s, math.inf)
    while s > 0 and Fraction(math.nextafter(s, -math.inf)) ** 2 >= value:
        s = math.nextafter(s, -math.inf)
    return s


def fixed_matmul(A, B) -> np.ndarray:
    """A @ B summed over the inner index in a fixed order with elementwise operations (no BLAS), so
    that the result is the same on every machine (BLAS kernels differ in FMA and blocking)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    out = np.zeros(A.shape[:-1] + B.shape[1:])
    for k in range(A.shape[-1]):
        out = out + A[..., k, None] * B[k]
    return out


def frozen(value, dtype=float) -> np.ndarray:
    """A read-only copy: the objects behind a certificate own their arrays, so that a caller's
    later edit of its own array changes nothing, and an edit of ours raises."""
    arr = np.array(value, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Game:
    """A nonlinear stochastic game ``D = (A, B, C, D, E, F, R, φ)`` with input boxes.

    Parameters
    ----------
    A, B, C, D, E, F, R
        System matrices of shapes (s,s), (s,m), (q,s), (s,p), (s,1), (1,s), (s,d).
    c
        The constant term (s,) of affine dynamics; None is 0.
    U, W
        Input boxes of Player I (dimension m) and Player II (dimension p).
    nonlinearity
        Name of φ in :data:`NONLINEARITIES`.
    slope_bounds
        ``(b_lo, b_hi)`` with ``b_lo <= b_hi``; defaults to the bounds of φ.
    name
        A label for reports.

    Examples
    --------
    >>> from repro.core.models import Box, Game
    >>> g = Game(A=[[1.0, 0.05], [0.0, 1.0]], B=[[0.01225], [0.49]], C=[[1.0, 0.0]], D=[[0.00125], [0.05]],
    ...          E=[0, 0], F=[0, 0], R=[[0.02, 0.0], [0.0, 0.02]], U=Box([-0.25], [0.25]), W=Box([-0.6], [0.6]))
    >>> (g.s, g.m, g.p, g.d, g.q), g.has_adversary
    ((2, 1, 1, 2, 1), True)
    >>> g.mean([0.1, 0.0], [0.1], [0.0])
    array([0.101225, 0.049   ])
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    F: np.ndarray
    R: np.ndarray
    U: Box
    W: Box
    nonlinearity: str = "zero"
    slope_bounds: tuple[float, float] | None = None
    name: str = "game"
    c: np.ndarray | None = None
    _phi: Callable = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        A = _matrix(self.A, "A")
        s = A.shape[0]
        if A.shape != (s, s):
            raise DimensionError(f"A must be square, got shape {A.shape}", key="model.A",
                                 fix="give model.A as s rows of s numbers")
        B = _matrix(self.B, "B", rows=s)
        C = _matrix(self.C, "C", cols=s)
        D = _matrix(self.D, "D", rows=s)
        E = _matrix(self.E, "E", rows=s, cols=1)
        F = _matrix(self.F, "F", rows=1, cols=s)
        R = _matrix(self.R, "R", rows=s)
        if self.U.dim != B.shape[1]:
            raise DimensionError(f"U has dimension {self.U.dim} but B has {B.shape[1]} columns",
                                 key="model.U", fix="give model.U one bound per column of model.B")
        if self.W.dim != D.shape[1]:
            raise DimensionError(f"W has dimension {self.W.dim} but D has {D.shape[1]} columns",
                                 key="model.W", fix="give model.W one bound per column of model.D")
        if self.nonlinearity not in NONLINEARITIES:
            raise ConfigError(f"unknown nonlinearity {self.nonlinearity!r}", key="model.nonlinearity",
                              fix=f"use one of {sorted(NONLINEARITIES)}")
        phi = NONLINEARITIES[self.nonlinearity]
        fn, (b_lo, b_hi) = phi.fn, phi.slope
        bounds = (b_lo, b_hi) if self.slope_bounds is None else tuple(map(float, self.slope_bounds))
        if len(bounds) != 2 or not all(np.isfinite(bounds)):
            raise ConfigError(f"slope bounds {bounds} are not two finite numbers", key="model.slope_bounds",
                              fix=f"give model.slope_bounds=[b_lo,b_hi] (φ = {self.nonlinearity}: [{b_lo:g},{b_hi:g}]), "
                                  "or null")
        if bounds[0] > bounds[1]:
            raise ConfigError(f"slope bounds {bounds} have b_lo > b_hi", key="model.slope_bounds",
                              fix=f"swap them: model.slope_bounds=[{bounds[1]:g},{bounds[0]:g}]")
        if bounds[0] > b_lo or bounds[1] < b_hi:
            raise ConfigError(
                f"slope bounds [{bounds[0]:g}, {bounds[1]:g}] do not hold for φ = {self.nonlinearity}, whose "
                f"slopes (φ(c) − φ(d))/(c − d) range over [{b_lo:g}, {b_hi:g}] (eq. (4.3))",
                key="model.slope_bounds", fix=f"use bounds containing [{b_lo:g}, {b_hi:g}], or null")
        offset = frozen(np.zeros(s) if self.c is None else _matrix(self.c, "c", rows=s, cols=1).ravel())
        for name, value in dict(A=A, B=B, C=C, D=D, E=E, F=F, R=R, c=offset).items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "slope_bounds", bounds)
        object.__setattr__(self, "_phi", fn)

    def to_config(self) -> dict[str, Any]:
        """The ``model`` config block that :meth:`from_config` turns back into this game (plain lists)."""
        return {"name": self.name, "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
                "D": self.D.tolist(), "E": self.E.tolist(), "F": self.F.tolist(), "R": self.R.tolist(),
                "c": self.c.tolist(), "nonlinearity": self.nonlinearity, "slope_bounds": list(self.slope_bounds),
                "U": {"lo": self.U.lo.tolist(), "hi": self.U.hi.tolist()},
                "W": {"lo": self.W.lo.tolist(), "hi": self.W.hi.tolist()}}

    # dimensions -----------------------------------------------------------
    @property
    def s(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Dimension of Player I's input."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Dimension of Player II's input."""
        return self.D.shape[1]

    @property
    def d(self) -> int:
        """Dimension of the noise ς."""
        return self.R.shape[1]

    @property
    def q(self) -> int:
        """Output dimension."""
        return self.C.shape[0]

    @property
    def has_adversary(self) -> bool:
        """False when W = {0}."""
        return not (self.W.is_point and np.all(self.W.lo == 0))

    # dynamics -------------------------------------------------------------
    def phi(self, z: np.ndarray) -> np.ndarray:
        """The scalar nonlinearity φ, elementwise."""
        return self._phi(np.asarray(z, dtype=float))

    @property
    def is_nonlinear(self) -> bool:
        """True when the term E φ(F x) is present and φ has a non-zero slope."""
        return bool(np.any(self.E @ self.F != 0)) and tuple(self.slope_bounds) != (0.0, 0.0)

    @property
    def is_affine(self) -> bool:
        """True when the constant term c is not zero."""
        return bool(np.any(self.c != 0))

    def mean(self, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Noise-free successor ``A x + B u + E φ(F x) + D w + c`` (batched on leading axes)."""
        x = np.asarray(x, dtype=float)
        fx = x @ self.F.T  # (..., 1)
        return x @ self.A.T + np.asarray(u, float) @ self.B.T + self.phi(fx) @ self.E.T \
            + np.asarray(w, float) @ self.D.T + self.c

    def step(self, x: np.ndarray, u: np.ndarray, w: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """One transition with the given standard-normal noise sample ς."""
        return self.mean(x, u, w) + np.asarray(noise, float) @ self.R.T

    def output(self, x: np.ndarray) -> np.ndarray:
        """Output map ``y = C x``, summed in a fixed order with elementwise operations.

        Not a BLAS product: its kernels (FMA or not, blocking) differ between CPUs in the last
        bit, and the outputs of the cell centres decide labels and Q'_ε, so they must be the same
        on every machine.
        """
        return fixed_matmul(np.asarray(x, dtype=float), self.C.T)

    def output_rounding(self, x: np.ndarray) -> float:
        """A float ≥ max over the rows of x of ‖fl(Cx) − Cx‖₂: how far :meth:`output` may be from the exact
        output of the float states (exact, in rational arithmetic on the distinct rows; 0.0 when exact).

        Q'_ε must hold every letter within ε of the *exact* ĥ(x̂); the synthesis widens ε by this.
        """
        x = np.asarray(x, dtype=float).reshape(-1, self.s)
        cols = np.flatnonzero(np.any(self.C != 0, axis=0))
        rows = np.unique(x[:, cols], axis=0) if x.size else np.zeros((0, cols.size))
        full = np.zeros((rows.shape[0], self.s))
        full[:, cols] = rows
        y = self.output(full)
        C = [[Fraction(float(v)) for v in row] for row in self.C]
        worst = Fraction(0)
        for r, yr in zip(full, y):
            rq = [Fraction(float(v)) for v in r]
            err2 = sum((Fraction(float(yr[k])) - sum(C[k][j] * rq[j] for j in cols)) ** 2 for k in range(self.q))
            worst = max(worst, err2)
        return _sqrt_above(worst)
