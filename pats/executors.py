"""Where ingest's per-interval jobs run besides this machine: the workers of a dask.distributed cluster.

`dask_map` gives the same ordered, lazy map as the local pool of `pats.ingest`: results come back in the
order of the items, with a bounded number of jobs in flight. The workers read the raw corpus themselves,
so its path must name the same files on every worker (a shared filesystem), and they must have this
package installed.
"""
from __future__ import annotations

import hashlib
import pickle
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from urllib.parse import urlsplit

#: Jobs in flight per worker thread: enough to keep every thread busy, few enough that the finished
#: intervals waiting to be written stay a bounded amount of memory however long the corpus.
IN_FLIGHT_PER_THREAD = 4
#: Seconds to wait for the scheduler to answer.
CONNECT_TIMEOUT = 30
EXAMPLE = "dask://10.0.0.5:8786"


class ExecutorError(RuntimeError):
    """An executor that cannot be parsed or reached, or a job that killed a worker on every try."""


def dask_address(executor: str) -> str | None:
    """The scheduler address (tcp://host:port) that `executor` names, or None for "local"; checked up front."""
    if executor == "local":
        return None
    parts = urlsplit(executor)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("dask", "tcp") or not parts.hostname or port is None or parts.path.strip("/"):
        raise ExecutorError(f"executor {executor!r}: expected 'local' or dask://HOST:PORT (e.g. {EXAMPLE})")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ExecutorError(f"executor {executor!r} needs the 'distributed' package "
                            "(pip install 'pats[dask]')") from None
    return f"tcp://{parts.netloc}"


@contextmanager
def dask_map(address: str, init: Callable, initargs: tuple) -> Iterator[Callable[[Callable, Iterable], Iterator]]:
    """An ordered map over the workers of the scheduler at `address`; each worker runs init(*initargs) once."""
    from distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except OSError as exc:
        raise ExecutorError(f"{address}: cannot connect to the dask scheduler ({exc})") from None
    try:
        state = (init, initargs)
        key = hashlib.sha256(pickle.dumps(state)).hexdigest()
        # a task's result, not scattered data: sent to each worker once, and recomputed if its holder dies
        shared = client.submit(_hold, state, pure=False)
        window = IN_FLIGHT_PER_THREAD * max(1, sum(client.nthreads().values()))
        yield lambda fn, items: _ordered(client, address, window, fn, items, key, shared)
    finally:
        client.close()


def _ordered(client, address: str, window: int, fn: Callable, items: Iterable, key: str, state) -> Iterator:
    from distributed import KilledWorker

    pending: deque = deque()

    def first():
        try:
            return pending.popleft().result()
        except KilledWorker as exc:
            raise ExecutorError(f"{address}: a job killed its dask worker on every try ({exc}); finished shards "
                                "are kept, re-run to resume") from None

    for item in items:
        # pure=False: never a result cached by the cluster from an earlier run on files that may have changed
        pending.append(client.submit(_call, key, state, fn, item, pure=False))
        if len(pending) >= window:
            yield first()
    while pending:
        yield first()


def _hold(state: tuple) -> tuple:
    return state


# Worker-side: which init state this process holds, and how many jobs are using it.
_WORKER = {"key": None, "running": 0}
_CHANGE = threading.Condition()


def _call(key: str, state: tuple, fn: Callable, item):
    """fn(item) in a dask worker, after init(*initargs) where this process holds another run's state."""
    with _CHANGE:
        while _WORKER["key"] != key and _WORKER["running"]:
            _CHANGE.wait()  # another run's jobs still use the old state: wait for them to finish
        if _WORKER["key"] != key:
            init, initargs = state
            init(*initargs)
            _WORKER["key"] = key
        _WORKER["running"] += 1
    try:
        return fn(item)
    finally:
        with _CHANGE:
            _WORKER["running"] -= 1
            _CHANGE.notify_all()
