"""Names from input files never make the toolkit write outside its output folder (issue 7).

Real raw corpora and release folders with hostile interval ids, speakers and video names: the hostile
rows are rejected with a message naming the table and the row, the good rows are still ingested, and
no file appears or changes anywhere but in the output folder.
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest

import rawcorpus as rc
from pats import Corpus
from pats.ingest import ingest
from pats.models.priors import cache_file
from pats.names import MAX_NAME_BYTES, UnsafeNameError, safe_component, unsafe
from pats.release import RELEASE_TABLE, ReleaseError, import_release, write_release

HOSTILE = [
    "../../evil",
    "..",
    "../x",
    "a/b",
    "a\\b",
    "a\x00b",
    "C:evil",
    "x" * (MAX_NAME_BYTES + 1),
    "tab\there",
    "..hidden",
    "é" * 101,
]  # the last: 101 characters, but 202 bytes of UTF-8
GOOD = ["cmu0000033570", "lec_cosmic|mirror", "a b", "ünïcødé-Ω", "x" * MAX_NAME_BYTES, ".dotfile", "12:30"]


def snapshot(folder: Path, skip: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under `folder` but `skip` and what it holds: path → (size, mtime)."""
    out = {}
    for dirpath, dirs, files in os.walk(folder):
        here = Path(dirpath)
        if here == skip or skip in here.parents:
            continue
        for name in dirs + files:
            if here / name == skip:
                continue
            st = (here / name).lstat()
            out[str((here / name).relative_to(folder))] = (st.st_size, st.st_mtime_ns)
    return out


def write_table(raw: Path, rows: list[tuple[str, str, str]]) -> None:
    """intervals.csv from (interval_id, speaker, video_fn) rows, each a 0.5 s interval of its own."""
    with open(raw / "intervals.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(rc.HEADER.strip().split(","))
        for k, (iid, speaker, video_fn) in enumerate(rows):
            start = 0.1 * (k % 10)
            w.writerow([iid, speaker, "train", f"{start:.1f}", f"{start + 0.5:.1f}", "0.5", video_fn, "x"])


def hostile_rows() -> list[tuple[str, str, str]]:
    """Each hostile name once as interval_id, once as speaker and once as the video file name."""
    rows = []
    for k, name in enumerate(HOSTILE):
        rows += [(name, "spk", "v1.mp4"), (f"sp{k}", name, "v1.mp4"), (f"vid{k}", "spk", name + ".mp4")]
    return rows


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """A raw corpus of one 2 s video: a good row per GOOD name (as id and speaker), then the hostile rows."""
    work = tmp_path_factory.mktemp("work")
    raw = work / "raw"
    rc.video(raw, "v1", 2.0)
    (raw / "videos.csv").write_text("video_fn,fps\nv1.mp4,30\n")
    good = [(name, name, "v1.mp4") for name in GOOD]
    write_table(raw, good + hostile_rows())
    return work


@pytest.fixture(scope="module")
def ingested(work) -> Path:
    out = work / "out"
    before = snapshot(work, out)
    ingest(work / "raw", out, jobs=1)
    assert snapshot(work, out) == before, "ingest wrote outside its output folder"
    return out


@pytest.mark.parametrize("name", HOSTILE)
def test_hostile_names_are_unsafe_and_refused_with_the_reason(name):
    assert unsafe(name)
    with pytest.raises(UnsafeNameError, match="speaker .*(empty|'..'|separator|drive|longer)"):
        safe_component(name, "speaker")


@pytest.mark.parametrize("name", GOOD)
def test_good_names_pass_unchanged(name):
    assert unsafe(name) is None and safe_component(name) == name


def test_ingest_rejects_hostile_rows_and_keeps_the_good_ones(ingested):
    m = pd.read_csv(ingested / "manifest.csv", dtype={"interval_id": str, "speaker": str}, keep_default_na=False)
    assert len(m) == len(GOOD) + 3 * len(HOSTILE)  # every row of the table is accounted for
    good = m.iloc[: len(GOOD)]
    assert list(good["interval_id"]) == GOOD and set(good["status"]) == {"ok"}
    assert set(m.iloc[len(GOOD) :]["status"]) == {"rejected"}
    rejects = pd.read_csv(ingested / "rejects.csv", keep_default_na=False)
    bad = rejects[rejects["code"] == "unsafe_name"]
    assert sorted(bad["row"]) == list(range(len(GOOD), len(m)))
    assert set(bad["file"]) == {"intervals.csv"} and set(bad["action"]) == {"row rejected"}
    for (_, r), field in zip(bad.sort_values("row").iterrows(), ["interval_id", "speaker", "video_fn"] * len(HOSTILE)):
        assert r["reason"].startswith(field + " ") and len(r["reason"]) < 200, r["reason"]


def test_nothing_escapes_the_output_folder(ingested):
    written = {p.relative_to(ingested) for p in ingested.rglob("*")}
    assert all(".." not in p.parts for p in written)
    assert {p.parts[0] for p in written} <= {"shards", "manifest.csv", "rejects.csv", "vocab.txt", "corpus.json"}


def test_export_and_reimport_keep_good_names_inside_their_folders(ingested, work, tmp_path):
    release = tmp_path / "release"
    before = snapshot(work, release)
    write_release(ingested, release)
    assert snapshot(work, release) == before
    files = sorted(p.relative_to(release).as_posix() for p in (release / "processed").rglob("*.h5"))
    assert files == sorted(f"processed/{n}/{n}.h5" for n in GOOD)
    # the release table gains hostile rows, with a file where a naive reader would look for each
    table = pd.read_csv(release / RELEASE_TABLE, dtype=str, keep_default_na=False)
    evil = [dict(table.iloc[0], interval_id=name, speaker="spk") for name in HOSTILE if "\x00" not in name]
    evil += [
        dict(table.iloc[0], interval_id=f"sp{k}", speaker=name) for k, name in enumerate(HOSTILE) if "\x00" not in name
    ]
    pd.concat([table, pd.DataFrame(evil)]).to_csv(release / RELEASE_TABLE, index=False)
    (release / "evil.h5").write_bytes((release / "processed" / GOOD[0] / f"{GOOD[0]}.h5").read_bytes())
    out = tmp_path / "imported"
    before = snapshot(tmp_path, out)
    summary = import_release(release, out)
    assert snapshot(tmp_path, out) == before
    assert summary.ok == len(GOOD) and summary.rejected == len(evil)
    rejects = pd.read_csv(out / "rejects.csv", keep_default_na=False)
    assert (rejects["code"] == "unsafe_name").sum() == len(evil)


def test_export_refuses_a_manifest_with_a_hostile_name_before_writing(ingested, work, tmp_path):
    corpus = tmp_path / "corpus"
    shutil.copytree(ingested, corpus)
    m = pd.read_csv(ingested / "manifest.csv", dtype=str, keep_default_na=False)
    m.loc[1, "speaker"] = "../../evil"  # a hand-edited manifest: ingest never writes such a name
    m.to_csv(corpus / "manifest.csv", index=False)
    out = tmp_path / "release"
    before = snapshot(tmp_path, out)
    with pytest.raises(ReleaseError, match=r"manifest\.csv: row 1: speaker '\.\./\.\./evil' .*nothing was exported"):
        write_release(Corpus(corpus), out)
    assert snapshot(tmp_path, out) == before and not out.exists()


@pytest.mark.parametrize(
    "speakers", [[name] for name in HOSTILE] + [["oliver", *HOSTILE], [f"speaker{i:02d}_long" for i in range(25)]]
)
def test_kmeans_cache_of_any_speaker_set_is_one_file_in_the_cache_folder(tmp_path, speakers):
    path = cache_file(tmp_path, speakers)
    assert path.parent == tmp_path / "kmeans" and unsafe(path.name) is None
    assert path != cache_file(tmp_path, speakers + ["more"])


def test_kmeans_cache_names_of_safe_speaker_sets_are_unchanged(tmp_path):
    assert cache_file(tmp_path, ["oliver", "lec_cosmic|mirror"]).name == "oliver_lec_cosmic-mirror.h5"
