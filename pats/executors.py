"""Where ingest's per-interval jobs run: a pool of worker processes here, or the workers of a dask.distributed cluster.

`process_map` and `dask_map` give the same ordered, lazy map: results come back in the order of the
items, with a bounded number of jobs in flight, and a worker's exception is raised as itself. Dask
workers read the raw corpus themselves, so its path must name the same files on every worker (a shared
filesystem), and they must have this package installed.
"""

from __future__ import annotations

import ctypes
import hashlib
import multiprocessing as mp
import os
import pickle
import signal
import struct
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection, wait
from typing import TYPE_CHECKING, Any, cast
from urllib.parse import urlsplit

if TYPE_CHECKING:
    from concurrent.futures import Executor

    from distributed import Client, Future
    from typing_extensions import TypeIs

#: Jobs in flight per worker thread: enough to keep every thread busy, few enough that the finished
#: intervals waiting to be written stay a bounded amount of memory however long the corpus.
IN_FLIGHT_PER_THREAD = 4
#: Jobs sent ahead to each local worker: one running and one waiting, so that no worker idles between jobs.
LOCAL_DEPTH = 2
#: Jobs a local worker may run ahead of the oldest unfinished one, whose results wait to be yielded in
#: order: enough that one long interval does not idle the other workers, and a bounded amount of memory
#: (an interval's arrays are a few MB).
LOCAL_AHEAD = 8
#: Seconds a local worker gets to exit once told to, before it is terminated.
EXIT_GRACE = 5.0
#: Seconds to wait for the scheduler to answer.
CONNECT_TIMEOUT = 30
EXAMPLE = "dask://10.0.0.5:8786"


class ExecutorError(RuntimeError):
    """An executor that cannot be parsed or reached, or a worker that died (locally, or on every dask try)."""


class WorkerDied(ExecutorError):
    """A local worker process died: killed, or out of memory."""

    def __init__(self, pid: int, exitcode: int | None):
        how = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit code {exitcode}"
        super().__init__(
            f"a worker process died (pid {pid}, {how}: killed, or out of memory); finished shards "
            "are kept, re-run to resume"
        )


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
        raise ExecutorError(
            f"executor {executor!r} needs the 'distributed' package (pip install 'pats[dask]')"
        ) from None
    return f"tcp://{parts.netloc}"


@contextmanager
def process_map(jobs: int, init: Callable, initargs: tuple) -> Iterator[Callable[[Callable, Iterable], Iterator]]:
    """An ordered map over `jobs` worker processes here; each runs init(*initargs) once.

    Not concurrent.futures or multiprocessing.Pool: their workers share one result pipe, and a worker
    killed in the middle of writing its result leaves the pool waiting forever for the rest of it. Here
    each worker has its own pipe, so a death is an end of file or a sentinel, and always an error.
    """
    workers = _Workers(jobs, init, initargs)
    try:
        yield workers.map
    finally:
        workers.close()


class _Workers:
    """Worker processes, each with its own duplex pipe; one map at a time runs over them."""

    def __init__(self, jobs: int, init: Callable, initargs: tuple):
        # fork where the platform has it: workers start in milliseconds with every module already imported
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        self.procs: list = []
        self.conns: list[Connection] = []
        self.clean = True  # False once a map stopped with jobs in flight: those workers are not listening
        self.mapping = False
        try:
            for _ in range(max(1, jobs)):
                ours, theirs = ctx.Pipe(duplex=True)
                # typeshed: get_context(str) is a BaseContext, which lacks Process (every real context has it)
                proc = ctx.Process(  # type: ignore[attr-defined]
                    target=_serve, args=(theirs, [ours, *self.conns], init, initargs), daemon=True
                )
                proc.start()
                theirs.close()  # now only the worker holds its end: its death is an end of file here
                self.procs.append(proc)
                self.conns.append(ours)
        except BaseException:
            self.clean = False
            self.close()
            raise

    def map(self, fn: Callable, items: Iterable) -> Iterator:
        """fn(item) for each item, in order, over the workers; raises WorkerDied where one dies.

        Items should be small (paths, plans): they are sent while large results may be coming back.
        """
        if self.mapping:
            raise RuntimeError("one map at a time over a process pool")
        if not self.clean:
            raise RuntimeError("this process pool stopped in the middle of a map: open a new one")
        self.mapping = True
        source = iter(items)
        window = LOCAL_AHEAD * len(self.procs)  # bounds the finished results held back for order
        sent = given = 0
        owner: dict[int, int] = {}  # job number -> worker index, for the jobs in flight
        load = [0] * len(self.procs)
        done: dict[int, tuple[bool, object]] = {}
        exhausted = False
        try:
            while True:
                while not exhausted and sent < given + window and min(load) < LOCAL_DEPTH:
                    try:
                        item = next(source)
                    except StopIteration:
                        exhausted = True
                        break
                    w = load.index(min(load))
                    self._send(w, (sent, fn, item))
                    owner[sent] = w
                    load[w] += 1
                    sent += 1
                if given in done:
                    ok, value = done.pop(given)
                    given += 1
                    if not ok:
                        raise cast(BaseException, value)  # a job's exception (`_serve`)
                    yield value
                    continue
                if exhausted and given == sent:
                    return
                for job, ok, value in self._receive():
                    load[owner.pop(job)] -= 1
                    done[job] = (ok, value)
        finally:
            self.mapping = False
            if owner:
                self.clean = False

    def _send(self, w: int, message: tuple) -> None:
        try:
            self.conns[w].send(message)
        except OSError:  # its end is closed: it died
            self._died(w)

    def _receive(self) -> list[tuple]:
        """The messages of every worker with one ready; waits for at least one, or for a death."""
        sentinels = {p.sentinel: w for w, p in enumerate(self.procs)}
        ready = wait([*self.conns, *sentinels])
        messages = [self._recv(self.conns.index(obj)) for obj in ready if isinstance(obj, Connection)]
        for obj in ready:
            if not isinstance(obj, Connection):
                self._died(sentinels[obj])
        return messages

    def _recv(self, w: int) -> tuple:
        """Worker w's next message; raises its init's exception where that failed, WorkerDied where it died."""
        try:
            job, ok, value = _read_reply(self.conns[w])
        except (EOFError, OSError):  # it died before or while writing the message
            raise self._death(w) from None
        if job < 0:  # its init failed, and it exited: that is the error, not its death
            self.clean = False
            raise value
        return job, ok, value

    def _died(self, w: int) -> None:
        """Raise why worker w is gone, seen by its sentinel or a failed send."""
        if self.conns[w].poll(0):
            self._recv(w)  # an init failure, or half a message, raises here
        raise self._death(w)

    def _death(self, w: int) -> WorkerDied:
        self.clean = False
        proc = self.procs[w]
        proc.join(1.0)
        return WorkerDied(proc.pid, proc.exitcode)

    def close(self) -> None:
        """Tell idle workers to exit; terminate any that are busy, dead-locked or slow to go."""
        if self.clean:
            for conn in self.conns:
                try:
                    conn.send(None)
                except OSError:
                    pass
        for proc in self.procs:
            if self.clean:
                proc.join(EXIT_GRACE)
            if proc.exitcode is None:
                proc.kill()
            proc.join()
        for conn in self.conns:
            conn.close()


def _serve(conn: Connection, inherited: list[Connection], init: Callable, initargs: tuple) -> None:
    """A local worker: init, then run the jobs of its pipe until told to stop or its coordinator dies."""
    if sys.platform == "linux":
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: a kill -9 of the run leaves no worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the coordinator's to handle
    for other in inherited:  # the coordinator's ends: held here, they would hide its death from recv
        other.close()
    try:
        init(*initargs)
    except BaseException as exc:
        _reply(conn, -1, False, exc)
        return
    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        job, fn, item = message
        try:
            _reply(conn, job, True, fn(item))
        except Exception as exc:
            _reply(conn, job, False, exc)


#: Whether a Connection's fileno() is a file descriptor that os.write and os.readv take (a socket, here):
#: then the buffers go unframed, straight from and into place (Connection.recv_bytes_into copies twice).
_RAW_FD = os.name == "posix"


def _reply(conn: Connection, job: int, ok: bool, value: object) -> None:
    """Send a result or an exception; one that cannot be pickled goes as a RuntimeError with its traceback.

    The result's buffers (numpy arrays) travel out of band, after the pickle: each is written from its array
    and read into its own buffer, without the copies of an in-band pickle (into the pickle, out of it, and
    multiprocessing's own reading in pieces)."""
    buffers: list[pickle.PickleBuffer] = []
    try:
        message = pickle.dumps((job, ok, value), protocol=5, buffer_callback=buffers.append)
        if not ok:
            pickle.loads(message, buffers=buffers)  # an exception class whose pickle cannot be loaded again is not rare
    except Exception as exc:
        if ok:
            value = exc
        text = "".join(traceback.format_exception(value)) if isinstance(value, BaseException) else repr(value)
        buffers = []
        message = pickle.dumps((job, False, RuntimeError(f"a worker's result could not be sent back:\n{text}")))
    raws = [b.raw() for b in buffers]
    conn.send_bytes(struct.pack(f"<{1 + len(raws)}Q", len(raws), *(r.nbytes for r in raws)))
    conn.send_bytes(message)
    for raw in raws:
        if _RAW_FD:
            while raw:
                raw = raw[os.write(conn.fileno(), raw) :]
        else:
            conn.send_bytes(raw)


def _read_reply(conn: Connection) -> tuple:
    """A message of `_reply`: the pickle, and its buffers read straight into place."""
    head = conn.recv_bytes()
    sizes = struct.unpack(f"<{len(head) // 8}Q", head)[1:]
    message = conn.recv_bytes()
    buffers = [bytearray(size) for size in sizes]
    for buf in buffers:
        if _RAW_FD:
            view = memoryview(buf)
            while view:
                n = os.readv(conn.fileno(), [view])
                if n == 0:
                    raise EOFError("the worker's end closed in the middle of a result")
                view = view[n:]
        else:
            conn.recv_bytes_into(buf)
    return pickle.loads(message, buffers=buffers)


def check_dask(address: str) -> None:
    """Raise ExecutorError unless the scheduler at `address` answers: before any long work that needs it."""
    _connect(address).close()


def _connect(address: str) -> Client:
    from distributed import Client

    try:
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except OSError as exc:
        raise ExecutorError(f"{address}: cannot connect to the dask scheduler ({exc})") from None


@contextmanager
def dask_map(address: str, init: Callable, initargs: tuple) -> Iterator[Callable[[Callable, Iterable], Iterator]]:
    """An ordered map over the workers of the scheduler at `address`; each worker runs init(*initargs) once."""
    client = _connect(address)
    try:
        with executor_map(client, init, initargs, name=address) as dmap:
            yield dmap
    finally:
        client.close()


def _ordered(
    client: Client, address: str, window: int, fn: Callable, items: Iterable, key: str, state: Future
) -> Iterator:
    from distributed import KilledWorker

    pending: deque = deque()

    def first() -> Any:
        try:
            return pending.popleft().result()
        except KilledWorker as exc:
            raise ExecutorError(
                f"{address}: a job killed its dask worker on every try ({exc}); finished shards "
                "are kept, re-run to resume"
            ) from None

    for item in items:
        # pure=False: never a result cached by the cluster from an earlier run on files that may have changed
        pending.append(client.submit(_call, key, state, fn, item, pure=False))
        if len(pending) >= window:
            yield first()
    while pending:
        yield first()


@contextmanager
def executor_map(
    executor: Executor | Client, init: Callable, initargs: tuple, name: str = "the dask client"
) -> Iterator[Callable[[Callable, Iterable], Iterator]]:
    """An ordered map over an executor the caller made and keeps: a `concurrent.futures.Executor` (threads
    or processes) or a dask `distributed.Client` (`name`: what its errors call it); each of its workers runs
    init(*initargs) once, before its first job. The executor is not shut down here."""
    state = (init, initargs)
    key = hashlib.sha256(pickle.dumps(state)).hexdigest()
    if is_dask_client(executor):
        # a task's result, not scattered data: sent to each worker once, and recomputed if its holder dies
        shared = executor.submit(_hold, state, pure=False)
        window = IN_FLIGHT_PER_THREAD * max(1, sum(executor.nthreads().values()))
        yield lambda fn, items: _ordered(executor, name, window, fn, items, key, shared)
        return
    check_executor(executor)
    workers = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
    yield lambda fn, items: _futures(executor, IN_FLIGHT_PER_THREAD * int(workers), fn, items, key, state)


def check_executor(executor: object) -> None:
    """Raise ExecutorError unless `executor` can run jobs: an object with a `submit` (a concurrent.futures
    Executor, a dask Client)."""
    if not callable(getattr(executor, "submit", None)):
        raise ExecutorError(
            f"executor {executor!r}: expected 'local', dask://HOST:PORT, a concurrent.futures "
            "Executor or a dask distributed Client"
        )


def is_dask_client(executor: object) -> TypeIs[Client]:
    """Whether `executor` is a dask distributed Client."""
    distributed = sys.modules.get("distributed")  # a Client exists only where distributed was imported
    return distributed is not None and isinstance(executor, distributed.Client)


def _futures(executor: Executor, window: int, fn: Callable, items: Iterable, key: str, state: tuple) -> Iterator:
    pending: deque = deque()
    try:
        for item in items:
            pending.append(executor.submit(_call, key, state, fn, item))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        for future in pending:  # the caller stopped early (an error): the jobs not yet started are dropped
            future.cancel()


def _hold(state: tuple) -> tuple:
    return state


# Worker-side: which init state this process holds, and how many jobs are using it.
_WORKER: dict[str, Any] = {"key": None, "running": 0}
_CHANGE = threading.Condition()


def _call(key: str, state: tuple, fn: Callable, item: object) -> Any:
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
