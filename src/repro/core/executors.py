"""Checks of the ``executor`` group before any work, and a Dask connection that fails fast.

A Dask client trusts its scheduler: it unpickles what the scheduler sends, so
``executor.address`` must be a scheduler you run or trust.  Before connecting,
:func:`probe_scheduler` checks that something listens there and that its first
bytes are a Dask handshake; a web server or another service would otherwise
have the client read its first bytes as a message length (the "3 EiB"
allocation) and wait for minutes.
"""

from __future__ import annotations

import re
import socket
import struct
from typing import Any

from repro.base.environment import seconds
from repro.base.schemas import ExecutorSchema
from repro.errors import ConfigError

#: The Monte Carlo backends (``executor.backend``).
BACKENDS = ("loky", "threads", "serial", "dask")
#: Address schemes a Dask client understands (a bare ``host:port`` means ``tcp``).
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def dask_timeout() -> float:
    """Seconds to wait for a Dask scheduler: TCP connect, its handshake, the client's connect
    (``REPRO_DASK_TIMEOUT``, default 10)."""
    return seconds("REPRO_DASK_TIMEOUT")

#: A Dask handshake is ~60 bytes; anything announcing more than this is not one.
_MAX_HANDSHAKE = 1 << 16

_ADDRESS_FIX = ("give the address the scheduler prints, e.g. executor.address=tcp://host:8786 "
                "(a scheduler you trust: the client unpickles what it sends), or executor.address=null "
                "for a LocalCluster on this machine")
_ADDRESS = re.compile(r"(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
                      r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})/?")


def parse_dask_address(address: Any) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a scheduler address such as ``tcp://10.0.0.5:8786``.

    Raises
    ------
    ConfigError
        ``executor.address`` is not ``[scheme://]host:port`` with a Dask scheme and a
        port in 1–65535.
    """
    text = str(address).strip()
    m = _ADDRESS.fullmatch(text)
    if m is None:
        raise ConfigError(f"{text!r} is not a Dask scheduler address (scheme://host:port)",
                          key="executor.address", fix=_ADDRESS_FIX)
    scheme = (m.group("scheme") or "tcp").lower()
    if scheme not in DASK_SCHEMES:
        raise ConfigError(f"{text!r}: Dask has no {scheme!r} protocol (use one of {list(DASK_SCHEMES)})",
                          key="executor.address", fix=_ADDRESS_FIX)
    port = int(m.group("port"))
    if not 1 <= port <= 65535:
        raise ConfigError(f"{text!r}: port {port} is not in 1–65535", key="executor.address", fix=_ADDRESS_FIX)
    return scheme, m.group("host").strip("[]"), port


def _looks_like_handshake(body: bytes) -> bool:
    return b"compression" in body or b"pickle-protocol" in body


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Check that a Dask scheduler answers at ``address`` (TCP connect, then its handshake).

    A scheduler sends its handshake (a short msgpack frame) as soon as a client
    connects; nothing is unpickled here.  For ``tls``, ``ws``, ``wss`` and ``ucx``
    only the TCP connection is checked.

    Raises
    ------
    ConfigError
        Nothing listens (refused, unreachable, unknown host, timeout), or the listener
        is not a Dask scheduler.
    """
    timeout = dask_timeout() if timeout is None else float(timeout)
    scheme, host, port = parse_dask_address(address)
    if scheme == "ucx":
        return
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        if isinstance(exc, socket.timeout):
            why = f"no answer within {timeout:g} s"
        raise ConfigError(f"no Dask scheduler answers at {address} ({why})", key="executor.address",
                          fix="start the scheduler (dask scheduler) or correct executor.address (a scheduler "
                              "you trust), or set executor.address=null for a LocalCluster here") from None
    if scheme != "tcp":
        sock.close()
        return
    try:
        sock.settimeout(timeout)
        head = _recv_exactly(sock, 8)
        (n,) = struct.unpack("<Q", head)
        body = _recv_exactly(sock, n) if 0 < n <= _MAX_HANDSHAKE else b""
    except (OSError, EOFError):
        head, body = b"", b""
    finally:
        sock.close()
    if not _looks_like_handshake(body):
        got = f"its first bytes are {head[:8]!r}" if head else f"it sent nothing within {timeout:g} s"
        raise ConfigError(f"{address} is not a Dask scheduler ({got}, not a Dask handshake)",
                          key="executor.address", fix=_ADDRESS_FIX)


def _recv_exactly(sock: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise EOFError("connection closed")
        buf += chunk
    return buf


def connect_client(address: str, timeout: float | None = None):
    """A ``dask.distributed.Client`` of the scheduler at ``address``, or a ConfigError within ``timeout``.

    Raises
    ------
    ConfigError
        Naming ``executor.address`` when the address is malformed, nothing answers, the
        listener is not a Dask scheduler or the client cannot connect in time.
    """
    timeout = dask_timeout() if timeout is None else float(timeout)
    probe_scheduler(address, timeout)
    from dask.distributed import Client

    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError, MemoryError) as exc:
        raise ConfigError(f"cannot connect a Dask client to {address}: {type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:300]}", key="executor.address", fix=_ADDRESS_FIX) from None


def _int_or_none(value: Any, key: str, minimum: int | None = None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key} must be an integer, got {value!r}", key=key,
                          fix=f"give {key} a whole number" + (f" ≥ {minimum}" if minimum is not None else ""))
    if minimum is not None and value < minimum:
        raise ConfigError(f"{key} must be at least {minimum}, got {value}", key=key,
                          fix=f"give {key} a whole number ≥ {minimum}")


def check_executor(ex: ExecutorSchema, connect: bool = True) -> None:
    """Check the ``executor`` group before any work (backend, workers, Dask address).

    Parameters
    ----------
    ex
        The ``executor`` group (``backend``, ``n_jobs``, ``address``, ``n_workers``).
    connect
        Also check that a Dask scheduler answers at ``executor.address``
        (:func:`probe_scheduler`, at most :func:`dask_timeout` seconds).

    Raises
    ------
    ConfigError
        Naming ``executor.backend``, ``executor.n_jobs``, ``executor.n_workers`` or
        ``executor.address``.
    """
    backend = str(ex.backend).lower()
    if backend not in BACKENDS:
        raise ConfigError(f"unknown executor {backend!r}", key="executor.backend",
                          fix=f"use one of {list(BACKENDS)}")
    _int_or_none(ex.n_jobs, "executor.n_jobs")
    if backend != "dask":
        return
    _int_or_none(ex.n_workers, "executor.n_workers", minimum=1)
    address = ex.address
    if address is None or str(address).strip() == "":
        return
    parse_dask_address(address)
    if connect:
        probe_scheduler(str(address).strip())
