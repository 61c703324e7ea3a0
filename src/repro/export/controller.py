"""Export the refined controller C̃_ρ out of ``repro``: an ``.npz`` and a numpy-only module, or C99.

    solution.export_controller("out/ctrl", format="npz")   # out/ctrl.npz, out/ctrl.py, out/ctrl.json
    solution.export_controller("out/ctrl", format="c")     # out/ctrl.c, out/ctrl.h, out/ctrl.json

Both carry every table :meth:`repro.core.controller.RefinedController.step` reads (the dynamics of
the game and of the abstraction, the relation's interface, the grid, the labelling, the DFA and
the policy) and the certificate the guarantee rests on: ε, δ, the relation (M, K, L, R̃ and
the verifier's margins), the reduction, the grid, the spec, and the guarantee with its x0.
Both run the step in the same order of floating-point operations as the compiled kernel, so
they return the same inputs bit for bit (C: built with ``-ffp-contract=off`` and the same libm),
also at the edges of φ and of the slope b (zero, subnormal, huge, infinite and NaN arguments).
A controller whose relation is not verified is refused: it certifies nothing.

The certificate carries the SHA-256 of the tables it was issued for (``certificate["tables"]``,
in the ``.json``, inside the ``.npz`` and in the C source): the numpy runtime recomputes it on
loading (:func:`repro.export.runtime.tables_digest`) and refuses tables, or a ``.json``, that do
not match; the C code recomputes it in ``<prefix>_check_tables()`` (:func:`c_tables_digest`:
SHA-256 over the ``static const`` tables and the scalar macros as compiled) and compares it with
``<PREFIX>_TABLES_SHA256`` of the header.  **This is not authentication**: anyone can recompute a
plain digest.  It catches a corrupted file and files mixed from two exports, not a deliberate
edit, which can rewrite the digest too.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from repro._version import __version__
from repro.core.controller import RefinedController
from repro.errors import ConfigError, RelationError
from repro.export.runtime import DIGEST_ENCODING, FORMAT_VERSION, tables_digest
from repro.framework.io import json_default, npz_bytes, write_files_atomic
from repro.spec.dfa_ops import dfa_record

#: The export formats: ``npz`` (tables + a numpy-only Python module) and ``c`` (C99 source + header).
FORMATS = ("npz", "c")
#: What :func:`c_tables_digest` hashes first (``certificate["tables"]["encoding"]`` of a C export).
C_DIGEST_ENCODING = "repro.controller.tables/c"
#: What the digest record of the certificate says it is for.
DIGEST_MEANING = ("a checksum of the tables this certificate was issued for: it catches a corrupted file and "
                  "files mixed from two exports; it is not authentication (anyone can recompute it, so a "
                  "deliberate edit can rewrite it too)")
#: File suffixes a user may give with ``path``; they are replaced by each format's own.
_SUFFIXES = (".npz", ".py", ".c", ".h", ".json")
#: The tables of :meth:`RefinedController.step_tables` that the C step reads, with their C names.
_C_DOUBLE = {**{f"{p}{k}": f"{p}{k}" for p in ("plant_", "abstract_") for k in ("A", "B", "E", "F", "D", "c", "R")},
             "P": "P_red", "M": "M_rel", "Pfit": "Pfit", "K": "K", "L": "L", "Q": "Q", "Rt": "Rt", "G": "G",
             "g_c": "g_c", "C": "C", "Rpinv": "Rpinv", "u_lo": "u_lo", "u_hi": "u_hi", "u_hat": "u_hat",
             "w_hat": "w_hat", "centers": "centers", "g_lo": "g_lo", "g_hi": "g_hi", "g_eta": "g_eta",
             "b_lo": "b_lo", "b_hi": "b_hi", "slope": "slope"}
#: The scalar macros of the C source that the digest covers (through its ``scalars`` table), in order.
_C_SCALARS = ("S", "M", "P", "ND", "NY", "SH", "MH", "NU", "NW", "NQ", "NL", "NB", "NCELL", "HORIZON",
              "PHICODE", "U0", "Q_INITIAL", "SINK_LETTER", "EPSILON")
#: The C element types of the tables and their codes in the template's digest loop.
_C_KINDS = {"double": "T_DOUBLE", "unsigned char": "T_UCHAR", "uint8_t": "T_U8", "uint16_t": "T_U16",
            "int32_t": "T_I32", "int64_t": "T_I64"}


@dataclass(frozen=True)
class ControllerExport:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    format
        ``"npz"`` or ``"c"``.
    files
        Role → path: ``tables`` and ``module`` (npz), ``source`` and ``header`` (c), ``certificate``.
    certificate
        The certificate record (also in ``files["certificate"]``), with ``tables``: the SHA-256
        of the tables it was issued for (a checksum against corruption and mix-ups, not
        authentication).
    """

    format: str
    files: dict[str, Path]
    certificate: dict[str, Any]


# ----------------------------------------------------------------------------- the certificate
def _arr(a) -> Any:
    return None if a is None else np.asarray(a, float).tolist()


def certificate_record(solution, controller: RefinedController, init) -> dict[str, Any]:
    """What the guarantee depends on, as plain data (the ``.json`` beside every export).

    Parameters
    ----------
    solution
        The :class:`repro.Solution` (its problem's relation must verify).
    controller
        The controller built from it.
    init
        The :class:`repro.framework.stages.InitialState` of the certified x0.
    """
    p = solution.problem
    game, abstraction, spec, relation = p.game, p.abstraction, p.spec, p.relation
    grid = abstraction.grid
    sound = solution.sound
    rel = relation.summary()
    rel["R_tilde_used"] = _arr(controller.R_tilde)
    if p.repair is not None:
        rel["repair"] = p.repair
    return {
        "format": "repro.controller", "format_version": FORMAT_VERSION, "repro_version": __version__,
        "controller": "refined controller C̃_ρ of Definition 5.1 (coupling, DFA, interface ν, φ fallback)",
        "game": {"name": game.name, "nonlinearity": game.nonlinearity, "s": game.s, "m": game.m, "p": game.p,
                 "d": game.d, "q": game.q, "U": {"lo": _arr(game.U.lo), "hi": _arr(game.U.hi)},
                 "W": {"lo": _arr(game.W.lo), "hi": _arr(game.W.hi)}},
        "epsilon": float(relation.epsilon), "delta": float(relation.delta), "verified": bool(p.verified),
        "relation": rel,
        "reduction": {"P": _arr(controller.P), "G": _arr(controller.G), "Q": _arr(controller.Q)},
        "grid": {"lo": _arr(grid.box.lo), "hi": _arr(grid.box.hi), "eta": _arr(grid.eta),
                 "shape": [int(n) for n in grid.shape], "cells": int(grid.size),
                 "u_hat": int(abstraction.u_hat.shape[0]), "w_hat": int(abstraction.w_hat.shape[0])},
        "spec": {"name": spec.name, "problem": spec.problem, "horizon": int(spec.horizon), "dfa": dfa_record(spec)},
        "guarantee": {"x0": init.x0.tolist(), "x0_hat": np.asarray(init.x0_hat, float).tolist(),
                      "x0_cell": int(init.cell), "q0_bar": spec.dfa.states[init.q0_bar],
                      "value": float(init.value), "guarantee": float(sound.guarantee(init.value)),
                      "meaning": ("P(the closed loop of C̃_ρ from x0 satisfies the spec) ≥ guarantee "
                                  "(sound operator; x̂ leaving the grid, φ, counts as failure)"),
                      "policy_operator": solution.result.operator, "certificate_operator": sound.operator},
    }


# ----------------------------------------------------------------------------- the export
def _stem(path) -> Path:
    """The file stem of ``path``, checked: a name of its own (not ``''``, ``'.'``, ``'/'`` or a folder), in a
    folder that is one (or can be made), short enough for the file system; a suffix of one of the
    export's files is dropped, any other suffix kept (``model.v1`` → ``model.v1.npz``)."""
    fix = "give a file stem such as 'out/ctrl' (the export writes out/ctrl.npz, out/ctrl.py, out/ctrl.json)"
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise ConfigError(f"path = {path!r:.60} is not a file path ({type(path).__name__})", key="path", fix=fix)
    text = os.fspath(path)
    if not isinstance(text, str) or "\0" in text:
        raise ConfigError(f"path = {text!r:.60} is not a file path", key="path", fix=fix)
    stem = Path(text).expanduser()
    if stem.name in ("", ".", "..") or text.endswith(("/", os.sep)):
        raise ConfigError(f"path = {text!r} names a folder, not a file stem", key="path", fix=fix)
    if stem.suffix in _SUFFIXES:
        stem = stem.with_name(stem.name[:-len(stem.suffix)])
        if stem.name in ("", ".", ".."):
            raise ConfigError(f"path = {text!r} has no file name before its suffix", key="path", fix=fix)
    try:
        return _checked_stem(stem, text, fix)
    except OSError as exc:                      # a folder name too long, a loop of links …
        raise ConfigError(f"path = {text[:80]!r}: {exc.strerror or exc}", key="path", fix=fix) from None


def _checked_stem(stem: Path, text: str, fix: str) -> Path:
    """:func:`_stem`'s checks on the file system."""
    probe = stem.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"path = {text!r}: {probe} is a file, not a folder", key="path",
                          fix="choose a stem whose folders are folders")
    try:
        name_max = int(os.pathconf(probe, "PC_NAME_MAX"))
    except (OSError, ValueError):
        name_max = 255
    longest = len(os.fsencode(f".{stem.name}.json.")) + 12          # the temporary name of the longest file
    if longest > name_max:
        raise ConfigError(f"path = {text[:40]!r}…: the file name {len(os.fsencode(stem.name))} bytes long is too "
                          f"long (the file system allows {name_max} bytes per name, and the export adds suffixes "
                          "and temporary names)", key="path", fix="choose a shorter file name")
    if stem.is_dir():
        raise ConfigError(f"path = {text!r} is a folder; the export writes files named after a stem",
                          key="path", fix=f"give a stem inside it, such as {str(stem / 'ctrl')!r}")
    return stem


def _file(stem: Path, suffix: str) -> Path:
    """``<stem><suffix>``: the whole name kept (``model.v1`` → ``model.v1.npz``)."""
    return stem.with_name(stem.name + suffix)


def export_controller(solution, path, format: str = "npz", *, x0=None, x0_hat=None) -> ControllerExport:
    """Write the refined controller of ``solution`` as ``format`` at ``path`` (a file stem).

    Parameters
    ----------
    solution
        A :class:`repro.Solution`; its relation must verify.
    path
        The stem of the files (``out/ctrl`` → ``out/ctrl.npz`` …); a suffix of one of the
        files is dropped, any other kept (``model.v1`` → ``model.v1.npz``).  The files are written
        together: each to a temporary file beside it, then all renamed, the certificate last (a full
        disk changes none of them); a symlink in the place of one is refused.
    format
        ``"npz"``: ``<stem>.npz`` (the tables and the certificate) and ``<stem>.py`` (a
        module that needs numpy only, :mod:`repro.export.runtime`); ``"c"``: ``<stem>.c``
        and ``<stem>.h`` (C99, ``static const`` tables, one step function, no allocation).
        Both also write ``<stem>.json``, the certificate.  The certificate carries the SHA-256
        of the tables (``certificate["tables"]``), which the numpy runtime checks on loading and
        the C code in ``<prefix>_check_tables()``; a plain digest that anyone can recompute, so
        it catches corruption and files mixed from two exports, not a deliberate edit.
    x0, x0_hat
        The initial state the guarantee is stated for (default: the problem's ``x0``) and its
        pinned abstract state, chosen as :meth:`repro.Solution.guarantee_at` chooses it.

    Raises
    ------
    RelationError
        When the relation does not verify (there is no certificate to carry).
    ConfigError
        For an unknown format; for a ``path`` that is no file stem (``''``, ``'.'``, ``'/'``, a folder,
        under a file, a name too long, not a string or path), naming ``path``; for an x0 that is none
        or no point of the region, naming ``initial.x0``; all before anything is written.
    OutputError
        Naming ``path``, when the files cannot be written (full disk, no permission, a symlink in
        the way); none of them was changed.
    """
    fmt = str(format).lower()
    if fmt not in FORMATS:
        raise ConfigError(f"unknown controller export format {format!r}", key="format",
                          fix=f"use one of {list(FORMATS)}")
    problem = solution.problem
    if not problem.verified:
        raise RelationError("the relation does not verify, so its controller certifies nothing and is not exported",
                            key="relation", fix="export the controller of a verified relation "
                                                "(relation.allow_unverified runs are for exploration only)")
    stem = _stem(path)                          # before any work: nothing is written for a bad path
    x0 = problem.x0 if x0 is None else x0
    if x0 is None:
        raise ConfigError("the export states its guarantee at an initial state, and none is known",
                          key="initial.x0", fix="pass x0=[...] to export_controller")
    init = solution._certified_start(x0, x0_hat)     # the rule and the checks of guarantee_at
    controller = RefinedController(problem.game, problem.abstraction, problem.spec, problem.relation,
                                   solution.result, problem.reduction)
    cert = certificate_record(solution, controller, init)
    tables = controller.step_tables()
    files, data = (_render_npz if fmt == "npz" else _render_c)(stem, tables, cert)      # both add cert["tables"]
    files["certificate"] = _file(stem, ".json")
    data.append(json.dumps(cert, indent=2, default=json_default).encode())
    # all to temporary names first, then renamed (the certificate last): a full disk changes none of them
    write_files_atomic(dict(zip(files.values(), data)), key="path",
                       fix="free disk space, or give a stem in a writable folder")
    return ControllerExport(format=fmt, files=files, certificate=cert)


def digest_record(digest: str, encoding: str) -> dict[str, str]:
    """``certificate["tables"]``: the SHA-256 of the tables, how it was computed, and what it is not."""
    return {"sha256": digest, "encoding": encoding, "meaning": DIGEST_MEANING}


def _render_npz(stem: Path, tables: Mapping[str, Any], cert: dict) -> tuple[dict[str, Path], list[bytes]]:
    """``<stem>.npz`` and ``<stem>.py`` (paths and bytes, not yet written); adds the tables' digest to ``cert``."""
    arrays = {k: np.asarray(v) for k, v in tables.items()}
    arrays["format_version"] = np.asarray(FORMAT_VERSION)
    cert["tables"] = digest_record(tables_digest(arrays), DIGEST_ENCODING)
    arrays["certificate"] = np.asarray(json.dumps(cert, default=json_default))
    tab, mod = _file(stem, ".npz"), _file(stem, ".py")
    runtime = (Path(__file__).parent / "runtime.py").read_text()
    header = (f"# Generated by repro {__version__} (repro.export.controller) for {tab.name}: the refined controller C̃_ρ.\n"
              f"# Needs numpy only. Run `python {mod.name}` to print the certificate.\n")
    return {"tables": tab, "module": mod}, [npz_bytes(arrays, compressed=True), (header + runtime).encode()]


# ----------------------------------------------------------------------------- C
def c_double(v: float) -> str:
    """An exact C99 literal of a double (hexadecimal; INFINITY/NAN from math.h)."""
    v = float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return v.hex()


def _int_type(values: np.ndarray) -> str:
    lo, hi = (int(values.min()), int(values.max())) if values.size else (0, 0)
    for ctype, a, b in (("uint8_t", 0, 255), ("uint16_t", 0, 65535), ("int32_t", -2**31, 2**31 - 1)):
        if a <= lo and hi <= b:
            return ctype
    return "int64_t"


@dataclass(frozen=True)
class CTable:
    """One ``static const`` array of the C source: its name, element type, elements and declaration."""

    name: str
    ctype: str
    values: np.ndarray      # the elements as compiled (flat; the one dummy 0 of an empty table)
    text: str


def c_table(name: str, values, ctype: str | None = None, per_line: int = 8) -> CTable:
    """The :class:`CTable` of a flattened array: ``static const <type> name[n] = {...};`` (one dummy entry when empty)."""
    a = np.asarray(values)
    flat = a.ravel()
    if ctype is None:
        ctype = "double" if a.dtype.kind == "f" else ("unsigned char" if a.dtype.kind == "b" else _int_type(flat))
    fmt = c_double if ctype == "double" else (lambda v: str(int(v)))
    items = [fmt(v) for v in flat] or ["0"]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    shape = "×".join(str(n) for n in a.shape) or "scalar"
    text = (f"/* {name}: {shape} */\nstatic const {ctype} {name}[{max(len(flat), 1)}] = {{\n    "
            + ",\n    ".join(lines) + "\n};")
    return CTable(name, ctype, flat if flat.size else np.zeros(1, flat.dtype), text)


def c_array(name: str, values, ctype: str | None = None, per_line: int = 8) -> str:
    """``static const <type> name[n] = {...};`` of a flattened array (one dummy entry when empty)."""
    return c_table(name, values, ctype, per_line).text


def c_tables_digest(tables) -> str:
    """SHA-256 (hexadecimal) of C tables as ``<prefix>_check_tables()`` recomputes it.

    Hashed: :data:`C_DIGEST_ENCODING` and a NUL, then per table in the order of the source its
    name and a NUL, its C type and a NUL, its number of elements (8 bytes, little-endian), and
    each element as 8 little-endian bytes: a double's IEEE 754 bits (every NaN as
    0x7ff8000000000000), an integer as a two's complement int64.  Not authentication: anyone can
    recompute it.

    Parameters
    ----------
    tables
        :class:`CTable` objects (or anything with ``name``, ``ctype`` and flat ``values``).
    """
    h = hashlib.sha256(C_DIGEST_ENCODING.encode() + b"\0")
    for t in tables:
        values = np.asarray(t.values).ravel()
        h.update(t.name.encode() + b"\0" + t.ctype.encode() + b"\0" + struct.pack("<Q", values.size))
        if t.ctype == "double":
            v = values.astype("<f8")
            bits = v.view("<u8").copy()
            bits[np.isnan(v)] = 0x7FF8000000000000
            h.update(bits.tobytes())
        else:
            h.update(values.astype("<i8").tobytes())
    return h.hexdigest()


def _comment(text: str) -> str:
    """Text that cannot end a C comment."""
    return text.replace("*/", "* /")


def c_identifier(name: str) -> str:
    """A C identifier from a file stem (``my-ctrl`` → ``my_ctrl``, ``9lives`` → ``c_9lives``).

    A name with characters outside ASCII (``контроллер``, ``控制器``) gets ``ctrl_`` + the first 10 hex
    digits of its SHA-256 (not a row of underscores: two such names of the same length would clash
    at link time); a name that would start with an underscore (reserved in C) gets a ``c`` in front.
    """
    if not name.isascii():
        ascii_part = re.sub(r"\W+", "_", name.encode("ascii", "ignore").decode(), flags=re.ASCII).strip("_")
        digest = hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:10]
        return f"ctrl_{ascii_part}_{digest}" if ascii_part else f"ctrl_{digest}"
    ident = re.sub(r"\W", "_", name, flags=re.ASCII) or "controller"
    if ident[0].isdigit():
        return f"c_{ident}"
    return f"c{ident}" if ident[0] == "_" else ident


def _write_c(stem: Path, tables: Mapping[str, Any], cert: dict) -> dict[str, Path]:
    """``<stem>.c`` and ``<stem>.h``, written (together); adds the tables' digest to ``cert``."""
    files, data = _render_c(stem, tables, cert)
    write_files_atomic(dict(zip(files.values(), data)))
    return files


def _render_c(stem: Path, tables: Mapping[str, Any], cert: dict) -> tuple[dict[str, Path], list[bytes]]:
    """``<stem>.c`` and ``<stem>.h`` (paths and bytes, not yet written); adds the tables' digest to ``cert``."""
    import jinja2

    prefix = c_identifier(stem.name)
    env = jinja2.Environment(loader=jinja2.PackageLoader("repro", "templates"), autoescape=False,
                             keep_trailing_newline=True, undefined=jinja2.StrictUndefined)
    t = tables
    g = cert["game"]
    dims = dict(s=g["s"], m=g["m"], p=g["p"], d=g["d"], q=g["q"], s_hat=int(t["centers"].shape[1]),
                m_hat=int(t["u_hat"].shape[1]), n_u_hat=int(t["u_hat"].shape[0]), n_w_hat=int(t["w_hat"].shape[0]),
                n_q=int(t["tau"].shape[0]), n_letters=int(t["tau"].shape[1]), n_boxes=int(t["b_lo"].shape[0]),
                n_cells=int(t["centers"].shape[0]), horizon=int(t["policy"].shape[0]))
    scalars = dict(S=dims["s"], M=dims["m"], P=dims["p"], ND=dims["d"], NY=dims["q"], SH=dims["s_hat"],
                   MH=dims["m_hat"], NU=dims["n_u_hat"], NW=dims["n_w_hat"], NQ=dims["n_q"], NL=dims["n_letters"],
                   NB=dims["n_boxes"], NCELL=dims["n_cells"], HORIZON=dims["horizon"], PHICODE=int(t["phicode"]),
                   U0=int(t["u0_idx"]), Q_INITIAL=int(t["q_initial"]), SINK_LETTER=int(t["sink_letter"]),
                   EPSILON=float(t["epsilon"]))
    ctables = [c_table(cname, t[key]) for key, cname in _C_DOUBLE.items()]
    ctables += [c_table("g_shape", t["g_shape"], "int64_t"), c_table("b_lo_closed", t["b_lo_closed"]),
                c_table("b_hi_closed", t["b_hi_closed"]), c_table("b_letter", t["b_letter"], "int32_t"),
                c_table("tau", t["tau"], "int32_t"), c_table("accepting", t["accepting"]),
                c_table("policy", t["policy"], per_line=24)]
    # the scalar macros as compiled: the template writes this table as {(double)S, ..., EPSILON}
    scalar_table = CTable("scalars", "double", np.array([float(scalars[k]) for k in _C_SCALARS]), "")
    digest = c_tables_digest([*ctables, scalar_table])
    cert["tables"] = digest_record(digest, C_DIGEST_ENCODING)
    text = json.dumps(cert, default=json_default).encode()          # ASCII: \u escapes
    arrays = [c.text for c in ctables]
    arrays.append(c_array("certificate_json", np.frombuffer(text + b"\0", np.uint8), "char", per_line=24))
    guarantee = cert["guarantee"]
    x0_c = "{" + ", ".join(c_double(v) for v in guarantee["x0"]) + "}"
    ctx = dict(stem=stem.name, prefix=prefix, PREFIX=prefix.upper(), version=__version__, dims=dims,
               tables=arrays, digest_tables=[dict(name=c.name, ctype=c.ctype, kind=_C_KINDS[c.ctype]) for c in ctables],
               scalar_names=list(_C_SCALARS), tables_sha256=digest,
               phicode=int(t["phicode"]), u0_idx=int(t["u0_idx"]), q_initial=int(t["q_initial"]),
               sink_letter=int(t["sink_letter"]), epsilon=c_double(t["epsilon"]),
               epsilon_text=f"epsilon = {cert['epsilon']:.17g}", delta=c_double(cert["delta"]),
               delta_text=f"delta = {cert['delta']:.17g}", guarantee=c_double(guarantee["guarantee"]),
               guarantee_text=f"{guarantee['guarantee']:.17g}", x0_c=x0_c, x0_cell=guarantee["x0_cell"],
               summary=_comment(f"{cert['game']['name']}: spec {cert['spec']['name']} ({cert['spec']['problem']}), "
                        f"H = {dims['horizon']}, {dims['n_cells']} cells, |Û'| = {dims['n_u_hat']}; "
                        f"P_f >= {100 * guarantee['guarantee']:.6g} % from x0 = {guarantee['x0']}"))
    source, header = _file(stem, ".c"), _file(stem, ".h")
    return {"source": source, "header": header}, [env.get_template("controller.c.j2").render(ctx).encode(),
                                                  env.get_template("controller.h.j2").render(ctx).encode()]
