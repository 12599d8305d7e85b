"""Ingest of real files: OpenPose output, MFA and Gentle speech with word timings."""

import json
import shutil

import numpy as np
import pytest

from helpers import assert_valid
from pats import Corpus, alignment, transcripts
from pats import skeleton as sk
from pats.ingest import ingest

TABLE = """interval_id,speaker,dataset,start_time,end_time,delta_time,video_fn,video_link
a1,signer,train,2019-09-26 00:00:00.000000000,2019-09-26 00:00:03.500000000,3.5,du_wohn_wo.mp4,x
a2,signer,dev,2019-09-26 00:00:03.500000000,2019-09-26 00:00:06.900000000,3.4,du_wohn_wo.mp4,x
b1,webcam,test,0.5,7.5,7.0,psl session.mp4,x
"""


@pytest.fixture(scope="module")
def real_corpus(shared_data, tmp_path_factory):
    raw = tmp_path_factory.mktemp("raw")
    (raw / "keypoints").mkdir()
    shutil.copytree(shared_data / "openpose/du_wohn_wo", raw / "keypoints/du_wohn_wo")
    shutil.copytree(shared_data / "openpose/psl_webcam_session", raw / "keypoints/psl_session")
    (raw / "audio").mkdir()
    (raw / "transcripts").mkdir()
    shutil.copy(shared_data / "speech/mfa/acoustic_corpus.wav", raw / "audio/du_wohn_wo.wav")
    shutil.copy(shared_data / "speech/mfa/acoustic_corpus.TextGrid", raw / "transcripts/du_wohn_wo.TextGrid")
    shutil.copy(shared_data / "speech/gentle/harvard-sentences-list30.mp3", raw / "audio/psl_session.mp3")
    shutil.copy(
        shared_data / "speech/gentle/forced-harvard-sentences-list30.json", raw / "transcripts/psl_session.json"
    )
    (raw / "intervals.csv").write_text(TABLE)
    (raw / "videos.csv").write_text("video_fn,fps\ndu_wohn_wo.mp4,25\npsl session.mp4,30\n")
    out = tmp_path_factory.mktemp("corpus")
    summary = ingest(raw, out, jobs=1)
    assert_valid(out)
    return raw, Corpus(out), summary


def _body(raw, folder, frame, name_fmt):
    doc = json.loads((raw / "keypoints" / folder / name_fmt.format(frame)).read_text())
    return np.array(doc["people"][0]["pose_keypoints_2d"]).reshape(25, 3) if doc["people"] else None


def test_every_row_is_ingested_without_rejection(real_corpus):
    _, corpus, summary = real_corpus
    assert summary.rows == 3 and summary.ok == 3 and summary.rejected == 0 and not summary.rejects
    m = corpus.manifest
    assert m["n_frames"].tolist() == [53, 51, 105]  # ceil(15 * duration)
    assert m["audio_sr"].tolist() == [16000, 16000, 8000]


def test_25fps_openpose_resampled_to_15fps(real_corpus):
    raw, corpus, _ = real_corpus
    data = corpus.read("a1", "pose/data")
    conf = corpus.read("a1", "pose/confidence")
    assert data.shape == (53, 104) and data.dtype == np.float32
    fmt = "du_wohn_wo_{:012d}_keypoints.json"
    for k in (0, 3, 6, 30):  # pose frame k at k/15 s is source frame 5k/3 exactly
        body = _body(raw, "du_wohn_wo", 5 * k // 3, fmt)
        neck = body[1]
        assert np.allclose(data[k, [0, 52]], neck[:2], atol=1e-3)
        assert np.allclose(data[k, [sk.RSHOULDER, 52 + sk.RSHOULDER]], body[2, :2] - neck[:2], atol=1e-3)
        assert np.isclose(conf[k, sk.NOSE], body[0, 2], atol=1e-6)
    # k = 1 lies at source frame 1.667: two thirds of the way from frame 1 to 2
    b1, b2 = _body(raw, "du_wohn_wo", 1, fmt), _body(raw, "du_wohn_wo", 2, fmt)
    assert np.allclose(data[1, 0], b1[1, 0] + (b2[1, 0] - b1[1, 0]) * 2 / 3, atol=1e-3)
    assert (conf[:, 10:52] == 0).all()  # no hand model was run: never observed
    norm = corpus.read("a1", "pose/normalize")
    assert np.allclose(np.hypot(norm[:, 1], norm[:, 53]), 167.0, atol=1e-3)


def test_frames_with_nobody_and_undetected_hands_are_filled(real_corpus):
    raw, corpus, _ = real_corpus
    data, conf = corpus.read("b1", "pose/data"), corpus.read("b1", "pose/confidence")
    fmt = "{:012d}_keypoints.json"
    k = 23  # 0.5 + 23/15 s = source frame 61 at 30 fps, which has people: []
    assert _body(raw, "psl_session", 61, fmt) is None
    assert (conf[k] == 0).all()
    before, after = _body(raw, "psl_session", 60, fmt), _body(raw, "psl_session", 62, fmt)
    assert np.isclose(data[k, 0], (before[1, 0] + after[1, 0]) / 2, atol=1e-3)
    # hands are confident only around source frames 64-90 and 231-234
    hand_seen = conf[:, sk.LHAND_ROOT : 52].max(axis=1) > 0
    frames_seen = 15 + 2 * np.flatnonzero(hand_seen)
    assert hand_seen.any() and ((frames_seen >= 60) & (frames_seen <= 95)).all()
    assert np.isfinite(data).all() and np.abs(data[:, 1:52]).max() < 1280


def test_audio_frames_follow_the_documented_rule(real_corpus):
    _, corpus, _ = real_corpus
    for iid, sr in (("a1", 16000), ("b1", 8000)):
        row = corpus.row(iid)
        n = round(row.duration * sr)
        n16 = round(n * 16000 / sr)
        assert corpus.read(iid, "audio/log_mel_400").shape == (1 + (n16 - 512) // 160, 64)
        assert corpus.read(iid, "audio/log_mel_512").shape == (1 + n // 512, 128)
        silence = corpus.read(iid, "audio/silence")
        assert silence.shape == (row.n_frames,) and set(np.unique(silence)) <= {0, 1}


def test_words_align_with_the_transcripts(real_corpus, shared_data):
    _, corpus, _ = real_corpus
    grid = transcripts.read_words(shared_data / "speech/mfa/acoustic_corpus.TextGrid")
    for iid, (lo, hi) in (("a1", (0.0, 3.5)), ("a2", (3.5, 6.9))):
        words = corpus.words(iid)
        expect = grid.select_by_end(lo, hi)
        assert words["word"].tolist() == expect.word.tolist() and len(words) > 3
        assert np.allclose(words["start"], expect.start - lo)
        n = corpus.row(iid).n_frames
        assert words["start_frame"].iloc[0] == 0 and words["end_frame"].iloc[-1] == n
        assert (words["start_frame"].iloc[1:].to_numpy() == words["end_frame"].iloc[:-1].to_numpy()).all()
        tokens = corpus.read(iid, "text/tokens")
        ids = corpus.vocab.ids(words["word"].tolist())
        assert tokens.tolist() == np.repeat(ids, words["end_frame"] - words["start_frame"]).tolist()
    gentle = corpus.words("b1")
    assert len(gentle) > 5 and (gentle["end"] <= 7.0 + 1e-9).all() and (gentle["end"] > 0).all()
    assert 1 not in corpus.read("b1", "text/tokens")  # every word is in the vocabulary


def test_shards_record_sources_and_checksums(real_corpus):
    _, corpus, _ = real_corpus
    from pats.shards import checksum, read_shard_index

    attrs, records = read_shard_index(corpus.path / "shards" / corpus.row("a1").shard)
    assert attrs["schema_version"] == 1 and json.loads(attrs["params"])["audio"]
    rec = next(r for r in records if r["interval_id"] == "a1")
    assert {s["role"] for s in rec["sources"]} == {"keypoints", "audio", "transcript"}
    assert rec["checksums"]["pose/data"] == checksum(corpus.read("a1", "pose/data"))
    assert alignment.n_pose_frames(rec["duration"]) == rec["n_frames"]
