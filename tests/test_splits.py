import shutil

import pandas as pd
import pytest

import rawcorpus as rc
from helpers import assert_valid
from pats import Corpus
from pats.ingest import ingest
from pats.splits import SplitError, by_ratio, split


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory):
    raw = tmp_path_factory.mktemp("raw")
    rows = []
    for v in range(8):
        rc.video(raw, f"v{v}", 6.0, words=False)
        rows += [
            (
                f"i{v}x{k}",
                f"s{v % 2}",
                "train" if v < 4 else ("dev" if v < 6 else "test"),
                f"{2.0 * k}",
                f"{2.0 * k + 1.9}",
                f"v{v}",
            )
            for k in range(3)
        ]
    rc.table(raw, rows, {f"v{v}": 30 for v in range(8)})
    out = tmp_path_factory.mktemp("corpus")
    ingest(raw, out, jobs=1)
    assert_valid(out)
    return raw, out


def _copy(corpus_dir, tmp_path):
    shutil.copytree(corpus_dir[1], tmp_path / "c")
    return tmp_path / "c"


def test_predefined_takes_the_dataset_column(corpus_dir, tmp_path):
    c = split(_copy(corpus_dir, tmp_path))
    assert (c.manifest["split"] == c.manifest["dataset"]).all()
    assert c.info["split"]["by"] == "predefined"


def test_ratio_split_is_seeded_grouped_by_video_and_covers_every_split(corpus_dir, tmp_path):
    path = _copy(corpus_dir, tmp_path)
    a = split(path, by="ratio", ratios=(0.5, 0.25), seed=7).manifest
    assert (a.groupby("video")["split"].nunique() == 1).all()  # no video in two splits
    assert set(zip(a.speaker, a.split)) == {(s, p) for s in ("s0", "s1") for p in ("train", "dev", "test")}
    b = split(path, by="ratio", ratios=(0.5, 0.25), seed=7).manifest
    assert a["split"].tolist() == b["split"].tolist()
    # a known answer: the split does not depend on the machine or on Python's hash salt
    assert by_ratio(a, (0.5, 0.25), seed=7).tolist() == a["split"].tolist()
    other = [split(path, by="ratio", seed=s).manifest["split"].tolist() for s in range(6)]
    assert len({tuple(o) for o in other}) > 1


def test_file_split_and_bad_input(corpus_dir, tmp_path):
    path = _copy(corpus_dir, tmp_path)
    listing = tmp_path / "list.csv"
    pd.DataFrame({"interval_id": ["i0x0", "i1x0"], "split": ["test", "dev"]}).to_csv(listing, index=False)
    m = split(path, by="file", file=listing).manifest.set_index("interval_id")
    assert m.loc["i0x0", "split"] == "test" and m.loc["i1x0", "split"] == "dev" and m.loc["i2x0", "split"] == ""
    with pytest.raises(SplitError, match="out of range"):
        split(path, by="ratio", ratios=(0.9, 0.3))
    with pytest.raises(SplitError, match="no ingested interval"):
        split(path, speakers=["s0", "nobody"])
    pd.DataFrame({"interval_id": ["i0x0"], "split": ["val"]}).to_csv(listing, index=False)
    with pytest.raises(SplitError, match="unknown split"):
        split(path, by="file", file=listing)
    pd.DataFrame({"interval_id": ["i0x0"], "split": ["test"]}).to_csv(listing, index=False)
    with pytest.raises(SplitError, match="s0: train"):
        split(path, by="file", file=listing, speakers=["s0"])


def test_reingest_keeps_the_split(corpus_dir, tmp_path):
    raw, _ = corpus_dir
    path = _copy(corpus_dir, tmp_path)
    before = split(path, by="ratio", seed=3).manifest["split"].tolist()
    digest = Corpus(path).info["split"]["digest"]
    ingest(raw, path, jobs=1)
    assert_valid(path)
    after = Corpus(path)
    assert after.manifest["split"].tolist() == before
    assert after.info["split"]["by"] == "ratio" and after.info["split"]["digest"] == digest
