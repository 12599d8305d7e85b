"""`--executor dask://HOST:PORT`: a dask.distributed cluster writes the same corpus as a local run."""

import functools
import os
import socket
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from helpers import tree
from pats import executors
from pats.executors import ExecutorError, dask_address, dask_map
from pats.ingest import ingest
from pats_cli.main import main

NO_DASK = "dask.distributed is not installed (pip install 'pats[dask]')"


@pytest.fixture(scope="module")
def cluster():
    """A local cluster of two worker processes, stopped at the end of the module."""
    distributed = pytest.importorskip("distributed", reason=NO_DASK)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


def test_a_dask_cluster_writes_the_same_corpus_as_one_local_job(faulty_raw, faulty_corpus, cluster, tmp_path):
    out, local = faulty_corpus
    summary = ingest(faulty_raw, tmp_path / "dask", executor=cluster.scheduler_address)  # tcp://127.0.0.1:PORT
    assert tree(out) == tree(tmp_path / "dask")
    assert (summary.ok, summary.partial, summary.rejected) == (local.ok, local.partial, local.rejected)


def test_the_cli_takes_a_dask_url(faulty_raw, faulty_corpus, cluster, tmp_path):
    out, _ = faulty_corpus
    url = cluster.scheduler_address.replace("tcp://", "dask://")
    result = CliRunner().invoke(main, ["ingest", str(faulty_raw), str(tmp_path / "cli"), "--executor", url])
    assert result.exit_code == 0, result.output
    assert tree(out) == tree(tmp_path / "cli")


@pytest.mark.parametrize("bad", ["dask://host", "spark://host:8786", "dask://host:port", "host:8786", "dask://h:1/x"])
def test_a_bad_executor_is_refused_with_the_expected_form(bad):
    with pytest.raises(ExecutorError, match="expected 'local' or dask://HOST:PORT"):
        dask_address(bad)
    result = CliRunner().invoke(main, ["ingest", ".", "out", "--executor", bad])
    assert result.exit_code == 2 and "Invalid value for '--executor'" in result.output


def test_without_the_package_a_dask_executor_is_refused_up_front(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now raises ImportError
    with pytest.raises(ExecutorError, match=r"needs the 'distributed' package \(pip install 'pats\[dask\]'\)"):
        dask_address("dask://10.0.0.5:8786")
    assert dask_address("local") is None


def test_an_unreachable_scheduler_is_reported_before_any_planning(monkeypatch, tmp_path):
    pytest.importorskip("distributed", reason=NO_DASK)
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", 1)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nobody listens there once the socket is closed
    # RAW does not exist: planning it would fail with another error
    with pytest.raises(ExecutorError, match=f"tcp://127.0.0.1:{port}: cannot connect to the dask scheduler"):
        ingest(tmp_path / "no-raw", tmp_path / "out", executor=f"dask://127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()


def test_executor_names_are_parsed():
    pytest.importorskip("distributed", reason=NO_DASK)
    assert dask_address("local") is None
    assert dask_address("dask://10.0.0.5:8786") == dask_address("tcp://10.0.0.5:8786") == "tcp://10.0.0.5:8786"


def _nothing() -> None:
    pass


def _fail(x: int) -> int:
    raise ValueError(f"bad item {x}")


def _die_once(marker: str, x: int) -> int:
    if x == 3 and not Path(marker).exists():
        Path(marker).touch()
        os._exit(1)  # the worker process dies mid-run
    return 2 * x


def test_a_job_error_surfaces_as_itself(cluster):
    with dask_map(cluster.scheduler_address, _nothing, ()) as dmap:
        with pytest.raises(ValueError, match="bad item 0"):
            list(dmap(_fail, range(3)))


def test_a_lost_worker_is_retried_and_results_keep_their_order(cluster, tmp_path):  # last: it restarts a worker
    with dask_map(cluster.scheduler_address, _nothing, ()) as dmap:
        assert list(dmap(functools.partial(_die_once, str(tmp_path / "died")), range(20))) == list(range(0, 40, 2))
    assert (tmp_path / "died").exists()
