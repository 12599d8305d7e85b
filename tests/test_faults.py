"""Faults during ingest (issue 7): a worker killed, a full disk, a read-only folder, a reader of a corpus
being rewritten. In every case no shard is corrupted, nothing written is lost, and the message says what
happened. (kill -9 of the coordinating process is in test_ingest_kill.py.)"""

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rawcorpus as rc
from helpers import assert_valid, tree
from pats import Corpus
from pats.corpus import CorpusError
from pats.ingest import ingest
from pats.validate import validate

SHARD_SECONDS = 4.0  # two intervals a shard: 18 shards


def _rows(speaker: str, video: str, count: int, seconds: float) -> list[tuple]:
    return [(f"{video}x{k}", speaker, "train", f"{4.0 * k}", f"{4.0 * k + seconds}", video) for k in range(count)]


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    """RAW: 36 intervals of 3 speakers; RAW/../extended: the same plus one long interval of a 4th speaker."""
    root = tmp_path_factory.mktemp("faults")
    raw, rows = root / "raw", []
    for v in range(12):
        rc.video(raw, f"v{v}", 12.0, fps=60.0)
        rows += _rows(f"s{v % 3}", f"v{v}", 3, 3.9)
    rc.video(raw, "long", 12.0, fps=60.0, words=False)  # no words: the vocabulary, so every digest, stays
    fps = {f"v{v}": 60 for v in range(12)} | {"long": 60}
    rc.table(raw, rows, fps)
    extended = root / "extended"
    extended.mkdir()
    for name in ("keypoints", "audio", "transcripts"):
        (extended / name).symlink_to(raw / name)
    rc.table(extended, rows + _rows("s9", "long", 1, 11.9), fps)  # s9 sorts last: new shards go at the end
    return raw


@pytest.fixture(scope="module")
def reference(raw, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    ingest(raw, out, jobs=1, shard_seconds=SHARD_SECONDS)
    return out


def _cmd(raw: Path, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "pats_cli.main",
        "ingest",
        str(raw),
        str(out),
        "--jobs",
        "2",
        "--shard-hours",
        str(SHARD_SECONDS / 3600),
    ]


def _shards(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "shards").iterdir())}


def _clean_failure(result, *expected: str) -> None:
    assert result.returncode == 1, result.stderr
    assert all(text in result.stderr for text in expected), result.stderr
    assert "Traceback" not in result.stderr


def _tmpfs(path: Path, options: str) -> bool:
    """Mount (or remount) a tmpfs at path; False where this process may not mount."""
    path.mkdir(exist_ok=True)
    remount = ["-o", f"remount,{options}"] if os.path.ismount(path) else ["-t", "tmpfs", "-o", options, "tmpfs"]
    return os.geteuid() == 0 and subprocess.run(["mount", *remount, str(path)], capture_output=True).returncode == 0


@pytest.fixture
def disk(tmp_path):
    """A folder for a small filesystem, unmounted afterwards."""
    yield tmp_path / "disk"
    if os.path.ismount(tmp_path / "disk"):
        subprocess.run(["umount", "-l", str(tmp_path / "disk")], check=True)


def _workers(pid: int) -> list[int]:
    """The child processes of pid (the worker pool of an ingest), from /proc."""
    tasks = Path(f"/proc/{pid}/task").iterdir()
    return [int(c) for task in tasks for c in (task / "children").read_text().split()]


def test_kill_9_of_a_worker_stops_the_run_with_a_message_and_a_rerun_completes(raw, reference, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(_cmd(raw, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and len(list((out / "shards").glob("*.h5"))) < 2:
        time.sleep(0.005)
    os.kill(_workers(proc.pid)[0], signal.SIGKILL)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("ingest hangs after one of its workers was killed")
    _clean_failure(
        subprocess.CompletedProcess([], proc.returncode, stdout, stderr),
        "a worker process died",
        "finished shards are kept, re-run to resume",
    )
    kept = _shards(out)
    assert 2 <= len(kept) < 18 and all(not n.endswith(".partial") for n in kept), "killed too late"
    # complete shards only; the manifest comes at the end of a run
    assert {p.file for p in validate(out).problems} == {"manifest.csv", "corpus.json"}
    result = subprocess.run(_cmd(raw, out), capture_output=True, text=True, check=True)
    assert f"{len(kept)} already complete (resumed)" in result.stdout
    assert tree(out) == tree(reference)
    assert_valid(out)


def _limit_file_size(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_full_disk_fails_naming_the_folder_keeps_the_corpus_and_a_rerun_completes(raw, reference, disk):
    extended = raw.parent / "extended"
    before = _shards(reference)
    used = sum(-(-p.stat().st_size // 4096) * 4096 for p in reference.rglob("*") if p.is_file())
    if _tmpfs(disk, f"size={used + (64 << 10)}"):  # room for the corpus, not for the long interval's shard
        limit, error = None, "No space left on device"
    else:  # no mounting here: a file size limit fails the same write, with EFBIG
        limit, error = _limit_file_size(max(map(len, before.values())) + 4096), "File too large"
    out = disk / "out"
    shutil.copytree(reference, out)
    result = subprocess.run(_cmd(extended, out), capture_output=True, text=True, preexec_fn=limit)
    _clean_failure(result, f"{out}: writing a shard failed", error, "re-run to resume")
    assert _shards(out) == before
    assert_valid(out)  # the corpus of the earlier run, whole
    if limit is None:
        assert _tmpfs(disk, "size=64m")  # space again
    result = subprocess.run(_cmd(extended, out), capture_output=True, text=True, check=True)
    assert "shards: 1 written, 18 already complete (resumed)" in result.stdout
    assert all(_shards(out)[name] == data for name, data in before.items())
    assert "s9" in set(Corpus(out).manifest.speaker)
    assert_valid(out)


def _read_only(path: Path, disk: Path) -> Path:
    """A copy of the corpus at path that nobody may write to: a read-only mount as root, else mode 0o555."""
    if os.geteuid() == 0:
        if not _tmpfs(disk, "size=64m"):
            pytest.skip("running as root, where chmod does not stop writes, and mounting a read-only tmpfs failed")
        shutil.copytree(path, disk / "out")
        assert _tmpfs(disk, "ro")
    else:
        shutil.copytree(path, disk / "out")
        for folder in (disk / "out", disk / "out" / "shards"):
            folder.chmod(0o555)
    return disk / "out"


@pytest.mark.parametrize("what", ["a finished corpus", "a corpus to extend"])
def test_a_read_only_output_folder_is_a_clean_error(raw, reference, disk, what):
    out = _read_only(reference, disk)
    source = raw if what == "a finished corpus" else raw.parent / "extended"
    result = subprocess.run(_cmd(source, out), capture_output=True, text=True)
    try:
        _clean_failure(result, f"Error: {out}: ")
        assert (
            ("Read-only file system" in result.stderr) if os.geteuid() == 0 else ("Permission denied" in result.stderr)
        )
        assert_valid(out)
    finally:
        if os.geteuid() != 0:
            for folder in (out, out / "shards"):
                folder.chmod(0o755)


def _every_read(corpus: Corpus, ids: list[str]) -> dict[str, np.ndarray | str]:
    """pose/data of each interval, or the message of a CorpusError."""
    out = {}
    for iid in ids:
        try:
            out[iid] = corpus.read(iid, "pose/data")
        except CorpusError as exc:
            out[iid] = str(exc)
    return out


def test_a_reader_during_an_ingest_that_rewrites_the_corpus_reads_true_data_or_a_clear_error(raw, reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reference, out)
    truth = Corpus(reference)
    ids = truth.intervals()
    early = Corpus(out)  # opened before the ingest; reads one shard now, the rest during or after it
    assert np.array_equal(early.read(ids[0], "pose/data"), truth.read(ids[0], "pose/data"))
    # a speaker that sorts first: every shard name now holds other intervals, so every shard is rewritten
    grown = tmp_path / "grown"
    grown.mkdir()
    for name in ("keypoints", "audio", "transcripts"):
        (grown / name).symlink_to(raw / name)
    table = (raw / "intervals.csv").read_text()
    (grown / "intervals.csv").write_text(
        table + "".join(f"{r[0]},a0,train,{r[3]},{r[4]},,long.mp4,x\n" for r in _rows("a0", "long", 2, 3.9))
    )
    shutil.copy(raw / "videos.csv", grown / "videos.csv")
    proc = subprocess.Popen(_cmd(grown, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen = []
    while proc.poll() is None:
        seen.append(_every_read(early, ids))
        try:
            seen.append(_every_read(Corpus(out), ids))  # opened during the run
        except CorpusError as exc:
            seen.append({"": str(exc)})
    assert proc.wait() == 0, proc.stderr.read()
    seen.append(_every_read(early, ids))
    errors = 0
    for reads in seen:
        for iid, got in reads.items():
            if isinstance(got, str):
                errors += 1
                assert "open the corpus again" in got, got
            else:
                assert np.array_equal(got, truth.read(iid, "pose/data")), iid
    assert errors, "the old reader never met a rewritten shard"
    fresh = Corpus(out)
    assert len(fresh.intervals()) == len(ids) + 2
    assert all(np.array_equal(fresh.read(iid, "pose/data"), truth.read(iid, "pose/data")) for iid in ids)
    assert fresh.read("longx1", "pose/data").shape == (59, 104)
    assert_valid(out)
