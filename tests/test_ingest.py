"""Ingest behaviour users rely on: rejections, accounting, determinism, resume, strict mode."""

import numpy as np
import pytest

from helpers import assert_valid, tree
from pats import Corpus
from pats.corpus import CorpusError
from pats.ingest import IngestError, ingest

EXPECTED = {  # row -> (code, action), for every bad row
    1: ("json_invalid", "frame dropped"),
    3: ("duplicate_id", "row rejected"),
    4: ("unsafe_name", "row rejected"),
    5: ("unsafe_name", "row rejected"),
    6: ("too_short", "interval rejected"),
    7: ("no_person", "interval rejected"),
    8: ("audio_missing", "modality missing"),
    9: ("audio_undecodable", "modality missing"),
    10: ("words_out_of_range", "modality missing"),
    11: ("keypoints_missing", "interval rejected"),
    12: ("bad_row", "row rejected"),
    13: ("no_fps", "interval rejected"),
}


def test_each_bad_input_is_rejected_with_its_reason_and_nothing_else(faulty_corpus):
    out, summary = faulty_corpus
    c = Corpus(out)
    rejects = c.rejects
    got = {}
    for r in rejects.itertuples():
        got.setdefault(int(r.row), set()).add((r.code, r.action))
    # row 1 has no bad input: the truncated frame 30 of v2 (25 fps) is at 1.2 s, inside row 2 (v2a)
    expected = {(2 if row == 1 else row): {v} for row, v in EXPECTED.items()}
    expected[9].add(("transcript_unreadable", "modality missing"))
    assert got == expected
    assert rejects.loc[rejects.code == "json_invalid", "file"].item() == "keypoints/v2/v2_000000000030_keypoints.json"
    assert "is already used by row 0" in rejects.loc[rejects.code == "duplicate_id", "reason"].item()
    assert all(r for r in rejects.reason)


def test_the_manifest_accounts_for_every_row(faulty_corpus):
    out, summary = faulty_corpus
    m = Corpus(out).manifest
    assert m["row"].tolist() == list(range(14)) and summary.rows == 14
    assert summary.ok + summary.partial + summary.rejected == 14
    status = dict(zip(m["row"], m["status"]))
    assert [r for r, s in status.items() if s == "ok"] == [0, 1, 2]
    assert [r for r, s in status.items() if s == "partial"] == [8, 9, 10]
    assert dict(zip(m["row"], m["missing"]))[8] == "audio" and dict(zip(m["row"], m["missing"]))[9] == "audio;text"


def test_a_bad_modality_keeps_the_others(faulty_corpus):
    out, _ = faulty_corpus
    c = Corpus(out)
    assert c.read("mute", "pose/data").shape == (45, 104)
    assert c.read("mute", "text/tokens").shape == (45,) and not c.read("mute", "text/tokens").any()  # no transcript
    with pytest.raises(CorpusError, match="has no audio"):
        c.read("mute", "audio/log_mel_400")
    assert c.read("late", "audio/log_mel_400").shape[0] > 0
    with pytest.raises(CorpusError, match="no ingested interval"):
        c.read("nobody", "pose/data")
    # the truncated frame is filled from its neighbours, its confidence 0
    conf = c.read("v2a", "pose/confidence")
    k = round((30 / 25 - 0.5) * 15)  # pose frame exactly on source frame 30
    assert (conf[k] == 0).all() and (conf[k - 1, :10] > 0).all()


def test_same_input_gives_byte_identical_output_with_any_number_of_jobs(faulty_raw, faulty_corpus, tmp_path):
    out, _ = faulty_corpus
    ingest(faulty_raw, tmp_path / "j2", jobs=2)
    assert tree(out) == tree(tmp_path / "j2")


@pytest.mark.parametrize("kind", ["threads", "processes"])
def test_an_executor_the_caller_made_gives_the_same_corpus(faulty_raw, faulty_corpus, tmp_path, kind):
    import concurrent.futures as cf

    out, _ = faulty_corpus
    pool = cf.ThreadPoolExecutor(2) if kind == "threads" else cf.ProcessPoolExecutor(2)
    with pool:
        ingest(faulty_raw, tmp_path / kind, executor=pool)
        assert not pool._shutdown_thread if kind == "processes" else not pool._shutdown  # left open for the caller
    assert tree(out) == tree(tmp_path / kind)


def test_an_object_that_is_no_executor_is_refused_before_anything_is_written(faulty_raw, tmp_path):
    from pats.executors import ExecutorError

    with pytest.raises(ExecutorError, match="expected 'local', dask://HOST:PORT, a concurrent.futures Executor"):
        ingest(faulty_raw, tmp_path / "out", executor=42)
    assert not (tmp_path / "out").exists()


def test_rerun_resumes_and_stale_or_partial_files_are_replaced(faulty_raw, faulty_corpus, tmp_path):
    out, _ = faulty_corpus
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shards = sorted((copy / "shards").glob("*.h5"))
    shards[0].unlink()
    (copy / "shards" / ".00001.h5.partial").write_bytes(b"half-written")
    (copy / "manifest.csv").unlink()
    summary = ingest(faulty_raw, copy, jobs=1)
    assert_valid(copy)
    assert summary.shards_written == 1 and summary.shards_reused == len(shards) - 1
    assert tree(out) == tree(copy)


def test_strict_stops_at_the_first_rejection(faulty_raw, tmp_path):
    with pytest.raises(IngestError, match="duplicate_id"):
        ingest(faulty_raw, tmp_path / "strict", jobs=1, strict=True)


def test_corpus_reader_windows_and_keys(faulty_corpus):
    out, _ = faulty_corpus
    c = Corpus(out)
    full = c.read("good", "pose/normalize")
    assert np.array_equal(c.read("good", "pose/normalize", 10, 20), full[10:20])
    with pytest.raises(CorpusError, match="unknown key"):
        c.read("good", "pose/nothing")
    assert set(c.intervals()) == {"good", "good2", "v2a", "mute", "broken", "late"}


def test_chunk_reads_equal_hdf5_slices_across_chunk_boundaries(faulty_corpus):
    import h5py

    out, _ = faulty_corpus
    c = Corpus(out)
    rng = np.random.default_rng(0)
    for iid in c.intervals():
        row = c.row(iid)
        with h5py.File(out / "shards" / row.shard, "r") as f:
            for key, group in (
                ("pose/data", "pose"),
                ("audio/log_mel_400", "log_mel_400"),
                ("audio/log_mel_512", "log_mel_512"),
                ("audio/silence", "silence"),
                ("text/tokens", "tokens"),
            ):
                n = int(row[f"{group}_length"])
                if n == 0:
                    continue
                whole = f[key][row[f"{group}_offset"] : row[f"{group}_offset"] + n]
                assert np.array_equal(c.read(iid, key), whole)
                for a in rng.integers(0, n, 5):
                    b = int(a + rng.integers(0, 300))
                    assert np.array_equal(c.read(iid, key, int(a), b), whole[a:b]), (iid, key, a, b)
    assert c._readers and all(r is not None for r in c._readers.values())  # the fast path was taken
