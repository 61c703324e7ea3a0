"""The refined controller C̃_ρ exported by ``repro``, run step by step with numpy alone.

This file is copied verbatim next to the ``.npz`` that
``repro.Solution.export_controller(path, format="npz")`` writes.  It imports nothing but
the standard library and numpy, so the controller runs wherever numpy does::

    from controller import ExportedController      # this file, renamed after the export
    ctrl = ExportedController("controller.npz")     # default: the .npz beside this file
    ctrl.certificate["guarantee"]                   # ε, δ, the relation, the grid, the spec, P_f at x0
    ctrl.reset(x0, ctrl.certificate["guarantee"]["x0_cell"])
    u = ctrl.step(x0)                               # k = 0: measure x0, get u(0)
    u = ctrl.step(x1, w0)                           # k ≥ 1: measure x(k) and Player II's w(k−1)

Each step does what ``repro.core.controller.RefinedController.step`` does, in the same order of
floating-point operations (plain Python floats, no BLAS), so both return the same inputs
bit for bit:

1. (k ≥ 1) the coupling: ς = R⁺(x(k) − A x − B u − E φ(F x) − D w − c) from the measured
   transition, x̂(k) = Π_x(Â_r x̂ + B̂_r û + Ê_r φ(F̂_r x̂) + D̂_r Π_w(w) + ĉ_r + R̂_r ς), or φ
   (cell −1, absorbing) outside the region;
2. q(k) = τ(q(k−1), L(C x(k)));
3. u(k) = ν(x(k), x̂(k), ρ_k(x̂(k), q(k))) with the interface (4.15)
   ν = (K + b L)(x − P x̂) + Q x̂ + R̃ û + G φ(F P x̂) + g_c.

At φ the policy has no entry: ν(x, x̄, û₀) with x̄ = (PᵀMP)⁻¹PᵀM x and û₀ the input of Û′
nearest 0; the certificate does not cover those steps.  An input outside U (beyond 1e-9)
is returned as computed and counted in :attr:`ExportedController.faults`.

The tables and the certificate belong together: the certificate carries the SHA-256 of the
tables (``certificate["tables"]["sha256"]``, over every array of the ``.npz`` but the
certificate, sorted by name, each as its name, dtype, shape and bytes: :func:`tables_digest`).
Loading recomputes it and refuses (:class:`TablesMismatchError`) a file whose tables do not
match, and a certificate ``.json`` (the one beside the ``.npz``, or the one passed) that
certifies other tables or differs from the certificate inside the ``.npz``.  **This is not
authentication**: anyone can recompute a plain digest, so it catches a corrupted file and
files mixed from two exports, not a deliberate edit (who edits the tables can write the
matching digest into the certificate).  Trust in the certificate rests on where the files
came from, or on checking the relation and the policy again with ``repro``.

``python <this file> [controller.npz]`` checks the tables and prints the certificate.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping

import numpy as np

#: The layout of the ``.npz`` this runtime reads (3: the certificate carries the tables' SHA-256).
FORMAT_VERSION = 3

#: What :func:`tables_digest` hashes first: the name of its encoding (``certificate["tables"]["encoding"]``).
DIGEST_ENCODING = "repro.controller.tables/npz"

#: Tolerance of the input-constraint check u ∈ U (absolute, per coordinate).
INPUT_TOL = 1e-9


class TablesMismatchError(ValueError):
    """The tables are not the ones the certificate was issued for.

    The file is corrupted, was edited, or mixes files of two exports.  Export the controller
    again.  (The digest is a checksum, not a signature: it does not prove who wrote the files.)
    """


def tables_digest(arrays: Mapping[str, Any]) -> str:
    """SHA-256 (hexadecimal) of the tables of an exported ``.npz``.

    Hashed: :data:`DIGEST_ENCODING` and a NUL, then for every array but ``certificate``, in
    the order of their names, the header ``"<name>\\0<dtype.str>\\0<shape, comma-separated>\\0<nbytes>\\0"``
    (UTF-8) and the array's bytes in C order.  A plain digest: it catches corruption and
    mix-ups, not a deliberate edit (anyone can recompute it).

    Parameters
    ----------
    arrays
        Name → array, as ``np.load`` returns them (or as the export writes them).
    """
    h = hashlib.sha256(DIGEST_ENCODING.encode() + b"\0")
    for name in sorted(arrays):
        if name == "certificate":
            continue
        a = np.asarray(arrays[name])
        head = f"{name}\0{a.dtype.str}\0{','.join(str(n) for n in a.shape)}\0{a.nbytes}\0"
        h.update(head.encode())
        h.update(a.tobytes(order="C"))
    return h.hexdigest()


def check_digest(certificate: Any, digest: str, where: str) -> None:
    """Raise :class:`TablesMismatchError` unless ``certificate["tables"]["sha256"]`` is ``digest``.

    Parameters
    ----------
    certificate
        A certificate record (parsed JSON).
    digest
        The SHA-256 of the tables at hand (:func:`tables_digest`).
    where
        What the certificate is, for the message.
    """
    record = certificate.get("tables") if isinstance(certificate, dict) else None
    want = record.get("sha256") if isinstance(record, dict) else None
    if not isinstance(want, str):
        raise TablesMismatchError(f"{where} carries no digest of the tables (certificate['tables']['sha256']), "
                                  "so nothing ties it to them; export the controller again with repro")
    if want != digest:
        raise TablesMismatchError(f"{where} was issued for other tables: it gives their SHA-256 as {want}, the "
                                  f"tables at hand hash to {digest}. The files are corrupted, edited, or mixed "
                                  "from two exports; export the controller again (a checksum, not a signature)")


def _sin(z: float) -> float:
    """sin(z) as the C library computes it: NaN at ±inf (``math.sin`` raises there)."""
    return math.nan if math.isinf(z) else math.sin(z)


def _cos(z: float) -> float:
    """cos(z) as the C library computes it: NaN at ±inf (``math.cos`` raises there)."""
    return math.nan if math.isinf(z) else math.cos(z)


def _cosh(z: float) -> float:
    """cosh(z) as the C library computes it: +inf on overflow (``math.cosh`` raises there)."""
    try:
        return math.cosh(z)
    except OverflowError:
        return math.inf


def _phi(code: int, z: float) -> float:
    """φ(z): 0 (code 0), sin (1) or tanh (2), the compiled kernel's ``_phi`` (NaN where libm gives NaN)."""
    if code == 0:
        return 0.0
    if code == 1:
        return _sin(z)
    return math.tanh(z)


def _slope(code: int, fx: float, fpx: float, fe: float, b_lo: float, b_hi: float) -> float:
    """(φ(fx) − φ(fpx))/fe without cancellation (product forms), clamped to [b_lo, b_hi].

    The compiled kernel's ``_slope`` operation for operation: 0 at fe = 0; for sin,
    cos((fx + fpx)/2)·sin(h)/h with h = fe/2, and 1 (the limit) when h rounds to 0 (fe = ±5e-324);
    for tanh, (sinh(fe)/fe)/(cosh fx · cosh fpx) for |fe| < 1 (fe ≠ 0 there: no division by 0,
    and sinh(fe) = fe for subnormal fe), else the quotient of differences.  No argument raises:
    inf and NaN give what the C library gives (NaN is not clamped).
    """
    if code == 0 or fe == 0.0:
        return 0.0
    if code == 1:
        h = 0.5 * fe
        b = _cos(0.5 * (fx + fpx)) * ((_sin(h) / h) if h != 0.0 else 1.0)
    elif abs(fe) < 1.0:
        b = (math.sinh(fe) / fe) / (_cosh(fx) * _cosh(fpx))
    else:
        b = (math.tanh(fx) - math.tanh(fpx)) / fe
    if b < b_lo:
        b = b_lo
    if b > b_hi:
        b = b_hi
    return b


class _Dyn:
    """A game's noise-free successor A x + B u + E φ(F x) + D w + c as Python lists."""

    def __init__(self, z, prefix: str, phicode: int):
        self.A = z[prefix + "A"].tolist()
        self.B = z[prefix + "B"].tolist()
        self.E = z[prefix + "E"].tolist()
        self.F = z[prefix + "F"].tolist()
        self.D = z[prefix + "D"].tolist()
        self.c = z[prefix + "c"].tolist()
        self.R = z[prefix + "R"].tolist()
        self.phicode = phicode

    def drift(self, x, u, w):
        """A x + B u + E φ(F x) + D w + c, summed in the order of the compiled kernel."""
        F0 = self.F[0]
        fx = 0.0
        for j in range(len(x)):
            fx += F0[j] * x[j]
        ph = _phi(self.phicode, fx)
        out = []
        for i in range(len(self.A)):
            Ai, Bi, Di = self.A[i], self.B[i], self.D[i]
            acc = 0.0
            for j in range(len(x)):
                acc += Ai[j] * x[j]
            for j in range(len(u)):
                acc += Bi[j] * u[j]
            acc += self.E[i][0] * ph
            for j in range(len(w)):
                acc += Di[j] * w[j]
            acc += self.c[i]
            out.append(acc)
        return out


class ExportedController:
    """C̃_ρ from an exported ``.npz``: :meth:`reset`, then one :meth:`step` per control period.

    Parameters
    ----------
    path
        The ``.npz`` written by ``export_controller``; default: the file beside this module
        with the suffix ``.npz``.
    certificate
        A certificate ``.json`` to check against the tables; default: the ``.json`` beside
        the ``.npz``, when there is one.

    Attributes
    ----------
    certificate
        What the guarantee depends on: ε, δ, the relation (M, K, L, R̃, margins), the
        reduction, the grid, the spec (DFA and labels), the guarantee with its x0, and
        ``tables``: the SHA-256 of the tables it was issued for.
    tables_sha256
        The SHA-256 of the tables as loaded (:func:`tables_digest`).

    Raises
    ------
    TablesMismatchError
        When the tables do not hash to the digest in the certificate inside the ``.npz``, or
        the certificate ``.json`` gives another digest or differs from that certificate:
        a corrupted file, an edited one, or files of two exports.  A checksum, not a
        signature: it does not catch a deliberate edit that rewrites the digest too.
    ValueError
        When the ``.npz`` is of another format version.
    """

    def __init__(self, path: str | Path | None = None, certificate: str | Path | None = None):
        path = Path(__file__).with_suffix(".npz") if path is None else Path(path)
        with np.load(path, allow_pickle=False) as npz:
            z = {name: npz[name] for name in npz.files}      # each array read (decompressed) once
        if "format_version" not in z or "certificate" not in z:
            raise TablesMismatchError(f"{path} is not a controller exported by repro (no format_version or "
                                      "certificate in it)")
        version = int(z["format_version"])
        if version != FORMAT_VERSION:
            raise ValueError(f"{path} has format version {version}; this runtime reads {FORMAT_VERSION} "
                             "(use the runtime exported with it, or export the controller again)")
        self.certificate = json.loads(str(z["certificate"]))
        self.tables_sha256 = tables_digest(z)
        check_digest(self.certificate, self.tables_sha256, f"the certificate inside {path}")
        json_path = path.with_suffix(".json") if certificate is None else Path(certificate)
        if certificate is not None or json_path.exists():
            self._check_json(json_path, path)
        code = int(z["phicode"])
        self._plant = _Dyn(z, "plant_", code)
        self._abstract = _Dyn(z, "abstract_", code)
        self.phicode = code
        for name in ("P", "M", "Pfit", "K", "L", "Q", "Rt", "G", "C", "Rpinv", "u_hat", "w_hat", "centers",
                     "b_lo", "b_hi", "b_lo_closed", "b_hi_closed", "tau"):
            setattr(self, "_" + name, z[name].tolist())
        for name in ("g_c", "u_lo", "u_hi", "g_lo", "g_hi", "g_eta", "g_shape", "b_letter", "accepting", "slope"):
            setattr(self, "_" + name, z[name].tolist())
        self.epsilon = float(z["epsilon"])
        self.u0_idx = int(z["u0_idx"])
        self.sink_letter = int(z["sink_letter"])
        self.initial_q = int(z["q_initial"])
        self.policy = np.ascontiguousarray(z["policy"])
        self.s, self.m = len(self._P), len(self._K)
        self.p = len(self._w_hat[0])
        self._state: dict | None = None

    def _check_json(self, json_path: Path, npz_path: Path) -> None:
        """The certificate ``.json`` certifies these tables and is the certificate inside the ``.npz``."""
        cert = json.loads(Path(json_path).read_text())
        check_digest(cert, self.tables_sha256, str(json_path))

        def canon(v):
            return json.dumps(v, sort_keys=True)

        if canon(cert) != canon(self.certificate):
            keys = sorted(k for k in set(cert) | set(self.certificate)
                          if canon(cert.get(k)) != canon(self.certificate.get(k)))
            raise TablesMismatchError(f"{json_path} is not the certificate inside {npz_path}: they differ at "
                                      f"{keys}. One of them was edited or comes from another export; export the "
                                      "controller again")

    # ------------------------------------------------------------------ pieces of one step
    @property
    def horizon(self) -> int:
        """The number of steps the policy covers."""
        return int(self.policy.shape[0])

    def _matvec(self, Mat, v):
        out = []
        for row in Mat:
            acc = 0.0
            for j in range(len(v)):
                acc += row[j] * v[j]
            out.append(acc)
        return out

    def _abstract_point(self, cell: int, x):
        return list(self._centers[cell]) if cell >= 0 else self._matvec(self._Pfit, x)

    def _locate(self, p) -> int:
        """Flat cell index of p, or −1 (half-open cells, the last one holds the upper edge)."""
        flat = 0
        for j in range(len(p)):
            n = self._g_shape[j]
            if p[j] == self._g_hi[j]:
                idx = n - 1
            else:
                t = (p[j] - self._g_lo[j]) / self._g_eta[j]
                if not (t >= 0 and t < n):     # floor(t) ∈ [0, n) ⟺ t ∈ [0, n); False for NaN
                    return -1
                idx = int(t)
            flat = flat * n + idx
        return flat

    def label(self, y) -> int:
        """L(y): the letter of the first box that holds y, else the sink letter."""
        for b in range(len(self._b_lo)):
            lo, hi, loc, hic = self._b_lo[b], self._b_hi[b], self._b_lo_closed[b], self._b_hi_closed[b]
            ok = True
            for j in range(len(y)):
                v = y[j]
                if not ((v >= lo[j]) if loc[j] else (v > lo[j])):
                    ok = False
                    break
                if not ((v <= hi[j]) if hic[j] else (v < hi[j])):
                    ok = False
                    break
            if ok:
                return self._b_letter[b]
        return self.sink_letter

    def _nearest(self, points, w) -> int:
        best, bd = 0, math.inf
        for i in range(len(points)):
            d = 0.0
            for j in range(len(w)):
                t = points[i][j] - w[j]
                d += t * t
            if d < bd:
                bd, best = d, i
        return best

    def interface(self, x, xh, uh):
        """ν(x, x̂, û) of (4.15)."""
        P, F0 = self._P, self._plant.F[0]
        s = len(x)
        fe = fx = fpx = 0.0
        for i in range(s):
            px = 0.0
            for j in range(len(xh)):
                px += P[i][j] * xh[j]
            fe += F0[i] * (x[i] - px)
            fx += F0[i] * x[i]
            fpx += F0[i] * px
        phi_px = _phi(self.phicode, fpx)
        b = _slope(self.phicode, fx, fpx, fe, self._slope[0], self._slope[1])
        out = []
        for r in range(len(self._K)):
            Kr, Lr, Qr, Rr = self._K[r], self._L[r], self._Q[r], self._Rt[r]
            acc = 0.0
            for i in range(s):
                px = 0.0
                for j in range(len(xh)):
                    px += P[i][j] * xh[j]
                acc += (Kr[i] + b * Lr[i]) * (x[i] - px)
            for j in range(len(xh)):
                acc += Qr[j] * xh[j]
            for j in range(len(uh)):
                acc += Rr[j] * uh[j]
            acc += self._G[r][0] * phi_px
            acc += self._g_c[r]
            out.append(acc)
        return out

    def _track(self, cell, x, u, w, xn, uh, wh, xh) -> int:
        """The coupling of Section 3: the abstract successor's cell under the recovered ς."""
        if cell < 0:
            return -1
        mean = self._plant.drift(x, u, w)
        vs = []
        for r in range(len(self._Rpinv)):
            acc = 0.0
            row = self._Rpinv[r]
            for j in range(len(x)):
                acc += row[j] * (xn[j] - mean[j])
            vs.append(acc)
        xhn = self._abstract.drift(xh, uh, wh)
        Rh = self._abstract.R
        for j in range(len(xhn)):
            acc = xhn[j]
            for r in range(len(vs)):
                acc += Rh[j][r] * vs[r]
            xhn[j] = acc
        return self._locate(xhn)

    def input_fault(self, u) -> bool:
        """u ∉ U (beyond the tolerance :data:`INPUT_TOL`)."""
        return any(u[j] < self._u_lo[j] - INPUT_TOL or u[j] > self._u_hi[j] + INPUT_TOL for j in range(len(u)))

    def related(self, x, cell: int) -> bool:
        """(x, x̂) ∈ R, i.e. ‖x − P x̂‖_M ≤ ε with x̂ the centre of ``cell`` (False at φ)."""
        if cell < 0:
            return False
        xh, P, M = self._centers[cell], self._P, self._M
        s = len(x)
        tot = 0.0
        for i in range(s):
            ei = x[i]
            for k in range(len(xh)):
                ei -= P[i][k] * xh[k]
            for j in range(s):
                ej = x[j]
                for k in range(len(xh)):
                    ej -= P[j][k] * xh[k]
                tot += ei * M[i][j] * ej
        return math.sqrt(max(tot, 0.0)) <= self.epsilon

    # ------------------------------------------------------------------ the controller
    def initial_cell(self, x0) -> int:
        """The cell of x̂0 = Π_x((PᵀMP)⁻¹PᵀM x0) (−1 for φ)."""
        return self._locate(self._matvec(self._Pfit, [float(v) for v in x0]))

    def reset(self, x0, cell0: int | None = None) -> None:
        """Start a trajectory at x0 with x̂0 in ``cell0`` (default: :meth:`initial_cell`).

        The certified start is ``certificate["guarantee"]["x0"]`` with ``["x0_cell"]``.
        """
        x0 = [float(v) for v in np.asarray(x0, float).reshape(self.s)]
        cell = self.initial_cell(x0) if cell0 is None else int(cell0)
        self._state = dict(k=0, x=x0, cell=cell, q=self.initial_q, ui=self.u0_idx, u=[0.0] * self.m, faults=0)

    def step(self, x, w_prev=None) -> np.ndarray:
        """One control step: measure x(k) (and w(k−1) for k ≥ 1), return u(k)."""
        st = self._state
        if st is None:
            raise RuntimeError("call reset(x0) first")
        k = st["k"]
        if k >= self.horizon:
            raise IndexError(f"the policy ends at the horizon {self.horizon}")
        x = [float(v) for v in np.asarray(x, float).reshape(self.s)]
        cell, q = st["cell"], st["q"]
        if k > 0:
            if w_prev is None:
                raise ValueError("step(x, w_prev) needs Player II's previous input for k >= 1")
            w = [float(v) for v in np.asarray(w_prev, float).reshape(self.p)]
            xh = self._abstract_point(cell, st["x"])
            wh = self._w_hat[self._nearest(self._w_hat, w)]
            cell = self._track(cell, st["x"], st["u"], w, x, self._u_hat[st["ui"]], wh, xh)
        q = self._tau[q][self.label(self._matvec(self._C, x))]
        xh = self._abstract_point(cell, x)
        ui = int(self.policy[k, q, cell]) if cell >= 0 else self.u0_idx
        u = self.interface(x, xh, self._u_hat[ui])
        st.update(k=k + 1, x=x, cell=cell, q=q, ui=ui, u=u, faults=st["faults"] + int(self.input_fault(u)))
        return np.array(u)

    @property
    def memory(self) -> dict:
        """Time, x, the cell of x̂ (−1 = φ), q, the û index and the faults so far."""
        return dict(self._state or {})

    @property
    def faults(self) -> int:
        """Input-constraint faults of the current trajectory."""
        return int((self._state or {}).get("faults", 0))


def main(argv: list[str] | None = None) -> int:
    """Check the tables of the exported controller against its certificate and print the certificate."""
    args = sys.argv[1:] if argv is None else argv
    ctrl = ExportedController(args[0] if args else None)
    print(json.dumps(ctrl.certificate, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
