"""What the digest scripts share (``check_paper_digests.py``, ``check_operator_digests.py``,
``check_determinism.py``): the digest of an array, comparing the JSON records of several runs
field by field, and writing a record."""

from __future__ import annotations

import hashlib
import json
import sys
from typing import Any, Callable, Mapping

import numpy as np


def array_digest(a) -> str:
    """SHA-256 of an array's dtype, shape and bytes: equal exactly when the arrays are bit for bit."""
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings as one mapping with dotted keys."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def compare(paths: list[str], select: Callable[[dict], Mapping[str, Any]]) -> int:
    """Compare the part ``select`` picks of the JSON records at ``paths``, every field of every run.

    Prints each field that differs (with its value in every run) and a summary line; returns 1
    when any field differs (a field missing from a run differs), else 0.
    """
    runs = [flatten(select(json.load(open(p)))) for p in paths]
    keys = sorted(set().union(*runs))
    bad = [k for k in keys if any(k not in r or r[k] != runs[0].get(k) for r in runs)]
    for k in bad:
        print(f"DIFFERENT {k}: " + " | ".join(f"{p}: {r.get(k)}" for p, r in zip(paths, runs)))
    print(f"{len(keys) - len(bad)} of {len(keys)} fields identical")
    return 1 if bad else 0


def emit(record: Mapping[str, Any], out: str | None, **dumps: Any) -> None:
    """The record as indented JSON, into ``out`` (a path) or on stdout."""
    text = json.dumps(record, indent=1, **dumps) + "\n"
    if out:
        with open(out, "w") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
