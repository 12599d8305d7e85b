"""`pats validate`: a sound corpus passes; each kind of damage is reported, naming the damaged file."""

import shutil

import h5py
import pandas as pd
import pytest
from click.testing import CliRunner

import rawcorpus as rc
from pats.ingest import ingest
from pats.validate import validate
from pats_cli.main import main


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    raw = tmp_path_factory.mktemp("raw")
    rc.video(raw, "v1", 6.0)
    rc.video(raw, "v2", 3.0, words=False)
    rc.video(raw, "empty", 2.0, nobody=True)
    rc.table(
        raw,
        [
            ("a1", "alice", "train", "0.0", "2.0", "v1"),
            ("a2", "alice", "dev", "2.0", "4.0", "v1"),
            ("b1", "bob", "test", "0.0", "3.0", "v2"),
            ("a1", "alice", "train", "0.0", "2.0", "v1"),
            ("nobody", "bob", "train", "0.0", "2.0", "empty"),
        ],
        {"v1": 30, "v2": 30, "empty": 30},
    )
    out = tmp_path_factory.mktemp("corpus")
    ingest(raw, out, jobs=1, shard_seconds=2.0)
    return out


@pytest.fixture
def copy(corpus, tmp_path):
    shutil.copytree(corpus, tmp_path / "c")
    return tmp_path / "c"


def _only(path, file: str):
    problems = validate(path).problems
    assert problems and {p.file for p in problems} == {file}, problems
    return problems


def test_a_sound_corpus_has_no_problems_and_the_cli_says_ok(corpus):
    report = validate(corpus)
    assert report.problems == [] and report.shards == 4 and report.intervals == 5
    result = CliRunner().invoke(main, ["validate", str(corpus)], env={"PATS_PROGRESS_SECONDS": "0.000001"})
    assert result.exit_code == 0 and result.stdout == "OK: 4 shards, 5 intervals checked\n"
    assert result.stderr.splitlines()[-1].startswith("validate: 4/4 shards (100%)")  # progress, in a log too


def test_flipped_bytes_in_an_array_are_a_checksum_mismatch(copy):
    path = copy / "shards" / "00000.h5"
    with h5py.File(path, "r") as f:
        start = f["pose/data"].id.get_chunk_info(0).byte_offset
    data = bytearray(path.read_bytes())
    data[start + 100 : start + 104] = bytes(b ^ 0xFF for b in data[start + 100 : start + 104])
    path.write_bytes(bytes(data))
    [problem] = _only(copy, "shards/00000.h5")
    assert problem.where == "pose/data 'a1'" and "checksum mismatch" in problem.message
    result = CliRunner().invoke(main, ["validate", str(copy)])
    assert result.exit_code == 1 and result.stdout == f"{copy}/shards/00000.h5: pose/data 'a1': {problem.message}\n"


def test_a_truncated_shard_is_reported_not_raised(copy):
    path = copy / "shards" / "00001.h5"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    [problem] = _only(copy, "shards/00001.h5")
    assert "unreadable HDF5 file" in problem.message


def test_a_deleted_shard_is_reported_once_with_its_rows(copy):
    (copy / "shards" / "00003.h5").unlink()
    [problem] = _only(copy, "shards/00003.h5")
    assert problem.message == "missing, named by 1 manifest row(s) (rows 2)"


def test_an_edited_frame_count_in_the_manifest(copy):
    m = pd.read_csv(copy / "manifest.csv", dtype=str, keep_default_na=False)
    m.loc[m.interval_id == "a2", "n_frames"] = "31"
    m.to_csv(copy / "manifest.csv", index=False)
    problems = _only(copy, "manifest.csv")
    assert {p.where for p in problems} == {"row 1 ('a2')"}
    assert any("n_frames is 31 here but 30 in shards/00001.h5" in p.message for p in problems)


def test_a_stray_partial_file_and_a_shard_the_manifest_does_not_name(copy):
    (copy / "shards" / ".00001.h5.partial").write_bytes(b"half-written")
    _only(copy, "shards/.00001.h5.partial")
    shutil.copy(copy / "shards" / "00000.h5", copy / "shards" / "00009.h5")
    problems = validate(copy).problems
    assert {p.file for p in problems} == {"shards/.00001.h5.partial", "shards/00009.h5"}
    assert any(p.message == "not named by any manifest row" for p in problems)


def test_a_rejected_row_with_arrays_and_a_wrong_status(copy):
    m = pd.read_csv(copy / "manifest.csv", dtype=str, keep_default_na=False)
    m.loc[m.interval_id == "nobody", "pose_length"] = "5"
    m.loc[m.interval_id == "b1", "status"] = "partial"
    m.to_csv(copy / "manifest.csv", index=False)
    messages = {(p.where, p.message.split(",")[0]) for p in _only(copy, "manifest.csv")}
    assert ("row 4 ('nobody')", "pose_length 5") in messages
    assert ("row 2 ('b1')", "status 'partial' contradicts missing ''") in messages
