"""MLflow from a helper process: a run's tracking overlaps its computation.

Importing MLflow and opening its store take seconds (2.5 s of the 8 s main job on the quiet
2-core machine, issue 25) and hold the interpreter's lock, so neither a thread nor a later
start hides them.  A :class:`~repro.framework.tracking.Tracker` in background mode
(``tracking.background``, the default) hands its work to one helper process per process that
tracks: entering a run sends ``start`` and returns at once; :meth:`Remote.log_results` sends the
results; leaving sends ``end`` and waits until the helper has done all three, so that when the
``with`` block has returned the store holds the same run, params, metrics, tags and artifacts
as the in-process tracker would have written, and its warnings have been given here.  The
helper serves every later run of the process too (a sweep's worker imports MLflow once) and
leaves when the process exits (:func:`close_at_exit`) or closes its end of the pipe.

The protocol is one JSON object per line: requests on the helper's stdin, one reply per request
on its stdout (``key``, ``op``, ``run_id``, ``parent_run_id``, ``enabled``, ``warnings``).  The
helper runs the in-process :class:`~repro.framework.tracking.Tracker` itself, with this process
as the runs' owner (``repro.pid``).  It starts in a session of its own and ignores SIGINT and
SIGTERM: a signal reaches the run's process, which ends the run KILLED through the helper.  When
its stdin closes with a run still open (its owner died: SIGKILL, a crash), the helper ends that
run KILLED itself.  If the helper dies, or does not answer within ``REPRO_LOCK_TIMEOUT`` + 600
seconds, tracking is off for the run (:class:`~repro.framework.tracking.TrackingWarning`, with
the end of the helper's stderr) and the run goes on.

The helper imports only the tracking layer: ``repro`` is a bare package there (this process's
folder of the ``repro`` package), so the package's API and its kernels are never imported twice.  This module
does not import :mod:`repro.framework.tracking` (which imports it): a run's side reaches the
tracker through the object it is given, and the helper's bootstrap hands :func:`serve` the
:class:`~repro.framework.tracking.Tracker` class.
"""

from __future__ import annotations

import atexit
import datetime as _dt
import itertools
import json
import os
import queue
import socket
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from typing import IO, Any, Mapping

#: Environment variables a run's tracking reads; sent with every start (the helper sees the
#: values of the moment the run starts, not of the moment the helper started).
ENV_PREFIXES = ("REPRO_", "MLFLOW_")
#: Seconds beyond the lock timeout that a reply may take before tracking is given up.
REPLY_GRACE_S = 600.0

BOOTSTRAP = """\
import json, signal, sys, types
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
pkg = types.ModuleType("repro")
pkg.__path__ = json.loads(sys.argv[1])
sys.modules["repro"] = pkg
from repro.framework.tracking import Tracker, TrackingWarning
from repro.framework.tracking_process import serve
serve(int(sys.argv[2]), Tracker, TrackingWarning)
from repro.base.leaving import leave
leave(0)                              # the owner waits for this exit: no teardown of MLflow's modules
"""


def _json(obj: Any) -> str:
    """One protocol line: numpy values as numbers, anything else JSON cannot hold as its text."""
    from repro.framework.io import json_default

    def default(value: Any) -> Any:
        try:
            return json_default(value)
        except TypeError:
            return str(value)

    return json.dumps(obj, default=default) + "\n"


# --------------------------------------------------------------------------- the run's process

class Remote:
    """The helper's handle of one :class:`~repro.framework.tracking.Tracker`'s run.

    The tracker gives it ``warn(text)`` (a tracking warning here), ``turn_off(reason)``
    (tracking is off for the run) and ``reply_limit()`` (seconds a reply may take).
    """

    def __init__(self, session: "_Session", tracker, key: str):
        self.session, self.tracker, self.key = session, tracker, key
        self.done: set[str] = set()

    def apply(self, reply: Mapping[str, Any]) -> None:
        """Take the helper's state of the run and give its warnings here."""
        t = self.tracker
        if reply.get("op") == "start":
            t._run_id, t._parent_run_id = reply.get("run_id"), reply.get("parent_run_id")
            t.uri = reply.get("uri") or t.uri
        t.enabled = bool(reply.get("enabled")) and t.enabled
        for text in reply.get("warnings") or ():
            t.warn(text)
        self.done.add(str(reply.get("op")))

    def fail(self, reason: str) -> None:
        """The helper is gone or silent: tracking is off for this run."""
        self.done.update(("start", "results", "end"))
        if self.tracker.enabled:
            self.tracker.turn_off(reason)

    def started(self) -> None:
        """Wait until the helper has started the run (its id is then known)."""
        self.session.wait(self, "start")

    def log_results(self, results: Mapping) -> None:
        """Hand the results record to the helper (it logs the metrics and the run's files)."""
        self.session.send(self, {"op": "results", "results": dict(results)})

    def end(self, status: str, message: str | None) -> None:
        """End the run and wait until the helper has ended it (the run is then in the store)."""
        try:
            self.session.send(self, {"op": "end", "status": status, "message": message})
            self.session.wait(self, "end")
        finally:
            self.session.release(self)


class _Session:
    """One helper process, the thread reading its replies, and the runs it holds open."""

    def __init__(self) -> None:
        package = [str(Path(__file__).absolute().parents[1])]          # the folder of ``repro``
        self.stderr: IO[bytes] = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-P", "-c", BOOTSTRAP, json.dumps(package), str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr, text=True, encoding="utf-8",
            start_new_session=True)
        self.replies: queue.Queue = queue.Queue()
        self.reader = threading.Thread(target=self._read, name="repro-tracking-replies", daemon=True)
        self.reader.start()
        self.remotes: dict[str, Remote] = {}
        self.keys = itertools.count()
        self.lock = threading.RLock()
        self.dead: str | None = None

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                self.replies.put(json.loads(line))
            except ValueError:
                continue
        self.replies.put(None)

    def _gone(self) -> str:
        """Why the helper stopped answering, with the end of its stderr."""
        code = self.proc.poll()
        self.stderr.seek(0)
        tail = " ".join(self.stderr.read()[-1500:].decode("utf-8", "replace").split())
        state = "is still running" if code is None else f"ended with exit code {code}"
        return f"the tracking helper process (pid {self.proc.pid}) {state}" + (f": {tail}" if tail else "")

    def _die(self, reason: str) -> None:
        self.dead = reason
        for remote in list(self.remotes.values()):
            remote.fail(reason)

    def open(self, tracker, parent: str | None) -> Remote:
        """Start ``tracker``'s run in the helper (not waiting for it)."""
        with self.lock:
            remote = Remote(self, tracker, str(next(self.keys)))
            self.remotes[remote.key] = remote
            env = {k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIXES)}
            self.send(remote, {"op": "start", "cfg": dict(tracker.cfg), "run_dir": str(tracker.run_dir),
                               "sweep_dir": None if tracker.sweep_dir is None else str(tracker.sweep_dir),
                               "nested": bool(tracker.nested), "parent": parent, "cwd": os.getcwd(), "env": env})
            return remote

    def send(self, remote: Remote, message: dict) -> None:
        with self.lock:
            if self.dead is not None:
                remote.fail(self.dead)
                return
            try:
                self.proc.stdin.write(_json({"key": remote.key, **message}))
                self.proc.stdin.flush()
            except (OSError, ValueError):
                self._die(self._gone())

    def wait(self, remote: Remote, op: str) -> None:
        """Read replies (each to its run) until ``remote`` has the reply to ``op``."""
        limit = remote.tracker.reply_limit()
        with self.lock:
            while op not in remote.done and self.dead is None:
                try:
                    reply = self.replies.get(timeout=limit)
                except queue.Empty:
                    self._die(f"{self._gone()}, and did not answer within {limit:g} s; it goes on in the background")
                    break
                if reply is None:
                    self.proc.wait()
                    self._die(self._gone())
                    break
                target = self.remotes.get(str(reply.get("key")))
                if target is not None:
                    target.apply(reply)
            if self.dead is not None:
                remote.fail(self.dead)

    def release(self, remote: Remote) -> None:
        """Forget an ended run.  The helper stays for this process's next run (a sweep's worker
        runs many: MLflow is imported and the store opened once); it leaves when this process
        closes its stdin (:meth:`close`, at exit) or dies."""
        with self.lock:
            self.remotes.pop(remote.key, None)

    def close(self, timeout: float = 60.0) -> None:
        """Close the helper's stdin and wait for it to leave (it first ends any run still open
        KILLED); after ``timeout`` seconds it is left to finish on its own."""
        with self.lock:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            if self.dead is None:
                try:
                    self.proc.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    pass
            self.stderr.close()


_SESSION: _Session | None = None
_SESSION_LOCK = threading.Lock()


def _session() -> _Session:
    """This process's helper, started if there is none (or it has died)."""
    global _SESSION
    with _SESSION_LOCK:
        if _SESSION is None or _SESSION.dead is not None or _SESSION.proc.poll() is not None:
            if _SESSION is not None:
                _SESSION.stderr.close()
            _SESSION = _Session()
        return _SESSION


@atexit.register
def close_at_exit() -> None:
    """At this process's exit: close the helper and wait until it has left (``python -m repro``
    runs the atexit callbacks before ``os._exit``), so that the store is complete on return."""
    global _SESSION
    with _SESSION_LOCK:
        session, _SESSION = _SESSION, None
    if session is not None:
        session.close()


def prestart() -> None:
    """Start this process's helper now, before any run: it imports MLflow and its store while the
    command line composes and checks the config (the command line calls it first thing)."""
    try:
        _session()
    except OSError:
        pass                                       # the run's tracker reports it when it starts


def discard() -> None:
    """Stop the helper if it holds no run (the run was refused, or is not tracked after all)."""
    global _SESSION
    with _SESSION_LOCK:
        session = _SESSION
        if session is None or session.remotes:
            return
        _SESSION = None
    session.proc.kill()
    session.proc.wait()
    session.stderr.close()


def open_remote(tracker) -> Remote:
    """Start ``tracker``'s run in this process's helper (started if there is none).

    A nested run whose parent is not in the helper (no run of this process is open there) is made
    the child of this process's active MLflow run, if MLflow is imported and a run is active.
    """
    session = _session()
    parent = tracker._parent
    if tracker.nested and parent is None and not session.remotes and "mlflow" in sys.modules:
        active = sys.modules["mlflow"].active_run()
        parent = None if active is None else active.info.run_id
    return session.open(tracker, parent)


# --------------------------------------------------------------------------- the helper process

def _apply_env(env: Mapping[str, str]) -> None:
    for name in [k for k in os.environ if k.startswith(ENV_PREFIXES) and k not in env]:
        del os.environ[name]
    os.environ.update(env)


def _handle(message: Mapping[str, Any], trackers: dict, owner: int, tracker_class: type) -> dict[str, Any]:
    key, op = str(message["key"]), message["op"]
    if op == "start":
        _apply_env(message["env"])
        os.chdir(message["cwd"])
        sweep = message.get("sweep_dir")
        tracker = tracker_class(message["cfg"], Path(message["run_dir"]), None if sweep is None else Path(sweep),
                          nested=bool(message.get("nested")), parent_run_id=message.get("parent"), owner_pid=owner)
        tracker.background = False                 # this is the process that talks to MLflow
        trackers[key] = tracker.__enter__()
    tracker = trackers[key]
    if op == "results":
        tracker.log_results(message["results"])
    elif op == "end":
        if tracker.enabled:
            tracker.finish(message["status"], message.get("message"))
        del trackers[key]
    return {"key": key, "op": op, "run_id": tracker._run_id, "parent_run_id": tracker._parent_run_id,
            "uri": tracker.uri, "enabled": tracker.enabled}


def serve(owner: int, tracker_class: type, warning: type[Warning]) -> None:
    """The helper's loop: one reply per request, until stdin closes; then end what is still open.

    Parameters
    ----------
    owner
        The pid of the runs' process (their ``repro.pid``).
    tracker_class
        :class:`~repro.framework.tracking.Tracker`, run here in-process.
    warning
        The category of the warnings sent back with each reply
        (:class:`~repro.framework.tracking.TrackingWarning`).
    """
    protocol = os.fdopen(os.dup(1), "w", encoding="utf-8")
    os.dup2(2, 1)                                  # a print from a library must not break the protocol
    requests: queue.Queue = queue.Queue()

    def read() -> None:                            # read at once: the run never waits to send
        for line in sys.stdin:
            requests.put(json.loads(line))
        requests.put(None)

    threading.Thread(target=read, daemon=True).start()
    try:                                           # at once: the run's start needs them (seconds)
        import mlflow  # noqa: F401
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401
    except Exception:  # noqa: BLE001 - the first start reports the fault as the run's
        pass
    trackers: dict[str, Any] = {}
    for message in iter(requests.get, None):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reply = _handle(message, trackers, owner, tracker_class)
        reply["warnings"] = [str(w.message) for w in caught if issubclass(w.category, warning)]
        protocol.write(_json(reply))
        protocol.flush()
    now = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    for tracker in reversed(list(trackers.values())):
        if tracker.enabled:
            tracker.finish("KILLED", f"marked KILLED at {now}: its process {owner} on {socket.gethostname()} "
                                     "ended without closing the run (SIGKILL, out of memory or a crash)")
