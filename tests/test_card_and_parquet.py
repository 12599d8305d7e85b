"""The dataset card (`pats info --card`) and the Parquet export (`pats export --layout parquet`): values read
back with pandas and Hugging Face `datasets` equal to Corpus.read, one file per split, nothing half-written."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import rawcorpus as rc
from pats.card import PATS_BIBTEX, PATS_LICENSE, TOOLKIT_BIBTEX, dataset_card, size_category
from pats.corpus import Corpus, split_digest
from pats.ingest import ingest
from pats.parquet import ParquetError, read_parquet_meta, write_parquet
from pats.shards import KEYS, MANIFEST_COLUMNS
from pats_cli.main import main

needs_pyarrow = pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason="the parquet layout needs pyarrow (pip install 'pats[parquet]')"
)

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory) -> Path:
    """Three speakers over train/dev/test: a1, a2 whole; b1 with no words; c1 without audio (partial); a
    duplicate row rejected."""
    root = tmp_path_factory.mktemp("card_parquet")
    raw = root / "raw"
    rc.video(raw, "v1", 4.0)
    rc.video(raw, "v2", 3.0, words=False)
    rc.video(raw, "v3", 2.0)
    (raw / "audio" / "v3.wav").unlink()
    rc.table(
        raw,
        [
            ("a1", "alice", "train", "0.0", "2.0", "v1"),
            ("a2", "alice", "dev", "2.0", "4.0", "v1"),
            ("b1", "bob", "test", "0.0", "3.0", "v2"),
            ("c1", "carol", "train", "0.0", "2.0", "v3"),
            ("a1", "alice", "train", "0", "1", "v1"),
        ],
        {"v1": 30, "v2": 30, "v3": 25},
    )
    ingest(raw, root / "corpus", jobs=1)
    return root / "corpus"


@pytest.fixture(scope="module")
def exported(corpus_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("parquet") / "out"
    write_parquet(corpus_dir, out)
    return out


def _cell(value, key: str) -> np.ndarray:
    """A pandas cell of a list column as the array Corpus.read gives (2-D: its rows, stacked)."""
    if KEYS[key][1]:
        return np.stack(value)
    return np.asarray(value) if key != "text/words/word" else np.array([str(x) for x in value], dtype=str)


# ------------------------------------------------------------------------------------------------- parquet


@needs_pyarrow
def test_parquet_rows_are_the_usable_intervals_with_values_equal_to_corpus_read(corpus_dir, exported):
    corpus = Corpus(corpus_dir)
    m = corpus.manifest
    ok = m[m["status"] != "rejected"]
    assert sorted(p.name for p in exported.iterdir()) == ["dev.parquet", "test.parquet", "train.parquet"]
    total = 0
    for split in ("train", "dev", "test"):
        df = pd.read_parquet(exported / f"{split}.parquet")
        want = ok[ok["split"] == split].reset_index(drop=True)
        assert len(df) == len(want) and (df["split"] == split).all()
        pd.testing.assert_frame_equal(df[list(MANIFEST_COLUMNS)], want[list(MANIFEST_COLUMNS)])
        total += len(df)
        for _, row in df.iterrows():
            iid = row["interval_id"]
            missing = str(row["missing"]).split(";")
            for key in KEYS:
                if key in ("text/bert", "text/w2v"):
                    assert key not in df.columns  # ingest computes neither: no column
                    continue
                if key.split("/")[0] in missing:  # the modality: pose, audio or text
                    assert row[key] is None, (iid, key)
                    continue
                got, ref = _cell(row[key], key), corpus.read(iid, key)
                assert got.dtype == ref.dtype and got.shape == ref.shape, (iid, key, got.dtype, got.shape)
                assert np.array_equal(got, ref), (iid, key)  # exact: no float is rounded on the way
    assert total == len(ok) == 4
    c1 = pd.read_parquet(exported / "train.parquet").set_index("interval_id").loc["c1"]
    assert c1["status"] == "partial" and c1["audio/log_mel_400"] is None and c1["pose/data"] is not None
    b1 = pd.read_parquet(exported / "test.parquet").iloc[0]
    assert b1["interval_id"] == "b1" and len(b1["text/words/word"]) == 0  # no words: an empty list, not null
    meta = read_parquet_meta(exported / "train.parquet")
    assert meta["format"] == "pats-parquet" and meta["keys"]["pose/data"] == {"shape": [None, 104], "dtype": "float32"}
    assert meta["split_digest"] == split_digest(m)


@needs_pyarrow
def test_parquet_schema_declares_row_widths_and_stored_dtypes(exported):
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pq.read_schema(exported / "train.parquet")
    assert schema.field("pose/normalize").type == pa.list_(pa.list_(pa.float32(), 104))
    assert schema.field("audio/log_mel_512").type == pa.list_(pa.list_(pa.float32(), 128))
    assert schema.field("audio/silence").type == pa.list_(pa.uint8())
    assert schema.field("text/tokens").type == pa.list_(pa.int32())
    assert schema.field("text/words/word").type == pa.list_(pa.string())
    assert schema.field("text/words/start").type == pa.list_(pa.float64())
    assert schema.field("interval_id").type == pa.string() and schema.field("n_frames").type == pa.int64()


@needs_pyarrow
def test_datasets_load_dataset_reads_the_export(corpus_dir, exported, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    datasets = pytest.importorskip("datasets", reason="Hugging Face datasets is not installed (pip install datasets)")
    files = {s: str(exported / f"{s}.parquet") for s in ("train", "dev", "test")}
    ds = datasets.load_dataset("parquet", data_files=files, cache_dir=str(tmp_path / "hf"))
    assert {s: ds[s].num_rows for s in files} == {"train": 2, "dev": 1, "test": 1}
    assert (
        ds["train"].features["pose/normalize"]
        == datasets.Features.from_arrow_schema(ds["train"].data.schema)["pose/normalize"]
    )
    corpus = Corpus(corpus_dir)
    item = ds["dev"].with_format("numpy")[0]
    assert item["interval_id"] == "a2"
    for key in ("pose/normalize", "audio/log_mel_400", "audio/silence", "text/words/start"):
        ref = corpus.read("a2", key)
        assert np.array_equal(item[key], ref), key
        feature = ds["dev"].features[key]
        inner = feature.feature.feature if KEYS[key][1] else feature.feature
        assert inner.dtype == ref.dtype.name, key  # numpy formatting widens small ints to int64; the data is not
    assert list(ds["dev"][0]["text/words/word"]) == corpus.read("a2", "text/words/word").tolist()
    by_name = datasets.load_dataset("parquet", data_dir=str(exported), cache_dir=str(tmp_path / "hf2"))
    assert sorted(by_name) == ["test", "train", "validation"]  # datasets names dev.parquet "validation"


@needs_pyarrow
def test_parquet_speakers_and_keys_and_a_stale_split_file(corpus_dir, tmp_path):
    out = tmp_path / "out"
    write_parquet(corpus_dir, out)
    summary = write_parquet(corpus_dir, out, speakers=["alice"], keys=["pose/normalize", "text/words/word"])
    assert summary.intervals == {"train": 1, "dev": 1} and summary.keys == ["pose/normalize", "text/words/word"]
    assert sorted(p.name for p in out.iterdir()) == ["dev.parquet", "train.parquet"]  # the old test.parquet removed
    df = pd.read_parquet(out / "train.parquet")
    assert df["interval_id"].tolist() == ["a1"]
    assert [c for c in df.columns if "/" in c] == ["pose/normalize", "text/words/word"]


@needs_pyarrow
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"speakers": ["nobody"]}, "'nobody'"),
        ({"keys": ["pose/nosuch"]}, "pose/nosuch"),
        ({"keys": ["text/bert"]}, "text/bert"),
    ],
)
def test_parquet_refusals_write_nothing(corpus_dir, tmp_path, kwargs, message):
    with pytest.raises(ParquetError, match=re.escape(message)):
        write_parquet(corpus_dir, tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()


@needs_pyarrow
def test_an_interval_without_a_split_is_refused_before_writing(corpus_dir, tmp_path):
    from pats.splits import split

    copy = tmp_path / "corpus"
    shutil.copytree(corpus_dir, copy)
    (tmp_path / "list.csv").write_text("interval_id,split\na1,train\na2,dev\nb1,test\n")  # c1 gets no split
    split(copy, by="file", file=tmp_path / "list.csv")
    with pytest.raises(ParquetError, match="'c1' has split ''.*pats split"):
        write_parquet(copy, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@needs_pyarrow
def test_an_import_of_the_release_keeps_float64_in_parquet_and_a_release_folder_exports_too(corpus_dir, tmp_path):
    from pats.release import Release, import_release, write_release

    write_release(corpus_dir, tmp_path / "release")
    import_release(tmp_path / "release", tmp_path / "imported")
    imported = Corpus(tmp_path / "imported")
    for source, out in ((imported, tmp_path / "pq_imported"), (tmp_path / "release", tmp_path / "pq_release")):
        write_parquet(source, out)
        reader = source if isinstance(source, Corpus) else Release(source)
        df = pd.concat([pd.read_parquet(out / f) for f in sorted(p.name for p in out.iterdir())])
        assert len(df) == len(reader.intervals())
        for _, row in df.iterrows():
            for key in ("pose/data", "audio/log_mel_400", "text/tokens"):
                if row[key] is None:
                    continue
                got, ref = _cell(row[key], key), reader.read(row["interval_id"], key)
                assert got.dtype == ref.dtype and np.array_equal(got, ref), (row["interval_id"], key)
        assert _cell(df.iloc[0]["pose/data"], "pose/data").dtype == np.float64  # as released, not rounded
    card = dataset_card(imported)
    assert f"license: {PATS_LICENSE[0]}" in card and 'pretty_name: "PATS (Pose-Audio-Transcript-Style)"' in card


@needs_pyarrow
def test_cli_export_parquet_prints_a_summary(corpus_dir, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main,
        ["export", str(corpus_dir), str(out), "--layout", "parquet", "--keys", "pose/data"],
        env={"PATS_PROGRESS_SECONDS": "0"},
    )
    assert result.exit_code == 0, result.output
    assert "intervals written: 4 (train 2, dev 1, test 1)" in result.output and "keys: pose/data" in result.output
    again = CliRunner().invoke(
        main, ["export", str(corpus_dir), str(out), "--layout", "parquet"], env={"PATS_PROGRESS_SECONDS": "0"}
    )
    assert again.exit_code == 0, again.output  # a folder holding an earlier export is written over
    assert not [p for p in out.iterdir() if p.name.endswith(".partial")]


# ---------------------------------------------------------------------------------------------------- card


def _front_matter(card: str) -> dict:
    yaml = pytest.importorskip("yaml", reason="PyYAML is not installed")
    assert card.startswith("---\n")
    return yaml.safe_load(card.split("---\n")[1])


def test_the_card_has_hugging_face_front_matter_and_every_section(corpus_dir):
    card = dataset_card(Corpus(corpus_dir))
    meta = _front_matter(card)
    assert meta["license"] == "unknown" and meta["language"] == ["en"] and meta["task_categories"] == ["other"]
    assert meta["size_categories"] == ["n<1K"] and "co-speech-gesture" in meta["tags"]
    assert meta["pretty_name"] == "corpus (PATS format)"
    headings = re.findall(r"^## (.+)$", card, flags=re.M)
    assert headings == ["Summary", "Speakers", "Splits", "Rejections", "Provenance", "Format", "Licence", "Citation"]
    assert size_category(999) == "n<1K" and size_category(1000) == "1K<n<10K" and size_category(84_000) == "10K<n<100K"


def test_the_card_counts_speakers_splits_and_rejections(corpus_dir):
    corpus = Corpus(corpus_dir)
    card = dataset_card(corpus)
    assert "| alice | 2 | 0.001 | 0.001 | 0.000 | 60 |" in card  # 2 s train, 2 s dev; 30 + 30 pose frames
    assert "| bob | 1 | 0.000 | 0.000 | 0.001 | 45 |" in card
    assert re.search(
        r"^\| train \| 2 \| 2 \| 0:00:04 \| 0\.001 \| 2\.00 \| 2\.00 \| 2\.00 \| 2\.00 \| 60 \| 1 \|$", card, flags=re.M
    ), card
    assert re.search(r"^\| \*\*total\*\* \| 4 \| 3 \| 0:00:09 \|", card, flags=re.M)
    assert "| `duplicate_id` | row rejected | 1 |" in card and "| `audio_missing` | modality missing | 1 |" in card
    assert f"`{split_digest(corpus.manifest)}`" in card and f"`{corpus.info['vocab_digest']}`" in card
    from pats.card import _shard_digests

    assert all(f"| {name} | `{digest}` |" in card for name, digest in _shard_digests(corpus))
    assert "| `text/bert` |" not in card and "| `pose/data` | (T, 104) | float32 | 4 |" in card
    assert "| `audio/log_mel_400` | (A400, 64) | float32 | 3 |" in card  # c1 has no audio
    assert "`pats-corpus`, schema version 1" in card


def test_the_card_cites_what_the_readme_cites(corpus_dir):
    card = dataset_card(Corpus(corpus_dir))
    readme = README.read_text(encoding="utf-8")
    for bibtex in (PATS_BIBTEX, TOOLKIT_BIBTEX):
        assert f"```bibtex\n{bibtex}\n```" in card
        assert f"```\n{bibtex}\n```" in readme or f"```bibtex\n{bibtex}\n```" in readme  # one text, two places
    assert "Ahuja, Chaitanya and Lee, Dong Won and Nakano, Yukiko I. and Morency, Louis-Philippe" in PATS_BIBTEX


def test_cli_info_card_prints_the_card(corpus_dir):
    result = CliRunner().invoke(main, ["info", str(corpus_dir), "--card"])
    assert result.exit_code == 0, result.output
    assert result.output == dataset_card(Corpus(corpus_dir))
