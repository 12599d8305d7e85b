"""A generated corpus through ingest: only the requested faults are rejected, and the styles and the
audio-gesture link are measurable from the ingested arrays alone (issue 3)."""

import json

import numpy as np
import pandas as pd
import pytest

from helpers import assert_valid
from pats import Corpus
from pats import skeleton as sk
from pats.ingest import ingest
from pats.synth import synthesize


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    raw = tmp_path_factory.mktemp("synth_raw")
    synthesize(raw, speakers=8, minutes=6.0, seed=3, faults=True)
    out = tmp_path_factory.mktemp("synth_corpus")
    ingest(raw, out, jobs=2)
    assert_valid(out)
    styles = json.loads((raw / "truth/styles.json").read_text())["speakers"]
    return raw, Corpus(out), styles


def _speaker_arrays(c: Corpus, speaker: str, key: str) -> list[np.ndarray]:
    m = c.manifest
    ids = m.loc[(m.speaker == speaker) & (m.status == "ok"), "interval_id"]
    return [c.read(i, key) for i in ids]


def _wrist_speed(pose: np.ndarray, joint: int) -> np.ndarray:
    return np.hypot(np.diff(pose[:, joint]), np.diff(pose[:, 52 + joint]))


def test_only_the_requested_faults_are_rejected_each_with_its_code(corpus):
    raw, c, _ = corpus
    faults = pd.read_csv(raw / "faults.csv", dtype={"interval_id": str})
    rejects = c.rejects
    got = sorted(zip(rejects["row"].astype(int), rejects["code"]))
    assert got == sorted(zip(faults["row"], faults["code"]))
    for f in faults.itertuples():
        r = rejects[(rejects["row"].astype(int) == f.row)].iloc[0]
        assert r.action == f.expect
    m = c.manifest
    bad_rows = set(faults["row"])
    assert (m.loc[~m.row.isin(bad_rows), "status"] == "ok").all()


def test_the_primary_arm_moves_more(corpus):
    _, c, styles = corpus
    for name, style in styles.items():
        poses = _speaker_arrays(c, name, "pose/normalize")
        right = np.mean([_wrist_speed(p, sk.RWRIST).mean() for p in poses])
        left = np.mean([_wrist_speed(p, sk.LWRIST).mean() for p in poses])
        if name == "oliver":  # right-armed, but like the real oliver he moves his left arm a lot too
            assert right > left, name
        elif style["primary_arm"] == "right":
            assert right > 1.5 * left, name
        elif style["primary_arm"] == "left":
            assert left > 1.5 * right, name


def _strokes_per_minute(c: Corpus, name: str, joint: int) -> float:
    """Movement bursts a minute: peaks of the smoothed wrist speed standing out by half its 95th percentile."""
    from scipy.signal import find_peaks

    poses = _speaker_arrays(c, name, "pose/normalize")
    speeds = [np.convolve(_wrist_speed(p, joint), np.ones(3) / 3, "same") for p in poses]
    prominence = 0.5 * np.percentile(np.concatenate(speeds), 95)
    peaks = sum(len(find_peaks(s, prominence=prominence, distance=4)[0]) for s in speeds)
    return peaks / (sum(len(p) for p in poses) / 15 / 60)


def test_the_high_frequency_speaker_makes_more_strokes_a_minute(corpus):
    _, c, styles = corpus
    assert styles["oliver"]["frequency"] == "high" and styles["seth"]["frequency"] == "low"
    assert _strokes_per_minute(c, "oliver", sk.RWRIST) > 1.3 * _strokes_per_minute(c, "seth", sk.RWRIST)


def _shoulder_ratio(c: Corpus, name: str) -> float:
    poses = np.concatenate(_speaker_arrays(c, name, "pose/data"))
    width = np.abs(poses[:, sk.LSHOULDER] - poses[:, sk.RSHOULDER])
    height = np.abs(poses[:, 52 + sk.NOSE])  # the nose relative to the neck: unchanged by turning
    return float(np.median(width / height))


def test_the_turned_speakers_shoulders_are_foreshortened(corpus):
    _, c, styles = corpus
    assert styles["lec_cosmic"]["orientation"] == "left" and styles["seth"]["orientation"] == "frontal"
    assert _shoulder_ratio(c, "lec_cosmic") < 0.85 * _shoulder_ratio(c, "seth")


def test_the_sitting_speaker_sits_lower_in_the_frame(corpus):
    _, c, styles = corpus
    for sitting, standing in (("seth", "maher"), ("oliver", "conan")):
        assert styles[sitting]["posture"] == "sitting" and styles[standing]["posture"] == "standing"
        neck_y = {n: np.median(np.concatenate(_speaker_arrays(c, n, "pose/data"))[:, 52]) for n in (sitting, standing)}
        assert neck_y[sitting] > neck_y[standing] + 50


def _loudness(log_mel: np.ndarray, n: int) -> np.ndarray:
    """Log energy per pose frame from log_mel_400 (centres (160 i + 256) / 16000 s)."""
    energy = np.exp(log_mel).sum(axis=1)
    frame = np.minimum(((160 * np.arange(len(energy)) + 256) / 16000 * 15).astype(int), n - 1)
    per = np.bincount(frame, energy, minlength=n) / np.maximum(np.bincount(frame, minlength=n), 1)
    return np.log(per + 1e-6)


@pytest.mark.parametrize("name", ["corden", "lec_cosmic", "ytch_prof", "oliver", "seth", "conan", "fallon", "maher"])
def test_loudness_and_wrist_speed_correlate_at_the_documented_lag(corpus, name):
    _, c, styles = corpus
    style = styles[name]
    joint = sk.LWRIST if style["primary_arm"] == "left" else sk.RWRIST
    lags = np.arange(0, 12)
    total = np.zeros(len(lags))
    m = c.manifest
    for iid in m.loc[(m.speaker == name) & (m.status == "ok"), "interval_id"]:
        pose = c.read(iid, "pose/normalize")
        speed = _wrist_speed(pose, joint)
        # speed[k] spans pose frames k and k+1, like the loudness of frame k: both centred at (k + 0.5) / 15 s
        loud = _loudness(c.read(iid, "audio/log_mel_400"), len(pose))[:-1]
        speed, loud = (speed - speed.mean()) / (speed.std() + 1e-9), (loud - loud.mean()) / (loud.std() + 1e-9)
        total += [np.dot(loud[: len(loud) - k], speed[k:]) for k in lags]
    best = lags[np.argmax(total)]
    assert abs(best - round(style["lag_s"] * 15)) <= 1, (name, best, style["lag_s"] * 15)
