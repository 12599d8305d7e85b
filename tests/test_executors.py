"""The local process pool of ingest: ordered, lazy, errors as themselves, and a dead worker is an error, never a hang."""

import functools
import itertools
import multiprocessing as mp
import os
import random
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pats.executors import WorkerDied, process_map


def _nothing() -> None:
    pass


def _slow_double(x: int) -> int:
    time.sleep(random.Random(x).random() * 0.004)
    return 2 * x


def _fail_at(bad: int, x: int) -> int:
    if x == bad:
        raise ValueError(f"bad item {x}")
    return x


def _unpicklable(x: int):
    return lambda: x


class _Unloadable(Exception):
    def __init__(self, path: str, reason: str):  # pickles as _Unloadable(message): one argument short
        super().__init__(f"{path}: {reason}")


def _raise_unloadable(x: int):
    raise _Unloadable("a.json", "truncated")


def _bad_init() -> None:
    raise OSError("no such corpus")


def _kill_self_at(bad: int, x: int) -> int:
    if x == bad:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.01)
    return x


def _writing(tid: int) -> bool:
    """Whether thread tid is inside a write of more than a megabyte (write or sendto, x86-64 or arm64)."""
    fields = Path(f"/proc/self/task/{tid}/syscall").read_text().split()
    return len(fields) > 3 and fields[0] in ("1", "44", "64", "206") and int(fields[3], 16) > 1 << 20


class _DiesWhileSent:
    """A result that kills its worker while the big write of its 256 MB is under way: half a message is sent.
    As bytes it travels inside the pickle; as a numpy array, out of band after it."""

    def __init__(self, array: bool = False):
        self.array = array

    def __reduce__(self):
        tid = threading.get_native_id()

        def watch() -> None:
            while not _writing(tid):
                pass
            os.kill(os.getpid(), signal.SIGKILL)

        threading.Thread(target=watch, daemon=True).start()
        if self.array:
            return np.asarray, (np.ones(32 << 20),)
        return bytes, (b"x" * (256 << 20),)


def _dies_while_sending(array: bool, x: int):
    return _DiesWhileSent(array) if x == 1 else x


def _arrays(x: int) -> dict:
    rng = np.random.default_rng(x)
    a = rng.standard_normal((300, 104)).astype(np.float32)
    return {
        "c": a,
        "fortran": np.asfortranarray(rng.standard_normal((50, 7))),
        "strided": a[::3, 1::2],
        "empty": np.zeros((0, 104), np.float32),
        "scalar": np.float64(x),
        "words": np.array(["ein", "Wort", ""], dtype=object),
        "bytes": bytearray(b"\x00\x01" * x),
        "int": x,
    }


def _run(fn, items, jobs=2, init=_nothing):
    with process_map(jobs, init, ()) as pmap:
        return list(pmap(fn, items))


def test_results_come_back_in_the_order_of_the_items():
    assert _run(_slow_double, range(300)) == [2 * x for x in range(300)]
    assert _run(_slow_double, range(7), jobs=3) == [2 * x for x in range(7)]
    assert _run(_slow_double, []) == []
    assert not mp.active_children()  # every worker exited with its pool


def test_the_map_is_lazy_so_an_endless_source_works():
    with process_map(2, _nothing, ()) as pmap:
        assert list(itertools.islice(pmap(_slow_double, itertools.count()), 10)) == list(range(0, 20, 2))
    assert not mp.active_children()


def test_one_pool_serves_maps_one_after_another():
    with process_map(2, _nothing, ()) as pmap:
        assert list(pmap(_slow_double, range(5))) == [0, 2, 4, 6, 8]
        assert list(pmap(functools.partial(_fail_at, -1), range(4))) == [0, 1, 2, 3]


def test_a_job_error_is_raised_as_itself_in_its_place():
    seen = []
    with pytest.raises(ValueError, match="bad item 5"):
        with process_map(2, _nothing, ()) as pmap:
            for x in pmap(functools.partial(_fail_at, 5), range(20)):
                seen.append(x)
    assert seen == [0, 1, 2, 3, 4]
    assert not mp.active_children()


def test_a_result_that_cannot_be_pickled_is_an_error_with_its_cause():
    with pytest.raises(RuntimeError, match="could not be sent back(.|\n)*pickle"):
        _run(_unpicklable, range(3))


def test_an_exception_that_cannot_be_unpickled_still_arrives_with_its_message():
    with pytest.raises(RuntimeError, match="could not be sent back(.|\n)*a.json: truncated"):
        _run(_raise_unloadable, range(3))


def test_an_init_error_is_raised_as_itself():
    with pytest.raises(OSError, match="no such corpus"):
        _run(_slow_double, range(3), init=_bad_init)


def test_a_killed_worker_stops_the_map_with_a_message():
    t0 = time.monotonic()
    with pytest.raises(WorkerDied, match=r"a worker process died \(pid \d+, signal 9: killed, or out of memory\)"):
        _run(functools.partial(_kill_self_at, 7), range(1000))
    assert time.monotonic() - t0 < 5
    assert not mp.active_children()  # the other worker, busy or not, is gone too


@pytest.mark.parametrize("array", [False, True], ids=["in the pickle", "out of band"])
def test_a_worker_killed_while_writing_its_result_is_an_error_not_a_hang(array):
    # the case that hangs concurrent.futures: half a result in a pipe that the other workers keep open
    with pytest.raises(WorkerDied, match="signal 9"):
        _run(functools.partial(_dies_while_sending, array), range(50))
    assert not mp.active_children()


def test_arrays_come_back_exactly_whatever_their_layout():
    got = _run(_arrays, range(6))
    for x, result in enumerate(got):
        want = _arrays(x)
        assert result.keys() == want.keys()
        for key, value in want.items():
            assert type(result[key]) is type(value), key
            if isinstance(value, np.ndarray):
                assert result[key].dtype == value.dtype and result[key].shape == value.shape, key
                assert result[key].flags.writeable
                np.testing.assert_array_equal(result[key], value)
            else:
                assert result[key] == value, key
    assert got[0]["fortran"].flags.f_contiguous and got[0]["c"].flags.c_contiguous


def test_stopping_early_leaves_no_worker_behind():
    with process_map(2, _nothing, ()) as pmap:
        for x in pmap(_slow_double, range(1000)):
            if x == 10:
                break
        with pytest.raises(RuntimeError, match="stopped in the middle of a map"):
            next(pmap(_slow_double, range(3)))  # its workers may still be sending that map's results
    assert not mp.active_children()


def _first_waits_for_last(marker: str, last: int, x: int) -> bool:
    """Job 0 waits for the last job to have run, on another worker: True if it did."""
    if x == last:
        Path(marker).touch()
    if x == 0:
        deadline = time.monotonic() + 20
        while not Path(marker).exists():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.001)
    return True


def test_one_long_job_does_not_stall_the_other_workers(tmp_path):
    # 12 jobs: while job 0 runs, the other worker must be sent (and run) every job up to the last
    fn = functools.partial(_first_waits_for_last, str(tmp_path / "last-ran"), 11)
    assert _run(fn, range(12)) == [True] * 12
