"""The commands `pats synth`, `split`, `import`, `export` and `render` run as a user runs them (click's runner,
or a fresh interpreter where the process matters), with what they write checked against README.md and
DATASET.md: the raw layout, the split column, the released layout and its round trip, parquet, the pictures.

One tiny generated corpus (2 speakers, 2 minutes) is made by `pats synth` and `pats ingest` once per module and
only read afterwards; tests that change a corpus change a copy."""

from __future__ import annotations

import csv
import filecmp
import hashlib
import importlib.util
import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from click.testing import CliRunner

import rawcorpus as rc
from pats import Corpus
from pats.release import read_missing
from pats.transcripts import read_words
from pats_cli.main import main

REPO = Path(__file__).resolve().parents[1]
ENV = {"PATS_PROGRESS_SECONDS": "0"}  # no progress lines: stdout and stderr hold only what is checked
SPEAKERS, MINUTES, SEED = 2, 2.0, 0
SYNTH_ARGS = ["--speakers", str(SPEAKERS), "--minutes", str(MINUTES), "--seed", str(SEED)]
#: The arrays of an ingested corpus (no text/bert, text/w2v).
ARRAY_KEYS = (
    "pose/data",
    "pose/normalize",
    "pose/confidence",
    "audio/log_mel_400",
    "audio/log_mel_512",
    "audio/silence",
    "text/tokens",
)
WORD_KEYS = ("text/words/word", "text/words/start", "text/words/end", "text/words/start_frame", "text/words/end_frame")
#: What `pats synth --help` and DATASET.md section 1 promise in a raw corpus.
RAW_LAYOUT = ("intervals.csv", "videos.csv", "keypoints", "audio", "transcripts", "truth")
PATS_COLUMNS = ["interval_id", "speaker", "dataset", "start_time", "end_time", "delta_time", "video_fn", "video_link"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def pats(*args, ok: bool = True):
    """`pats ARGS` through click's runner; with `ok`, it must exit 0 (its output shown where it does not)."""
    result = CliRunner().invoke(main, [str(a) for a in args], env=ENV)
    if ok:
        assert result.exit_code == 0, f"pats {' '.join(map(str, args))}:\n{result.output}\n{result.exception!r}"
    return result


def error_line(result) -> str:
    """The one line of a refused command, besides click's usage hint; no traceback, a non-zero exit."""
    assert result.exit_code != 0 and isinstance(result.exception, SystemExit), (result.output, result.exception)
    assert "Traceback" not in result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip() and not ln.startswith(("Usage:", "Try '"))]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    return lines[0]


def video_key(video_fn: str) -> str:
    """DATASET.md 1: `video_fn` up to its first '.', spaces replaced by '_'."""
    return video_fn.split(".")[0].replace(" ", "_")


def seconds(ts: str) -> float:
    """The PATS timestamp form `2019-09-26 00:00:30.866666555`: the time of day is the offset."""
    h, m, s = ts.split()[-1].split(":")
    return int(h) * 3600 + int(m) * 60 + float(s)


def digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def png_size(path: Path) -> tuple[int, int]:
    """(height, width) from a PNG's IHDR, after checking it is a whole PNG that OpenCV decodes to that size."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR", f"{path} is not a PNG"
    assert data[-12:-8] == b"\x00\x00\x00\x00" and data[-8:-4] == b"IEND", f"{path} is truncated"
    width, height = struct.unpack(">II", data[16:24])
    img = cv2.imread(str(path))
    assert img is not None and img.shape == (height, width, 3), path
    assert img.std() > 5, f"{path} is blank"
    return height, width


def copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ------------------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """`pats synth raw/ --speakers 2 --minutes 2 --seed 0`: (raw folder, the line it printed)."""
    raw = tmp_path_factory.mktemp("cli_commands") / "raw"
    result = pats("synth", raw, *SYNTH_ARGS)
    return raw, result.stdout


@pytest.fixture(scope="module")
def corpus(synth):
    """`pats ingest raw/ corpus/ --jobs 1` of the synth fixture: (corpus folder, what ingest printed)."""
    raw, _ = synth
    out = raw.parent / "corpus"
    result = pats("ingest", raw, out, "--jobs", "1")
    return out, result.stdout


@pytest.fixture(scope="module")
def many_videos(tmp_path_factory) -> Path:
    """An ingested corpus of 2 speakers x 12 videos of unequal length, 2 intervals each, for proportions."""
    root = tmp_path_factory.mktemp("split_videos")
    raw = root / "raw"
    rows, fps = [], {}
    for s in range(2):
        for v in range(12):
            name = f"s{s}v{v:02d}"
            length = 1.0 + 0.25 * ((v * 5 + s) % 7)  # 1 s to 2.5 s
            rc.video(raw, name, length, fps=10.0, words=False)
            half = length / 2
            rows += [
                (f"{name}a", f"spk{s}", "train", "0.0", f"{half - 0.05:.2f}", name),
                (f"{name}b", f"spk{s}", "train", f"{half:.2f}", f"{length - 0.1:.2f}", name),
            ]
            fps[name] = 10
    rc.table(raw, rows, fps)
    pats("ingest", raw, root / "corpus", "--jobs", "1")
    return root / "corpus"


@pytest.fixture(scope="module")
def release(corpus, tmp_path_factory):
    """A copy of the corpus split `--by ratio --ratios 0.5,0.25 --seed 1`, and `pats export` of it in the
    released layout: (corpus, export folder, what export printed)."""
    root = tmp_path_factory.mktemp("release")
    c = copy(corpus[0], root / "corpus")
    pats("split", c, "--by", "ratio", "--ratios", "0.5,0.25", "--seed", "1")
    result = pats("export", c, root / "pats_layout", "--layout", "pats")
    return c, root / "pats_layout", result.stdout


@pytest.fixture(scope="module")
def bench_run(corpus, tmp_path_factory) -> Path:
    """A finished 4-step Mix-StAGE run on the corpus, at the widths test_bench.py uses for its tiny runs
    (`pats bench` itself has no option for them, and at the cpu preset it takes ~25 s on 2 cores)."""
    from pats.bench import run_bench

    out = tmp_path_factory.mktemp("bench_run") / "run"
    speakers = sorted(set(Corpus(corpus[0]).manifest.speaker))
    run_bench(
        corpus[0],
        model="mixstage",
        speakers=speakers,
        preset="cpu",
        seeds=(0,),
        steps=4,
        out=out,
        batch_size=8,
        eval_every=2,
        classifier_steps=2,
        model_settings={"scale": 0.0625},
        classifier_settings={"scale": 0.0625},
        permutations=9,
    )
    return out


# ------------------------------------------------------------------------------------------- synth


def test_synth_writes_the_documented_raw_layout_with_what_it_reports(synth):
    raw, printed = synth
    assert all((raw / name).exists() for name in RAW_LAYOUT), sorted(p.name for p in raw.iterdir())
    assert (raw / "truth" / "truth.h5").is_file()
    m = re.fullmatch(
        r"wrote (.+): (\d+) speakers \(([^)]*)\), (\d+) videos, (\d+) intervals, (\d+) OpenPose frames, "
        r"([0-9.]+) min of synthetic audio, 0 faults in [0-9.]+ s\n",
        printed,
    )
    assert m, printed
    speakers = m[3].split(", ")
    n_videos, n_intervals, n_frames, audio_min = int(m[4]), int(m[5]), int(m[6]), float(m[7])

    with open(raw / "intervals.csv", newline="") as f:
        assert next(csv.reader(f)) == PATS_COLUMNS  # the PATS cmu_intervals_df.csv columns, in order
    table = pd.read_csv(raw / "intervals.csv", dtype=str, keep_default_na=False)
    videos = pd.read_csv(raw / "videos.csv", dtype=str, keep_default_na=False)
    # the requested speakers, the requested minutes of intervals (README: `--minutes` is the interval total)
    assert int(m[2]) == SPEAKERS == len(speakers) and sorted(set(table.speaker)) == sorted(speakers)
    total = sum(seconds(b) - seconds(a) for a, b in zip(table.start_time, table.end_time))
    assert total / 60 == pytest.approx(MINUTES, rel=0.05)
    assert len(table) == n_intervals and table.interval_id.is_unique
    assert set(table.dataset) == {"train", "dev", "test"}
    assert len(videos) == n_videos and set(videos.video_fn) == set(table.video_fn)
    assert all(float(f) > 0 for f in videos.fps)

    keys = sorted(video_key(v) for v in videos.video_fn)
    assert sorted(p.name for p in (raw / "keypoints").iterdir()) == keys
    frames = sorted((raw / "keypoints").rglob("*_keypoints.json"))
    assert len(frames) == n_frames
    audio_seconds = 0.0
    fps = dict(zip(videos.video_fn, map(float, videos.fps)))
    for _, row in table.iterrows():
        key = video_key(row.video_fn)
        start, end = seconds(row.start_time), seconds(row.end_time)
        assert float(row.delta_time) == pytest.approx(end - start, abs=1e-6)
        # the frames of the interval are there, named as --pattern's default reads them
        for n in (int(np.ceil(start * fps[row.video_fn])), int(end * fps[row.video_fn])):
            assert (raw / "keypoints" / key / f"{key}_{n:012d}_keypoints.json").is_file(), (key, n)
        audio = [p for p in (raw / "audio").glob(f"{key}.*") if p.suffix in (".wav", ".flac", ".mp3")]
        assert len(audio) == 1 and sf.info(audio[0]).duration >= end - 0.1
        transcript = list((raw / "transcripts").glob(f"{key}.*"))
        assert len(transcript) == 1
        words = read_words(transcript[0])
        inside = (words.end > start) & (words.end <= end)  # the PATS rule for an interval's words
        assert inside.sum() >= 1 and np.all(np.diff(words.start) >= 0)
    for key in keys:
        audio_seconds += sf.info(next(p for p in (raw / "audio").glob(f"{key}.*"))).duration
    assert audio_seconds / 60 == pytest.approx(audio_min, abs=0.051)


def test_synth_same_seed_gives_the_same_bytes_in_another_process_and_another_seed_differs(synth, tmp_path):
    raw, printed = synth
    # a fresh interpreter with its own hash salt, as a user runs it
    again = subprocess.run(
        [sys.executable, "-m", "pats_cli.main", "synth", str(tmp_path / "again"), *SYNTH_ARGS],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
        env={**os.environ, **ENV, "PYTHONHASHSEED": "random"},
    )
    assert again.returncode == 0, again.stderr
    a, b = digests(raw), digests(tmp_path / "again")
    assert a.keys() == b.keys() and [k for k in a if a[k] != b[k]] == []
    assert again.stdout.split(" in ")[0].replace(str(tmp_path / "again"), "OUT") == printed.split(" in ")[0].replace(
        str(raw), "OUT"
    )
    other = pats("synth", tmp_path / "other", "--speakers", str(SPEAKERS), "--minutes", str(MINUTES), "--seed", "1")
    assert "2 speakers" in other.stdout
    c = digests(tmp_path / "other")
    assert a["intervals.csv"] != c["intervals.csv"]
    shared = [k for k in c if k in a and k.startswith(("audio/", "keypoints/", "transcripts/"))]
    assert len(shared) > 10 and all(a[k] != c[k] for k in shared)


def test_synth_refuses_a_folder_with_a_corpus_and_force_rewrites_it_whole(synth, tmp_path):
    raw, _ = synth
    target = copy(raw, tmp_path / "raw")
    line = error_line(pats("synth", target, "--speakers", "1", "--minutes", "0.3", ok=False))
    assert "--force" in line and digests(target) == digests(raw)
    pats("synth", target, "--speakers", "1", "--minutes", "0.3", "--seed", "3", "--force")
    table = pd.read_csv(target / "intervals.csv", dtype=str)
    assert set(table.speaker) == {"corden"}
    # no file of the earlier, larger corpus is left: every keypoint folder and audio file is a video of the table
    keys = {video_key(v) for v in table.video_fn}
    assert {p.name for p in (target / "keypoints").iterdir()} == keys
    assert {p.stem for p in (target / "audio").iterdir()} == keys


def test_ingest_of_synth_gives_a_corpus_validate_accepts(synth, corpus):
    raw, printed = synth
    path, ingested = corpus
    n = int(re.search(r"(\d+) intervals,", printed)[1])
    assert (
        f"rows in the interval table: {n}\nintervals ingested: {n} ({n} complete, 0 with a modality missing)"
        in ingested
    ), ingested
    assert all((path / f).exists() for f in ("manifest.csv", "rejects.csv", "vocab.txt", "corpus.json", "shards"))
    checked = pats("validate", path)
    shards = len(list((path / "shards").glob("*.h5")))
    assert checked.stdout == f"OK: {shards} shards, {n} intervals checked\n"
    m = Corpus(path).manifest
    table = pd.read_csv(raw / "intervals.csv", dtype=str, keep_default_na=False)
    assert m.interval_id.tolist() == table.interval_id.tolist() and (m.status == "ok").all()
    assert (m.split == m.dataset).all() and m.dataset.tolist() == table.dataset.tolist()
    assert (m.n_frames == np.ceil(15 * m.duration - 1e-6).astype(int)).all()  # DATASET.md 2: T = ceil(15 d)
    info = pats("info", path).stdout
    assert all(s in info for s in set(m.speaker)) and f"{n} rows: {n} complete" in info


# ------------------------------------------------------------------------------------------- split


def test_split_by_ratio_puts_every_interval_in_one_split_whole_videos_near_the_ratios(many_videos, tmp_path):
    c = copy(many_videos, tmp_path / "a")
    result = pats("split", c, "--by", "ratio", "--ratios", "0.6,0.2", "--seed", "5")
    digest = re.search(rf"split written to {re.escape(str(c))}/manifest.csv \(digest ([0-9a-f]+)\)", result.stdout)
    assert digest, result.stdout
    assert "spk0" in result.stdout and "spk1" in result.stdout and "note:" not in result.stdout
    corpus = Corpus(c)
    m = corpus.manifest
    assert len(m) == 48 and m.interval_id.is_unique and set(m.split) == {"train", "dev", "test"}
    assert (m.groupby("video").split.nunique() == 1).all()  # --by ratio never splits a video
    for speaker, rows in m.groupby("speaker"):
        per_video = rows.groupby("video").duration.sum()
        largest = per_video.max() / per_video.sum()  # shares move by whole videos
        shares = rows.groupby("split").duration.sum() / rows.duration.sum()
        for split, want in (("train", 0.6), ("dev", 0.2), ("test", 0.2)):
            assert abs(shares[split] - want) <= largest, (speaker, shares.to_dict())
    assert corpus.info["split"] == {"by": "ratio", "ratios": [0.6, 0.2], "seed": 5, "file": None, "digest": digest[1]}
    assert pats("validate", c).stdout.startswith("OK: ")

    # the same seed on another copy: the same manifest, byte for byte, and the same digest
    b = copy(many_videos, tmp_path / "b")
    again = pats("split", b, "--by", "ratio", "--ratios", "0.6,0.2", "--seed", "5")
    assert filecmp.cmp(c / "manifest.csv", b / "manifest.csv", shallow=False)
    assert f"(digest {digest[1]})" in again.stdout
    others = set()
    for seed in (6, 7, 8):
        pats("split", b, "--by", "ratio", "--ratios", "0.6,0.2", "--seed", seed)
        others.add(tuple(Corpus(b).manifest.split))
    assert others - {tuple(m.split)}, "other seeds all give the seed-5 split"
    # --by predefined (the default) puts the table's dataset column back
    pats("split", b)
    back = Corpus(b)
    assert (back.manifest.split == back.manifest.dataset).all() and back.info["split"]["by"] == "predefined"


def test_split_by_file_assigns_the_listed_intervals(corpus, tmp_path):
    c = copy(corpus[0], tmp_path / "c")
    m = Corpus(c).manifest
    listed = {m.interval_id[0]: "test", m.interval_id[1]: "dev", m.interval_id[len(m) - 1]: "train"}
    listing = tmp_path / "list.csv"
    pd.DataFrame({"interval_id": list(listed), "split": list(listed.values())}).to_csv(listing, index=False)
    result = pats("split", c, "--by", "file", "--file", listing)
    after = Corpus(c)
    got = dict(zip(after.manifest.interval_id, after.manifest.split))
    assert {k: got[k] for k in listed} == listed
    assert [v for k, v in got.items() if k not in listed] == [""] * (len(m) - 3)  # unlisted: no split
    assert "note: no data for" in result.stdout
    assert after.info["split"]["by"] == "file" and after.info["split"]["file"] == str(listing)


def test_split_with_a_bad_option_is_one_line_and_changes_nothing(corpus, tmp_path):
    c = copy(corpus[0], tmp_path / "c")
    before = digests(c)
    for argv, names in (
        (["--by", "ratio", "--ratios", "0.7"], "two numbers"),
        (["--by", "ratio", "--ratios", "0.6,0.2,0.2"], "two numbers"),
        (["--by", "ratio", "--ratios", "1.0,0"], "out of range"),
        (["--by", "file"], "--file"),
        (["--file", str(c / "manifest.csv")], "--by file"),
    ):
        line = error_line(pats("split", c, *argv, ok=False))
        assert names in line, (argv, line)
    assert digests(c) == before


# ------------------------------------------------------------------------------------- export / import


def test_export_writes_the_released_layout_of_the_split_corpus(synth, release):
    raw, _ = synth
    c, out, printed = release
    m = Corpus(c).manifest
    n = len(m)
    assert printed.startswith(f"intervals written: {n} (0 listed in missing_intervals.h5")
    assert {p.name for p in out.iterdir()} == {
        "cmu_intervals_df.csv",
        "cmu_intervals_df_transforms.csv",
        "missing_intervals.h5",
        "processed",
    }
    files = sorted(str(p.relative_to(out / "processed")) for p in (out / "processed").rglob("*.h5"))
    assert files == sorted(f"{s}/{i}.h5" for s, i in zip(m.speaker, m.interval_id))
    # the interval table as the raw corpus had it, with `dataset` now the manifest's split
    exported = pd.read_csv(out / "cmu_intervals_df.csv", dtype=str, keep_default_na=False)
    table = pd.read_csv(raw / "intervals.csv", dtype=str, keep_default_na=False)
    assert sorted(exported.columns) == sorted(PATS_COLUMNS)
    exported = exported.set_index("interval_id").loc[table.interval_id].reset_index()
    assert exported.dataset.tolist() == m.split.tolist() != m.dataset.tolist()
    for col in ("speaker", "start_time", "end_time", "video_fn", "video_link"):
        assert exported[col].tolist() == table[col].tolist(), col
    assert read_missing(out / "missing_intervals.h5") == []  # every interval has every key
    iid, speaker, T = m.interval_id[0], m.speaker[0], int(m.n_frames[0])
    with h5py.File(out / "processed" / speaker / f"{iid}.h5", "r") as h5:
        for key in ("pose/data", "pose/normalize", "pose/confidence"):
            assert h5[key].shape == (T, 104) and h5[key].dtype == np.float64
        assert h5["audio/log_mel_400"].shape[1] == 64 and h5["audio/log_mel_512"].shape[1] == 128
        assert h5["audio/silence"].shape == (2 * T,) and h5["audio/silence"].dtype == np.int64
        assert h5["text/tokens"].shape == (T,) and "text/meta" in h5


def test_import_of_the_export_gives_back_the_arrays_words_and_manifest(release, tmp_path):
    c, out, _ = release
    imported = tmp_path / "imported"
    result = pats("import", out, imported)
    src, dst = Corpus(c), Corpus(imported)
    n = len(src.manifest)
    assert f"intervals ingested: {n} ({n} complete, 0 with a modality missing)" in result.stdout, result.stdout
    assert pats("validate", imported).stdout.startswith("OK: ")
    a, b = src.manifest, dst.manifest
    # every column but the two the release does not carry (fps_source, audio_sr); dataset is the split now
    same = [col for col in a.columns if col not in ("fps_source", "audio_sr", "dataset")]
    pd.testing.assert_frame_equal(a[same].reset_index(drop=True), b[same].reset_index(drop=True))
    assert b.dataset.tolist() == a.split.tolist()
    for iid in src.intervals():
        for key in ARRAY_KEYS:
            x, y = src.read(iid, key), dst.read(iid, key)
            assert x.shape == y.shape and np.array_equal(x, y), (iid, key)  # float32 widened exactly
        wa, wb = src.words(iid), dst.words(iid)
        assert wa.word.tolist() == wb.word.tolist() and len(wa) > 0
        assert np.array_equal(wa.start_frame, wb.start_frame) and np.array_equal(wa.end_frame, wb.end_frame)
        # the release has no word times: the import gives frames / 15 (DATASET.md 5)
        assert np.allclose(wb.start, wb.start_frame / 15) and np.allclose(wb.end, wb.end_frame / 15)
    assert dst.dtype("pose/data") == np.float64 and dst.dtype("text/tokens") == np.int64

    # export of the import: the same released files (DATASET.md: an import comes back bit for bit)
    again = tmp_path / "again"
    pats("export", imported, again)
    assert filecmp.cmp(out / "cmu_intervals_df.csv", again / "cmu_intervals_df.csv", shallow=False)
    for path in sorted((out / "processed").rglob("*.h5")):
        with h5py.File(path, "r") as x, h5py.File(again / path.relative_to(out), "r") as y:
            for key in ARRAY_KEYS:
                assert x[key].dtype == y[key].dtype and np.array_equal(x[key][()], y[key][()]), (path, key)
            assert np.array_equal(x["text/meta/block1_values"][()], y["text/meta/block1_values"][()])


def test_import_float32_and_speakers(release, tmp_path):
    c, out, _ = release
    src = Corpus(c)
    speaker = sorted(set(src.manifest.speaker))[0]
    pats("import", out, tmp_path / "f32", "--float32", "--speakers", speaker)
    dst = Corpus(tmp_path / "f32")
    assert set(dst.manifest.speaker) == {speaker}
    assert dst.intervals() == [i for i in src.intervals() if src.row(i).speaker == speaker]
    assert dst.dtype("pose/normalize") == np.float32 and dst.dtype("audio/log_mel_400") == np.float32
    for iid in dst.intervals():
        for key in ("pose/normalize", "audio/log_mel_400"):
            y = dst.read(iid, key)
            assert y.dtype == np.float32 and np.array_equal(src.read(iid, key), y), (iid, key)
    assert pats("validate", tmp_path / "f32").stdout.startswith("OK: ")


@pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason="the parquet layout needs pyarrow (pip install 'pats[parquet]')"
)
def test_export_parquet_writes_one_file_per_split_with_the_corpus_values(release, tmp_path):
    c, _, _ = release
    src = Corpus(c)
    m = src.manifest
    out = tmp_path / "parquet"
    result = pats("export", c, out, "--layout", "parquet")
    counts = m.split.value_counts()
    assert (
        f"intervals written: {len(m)} (train {counts['train']}, dev {counts['dev']}, test {counts['test']})"
        in result.stdout
    ), result.stdout
    assert sorted(p.name for p in out.iterdir()) == ["dev.parquet", "test.parquet", "train.parquet"]
    for split in ("train", "dev", "test"):
        df = pd.read_parquet(out / f"{split}.parquet")
        assert df.interval_id.tolist() == m.interval_id[m.split == split].tolist()
        assert (df.split == split).all()
        assert {*ARRAY_KEYS, *WORD_KEYS} <= set(df.columns) and "text/bert" not in df.columns
        for _, row in df.iterrows():
            pose = np.stack(row["pose/normalize"])
            assert pose.dtype == np.float32 and np.array_equal(pose, src.read(row.interval_id, "pose/normalize"))
            assert np.array_equal(row["audio/silence"], src.read(row.interval_id, "audio/silence"))
            assert list(row["text/words/word"]) == src.words(row.interval_id).word.tolist()
    narrow = pats("export", c, tmp_path / "narrow", "--layout", "parquet", "--keys", "pose/normalize")
    assert "keys: pose/normalize\n" in narrow.stdout
    cols = pd.read_parquet(tmp_path / "narrow" / "train.parquet").columns
    assert "pose/normalize" in cols and not [k for k in cols if "/" in k and k != "pose/normalize"]


# ------------------------------------------------------------------------------------------- render


def test_render_writes_the_videos_pictures_and_a_report_that_links_them(synth, bench_run):
    raw, _ = synth
    result = pats("render", bench_run, "--windows", "2", "--audio", raw)
    written = [Path(line) for line in result.stdout.splitlines()]
    out = bench_run / "render"  # the default --out
    assert all(p.parent == out and p.is_file() for p in written), result.stdout
    names = [p.name for p in written]
    videos = [p for p in written if p.suffix == ".mp4"]
    speakers = sorted(set(Corpus(raw.parent / "corpus").manifest.speaker))
    assert len(videos) == 2 and all(re.fullmatch(rf"window[01]_({'|'.join(speakers)})\.mp4", p.name) for p in videos)
    assert names[2:] == ["transfer_grid.png", "tsne.png", "dev_curves.png", "report.html"]

    # the pictures: whole PNGs of the documented sizes (render.tsne_plot, render.loss_curves)
    assert png_size(out / "tsne.png") == (600, 760)
    assert png_size(out / "dev_curves.png") == (480, 720)
    grid_h, grid_w = png_size(out / "transfer_grid.png")
    assert grid_h > 100 and grid_w > 100

    # the videos: 64 frames (one test window at 15 fps), two 320-pixel panels side by side, with sound
    for video in videos:
        cap = cv2.VideoCapture(str(video))
        assert cap.isOpened()
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 64 and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(15)
        frames = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if frames == 0:
                first = frame
            frames += 1
        cap.release()
        assert frames == 64 and first.shape[1] == 2 * 320 + 2
        assert (first.reshape(-1, 3) < 200).any(axis=1).mean() > 0.005  # a skeleton on the white canvas
        poster = video.with_suffix(".poster.png")
        assert png_size(poster) == first.shape[:2]
        import imageio_ffmpeg

        probe = subprocess.run(
            [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(video)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert re.search(r"Video: h264", probe.stderr) and re.search(r"Audio: aac", probe.stderr), probe.stderr

    # the report: every printed picture and video, each poster, linked by a path that exists
    page = (out / "report.html").read_text(encoding="utf-8")
    linked = re.findall(r'(?:src|poster)="([^"]+)"', page)
    assert all((out / link).is_file() for link in linked)
    assert sorted(linked) == sorted(names[:-1] + [p.with_suffix(".poster.png").name for p in videos])
    assert page.count("<video") == 2 and page.count("<img") == 3
    assert "pats bench: mixstage on 2 speaker(s)" in page and "<th>model</th>" in page
