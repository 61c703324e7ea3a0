"""Read-only values for the objects behind a certificate.

A guarantee is computed from a game, a reduction, a spec, an abstraction, a relation and a
synthesis; once it is checked, none of them may change.  The dataclasses are frozen (an attribute
cannot be assigned), their arrays are read-only copies (:func:`frozen_array`), and the mappings
they carry (a relation's verification record, a synthesis' facts) are :class:`FrozenDict` and
:class:`FrozenList`: they read, compare, serialise (JSON, pickle) and copy as a ``dict`` and a
``list`` do, and refuse every change.  :class:`Sealed` does the same for a class that is not a
dataclass: once :meth:`Sealed._seal` ran, an assignment raises.

What a Python process does to its own memory cannot be prevented (``object.__setattr__``, a
write to ``__dict__``, ``arr.setflags(write=True)``): these are not changes by accident, and no
guarantee is promised after them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["FrozenDict", "FrozenList", "ReadOnlyError", "Sealed", "deep_frozen", "frozen_array", "is_read_only",
           "sealed_array", "thawed"]


class ReadOnlyError(TypeError):
    """A change of a value that a certificate rests on."""


def frozen_array(value: Any, dtype: Any = None) -> np.ndarray:
    """A read-only copy of ``value`` as an array (of ``dtype`` if given)."""
    arr = np.array(value, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def is_read_only(arr: np.ndarray) -> bool:
    """Whether no one can write ``arr``'s elements: it and every array it is a view of are read-only."""
    while isinstance(arr, np.ndarray):
        if arr.flags.writeable:
            return False
        arr = arr.base
    return True


def sealed_array(value: Any) -> Any:
    """``value`` itself when it is a read-only array no one can write (:func:`is_read_only`), else a
    read-only copy; None stays None."""
    if value is None:
        return None
    if isinstance(value, np.ndarray) and is_read_only(value):
        return value
    return frozen_array(value)


def _refuse(self, *args, **kwargs):
    raise ReadOnlyError(f"this {type(self).__name__} belongs to a checked object and cannot be changed; "
                        "build a new object instead")


class FrozenDict(dict):
    """A ``dict`` that refuses every change (JSON and pickle see a plain dict)."""

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse
    __ior__ = _refuse

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __copy__(self) -> "FrozenDict":
        return self

    def __deepcopy__(self, memo) -> "FrozenDict":
        return self


class FrozenList(list):
    """A ``list`` that refuses every change (equal to the list of its items)."""

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse
    append = clear = extend = insert = pop = remove = reverse = sort = _refuse

    def __reduce__(self):
        return (FrozenList, (list(self),))

    def __copy__(self) -> "FrozenList":
        return self

    def __deepcopy__(self, memo) -> "FrozenList":
        return self


def deep_frozen(value: Any) -> Any:
    """``value`` with every mapping a :class:`FrozenDict`, every list a :class:`FrozenList` and every
    array a read-only copy, recursively (tuples keep their type; other values are returned as they are)."""
    if isinstance(value, FrozenDict | FrozenList):
        return value
    if isinstance(value, dict):
        return FrozenDict({k: deep_frozen(v) for k, v in value.items()})
    if isinstance(value, list):
        return FrozenList(deep_frozen(v) for v in value)
    if isinstance(value, tuple):
        return type(value)(*map(deep_frozen, value)) if hasattr(value, "_fields") else tuple(map(deep_frozen, value))
    if isinstance(value, np.ndarray):
        return sealed_array(value)
    return value


def thawed(value: Any) -> Any:
    """A plain copy of ``value``: every mapping a ``dict`` and every list a ``list``, recursively (what
    YAML writers take; arrays are left as they are)."""
    if isinstance(value, dict):
        return {k: thawed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [thawed(v) for v in value]
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        return tuple(thawed(v) for v in value)
    return value


class Sealed:
    """A class whose attributes cannot be assigned or deleted once :meth:`_seal` has run."""

    _sealed: bool = False

    def _seal(self) -> None:
        object.__setattr__(self, "_sealed", True)

    def __setattr__(self, name: str, value: Any) -> None:
        if self._sealed:
            raise ReadOnlyError(f"{type(self).__name__}.{name} cannot be changed once built")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        if self._sealed:
            raise ReadOnlyError(f"{type(self).__name__}.{name} cannot be deleted once built")
        object.__delattr__(self, name)
