"""The released PATS layout: reading a release, importing it into a corpus, exporting it back, safely."""

import json
import os
import pickle
import shutil
import time

import h5py
import numpy as np
import pandas as pd
import pytest

from helpers import assert_valid
from pats import Corpus, shards
from pats.corpus import CorpusError
from pats.release import (
    META,
    RELEASE_COLUMNS,
    Release,
    ReleaseError,
    UnsafePickleError,
    import_release,
    pickle_words,
    read_meta,
    read_missing,
    timestamp,
    unpickle_words,
    write_release,
)
from pats.validate import validate

REAL = "processed/noah/cmu0000033570.h5"
IID = "cmu0000033570"
FLOAT_KEYS = (
    "pose/data",
    "pose/normalize",
    "pose/confidence",
    "audio/log_mel_400",
    "audio/log_mel_512",
    "text/bert",
    "text/w2v",
)
#: The first and last words of the real interval's text/meta (read with pickletools, not by unpickling).
FIRST_WORDS = ["it", "feels", "like", "there's", "no", "right", "answer", "when"]
LAST_WORDS = ["this", "Confederate", "statue", "thing"]


def _main_row(iid, start=60.0, T=109, speaker="noah", dataset="train"):
    end = start + T / 15
    return {
        "dataset": dataset,
        "delta_time": repr(end - start),
        "end_time": timestamp(end),
        "interval_id": iid,
        "speaker": speaker,
        "start_time": timestamp(start),
        "video_fn": "noah_video",
        "video_link": "https://www.youtube.com/watch?v=AAAAAAAAAAA",
    }


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _poison_meta(path, payload):
    with h5py.File(path, "a") as h5:
        group = h5[META]
        del group["block0_values"]
        ds = group.create_dataset("block0_values", shape=(1,), maxshape=(None,), dtype=h5py.vlen_dtype(np.uint8))
        ds[0] = np.frombuffer(payload, np.uint8)
        ds.attrs["CLASS"], ds.attrs["PSEUDOATOM"], ds.attrs["transposed"] = b"VLARRAY", b"object", np.uint8(1)


@pytest.fixture(scope="module")
def release_dir(shared_data, tmp_path_factory):
    """A minimal release: the real interval, copies of it in every situation, and rows of the real table."""
    root = tmp_path_factory.mktemp("release")
    real = shared_data / "pats" / REAL
    real_table = pd.read_csv(shared_data / "pats/cmu_intervals_df_transforms.csv", dtype=str, keep_default_na=False)
    assert IID not in set(real_table["interval_id"])  # so the test table needs a row of its own for it
    (root / "processed/noah").mkdir(parents=True)
    (root / "processed/noah|mirror").mkdir()
    shutil.copy(real, root / REAL)
    for iid in ("cmu0000033571", "cmu0000033572", "cmu0000033574"):
        shutil.copy(real, root / f"processed/noah/{iid}.h5")
    shutil.copy(real, root / "processed/noah|mirror/cmu0000033570|mirror.h5")
    for path in root.rglob("*.h5"):
        path.chmod(0o644)
    with h5py.File(root / "processed/noah/cmu0000033572.h5", "a") as h5:
        del h5[META]  # text without its word table: the text modality is missing
    marker = root / "pwned"
    _poison_meta(root / "processed/noah/cmu0000033574.h5", pickle.dumps(_Evil(marker)))
    main = [
        _main_row(IID),
        _main_row("cmu0000033571", 100.0, dataset="dev"),
        _main_row("cmu0000033572", 120.0),
        _main_row("cmu0000033573", 140.0, dataset="test"),
        _main_row("cmu0000033574", 160.0),
    ]
    pd.DataFrame(main, columns=list(RELEASE_COLUMNS)).to_csv(root / "cmu_intervals_df.csv", index=False)
    transforms = real_table.iloc[:3].to_dict("records") + [dict(_main_row(f"{IID}|mirror", speaker="noah|mirror"))]
    pd.DataFrame(transforms, columns=list(real_table.columns)).to_csv(
        root / "cmu_intervals_df_transforms.csv", index=False
    )
    with h5py.File(root / "missing_intervals.h5", "w") as h5:
        h5.create_dataset(
            "intervals", data=np.array(["cmu0000033571", "115309"], dtype=object), dtype=h5py.special_dtype(vlen=str)
        )
    return root, marker


@pytest.fixture(scope="module")
def imported(release_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus")
    calls = []
    summary = import_release(release_dir[0], out, progress=lambda d, t: calls.append((d, t)))
    assert_valid(out)
    return out, Corpus(out), summary, calls


@pytest.fixture(scope="module")
def exported(imported, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    return out, write_release(imported[1], out)


# -- text/meta and its pickle -----------------------------------------------------------------------------


def test_real_text_meta_is_read_without_pytables(shared_data):
    with h5py.File(shared_data / "pats" / REAL, "r") as h5:
        meta = read_meta(h5)
        T = len(h5["pose/data"])
    assert list(meta.columns) == ["Word", "start_frame", "end_frame"] and len(meta) == 23
    words = meta["Word"].tolist()
    assert words[:8] == FIRST_WORDS and words[-4:] == LAST_WORDS and all(type(w) is str for w in words)
    assert meta["start_frame"].dtype == np.float64 and meta["start_frame"].iloc[0] == 0
    assert (meta["start_frame"].to_numpy()[1:] == meta["end_frame"].to_numpy()[:-1]).all()
    assert meta["end_frame"].iloc[-1] == T == 109


def test_a_pickle_that_runs_code_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    with pytest.raises(UnsafePickleError, match=r"some/file\.h5.*(posix|os)\.system"):
        unpickle_words(pickle.dumps(_Evil(marker)), "some/file.h5")
    assert not marker.exists()
    evil_eval = b"\x80\x04cbuiltins\neval\n\x8c\x0b__import__()\x85R."
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        unpickle_words(evil_eval, "f.h5")


def test_word_pickles_that_are_not_columns_of_str_are_refused():
    good = pickle_words(["a", "b"])
    with pytest.raises(UnsafePickleError, match="not only str"):
        unpickle_words(pickle.dumps(np.array([[1], [2]], dtype=object)), "f.h5")
    # numpy's own __setstate__ would crash the process on this one: the state is checked first
    with pytest.raises(UnsafePickleError, match="does not match"):
        unpickle_words(good.replace(b"K\x02K\x01\x86", b"K\x07K\x01\x86"), "f.h5")
    with pytest.raises(UnsafePickleError, match="dtype"):
        unpickle_words(pickle.dumps(np.array([[1.5]])), "f.h5")
    with pytest.raises(CorpusError, match="cannot be unpickled"):
        unpickle_words(good[:-7], "f.h5")


def test_written_word_pickle_is_what_numpy_itself_reads():
    words = ["it", "", "naïve", "x" * 300]
    data = pickle_words(words)
    assert b"numpy.core.multiarray" in data and b"numpy._core" not in data  # readable by numpy 1.x too
    trusted = pickle.loads(data)  # our own bytes: the ordinary unpickler is fine here
    assert trusted.shape == (4, 1) and trusted.dtype == object and trusted[:, 0].tolist() == words
    assert unpickle_words(data)[:, 0].tolist() == words


# -- reading a release ------------------------------------------------------------------------------------


def test_release_lists_readable_intervals_and_reports_the_others(release_dir):
    root, marker = release_dir
    rel = Release(root)
    assert rel.intervals() == [IID, "cmu0000033572", "cmu0000033574", f"{IID}|mirror"]
    m = rel.manifest
    assert len(m) == 9 and m["row"].tolist() == list(range(9))  # every row of both tables
    assert list(m.columns) == list(shards.MANIFEST_COLUMNS)
    status = dict(zip(m["interval_id"], m["status"]))
    assert status[IID] == "ok" and status[f"{IID}|mirror"] == "ok"
    assert status["cmu0000033572"] == status["cmu0000033574"] == "partial"
    codes = {(r.interval_id, r.code) for r in rel.reject_list}
    assert ("cmu0000033571", "release_listed_missing") in codes  # the file exists, but it is listed
    assert ("cmu0000033573", "release_file_missing") in codes
    assert ("cmu0000033572", "release_key_missing") in codes
    assert ("cmu0000033574", "release_unreadable") in codes and not marker.exists()
    absent = [r for r in rel.reject_list if r.code == "release_file_missing"]
    assert {r.interval_id for r in absent} >= {"cmu0000006370|mirror", "cmu0000006376|mirror"}
    assert all(r.file == f"processed/lec_cosmic|mirror/{r.interval_id}.h5" for r in absent if "6" in r.interval_id)
    row = rel.row(IID)
    assert row["n_frames"] == 109 and row["pose_length"] == 109 and row["silence_length"] == 108
    assert row["log_mel_400_length"] == 721 and row["words_length"] == 23 and row["bert_length"] == 109
    assert (
        row["split"] == "train" and row["start"] == pytest.approx(60.0) and row["duration"] == pytest.approx(109 / 15)
    )
    assert rel.row("cmu0000033572")["missing"] == "text"
    with pytest.raises(ReleaseError, match="has no text"):
        rel.read("cmu0000033572", "text/tokens")
    with pytest.raises(ReleaseError, match="no readable interval"):
        rel.row("cmu0000033571")


def test_release_reads_in_the_corpus_layout(release_dir, shared_data):
    rel = Release(release_dir[0], speakers=["noah"])
    assert rel.intervals() == [IID, "cmu0000033572", "cmu0000033574"]
    with h5py.File(shared_data / "pats" / REAL, "r") as h5:
        for key in FLOAT_KEYS:  # the released dtypes and values: float64, text/bert float32
            got = rel.read(IID, key)
            assert got.dtype == h5[key].dtype == rel.dtype(key) and np.array_equal(got, h5[key][()]), key
            assert np.array_equal(rel.read(IID, key, 3, 70), h5[key][3:70]), key
        silence = rel.read(IID, "audio/silence")
        assert silence.dtype == np.uint8 and np.array_equal(silence, h5["audio/silence"][::2])
        assert np.array_equal(rel.read(IID, "audio/silence", 100, 108), h5["audio/silence"][200::2])
        tokens = rel.read(IID, "text/tokens", 5, 20)
        assert tokens.dtype == np.int64 and np.array_equal(tokens, h5["text/tokens"][5:20])
        assert np.array_equal(rel.read(IID, "pose/data", 100, 500), h5["pose/data"][100:])
        out = np.zeros((3, 64, 64), np.float32)  # a batch of windows, cast to the batch's dtype
        rel.read_batch([IID, IID, IID], "audio/log_mel_400", np.array([0, 600, 657]), out)
        for j, s in enumerate((0, 600, 657)):
            assert np.array_equal(out[j], h5["audio/log_mel_400"][s : s + 64].astype(np.float32))
    words = rel.words(IID)
    assert list(words.columns) == ["word", "start", "end", "start_frame", "end_frame"]
    assert words["word"].tolist()[:8] == FIRST_WORDS and words["end_frame"].iloc[-1] == 109
    assert np.allclose(words["start"], words["start_frame"] / 15) and words["start_frame"].dtype == np.int32


def test_release_pickles_without_open_handles(release_dir):
    rel = Release(release_dir[0], speakers="noah")
    before = rel.read(IID, "pose/normalize", 0, 3)
    clone = pickle.loads(pickle.dumps(rel))
    assert clone._files == {} and np.array_equal(clone.read(IID, "pose/normalize", 0, 3), before)
    rel.close()
    clone.close()


def test_unknown_speaker_and_missing_table_are_errors(release_dir, tmp_path):
    with pytest.raises(ReleaseError, match="no speaker 'nobody'"):
        Release(release_dir[0], speakers=["nobody"])
    with pytest.raises(ReleaseError, match="not a PATS release"):
        Release(tmp_path)


# -- import -----------------------------------------------------------------------------------------------


def test_import_writes_the_corpus_layout(imported):
    out, corpus, summary, calls = imported
    assert summary.rows == 9 and summary.ok == 2 and summary.partial == 2 and summary.rejected == 5
    assert calls[0] == (0, 4) and calls[-1] == (4, 4)
    assert corpus.info["source"] == "pats-release" and corpus.info["format"] == "pats-corpus"
    assert (out / "vocab.txt").read_text() == "<pad>\n<unk>\n"
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["00000.h5", "00001.h5"]  # one per speaker
    m = corpus.manifest
    assert m["row"].tolist() == list(range(9)) and m["interval_id"].tolist()[0] == IID
    rejects = corpus.rejects
    assert set(rejects["code"]) == {
        "release_listed_missing",
        "release_file_missing",
        "release_key_missing",
        "release_unreadable",
    }
    assert corpus.intervals() == [IID, "cmu0000033572", "cmu0000033574", f"{IID}|mirror"]


def test_imported_corpus_reads_like_the_release(imported, release_dir):
    corpus = imported[1]
    rel = Release(release_dir[0])
    for iid in corpus.intervals():
        row = rel.row(iid)
        for key in shards.KEYS:
            group = shards.KEYS[key][0]
            if int(row[f"{group}_length"]) == 0:
                continue
            a, b = corpus.read(iid, key), rel.read(iid, key)
            assert a.dtype == b.dtype and np.array_equal(a, b), (iid, key)
    assert corpus.words(IID).equals(rel.words(IID))


# -- export -----------------------------------------------------------------------------------------------


def test_export_gives_back_the_released_arrays(exported, shared_data):
    out, summary = exported
    with h5py.File(shared_data / "pats" / REAL, "r") as src, h5py.File(out / REAL, "r") as dst:
        assert sorted(_keys(dst)) == sorted(_keys(src))
        for key in _keys(src):  # import then export: every array the original loader reads, bit for bit
            if key.startswith(META):
                continue
            a, b = src[key][()], dst[key][()]
            assert b.dtype == a.dtype and b.shape == a.shape and b.tobytes() == a.tobytes(), key
        assert read_meta(dst).equals(read_meta(src))


def test_exported_text_meta_has_the_released_layout(exported, shared_data):
    out, _ = exported

    def layout(path):
        with h5py.File(path, "r") as h5:
            g = h5[META]
            nodes = {k: (g[k].dtype.str if g[k].dtype.kind != "O" else "vlen", g[k].shape) for k in g}
            attrs = {k: (type(v), v if not isinstance(v, h5py.Empty) else "empty") for k, v in g.attrs.items()}
            sub = {k: {a: type(v) for a, v in g[k].attrs.items()} for k in g}
            return nodes, attrs, sub, dict(h5["text"].attrs)

    assert layout(out / REAL) == layout(shared_data / "pats" / REAL)


def test_export_honours_the_compatibility_checklist(exported, imported):
    out, summary = exported
    assert summary.intervals == 4 and summary.missing == 2
    main = pd.read_csv(out / "cmu_intervals_df.csv", dtype=str, keep_default_na=False)
    transforms = pd.read_csv(out / "cmu_intervals_df_transforms.csv", dtype=str)
    assert list(main.columns) == list(transforms.columns) == list(RELEASE_COLUMNS)
    assert main["interval_id"].tolist() == [IID, "cmu0000033572", "cmu0000033574"]
    assert transforms["interval_id"].tolist() == [f"{IID}|mirror"]
    assert set(main["dataset"]) <= {"train", "dev", "test"}
    main["delta_time"].astype(float)
    assert all(len(t.split()) == 2 and pd.to_timedelta(t.split()[1]) >= pd.Timedelta(0) for t in main["start_time"])
    assert main.iloc[0].to_dict() == _main_row(IID)  # the released strings came through the corpus
    with h5py.File(out / "missing_intervals.h5", "r") as h5:
        ds = h5["intervals"]
        assert ds.ndim == 1 and h5py.check_string_dtype(ds.dtype).length is None  # vlen str
    assert sorted(read_missing(out / "missing_intervals.h5")) == ["cmu0000033572", "cmu0000033574"]
    with h5py.File(out / "processed/noah/cmu0000033572.h5", "r") as h5:
        assert META not in h5 and "pose/data" in h5  # lacks a key the others have: listed above
    for path in (out / "processed").rglob("*.h5"):
        with h5py.File(path, "r") as h5:
            T = len(h5["pose/data"])
            assert all(len(h5[k]) == T for k in ("text/tokens", "text/bert", "text/w2v") if k in h5)
            if META in h5:
                meta = read_meta(h5)
                s, e = meta["start_frame"].to_numpy(), meta["end_frame"].to_numpy()
                assert s[0] == 0 and e[-1] == T and (s[1:] == e[:-1]).all()
    assert not list(out.rglob(".*.partial"))


def test_export_of_a_release_keeps_its_float64_values(release_dir, tmp_path, shared_data):
    summary = write_release(release_dir[0], tmp_path, speakers=["noah|mirror"])
    assert summary.intervals == 1 and summary.missing == 0
    with (
        h5py.File(shared_data / "pats" / REAL, "r") as src,
        h5py.File(tmp_path / "processed/noah|mirror/cmu0000033570|mirror.h5", "r") as dst,
    ):
        for key in _keys(src):
            if key.startswith(META):
                continue
            assert dst[key].dtype == src[key].dtype and np.array_equal(dst[key][()], src[key][()]), key
    assert pd.read_csv(tmp_path / "cmu_intervals_df.csv").empty


def test_round_trip_of_the_export_reimports_identically(exported, imported, tmp_path):
    again = import_release(exported[0], tmp_path / "c2")
    assert_valid(tmp_path / "c2")
    a, b = imported[1], Corpus(tmp_path / "c2")
    # the two partial intervals were listed in missing_intervals.h5, so a reader of the export skips them
    assert again.ok == 2 and again.partial == 0 and again.rejected == 2
    assert b.intervals() == [IID, f"{IID}|mirror"]
    for iid in b.intervals():
        for key in ("pose/data", "audio/silence", "text/tokens", "text/bert", "text/w2v", "text/words/word"):
            row = a.row(iid)
            if int(row[f"{shards.KEYS[key][0]}_length"]):
                assert np.array_equal(a.read(iid, key), b.read(iid, key)), (iid, key)


def _keys(h5):
    names = []
    h5.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return names


def test_export_of_an_ingested_corpus(tmp_path):
    """A corpus made by `pats ingest` (vocabulary tokens, no BERT/w2v, one silence flag per frame) exports too."""
    import rawcorpus as rc
    from pats.ingest import ingest

    raw = tmp_path / "raw"
    rc.video(raw, "v1", 4.0)
    rc.video(raw, "v2", 3.0, words=False)
    rc.table(
        raw,
        [
            ("a1", "alice", "train", "0.0", "2.0", "v1"),
            ("a2", "alice", "dev", "2.0", "4.0", "v1"),
            ("b1", "bob", "test", "0.0", "3.0", "v2"),
        ],
        {"v1": 30, "v2": 30},
    )
    ingest(raw, tmp_path / "corpus", jobs=1)
    assert_valid(tmp_path / "corpus")
    corpus = Corpus(tmp_path / "corpus")
    out = tmp_path / "export"
    summary = write_release(corpus, out)
    assert summary.intervals == 3 and "text/bert" not in summary.keys and META in summary.keys
    assert read_missing(out / "missing_intervals.h5") == ["b1"]  # no words, so no text/meta
    table = pd.read_csv(out / "cmu_intervals_df.csv", dtype=str, keep_default_na=False)
    assert table["video_fn"].tolist() == ["v1.mp4", "v1.mp4", "v2.mp4"] and table["dataset"].tolist() == [
        "train",
        "dev",
        "test",
    ]
    assert table["start_time"].tolist()[1] == "1970-01-01 00:00:02.000000000"
    with h5py.File(out / "processed/alice/a1.h5", "r") as h5:
        T = corpus.row("a1")["n_frames"]
        flags = corpus.read("a1", "audio/silence")
        assert h5["audio/silence"].shape == (2 * T,) and np.array_equal(h5["audio/silence"][::2], flags)
        assert not h5["audio/silence"][1::2].any() and h5["pose/data"].dtype == np.float64
        meta, words = read_meta(h5), corpus.words("a1")
        assert meta["Word"].tolist() == words["word"].tolist()
        assert np.array_equal(meta["end_frame"], words["end_frame"]) and meta["end_frame"].iloc[-1] == T
    # the same corpus exported again gives the same bytes (no object timestamps in the files)
    time.sleep(1.1)
    again = tmp_path / "again"
    write_release(corpus, again)
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (out / f).read_bytes() == (again / f).read_bytes(), f


def test_a_damaged_interval_file_is_reported(release_dir, tmp_path):
    root = tmp_path / "rel"
    shutil.copytree(release_dir[0], root)
    (root / REAL).write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    rel = Release(root, speakers="all")
    assert IID not in rel.intervals()
    (bad,) = [r for r in rel.reject_list if r.interval_id == IID]
    assert bad.code == "release_unreadable" and bad.action == "interval rejected" and bad.file == REAL


def test_words_can_be_checked_when_read_instead(release_dir):
    rel = Release(release_dir[0], speakers="noah", check_words=False)
    assert rel.intervals() == [IID, "cmu0000033572", "cmu0000033574"]  # the poisoned meta is not parsed yet
    assert rel.row("cmu0000033574")["words_length"] == 23
    assert rel.read("cmu0000033574", "pose/data").shape == (109, 104)
    with pytest.raises(UnsafePickleError, match="cmu0000033574.h5"):
        rel.words("cmu0000033574")
    assert not release_dir[1].exists()


def test_pandas_reads_the_exported_text_meta_where_pytables_is_installed(exported, shared_data):
    pytest.importorskip("tables", reason="PyTables is not a dependency; this check runs where it is installed")
    real = pd.read_hdf(shared_data / "pats" / REAL, META)
    assert pd.read_hdf(exported[0] / REAL, META).equals(real)


# -- lossless by default, float32 on request -------------------------------------------------------------


def test_import_keeps_the_released_dtypes_and_float32_halves_the_floats(release_dir, imported, shared_data, tmp_path):
    from click.testing import CliRunner

    from pats_cli.main import main

    out, corpus = imported[0], imported[1]
    declared = corpus.info["dtypes"]
    assert declared["pose/data"] == "float64" and declared["text/tokens"] == "int64" and "text/bert" not in declared
    with h5py.File(shared_data / "pats" / REAL, "r") as src:
        for key in FLOAT_KEYS + ("text/tokens",):
            got = corpus.read(IID, key)
            assert got.dtype == src[key].dtype == corpus.dtype(key) and got.tobytes() == src[key][()].tobytes(), key
        result = CliRunner().invoke(main, ["import", str(release_dir[0]), str(tmp_path / "c32"), "--float32"])
        assert result.exit_code == 0, result.output
        assert_valid(tmp_path / "c32")
        small = Corpus(tmp_path / "c32")
        for key in FLOAT_KEYS:
            assert small.read(IID, key).dtype == np.float32 == small.dtype(key), key
            assert np.array_equal(small.read(IID, key), src[key][()].astype(np.float32)), key
        size = {c: sum(p.stat().st_size for p in (c / "shards").glob("*.h5")) for c in (out, tmp_path / "c32")}
        assert size[tmp_path / "c32"] < 0.6 * size[out]  # float64 pose, audio and w2v dominate
        back = tmp_path / "back32"
        write_release(small, back)
        with h5py.File(back / REAL, "r") as dst:  # the released dtypes again, the values rounded to float32
            for key in FLOAT_KEYS:
                assert dst[key].dtype == src[key].dtype
                assert np.array_equal(dst[key][()], src[key][()].astype(np.float32))
    digests = {json.loads((c / "corpus.json").read_text())["params"]["dtypes"] for c in (out, tmp_path / "c32")}
    assert len(digests) == 2  # the params say which it is


def test_a_shard_declares_its_wide_dtypes_and_validate_checks_them(imported, tmp_path):
    out = tmp_path / "corpus"
    shutil.copytree(imported[0], out)
    shard = next((out / "shards").glob("*.h5"))
    with h5py.File(shard, "r") as h5:
        assert json.loads(h5.attrs["dtypes"])["pose/data"] == "float64" and h5["pose/data"].dtype == np.float64
    with h5py.File(shard, "a") as h5:
        h5.attrs["dtypes"] = json.dumps({"pose/data": "int8"})
    problems = [str(p) for p in validate(out).problems]
    assert any("'pose/data' cannot be int8" in p for p in problems), problems


# -- the release folder read directly: the index, the words only when asked for -------------------------


def test_a_release_is_opened_again_from_its_index_without_opening_interval_files(release_dir, tmp_path, monkeypatch):
    import pats.release.read as pr  # where Release finds the functions patched below

    root = tmp_path / "rel"
    shutil.copytree(release_dir[0], root)
    index = tmp_path / "index"
    first = Release(root, index=index)
    assert len(list(index.glob("release-*.npz"))) == 1

    real_open = pr.h5py.h5f.open

    def opened(name, *args, **kwargs):
        assert b"/processed/" not in bytes(name), f"an interval file was opened: {name!r}"
        return real_open(name, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(pr.h5py.h5f, "open", opened)
        m.setattr(pr, "_word_table", lambda *a: pytest.fail("text/meta read"))
        again = Release(root, index=index)
        assert again.manifest.equals(first.manifest)
        assert [r.__dict__ for r in again.reject_list] == [r.__dict__ for r in first.reject_list]
        assert np.array_equal(again.read(IID, "pose/data", 2, 9), first.read(IID, "pose/data", 2, 9))
    scanned = []
    real_scan = pr._scan_file
    monkeypatch.setattr(pr, "_scan_file", lambda path, *a: scanned.append(path.name) or real_scan(path, *a))
    os.utime(root / REAL, ns=(1, 1))  # a changed file is read again, the others are not
    third = Release(root, index=index)
    assert scanned == [f"{IID}.h5"] and third.manifest.equals(first.manifest)
    assert not Release(root, index=False).manifest.empty and len(list(index.glob("*.npz"))) == 1


def test_a_file_changed_after_opening_is_refused(release_dir, tmp_path):
    root = tmp_path / "rel"
    shutil.copytree(release_dir[0], root)
    rel = Release(root, speakers="noah")
    os.utime(root / REAL, ns=(5, 5))
    with pytest.raises(ReleaseError, match="changed since the release was opened"):
        rel.read(IID, "pose/normalize")


def test_the_dataset_reads_text_meta_only_when_a_text_key_is_asked_for(release_dir, monkeypatch):
    import pats.release.read as pr  # where Release finds the functions patched below
    from pats.dataset import PATSDataset

    root = release_dir[0]
    checked = []
    real = pr._word_table
    monkeypatch.setattr(pr, "_word_table", lambda h5, n, where: checked.append(where) or real(h5, n, where))
    monkeypatch.setenv("PATS_CACHE_DIR", str(root.parent / "fresh_index"))  # nothing known yet
    plain = PATSDataset(root, ["noah"], split=None, modalities=("pose/normalize", "audio/log_mel_400"))
    assert checked == [] and set(plain._sel.src_id) == {IID, "cmu0000033572", "cmu0000033574"}
    text = PATSDataset(root, ["noah"], split=None, modalities=("pose/normalize", "text/tokens"))
    assert checked and set(text._sel.src_id) == {IID}  # the poisoned and the absent text/meta: no text
    assert not release_dir[1].exists()


def test_the_dataset_on_a_release_keeps_float64_unless_asked(release_dir, shared_data):
    import torch

    from pats.dataset import PATSDataset

    with h5py.File(shared_data / "pats" / REAL, "r") as h5:
        want = h5["pose/normalize"][0:64]
    d64 = PATSDataset(release_dir[0], ["noah"], split="train", modalities=("pose/normalize", "audio/silence"))
    d32 = PATSDataset(
        release_dir[0], ["noah"], split="train", modalities=("pose/normalize", "audio/silence"), dtype=torch.float32
    )
    a, b = d64[0], d32[0]
    assert a["meta"]["interval_id"] == IID and a["meta"]["idx"] == 0
    assert a["pose/normalize"].dtype == torch.float64 and np.array_equal(a["pose/normalize"].numpy(), want)
    assert b["pose/normalize"].dtype == torch.float32
    assert np.array_equal(b["pose/normalize"].numpy(), want.astype(np.float32))
    assert a["audio/silence"].dtype == torch.float32 and b["audio/silence"].dtype == torch.float32
