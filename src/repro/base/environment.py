"""The environment variables of ``repro`` (``REPRO_*``), parsed in one place.

Every variable a user may set is listed in :data:`VARIABLES` and read through
:func:`seconds`, :func:`folder`, :func:`file`, :func:`flag` or :func:`url` when it is used;
a value that cannot be used is refused with a :class:`~repro.errors.ConfigError` naming the
variable (exit status 2 on the command line, which calls :func:`check_environment` before
anything else).
Each raw value is parsed once (the parse is cached by the text).  A ``REPRO_*`` variable that is
none of these (``REPRO_CACHEDIR``, ``REPRO_LOCK_TIMOUT``) is warned about, naming the closest one.

=========================== ======= ===================================================
variable                    default meaning
=========================== ======= ===================================================
``REPRO_LOCK_TIMEOUT``      60      seconds to wait for a lock (MLflow store, sweep parent,
                                    cache entry) before giving up with the holder's name
``REPRO_DASK_TIMEOUT``      10      seconds to wait for a Dask scheduler (connect, handshake)
``REPRO_TRACKING_TIMEOUT``  5       seconds to wait for an ``http(s)://`` MLflow server to
                                    answer the probe before the run goes on untracked
``REPRO_CACHE_DIR``         —       the content cache (else ``./.cache/repro``, or the
                                    per-user cache directory from Python)
``REPRO_CACHE_KEY``         —       the file of the cache's secret key (else
                                    ``cache.key`` in the per-user config folder,
                                    :func:`repro.framework.cache.default_key_file`);
                                    an absolute path to a file, never a folder
``REPRO_LOCK_DIR``          —       the private per-user lock folder
``REPRO_ALLOW_CONFIG_CODE`` 0       ``1`` lets config files and overrides name code
``REPRO_MLFLOW_UI``         —       where the HTML report links the MLflow runs
                                    (``http://127.0.0.1:5000``, what ``mlflow ui`` serves)
=========================== ======= ===================================================

Timeouts must be finite numbers of seconds in (0, 10⁶]; flags ``1/true/yes`` or
``0/false/no`` (or empty); a key file an absolute path (after ``~``) that does not end in a
separator, ``.`` or ``..`` (whether the file is usable is checked when it is read, see
:mod:`repro.framework.cache`).
"""

from __future__ import annotations

import difflib
import functools
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from repro.errors import ConfigError

#: The largest timeout accepted (seconds): sockets and sleeps refuse larger ones.
MAX_SECONDS = 1e6


@dataclass(frozen=True)
class Variable:
    """One environment variable: its kind (``seconds``, ``folder``, ``file``, ``flag``, ``url``), default and meaning."""

    kind: str
    default: str
    meaning: str


VARIABLES: dict[str, Variable] = {
    "REPRO_LOCK_TIMEOUT": Variable("seconds", "60", "seconds to wait for a lock"),
    "REPRO_DASK_TIMEOUT": Variable("seconds", "10", "seconds to wait for a Dask scheduler"),
    "REPRO_TRACKING_TIMEOUT": Variable("seconds", "5", "seconds to wait for an http(s) MLflow server"),
    "REPRO_CACHE_DIR": Variable("folder", "", "the content cache"),
    "REPRO_CACHE_KEY": Variable("file", "", "the file of the cache's secret key"),
    "REPRO_LOCK_DIR": Variable("folder", "", "the per-user lock folder"),
    "REPRO_ALLOW_CONFIG_CODE": Variable("flag", "0", "let configs name code"),
    "REPRO_MLFLOW_UI": Variable("url", "http://127.0.0.1:5000", "where the report links MLflow runs"),
}

#: ``REPRO_*`` variables that ``repro`` sets for its own children, or its tests read: not the user's.
INTERNAL = frozenset({"REPRO_DRIVER_PID", "REPRO_SWEEP_REPORT", "REPRO_CHROMIUM"})

_TRUE = ("1", "true", "yes")
_FALSE = ("", "0", "false", "no")


def _raw(name: str, env: Mapping[str, str] | None) -> str:
    if name not in VARIABLES:
        raise KeyError(f"{name} is not a variable of repro.base.environment")
    return (os.environ if env is None else env).get(name, VARIABLES[name].default)


@functools.lru_cache(maxsize=256)
def _parse(name: str, raw: str) -> float | Path | bool | str | None:
    kind = VARIABLES[name].kind
    text = raw.strip()
    if kind == "seconds":
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and 0 < value <= MAX_SECONDS):
            raise ConfigError(f"the environment variable {name}={raw!r} is not a number of seconds in "
                              f"(0, {MAX_SECONDS:g}]", key=name,
                              fix=f"set {name} to a positive number of seconds (default {VARIABLES[name].default}), "
                                  f"or unset it")
        return value
    if kind == "folder":
        return Path(text).expanduser() if text else None
    if kind == "file":
        if not text:
            return None
        expanded = os.path.expanduser(text)
        if not os.path.isabs(expanded) or os.path.basename(expanded) in ("", ".", ".."):
            raise ConfigError(f"the environment variable {name}={raw!r} is not the absolute path of a file",
                              key=name, fix=f"set {name} to an absolute file path such as ~/.config/repro/cache.key "
                                            f"(outside the cache folder), or unset it")
        return Path(expanded)
    if kind == "url":
        if not text.startswith(("http://", "https://")):
            raise ConfigError(f"the environment variable {name}={raw!r} is not an http(s) address", key=name,
                              fix=f"set {name} to the address of `mlflow ui` (default {VARIABLES[name].default})")
        return text.rstrip("/")
    if text.lower() in _TRUE:
        return True
    if text.lower() in _FALSE:
        return False
    raise ConfigError(f"the environment variable {name}={raw!r} is neither on nor off", key=name,
                      fix=f"set {name}=1 (on) or {name}=0 (off), or unset it")


def seconds(name: str, env: Mapping[str, str] | None = None) -> float:
    """A timeout variable in seconds (finite, in (0, :data:`MAX_SECONDS`]).

    Raises
    ------
    ConfigError
        Naming the variable, for a value that is not such a number (``abc``, ``nan``, ``0``, ``-1``).
    """
    value = _parse(name, _raw(name, env))
    assert isinstance(value, float), name
    return value


def folder(name: str, env: Mapping[str, str] | None = None) -> Path | None:
    """A folder variable (``~`` expanded), None when unset or empty."""
    value = _parse(name, _raw(name, env))
    assert value is None or isinstance(value, Path), name
    return value


def file(name: str, env: Mapping[str, str] | None = None) -> Path | None:
    """A file variable (``~`` expanded, absolute), None when unset or empty.

    Raises
    ------
    ConfigError
        Naming the variable, for a relative path or one that names a folder (``dir/``, ``.``, ``..``).
    """
    value = _parse(name, _raw(name, env))
    assert value is None or isinstance(value, Path), name
    return value


def flag(name: str, env: Mapping[str, str] | None = None) -> bool:
    """A flag variable: ``1/true/yes`` is on, ``0/false/no`` or empty off.

    Raises
    ------
    ConfigError
        Naming the variable, for any other value.
    """
    value = _parse(name, _raw(name, env))
    assert isinstance(value, bool), name
    return value


def url(name: str, env: Mapping[str, str] | None = None) -> str:
    """An http(s) address variable, without a trailing slash."""
    value = _parse(name, _raw(name, env))
    assert isinstance(value, str), name
    return value


def check_environment(env: Mapping[str, str] | None = None) -> None:
    """Parse every variable of :data:`VARIABLES` (the command line calls this first).

    Raises
    ------
    ConfigError
        Naming the first variable whose value cannot be used.
    """
    for name in VARIABLES:
        _parse(name, _raw(name, env))
    for name in sorted(os.environ if env is None else env):
        if name.startswith("REPRO_") and name not in VARIABLES and name not in INTERNAL:
            near = difflib.get_close_matches(name, list(VARIABLES), n=1)
            warnings.warn(f"{name} is not a variable repro reads, so it is ignored"
                          + (f": did you mean {near[0]}?" if near else f" (known: {', '.join(VARIABLES)})"),
                          UserWarning, stacklevel=2)
