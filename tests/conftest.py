"""Shared fixtures: the real files in ../shared/data, skipped with a reason where that folder is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

import rawcorpus as rc
from helpers import assert_valid
from pats.ingest import ingest
from pats.synth import synthesize

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def _release_indexes(tmp_path_factory):
    """Release folders opened by the tests keep their indexes in a temporary folder, not the user's cache."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PATS_CACHE_DIR", str(tmp_path_factory.mktemp("pats_cache")))
        yield


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real test files beside the checkout (../shared/data)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real test files not found at {SHARED_DATA} (a clone without ../shared has none)")
    return SHARED_DATA


@pytest.fixture(scope="module")
def faulty_raw(tmp_path_factory):
    """A raw corpus with one fault of each kind beside good intervals (rawcorpus)."""
    raw = tmp_path_factory.mktemp("raw")
    rc.video(raw, "v1", 8.0)
    rc.video(raw, "v2", 5.0, fps=25.0, sr=44100)
    rc.video(raw, "empty", 3.0, nobody=True)
    rc.video(raw, "mute", 3.0, words=False)
    (raw / "audio" / "mute.wav").unlink()
    rc.video(raw, "broken", 3.0)
    (raw / "audio" / "broken.wav").write_bytes(b"RIFF\x00\x00garbage" * 10)
    (raw / "transcripts" / "broken.csv").write_text("Word,Start,End\nhello,abc,1\n")
    frame = raw / "keypoints/v2/v2_000000000030_keypoints.json"
    frame.write_bytes(frame.read_bytes()[:40])
    (raw / "transcripts" / "late.csv").write_text("Word,Start,End\nhi,0.1,0.5\nlate,3.0,9.5\n")
    rc.table(
        raw,
        [
            ("good", "alice", "train", "0.0", "4.0", "v1"),
            ("good2", "alice", "dev", "4.0", "7.9", "v1"),
            ("v2a", "bob", "test", "0.5", "4.5", "v2"),  # holds the truncated frame 30
            ("good", "alice", "train", "0.0", "4.0", "v1"),  # duplicate id
            ("../evil", "alice", "train", "0.0", "1.0", "v1"),
            ("slash", "a/b", "train", "0.0", "1.0", "v1"),
            ("short", "alice", "train", "1.0", "1.05", "v1"),
            ("nobody", "carol", "train", "0.0", "3.0", "empty"),
            ("mute", "carol", "train", "0.0", "3.0", "mute"),
            ("broken", "carol", "train", "0.0", "3.0", "broken"),
            ("late", "carol", "train", "4.5", "7.5", "v1"),  # per-interval transcript past its 3 s
            ("novideo", "carol", "train", "0.0", "2.0", "absent"),
            ("badtime", "carol", "train", "soon", "2.0", "v1"),
            ("nofps", "carol", "train", "0.0", "2.0", "v3"),
        ],
        {"v1": 30, "v2": 25, "empty": 30, "mute": 30, "broken": 30, "absent": 30},
    )
    (raw / "keypoints" / "v3").mkdir()
    return raw


@pytest.fixture(scope="module")
def faulty_corpus(faulty_raw, tmp_path_factory):
    """faulty_raw ingested with one job, and the ingest summary."""
    out = tmp_path_factory.mktemp("out")
    summary = ingest(faulty_raw, out, jobs=1)
    assert_valid(out)
    return out, summary


@pytest.fixture(scope="module")
def bench_corpus(tmp_path_factory):
    """A generated 2-speaker, 2-minute corpus (seed 0), ingested."""
    root = tmp_path_factory.mktemp("bench")
    synthesize(root / "raw", speakers=2, minutes=2, seed=0)
    ingest(root / "raw", root / "corpus", jobs=1)
    assert_valid(root / "corpus")
    return root / "corpus"
