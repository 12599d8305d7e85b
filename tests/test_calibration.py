"""The generated corpus is calibrated to real PATS statistics (issue 12): a still pose is far from a
64-frame window's motion, the real oliver's per-joint spread is matched, and the coupling knob decides how
much of the motion the audio determines."""

import h5py
import numpy as np
import pytest

from pats import skeleton as sk
from pats.ingest import ingest
from pats.synth import calibration as cal
from pats.synth import synthesize


@pytest.fixture(scope="module")
def default_corpus(tmp_path_factory):
    raw = tmp_path_factory.mktemp("cal_raw")
    synthesize(raw, speakers=4, minutes=6.0, seed=0)
    out = tmp_path_factory.mktemp("cal_corpus")
    ingest(raw, out, jobs=2)
    return raw, out


@pytest.fixture(scope="module")
def oliver(tmp_path_factory):
    raw = tmp_path_factory.mktemp("oliver_raw")
    synthesize(raw, styles=["oliver"], minutes=6.0, seed=0)
    out = tmp_path_factory.mktemp("oliver_corpus")
    ingest(raw, out, jobs=2)
    return out


def test_a_window_held_still_is_far_from_its_motion(default_corpus):
    """Median PCK of each 64-frame window's own mean pose held still: 0.20-0.55 (real PATS: 0.23-0.54)."""
    per = cal.corpus_intervals(default_corpus[1])
    pck = np.concatenate([cal.window_mean_pck(iv) for iv in per.values()])
    assert len(pck) > 100
    assert 0.20 <= float(np.median(pck)) <= 0.55
    assert pck.min() > 0.0 and pck.max() < 1.0


def test_the_real_interval_gives_the_documented_band(shared_data):
    with h5py.File(shared_data / "pats/processed/noah/cmu0000033570.h5", "r") as f:
        pose = f["pose/normalize"][()]
    pck = cal.window_mean_pck([pose], hop=1)
    assert len(pck) == 109 - 64 + 1
    assert 0.20 <= pck.min() and pck.max() <= 0.56
    assert 0.25 <= float(np.median(pck)) <= 0.35


def test_generated_oliver_matches_the_real_oliver_spread(oliver, shared_data):
    real = cal.muvar_std(shared_data / "pats/muvar/oliver.h5")
    st = cal.motion_statistics(cal.corpus_intervals(oliver)["oliver"])
    ratios = cal.std_ratios(st["joint_std"], real)
    for joint, (rx, ry) in ratios.items():
        # within 1.5 everywhere but the left elbow, whose x spread comes to 1.4-1.55 and y to 0.7-0.85 of the
        # real one (two-link IK moves the elbow with the wrist more than oliver's does; docs/synth.md)
        band = 1.6 if joint == "LElbow" else 1.5
        assert 1 / band <= rx <= band and 1 / band <= ry <= band, (joint, rx, ry)


def test_coupling_decides_which_strokes_the_audio_caused(tmp_path):
    flags = {}
    for c in (0.0, 1.0):
        synthesize(tmp_path / f"c{c}", speakers=1, minutes=1.0, seed=1, coupling=c)
        with h5py.File(tmp_path / f"c{c}" / "truth/truth.h5", "r") as f:
            assert f.attrs["coupling"] == c
            flags[c] = np.concatenate([g["strokes/audio"][()] for g in f["videos"].values()])
            for g in f["videos"].values():
                assert g["oracle"].shape == g["pose"].shape
    assert len(flags[0.0]) > 10 and not flags[0.0].any()
    assert len(flags[1.0]) > 10 and flags[1.0].all()
    with pytest.raises(ValueError, match="coupling"):
        synthesize(tmp_path / "bad", speakers=1, minutes=1.0, coupling=1.5)


def _lagged_xcorr(truth: h5py.File) -> float:
    """Correlation of loudness with the primary wrist's speed at the speaker's lag, 1-s trends removed."""
    num = den_a = den_b = 0.0
    for g in truth["videos"].values():
        fps, lag = g.attrs["fps"], g.attrs["lag_s"]
        pose = g["pose"][()]
        t = np.arange(len(pose)) / fps
        env = np.interp(t, np.arange(len(g["loudness"])) / g["loudness"].attrs["rate"], g["loudness"][()])
        speed = np.linalg.norm(np.gradient(pose[:, sk.RWRIST], axis=0), axis=1)
        w = int(round(fps))
        a = env - np.convolve(env, np.ones(w) / w, "same")
        b = speed - np.convolve(speed, np.ones(w) / w, "same")
        k = int(round(lag * fps))
        a, b = a[: len(a) - k], b[k:]
        num += float((a * b).sum())
        den_a += float((a * a).sum())
        den_b += float((b * b).sum())
    return num / np.sqrt(den_a * den_b)


def test_without_coupling_the_audio_does_not_time_the_strokes(tmp_path):
    r = {}
    for c in (0.0, 1.0):
        synthesize(tmp_path / f"c{c}", styles=["lec_cosmic"], minutes=2.0, seed=2, coupling=c)
        with h5py.File(tmp_path / f"c{c}" / "truth/truth.h5", "r") as f:
            r[c] = _lagged_xcorr(f)
    assert r[1.0] > 0.08
    assert abs(r[0.0]) < 0.04
    assert r[1.0] > 3 * abs(r[0.0])
