"""The synthetic corpus: layout contract with ingest, determinism, ground truth, styles, audio->gesture link, faults."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import soundfile as sf

from pats import skeleton as sk
from pats.synth import FAULT_CODES, FAULT_EXPECT, STYLE_PRESETS, Noise, Style, compare_with_real, synthesize
from pats.synth.corpus import INTERVAL_COLUMNS, plan_videos
from pats.synth.speech import espeak_available
from pats.synth.styles import DEFAULT_SPEAKERS, resolve_styles

SPEAKERS = 4  # corden (standing, both arms, high), lec_cosmic (sitting, turned left, right arm, low),
#               ytch_prof (sitting, turned right, left arm, low), oliver (sitting, frontal, right arm, high)
MINUTES = 3.0
TS = re.compile(r"^2019-09-26 (\d\d):(\d\d):(\d\d\.\d{9})$")


def _digest(folder: Path) -> dict[str, str]:
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = Path(root) / f
            out[str(p.relative_to(folder))] = hashlib.sha1(p.read_bytes()).hexdigest()
    return out


def _seconds(ts: str) -> float:
    m = TS.match(ts)
    assert m, ts
    return int(m[1]) * 3600 + int(m[2]) * 60 + float(m[3])


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "a"
    calls = []
    report = synthesize(
        out, speakers=SPEAKERS, minutes=MINUTES, seed=0, faults=True, progress=lambda d, t: calls.append((d, t))
    )
    assert calls and calls[-1][0] == calls[-1][1] == report.n_videos
    assert [d for d, _ in calls] == list(range(1, len(calls) + 1))
    return out


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "clean"
    synthesize(out, speakers=2, minutes=0.5, seed=2, noise=Noise.none())
    return out


@pytest.fixture(scope="module")
def truth(corpus):
    with h5py.File(corpus / "truth" / "truth.h5", "r") as f:
        yield f


def _videos(truth, include_faults: bool = False):
    for name, g in truth["videos"].items():
        if include_faults or not g.attrs["fault"]:
            yield name, g


# ---------------------------------------------------------------- determinism
def test_same_seed_same_bytes_other_seed_differs(corpus, tmp_path):
    again = tmp_path / "again"
    synthesize(again, speakers=SPEAKERS, minutes=MINUTES, seed=0, faults=True)
    a, b = _digest(corpus), _digest(again)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []
    assert any(k.endswith(".mp3") for k in a)  # mp3 written by soundfile is deterministic too
    other = tmp_path / "other"
    synthesize(other, speakers=1, minutes=0.3, seed=1)
    c = _digest(other)
    shared = [k for k in c if k in a and k.startswith(("audio/", "keypoints/"))]
    assert shared and all(a[k] != c[k] for k in shared)


# ---------------------------------------------------------------- layout
def test_tables_and_referenced_files(corpus, truth):
    with open(corpus / "intervals.csv", newline="") as f:
        assert next(csv.reader(f)) == list(INTERVAL_COLUMNS)
    rows = _rows(corpus / "intervals.csv")
    videos = {r["video_fn"]: float(r["fps"]) for r in _rows(corpus / "videos.csv")}
    assert set(videos.values()) <= {25.0, 29.97, 30.0} and len(set(videos.values())) >= 2
    faulty = {int(r["row"]) for r in _rows(corpus / "faults.csv")}
    for i, r in enumerate(rows):
        assert r["video_fn"] in videos and r["video_fn"].endswith(".mp4")
        assert re.fullmatch(r"https://www\.youtube\.com/watch\?v=[A-Za-z0-9_-]{11}", r["video_link"])
        start, end = _seconds(r["start_time"]), _seconds(r["end_time"])
        assert abs((end - start) - float(r["delta_time"])) < 1e-6
        if i in faulty:
            continue
        assert re.fullmatch(r"syn\d{6}", r["interval_id"])
        assert r["dataset"] in ("train", "dev", "test")
        key = r["video_fn"].split(".")[0].replace(" ", "_")
        g = truth["videos"][key]
        fps = videos[r["video_fn"]]
        assert g.attrs["fps"] == fps and g.attrs["speaker"] == r["speaker"]
        assert (corpus / g.attrs["audio"]).is_file() and (corpus / g.attrs["transcript"]).is_file()
        assert g.attrs["audio"].startswith(f"audio/{key}.") and g.attrs["transcript"].startswith(f"transcripts/{key}.")
        last = int(round(end * fps))
        assert last < g.attrs["n_frames"]
        for k in (int(round(start * fps)), last):
            assert (corpus / "keypoints" / key / f"{key}_{k:012d}_keypoints.json").is_file()
    ids = [r["interval_id"] for i, r in enumerate(rows) if i not in faulty]
    assert len(ids) == len(set(ids))
    assert any(" " in fn for fn in videos)  # the PATS video_fn -> folder convention is exercised


def test_every_video_has_all_its_frames_and_one_split(corpus, truth):
    rows = _rows(corpus / "intervals.csv")
    split_of: dict[str, set] = {}
    for r in rows:
        split_of.setdefault(r["video_fn"], set()).add(r["dataset"])
    assert all(len(s) == 1 for s in split_of.values())
    for name, g in _videos(truth):
        assert len(os.listdir(corpus / "keypoints" / name)) == g.attrs["n_frames"]
    per_speaker: dict[str, dict[str, float]] = {}
    for r in rows:
        if re.fullmatch(r"syn\d{6}", r["interval_id"]) and "fault" not in r["video_fn"]:
            d = per_speaker.setdefault(r["speaker"], {})
            d[r["dataset"]] = d.get(r["dataset"], 0.0) + float(r["delta_time"])
    assert sorted(per_speaker) == sorted(DEFAULT_SPEAKERS[:SPEAKERS])
    for d in per_speaker.values():
        assert set(d) == {"train", "dev", "test"}
        assert 0.6 < d["train"] / sum(d.values()) < 0.8


def test_interval_plan_like_pats():
    specs = plan_videos(resolve_styles(4), 40.0, seed=5)
    durations = np.array([(b - a) / s.fps for s in specs for a, b in s.intervals])
    assert 8.0 < durations.mean() < 12.0 and durations.std() > 3.0
    assert abs(durations.sum() - 40 * 60) < 5.0
    assert any(len(s.intervals) > 1 for s in specs)
    for s in specs:
        for (_a0, b0), (a1, _) in zip(s.intervals, s.intervals[1:]):
            assert a1 > b0  # gaps between intervals inside a video
        assert s.intervals[-1][1] < s.n_frames


def test_audio_and_transcripts(corpus, truth):
    formats = set()
    for _name, g in _videos(truth):
        style = STYLE_PRESETS[g.attrs["speaker"]]
        info = sf.info(str(corpus / g.attrs["audio"]))
        assert info.samplerate == style.sample_rate
        assert abs(info.frames / info.samplerate - g.attrs["duration"]) < 0.06
        formats.add(Path(g.attrs["audio"]).suffix)
        words = [
            (t.decode() if isinstance(t, bytes) else t, a, b)
            for t, (a, b) in zip(g["words/text"][()], g["words/times"][()])
        ]
        text = (corpus / g.attrs["transcript"]).read_text()
        if style.transcript_format == "csv":
            got = [(r["Word"], float(r["Start"]), float(r["End"])) for r in csv.DictReader(text.splitlines())]
        elif style.transcript_format == "gentle":
            doc = json.loads(text)
            assert all(
                w["case"] == "success"
                and doc["transcript"][w["startOffset"] : w["endOffset"]].lower() == w["alignedWord"]
                for w in doc["words"]
            )
            got = [(w["alignedWord"], w["start"], w["end"]) for w in doc["words"]]
        else:
            assert text.startswith('File type = "ooTextFile"\nObject class = "TextGrid"\n')
            got = None
            for w, _, _ in words[:5]:
                assert f'"{w}"' in text
        if got is not None:
            assert [w for w, _, _ in got] == [w for w, _, _ in words]
            assert np.allclose([x[1:] for x in got], [x[1:] for x in words], atol=0.006)
        # words sit where the audio is loud; the pauses are near silent
        env, t = g["loudness"][()], np.arange(len(g["loudness"])) / g["loudness"].attrs["rate"]
        inside = np.zeros(len(env), bool)
        for _, a, b in words:
            inside |= (t >= a) & (t < b)
        assert env[inside].mean() > 0.4 and env[~inside].mean() < 0.1
    assert formats == {".wav", ".flac", ".mp3"}


def test_syllables_are_loudness_peaks(truth):
    from scipy.signal import find_peaks

    for _name, g in list(_videos(truth))[:4]:
        env = g["loudness"][()]
        peaks, _ = find_peaks(env, prominence=0.03)
        nuclei = g["syllables"][()][:, 1]
        dist = np.abs(peaks[None, :] / 100.0 - nuclei[:, None]).min(axis=1)
        assert np.median(dist) <= 0.02


def test_openpose_json_format(corpus, truth):
    n_empty = n_two = n_hand_missing = n = 0
    conf_body, conf_hand = [], []
    num = re.compile(r"-?\d+(\.\d+)?(e[-+]\d+)?")
    for name, g in _videos(truth):
        folder = corpus / "keypoints" / name
        face = STYLE_PRESETS[g.attrs["speaker"]].face
        for k in range(0, g.attrs["n_frames"], 3):
            text = (folder / f"{name}_{k:012d}_keypoints.json").read_text()
            assert not text.endswith("\n")
            d = json.loads(text)
            assert d["version"] == 1.3
            n += 1
            n_empty += d["people"] == []
            n_two += len(d["people"]) == 2
            for p in d["people"]:
                assert list(p) == [
                    "person_id",
                    "pose_keypoints_2d",
                    "face_keypoints_2d",
                    "hand_left_keypoints_2d",
                    "hand_right_keypoints_2d",
                    "pose_keypoints_3d",
                    "face_keypoints_3d",
                    "hand_left_keypoints_3d",
                    "hand_right_keypoints_3d",
                ]
                assert len(p["pose_keypoints_2d"]) == 75 and len(p["hand_left_keypoints_2d"]) == 63
                assert len(p["face_keypoints_2d"]) == (0 if face == "off" else 210)
                if face == "zeros":
                    assert not any(p["face_keypoints_2d"])
            if len(d["people"]) == 1:
                p = d["people"][0]
                c = np.array(p["pose_keypoints_2d"]).reshape(25, 3)[list(sk.OPENPOSE_BODY["BODY_25"]), 2]
                conf_body += c[c > 0].tolist()
                h = np.array(p["hand_right_keypoints_2d"]).reshape(21, 3)
                n_hand_missing += not h.any()
                conf_hand += h[h[:, 2] > 0, 2].tolist()
        # numbers as a C++ ostream prints them: at most 6 significant digits
        for tok in re.findall(r"(?<=[\[,])[^\[\],{}\"]+(?=[\],])", text):
            assert num.fullmatch(tok) and len(tok.replace("-", "").replace(".", "").lstrip("0")) <= 6
    assert n_empty > 0 and n_two > 0 and n_hand_missing > 0
    assert 0.65 < np.mean(conf_body) < 0.9 and np.mean(conf_hand) < np.mean(conf_body)


def test_legs_visible_only_for_standing_speakers(corpus, truth):
    hips = 8  # BODY_25 MidHip
    for name, g in _videos(truth):
        style = STYLE_PRESETS[g.attrs["speaker"]]
        seen = []
        for k in range(0, g.attrs["n_frames"], 10):
            people = json.loads((corpus / "keypoints" / name / f"{name}_{k:012d}_keypoints.json").read_text())["people"]
            if len(people) == 1:
                seen.append(people[0]["pose_keypoints_2d"][3 * hips + 2] > 0)
        assert (np.mean(seen) > 0.6) if style.posture == "standing" else (np.mean(seen) < 0.2)


# ---------------------------------------------------------------- ground truth
def test_clean_truth_equals_json(clean):
    with h5py.File(clean / "truth" / "truth.h5", "r") as f:
        for name, g in f["videos"].items():
            pose = g["pose"][()]
            assert not g["noise/no_person"][()].any()
            for k in range(0, len(pose), 7):
                d = json.loads((clean / "keypoints" / name / f"{name}_{k:012d}_keypoints.json").read_text())
                assert len(d["people"]) == 1
                p = d["people"][0]
                body = np.array(p["pose_keypoints_2d"]).reshape(25, 3)[list(sk.OPENPOSE_BODY["BODY_25"])]
                left = np.array(p["hand_left_keypoints_2d"]).reshape(21, 3)
                right = np.array(p["hand_right_keypoints_2d"]).reshape(21, 3)
                got = np.concatenate([body, left, right])
                assert (got[:, 2] > 0).all()
                np.testing.assert_allclose(got[:, :2], pose[k], rtol=1e-5, atol=1e-3)


def test_truth_file_contents(corpus, truth):
    styles = json.loads((corpus / "truth" / "styles.json").read_text())
    assert set(styles["speakers"]) == set(DEFAULT_SPEAKERS[:SPEAKERS])
    assert all(field in styles["_doc"] for field in next(iter(styles["speakers"].values())))
    settings = json.loads((corpus / "synth.json").read_text())
    assert settings["seed"] == 0 and settings["speech"] == "synthetic" and settings["faults"] is True
    assert json.loads(truth.attrs["joint_names"]) == list(sk.JOINTS)
    for spk in DEFAULT_SPEAKERS[:SPEAKERS]:
        assert truth["speakers"][spk].attrs["lag_s"] == STYLE_PRESETS[spk].lag_s
    for _name, g in _videos(truth):
        assert g["pose"].shape == (g.attrs["n_frames"], sk.N_JOINTS, 2)
        assert g["loudness"].attrs["rate"] == 100.0
        st = g["strokes"]
        n_shapes = len(json.loads(st.attrs["shape_names"]))
        assert len(st["time"]) == len(st["shape"]) == len(st["amplitude"])
        assert ((st["shape"][()] >= 0) & (st["shape"][()] < n_shapes)).all()
        np.testing.assert_allclose(st["time"][()] - st["peak_time"][()], g.attrs["lag_s"])
        assert (g["pauses"][()][:, 1] > g["pauses"][()][:, 0]).all()


# ---------------------------------------------------------------- styles
def _speaker_pose(truth, speaker):
    return [(g["pose"][()], g.attrs["fps"], g) for _, g in _videos(truth) if g.attrs["speaker"] == speaker]


def _wrist_motion(truth, speaker, joint):
    vals = []
    for pose, fps, _ in _speaker_pose(truth, speaker):
        rel = pose[:, joint] - pose[:, sk.NECK]
        scale = np.linalg.norm(pose[:, sk.RSHOULDER] - pose[:, sk.NECK], axis=1).mean()
        vals.append(np.linalg.norm(np.diff(rel, axis=0), axis=1).sum() * fps / len(pose) / scale)
    return float(np.mean(vals))


def test_primary_arm_moves_more(truth):
    # oliver is right-armed but, like the real oliver (muvar/oliver.h5), moves his left arm a lot too
    assert _wrist_motion(truth, "lec_cosmic", sk.RWRIST) > 1.4 * _wrist_motion(truth, "lec_cosmic", sk.LWRIST)
    assert _wrist_motion(truth, "ytch_prof", sk.LWRIST) > 1.4 * _wrist_motion(truth, "ytch_prof", sk.RWRIST)
    assert _wrist_motion(truth, "oliver", sk.RWRIST) > _wrist_motion(truth, "oliver", sk.LWRIST)
    both = _wrist_motion(truth, "corden", sk.RWRIST) / _wrist_motion(truth, "corden", sk.LWRIST)
    assert 0.7 < both < 1.4


def _strokes_per_minute(truth, speaker):
    n = sum(len(g["strokes/time"]) for _, _, g in _speaker_pose(truth, speaker))
    return 60.0 * n / sum(g.attrs["duration"] for _, _, g in _speaker_pose(truth, speaker))


def _wrist_speeds(truth, speaker, joint):
    out = []
    for pose, fps, _ in _speaker_pose(truth, speaker):
        scale = np.linalg.norm(pose[:, sk.RSHOULDER] - pose[:, sk.NECK], axis=1).mean()
        out.append((np.linalg.norm(np.diff(pose[:, joint], axis=0), axis=1) * fps / scale, fps))
    return out


def _speed_peaks_per_minute(speeds, height):
    from scipy.signal import find_peaks

    count = sum(len(find_peaks(s, height=height, distance=max(1, int(0.25 * fps)))[0]) for s, fps in speeds)
    return 60.0 * count / sum(len(s) / fps for s, fps in speeds)


def test_high_frequency_speakers_gesture_more_often(truth):
    for high, low in (("oliver", "lec_cosmic"), ("corden", "ytch_prof")):
        assert _strokes_per_minute(truth, high) > 1.8 * _strokes_per_minute(truth, low)
        # visible in the pose too: fast wrist movements (strokes), with one threshold for both speakers
        joint = {s: (sk.LWRIST if STYLE_PRESETS[s].primary_arm == "left" else sk.RWRIST) for s in (high, low)}
        speeds = {s: _wrist_speeds(truth, s, joint[s]) for s in (high, low)}
        height = 0.5 * np.percentile(np.concatenate([v for s in speeds.values() for v, _ in s]), 99)
        assert _speed_peaks_per_minute(speeds[high], height) > 1.5 * _speed_peaks_per_minute(speeds[low], height)


def test_turned_speakers_shoulders_foreshortened(truth):
    def width_ratio(speaker):
        r = []
        for pose, _, g in _speaker_pose(truth, speaker):
            width = np.abs(pose[:, sk.LSHOULDER, 0] - pose[:, sk.RSHOULDER, 0]).mean()
            r.append(width / (2 * g.attrs["shoulder_px"]))
        return float(np.mean(r))

    for frontal in ("oliver", "corden"):
        assert width_ratio(frontal) > 0.95
    for turned in ("lec_cosmic", "ytch_prof"):
        assert width_ratio(turned) < 0.85
    # and the nose turns with the body: to image left for lec_cosmic, to image right for ytch_prof
    nose = {
        s: np.mean([(p[:, sk.NOSE, 0] - p[:, sk.NECK, 0]).mean() for p, _, _ in _speaker_pose(truth, s)])
        for s in ("lec_cosmic", "ytch_prof")
    }
    assert nose["lec_cosmic"] < 0 < nose["ytch_prof"]


def test_sitting_speakers_sit_lower(truth):
    neck_y = {
        s: np.mean([p[:, sk.NECK, 1].mean() for p, _, _ in _speaker_pose(truth, s)])
        for s in DEFAULT_SPEAKERS[:SPEAKERS]
    }
    standing = [s for s in neck_y if STYLE_PRESETS[s].posture == "standing"]
    sitting = [s for s in neck_y if STYLE_PRESETS[s].posture == "sitting"]
    assert standing and sitting
    assert max(neck_y[s] for s in standing) + 50 < min(neck_y[s] for s in sitting)


def test_body_sizes_and_positions_differ(truth):
    sizes = {}
    for s in DEFAULT_SPEAKERS[:SPEAKERS]:
        sizes[s] = np.mean(
            [np.linalg.norm(p[:, sk.RSHOULDER] - p[:, sk.NECK], axis=1).mean() for p, _, _ in _speaker_pose(truth, s)]
        )
    assert all(60 < v < 175 for v in sizes.values())
    assert max(sizes.values()) > 1.5 * min(sizes.values())


# ---------------------------------------------------------------- audio drives the gestures
def _highpass_z(x: np.ndarray, width: int) -> np.ndarray:
    """x minus its moving average over `width` samples, standardised."""
    y = x - np.convolve(x, np.ones(width) / width, mode="same")
    return (y - y.mean()) / y.std()


def _loudness_speed_xcorr(truth, speaker: str, lags_s: np.ndarray) -> np.ndarray:
    """Cross-correlation of the truth loudness with the primary wrist's speed, pooled over the speaker's videos.

    Both signals lose their 1-s moving average first: speaking versus pausing gives a broad pedestal
    (arms up while talking); the stroke timing is in the fast part.
    """
    joint = sk.LWRIST if STYLE_PRESETS[speaker].primary_arm == "left" else sk.RWRIST
    total = np.zeros(len(lags_s))
    for pose, fps, g in _speaker_pose(truth, speaker):
        t = np.arange(len(pose)) / fps
        rate = g["loudness"].attrs["rate"]
        env = _highpass_z(np.interp(t, np.arange(len(g["loudness"])) / rate, g["loudness"][()]), int(round(fps)))
        speed = _highpass_z(np.linalg.norm(np.gradient(pose[:, joint], axis=0), axis=1), int(round(fps)))
        n = len(env)
        for i, lag in enumerate(lags_s):
            k = int(round(lag * fps))
            total[i] += np.sum(env[: n - k] * speed[k:])
    return total


def test_loudness_drives_wrist_speed_at_documented_lag(truth):
    lags = np.arange(0.0, 0.61, 0.01)
    for spk in DEFAULT_SPEAKERS[:SPEAKERS]:
        lag = STYLE_PRESETS[spk].lag_s
        best = lags[int(np.argmax(_loudness_speed_xcorr(truth, spk, lags)))]
        # overlapping strokes and the free wander blur the peak a little: within two source frames
        two_frames = 2.0 / min(f for _, f, _ in _speaker_pose(truth, spk))
        assert abs(best - lag) <= two_frames + 1e-9, (spk, best, lag)


def test_loud_peaks_predict_fast_wrists(truth):
    """The audio tells when the wrist moves: right after the loudest syllables (+ lag) it is several times
    faster than at a typical moment, which is all that the style alone (no audio) can predict."""
    from scipy.signal import find_peaks

    for spk in DEFAULT_SPEAKERS[:SPEAKERS]:
        style = STYLE_PRESETS[spk]
        joint = sk.LWRIST if style.primary_arm == "left" else sk.RWRIST
        at_peaks, everywhere = [], []
        for pose, fps, g in _speaker_pose(truth, spk):
            env, rate = g["loudness"][()], g["loudness"].attrs["rate"]
            speed = np.linalg.norm(np.gradient(pose[:, joint], axis=0), axis=1) * fps
            peaks, props = find_peaks(env, height=0.25, prominence=0.03)
            loud = peaks[props["peak_heights"] >= np.quantile(props["peak_heights"], 0.75)] if len(peaks) else peaks
            frames = np.round((loud / rate + style.lag_s) * fps).astype(int)
            at_peaks += speed[frames[frames < len(speed)]].tolist()
            everywhere += speed.tolist()
        assert np.mean(at_peaks) > 2.0 * np.median(everywhere), spk


# ---------------------------------------------------------------- faults
def test_faults_table_refers_to_real_rows_and_files(corpus):
    rows = _rows(corpus / "intervals.csv")
    faults = _rows(corpus / "faults.csv")
    with open(corpus / "faults.csv", newline="") as f:
        assert next(csv.reader(f)) == ["row", "interval_id", "fault", "file", "code", "expect"]
    assert {f["code"] for f in faults} == set(FAULT_CODES)
    for f in faults:
        row = int(f["row"])
        assert rows[row]["interval_id"] == f["interval_id"]
        assert f["expect"] == FAULT_EXPECT[f["code"]]
        path = corpus / f["file"]
        assert path.exists() == (f["code"] not in ("audio_missing", "keypoints_missing")), f
        assert path.resolve().is_relative_to(corpus.resolve())
    by_code = {f["code"]: f for f in faults}
    with pytest.raises(ValueError):
        json.loads((corpus / by_code["json_invalid"]["file"]).read_text())
    with pytest.raises(sf.LibsndfileError):
        sf.info(str(corpus / by_code["audio_undecodable"]["file"]))
    dup = by_code["duplicate_id"]
    assert [r["interval_id"] for r in rows].count(dup["interval_id"]) == 2
    short = rows[int(by_code["too_short"]["row"])]
    assert float(short["delta_time"]) < 1 / 15
    unsafe = [rows[int(f["row"])] for f in faults if f["code"] == "unsafe_name"]
    assert any(r["interval_id"] == "../escape" for r in unsafe) and any("/" in r["speaker"] for r in unsafe)
    words = _rows(corpus / by_code["words_out_of_range"]["file"])
    dur = float(rows[int(by_code["words_out_of_range"]["row"])]["delta_time"])
    assert max(float(w["End"]) for w in words) > dur
    frames = os.listdir(corpus / by_code["no_person"]["file"])
    assert frames and all(
        json.loads((corpus / by_code["no_person"]["file"] / f).read_text())["people"] == [] for f in frames[:20]
    )


def test_faults_leave_the_rest_alone(corpus, tmp_path):
    """The same corpus without faults has the same non-fault files, byte for byte."""
    plain = tmp_path / "plain"
    synthesize(plain, speakers=1, minutes=0.4, seed=7)
    with_faults = tmp_path / "faulty"
    synthesize(with_faults, speakers=1, minutes=0.4, seed=7, faults=True)
    a, b = _digest(plain), _digest(with_faults)
    for k, v in a.items():
        if k not in ("intervals.csv", "videos.csv", "synth.json") and not k.startswith("truth/"):
            assert b[k] == v, k
    rows_a, rows_b = _rows(plain / "intervals.csv"), _rows(with_faults / "intervals.csv")
    assert rows_b[: len(rows_a)] == rows_a


# ---------------------------------------------------------------- API
def test_styles_api():
    from pats.synth.gestures import SHAPES
    from pats.synth.styles import SHAPE_NAMES

    assert tuple(SHAPES) == SHAPE_NAMES
    with pytest.raises(ValueError):
        Style(name="x", repertoire=("beat", "sweep", "juggle"))
    assert list(DEFAULT_SPEAKERS[:4]) == ["corden", "lec_cosmic", "ytch_prof", "oliver"]
    assert [s.name for s in resolve_styles(2, ["seth", "maher"])] == ["seth", "maher"]
    custom = Style(name="my-speaker", primary_arm="left", frequency="low", posture="standing")
    assert resolve_styles(1, [custom])[0].effective_rest == "hanging"
    assert len(resolve_styles(10)) == 10
    with pytest.raises(ValueError):
        resolve_styles(1, ["nobody_of_that_name"])
    with pytest.raises(ValueError):
        Style(name="bad/name")
    with pytest.raises(ValueError):
        Style(name="x", primary_arm="middle")
    with pytest.raises(ValueError):
        resolve_styles(2, ["oliver", "oliver"])
    attrs = {(s.primary_arm, s.frequency, s.orientation, s.posture) for s in resolve_styles(8)}
    for i, values in enumerate(
        (("left", "right", "both"), ("low", "high"), ("left", "frontal", "right"), ("sitting", "standing"))
    ):
        assert {a[i] for a in attrs} == set(values)


def test_compare_with_real(corpus, shared_data):
    real = shared_data / "pats" / "processed" / "noah" / "cmu0000033570.h5"
    if not real.is_file():
        pytest.skip(f"{real} not found")
    result = compare_with_real(corpus, real)
    r, s = result["real"], result["synthetic"]
    assert 80 < r["shoulder_px"]["mean"] < 170 and 80 < s["shoulder_px"]["mean"] < 170
    for j in ("RWrist", "LWrist"):
        assert abs(r["position_in_shoulders"][j]["y"]["p50"] - s["position_in_shoulders"][j]["y"]["p50"]) < 0.6
    assert abs(r["confidence"]["body"]["mean"] - s["confidence"]["body"]["mean"]) < 0.1
    assert s["confidence"]["right_hand"]["mean"] < s["confidence"]["body"]["mean"]
    assert set(result["synthetic_per_speaker"]) == set(DEFAULT_SPEAKERS[:SPEAKERS])


@pytest.mark.skipif(not espeak_available(), reason="espeak-ng is not installed")
def test_espeak_speech(tmp_path):
    out = tmp_path / "espeak"
    rep = synthesize(out, speakers=1, minutes=0.2, seed=0, speech="espeak-ng")
    assert rep.speech == "espeak-ng"
    assert json.loads((out / "synth.json").read_text())["speech"] == "espeak-ng"
    with h5py.File(out / "truth" / "truth.h5", "r") as f:
        for _, g in f["videos"].items():
            env, t = g["loudness"][()], np.arange(len(g["loudness"])) / 100.0
            inside = np.zeros(len(env), bool)
            for a, b in g["words/times"][()]:
                inside |= (t >= a) & (t < b)
            assert inside.any() and env[inside].mean() > 3 * env[~inside].mean()


def test_espeak_absent_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match="espeak-ng"):
        synthesize(tmp_path / "x", speakers=1, minutes=0.2, speech="espeak-ng")
