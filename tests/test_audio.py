"""Tests for pats.audio: segment decoding, the two log-mel features and the silence flags."""

from __future__ import annotations

import contextlib
import importlib.util
import json
from pathlib import Path

import librosa
import numpy as np
import pytest
import soundfile as sf
import soxr

from pats import audio as A

MFA_WAV = "speech/mfa/acoustic_corpus.wav"
MFA_WAV2 = "speech/mfa/cold_corpus.wav"
GENTLE_MP3 = "speech/gentle/harvard-sentences-list30.mp3"
PATS_H5 = "pats/processed/noah/cmu0000033570.h5"


def _need(root: Path, rel: str) -> Path:
    p = root / rel
    if not p.is_file():
        pytest.skip(f"shared data file {p} is missing")
    return p


# ---------------------------------------------------------------- float64 librosa references


def ref_mel_400(y: np.ndarray, sr: int) -> np.ndarray:
    """log_mel_400 before the log, straight from librosa in float64: (frames, 64)."""
    y = np.asarray(y, np.float64)
    n16 = round(len(y) * 16000 / sr)
    y16 = y if sr == 16000 else librosa.resample(y, orig_sr=sr, target_sr=16000, res_type="soxr_hq")
    y16 = librosa.util.fix_length(y16, size=n16)
    S = np.abs(librosa.stft(y16, n_fft=512, hop_length=160, win_length=400, center=False))
    M = librosa.filters.mel(sr=16000, n_fft=512, n_mels=64, fmin=125, fmax=7500, htk=False, norm=None, dtype=np.float64)
    return (M @ S).T


def ref_mel_512(y: np.ndarray, sr: int) -> np.ndarray:
    """log_mel_512 before the log, straight from librosa in float64 with PATS's reflect padding."""
    S = librosa.feature.melspectrogram(
        y=np.asarray(y, np.float64), sr=sr, n_fft=2048, hop_length=512, pad_mode="reflect", dtype=np.float64
    )
    return S.T


def log_error(ours: np.ndarray, ref_mel: np.ndarray, above: float = 1e-6, min_kept: float = 0.5) -> float:
    """Largest |ours - log(ref)| over the entries where the reference mel value exceeds `above`."""
    assert ours.shape == ref_mel.shape
    assert ours.dtype == np.float32
    keep = ref_mel > above
    assert keep.mean() >= min_kept
    return float(np.abs(ours.astype(np.float64)[keep] - np.log(ref_mel[keep])).max())


def noise(seconds: float, sr: int, seed: int = 0, scale: float = 0.1) -> np.ndarray:
    return (scale * np.random.default_rng(seed).standard_normal(round(seconds * sr))).astype(np.float32)


# ---------------------------------------------------------------- frame counts and times

SAMPLE_RATES = [8000, 16000, 22050, 44100, 48000]
DURATIONS = [0.0, 0.01, 0.0319, 0.032, 0.0321, 0.0423, 0.5, 1.0, 2.345, 7.27]


@pytest.mark.parametrize("sr", SAMPLE_RATES)
def test_frame_counts_match_arrays(sr):
    for d in DURATIONS:
        y = noise(d, sr, seed=3)
        assert len(y) == round(d * sr)
        assert A.log_mel_512(y, sr).shape == (A.n_frames_512(d, sr), 128), d
        assert A.log_mel_400(y, sr).shape == (A.n_frames_400(len(y) / sr), 64), d


def test_frame_count_known_values():
    assert A.n_frames_400(1.0) == 97  # 1 + (16000 - 512) // 160
    assert A.n_frames_400(512 / 16000) == 1
    assert A.n_frames_400(511 / 16000) == 0
    assert A.n_frames_400((512 + 160) / 16000) == 2
    assert A.n_frames_400(10.0) == 997
    assert A.n_frames_512(1.0, 44100) == 87  # 1 + 44100 // 512
    assert A.n_frames_512(0.0, 44100) == 1
    assert A.n_frames_512(1.0, 48000) == 94
    assert A.n_frames_512(511 / 22050, 22050) == 1
    assert A.n_frames_512(512 / 22050, 22050) == 2


def test_frame_times_known_values():
    np.testing.assert_allclose(A.frame_times_400(3), [0.016, 0.026, 0.036])
    np.testing.assert_allclose(A.frame_times_512(3, 44100), [0.0, 512 / 44100, 1024 / 44100])
    assert A.frame_times_400(0).shape == (0,)


@pytest.mark.parametrize("sr", [16000, 44100])
def test_frame_times_locate_a_click(sr):
    """A single click lands in the frame whose centre is nearest to it, for both features."""
    for t0 in (0.2503, 0.5117, 0.8):
        y = np.zeros(sr, np.float32)
        y[round(t0 * sr)] = 1.0
        e400 = A.log_mel_400(y, sr).sum(axis=1)
        e512 = A.log_mel_512(y, sr).sum(axis=1)
        near400 = np.abs(A.frame_times_400(len(e400)) - t0)
        near512 = np.abs(A.frame_times_512(len(e512), sr) - t0)
        assert near400[np.argmax(e400)] <= near400.min() + 1e-3
        assert near512[np.argmax(e512)] <= near512.min() + 1e-9


# ---------------------------------------------------------------- known answers


@pytest.mark.parametrize("f", [300.0, 1000.0, 3150.0, 6000.0])
def test_pure_tone_peaks_in_its_mel_band(f):
    sr = 44100
    t = np.arange(2 * sr) / sr
    y = (0.5 * np.sin(2 * np.pi * f * t)).astype(np.float32)
    edges400 = librosa.mel_frequencies(64 + 2, fmin=125, fmax=7500)
    b = int(np.median(np.argmax(A.log_mel_400(y, sr), axis=1)))
    assert edges400[b] < f < edges400[b + 2]
    assert abs(edges400[b + 1] - f) <= (edges400[b + 2] - edges400[b]) / 2
    edges512 = librosa.mel_frequencies(128 + 2, fmin=0, fmax=sr / 2)
    b = int(np.median(np.argmax(A.log_mel_512(y, sr), axis=1)))
    assert edges512[b] < f < edges512[b + 2]


@pytest.mark.parametrize("sr", [16000, 44100])
def test_digital_silence_gives_the_floors(sr):
    y = np.zeros(sr, np.float32)
    a, b = A.log_mel_400(y, sr), A.log_mel_512(y, sr)
    assert a.dtype == b.dtype == np.float32
    np.testing.assert_array_equal(a, np.float32(np.log(1e-6)))
    np.testing.assert_array_equal(b, np.float32(np.log(1e-10)))


def test_empty_and_tiny_inputs():
    assert A.log_mel_400(np.zeros(0, np.float32), 44100).shape == (0, 64)
    assert A.log_mel_400(np.ones(100, np.float32), 44100).shape == (0, 64)
    np.testing.assert_array_equal(
        A.log_mel_512(np.zeros(0, np.float32), 44100), np.full((1, 128), np.log(1e-10), np.float32)
    )


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="1-D"):
        A.log_mel_512(np.zeros((100, 2), np.float32), 44100)
    y = noise(0.5, 16000)
    y[100] = np.nan
    for fn in (A.log_mel_400, A.log_mel_512):
        with pytest.raises(ValueError, match="NaN"):
            fn(y, 16000)
    with pytest.raises(ValueError, match="NaN"):
        A.silence(y, 16000, 7)


# ---------------------------------------------------------------- agreement with librosa


@pytest.mark.parametrize("sr", [44100, 48000])
def test_agrees_with_librosa_on_noise(sr):
    y = noise(6.0, sr, seed=sr)
    assert log_error(A.log_mel_400(y, sr), ref_mel_400(y, sr)) < 1e-3
    assert log_error(A.log_mel_512(y, sr), ref_mel_512(y, sr)) < 1e-3


def test_agrees_with_librosa_on_band_limited_audio():
    """Noise from an 8 kHz source: bands above 4 kHz sit ~1e-6 below the frame, beyond float32's reach."""
    y = noise(5.0, 8000, seed=8)
    assert log_error(A.log_mel_400(y, 8000), ref_mel_400(y, 8000)) < 1e-3
    # Full band, band-limited, full band again: 12 s each, so the float64 switch goes both ways.
    narrow = soxr.resample(noise(12.0, 8000, seed=9).astype(np.float64), 8000, 16000, "HQ")
    mixed = np.concatenate([noise(12.0, 16000, seed=1), narrow.astype(np.float32), noise(12.0, 16000, seed=2)])
    assert log_error(A.log_mel_400(mixed, 16000), ref_mel_400(mixed, 16000)) < 1e-3
    y44 = soxr.resample(y.astype(np.float64), 8000, 44100, "HQ").astype(np.float32)
    assert log_error(A.log_mel_400(y44, 44100), ref_mel_400(y44, 44100)) < 1e-3
    assert log_error(A.log_mel_512(y44, 44100), ref_mel_512(y44, 44100), above=1e-6) < 1e-3


@pytest.mark.parametrize("n", [1, 7, 100, 1000, 1023, 1024, 1025, 2048, 3000, 4096, 4097, 5000, 6145])
def test_log_mel_512_short_and_edge_lengths_agree_with_librosa(n):
    """Reflect padding of arrays shorter than n_fft/2, and the edge frames of the in-place path."""
    y = noise(n / 22050, 22050, seed=n)
    ours = A.log_mel_512(y, 22050)
    with pytest.warns(UserWarning) if n < 2048 else contextlib.nullcontext():
        ref = ref_mel_512(y, 22050)
    assert log_error(ours, ref, min_kept=0.5 if n >= 100 else 0.005) < 1e-3


@pytest.mark.parametrize("rel", [MFA_WAV, GENTLE_MP3])
def test_agrees_with_librosa_on_real_speech(shared_data, rel):
    y, sr = A.read_segment(_need(shared_data, rel), 0.0, 20.0)
    assert log_error(A.log_mel_400(y, sr), ref_mel_400(y, sr)) < 1e-3
    assert log_error(A.log_mel_512(y, sr), ref_mel_512(y, sr)) < 1e-3
    y44 = soxr.resample(y, sr, 44100, "HQ")
    y44 = 0.99 * y44 / np.abs(y44).max()  # as loud as it gets: float32 error grows with level
    assert log_error(A.log_mel_400(y44, 44100), ref_mel_400(y44, 44100)) < 1e-3
    assert log_error(A.log_mel_512(y44, 44100), ref_mel_512(y44, 44100)) < 1e-3


def test_resample_choice_is_passed_through():
    y = noise(1.0, 44100, seed=5)
    default = A.log_mel_400(y, 44100)
    np.testing.assert_array_equal(default, A.log_mel_400(y, 44100, resample="soxr_hq"))
    poly = A.log_mel_400(y, 44100, resample="polyphase")
    assert poly.shape == default.shape
    assert 0 < np.abs(poly - default).max() < 1.0
    if importlib.util.find_spec("resampy") is None:
        with pytest.raises(ImportError, match="resampy"):
            A.log_mel_400(y, 44100, resample="kaiser_best")


def test_released_interval_is_consistent_with_our_conventions(shared_data):
    """The released shapes imply one duration at 44.1 kHz; the value ranges match real speech."""
    h5py = pytest.importorskip("h5py")
    with h5py.File(_need(shared_data, PATS_H5), "r") as f:
        r400, r512 = f["audio/log_mel_400"][()], f["audio/log_mel_512"][()]
    assert r400.shape == (721, 64) and r512.shape == (624, 128)
    d = np.arange(7.0, 7.5, 1e-4)
    both = [x for x in d if A.n_frames_400(x) == 721 and A.n_frames_512(x, 44100) == 624]
    assert both and not [x for x in d if A.n_frames_400(x) == 721 and A.n_frames_512(x, 48000) == 624]
    assert r400.min() >= np.log(1e-6) - 1e-6 and r512.min() >= np.log(1e-10) - 1e-6
    y, sr = A.read_segment(_need(shared_data, MFA_WAV))
    y44 = soxr.resample(y, sr, 44100, "HQ")
    # Natural log of magnitude (400) and power (512): log10 or the other spectrum would miss by > 4.
    assert abs(np.median(A.log_mel_400(y44, 44100)) - np.median(r400)) < 2.5
    below_7k = librosa.mel_frequencies(130, fmin=0, fmax=22050)[2:] < 7000
    assert abs(np.median(A.log_mel_512(y44, 44100)[:, below_7k]) - np.median(r512[:, below_7k])) < 3.5


def test_feature_params_are_json_and_complete():
    p = A.feature_params()
    back = json.loads(json.dumps(p))
    assert back["log_mel_400"]["n_mels"] == 64 and back["log_mel_400"]["mel_norm"] is None
    assert back["log_mel_512"]["pad_mode"] == "reflect" and back["log_mel_512"]["zero_to"] == 1e-10
    assert back["silence"]["floor_dbfs"] == A.SILENCE_FLOOR_DBFS
    assert back["silence"]["range_db"] == A.SILENCE_RANGE_DB
    assert {"librosa", "scipy", "numpy", "soxr", "libsndfile"} <= set(back["versions"])
    json.dumps(A.LOG_MEL_400), json.dumps(A.LOG_MEL_512)


# ---------------------------------------------------------------- read_segment


@pytest.fixture(scope="module")
def test_signal() -> tuple[np.ndarray, int]:
    """3 s of 22.05 kHz stereo: different tones left and right plus noise, so offsets show."""
    sr = 22050
    t = np.arange(3 * sr) / sr
    rng = np.random.default_rng(11)
    left = 0.3 * np.sin(2 * np.pi * 440 * t) + 0.05 * rng.standard_normal(len(t))
    right = 0.2 * np.sin(2 * np.pi * 1250 * t * (1 + 0.1 * t)) + 0.05 * rng.standard_normal(len(t))
    return np.stack([left, right], axis=1).astype(np.float32), sr


@pytest.mark.parametrize("fmt", ["wav", "flac"])
def test_read_segment_equals_slice_of_full_decode(tmp_path, test_signal, fmt):
    data, sr = test_signal
    p = tmp_path / f"x.{fmt}"
    sf.write(p, data[:, 0], sr, subtype="PCM_16")
    full, _ = sf.read(p, dtype="float32")
    for start, dur in [(0.0, 1.0), (0.5, 0.7), (1.2345, 0.321), (2.0, 1.0)]:
        y, r = A.read_segment(p, start, dur)
        assert r == sr and y.dtype == np.float32 and len(y) == round(dur * sr)
        s0 = round(start * sr)
        np.testing.assert_array_equal(y, full[s0 : s0 + len(y)])
    y, _ = A.read_segment(p, 1.0)
    np.testing.assert_array_equal(y, full[sr:])


def test_read_segment_mp3_matches_full_decode(tmp_path):
    """Low-bitrate MP3: after a bare seek mpg123 decodes the first ~0.3 s wrong; the pre-roll fixes it."""
    sr = 16000
    t = np.arange(6 * sr) / sr
    y = (0.3 * np.sin(2 * np.pi * 440 * t) * np.sin(2 * np.pi * 0.7 * t)).astype(np.float32)
    p = tmp_path / "x.mp3"
    sf.write(p, y, sr, format="MP3")
    full, _ = sf.read(p, dtype="float32")
    for start in (0.0, 1.25, 2.5, 4.4):
        seg, r = A.read_segment(p, start, 1.0)
        s0 = round(start * sr)
        assert r == sr and len(seg) == sr
        np.testing.assert_allclose(seg, full[s0 : s0 + sr], atol=1e-4)


@pytest.mark.parametrize("fmt", ["wav", "flac"])
def test_read_segment_16_bit_pcm_equals_libsndfile_float_decode(tmp_path, test_signal, fmt):
    """16-bit PCM WAV is read as int16 and scaled by 2**-15, FLAC as float32 by libsndfile: either way the same
    float32 bits as libsndfile's own conversion, mono and stereo, the full range included."""
    data, sr = test_signal
    edges = np.array([[-1.0, 1.0], [1.0, -1.0], [-32767 / 32768, 1 / 32768]], np.float32)  # -32768, 32767, ...
    data = np.concatenate([edges, data])
    for channels in (data[:, 0], data):
        p = tmp_path / f"x{channels.ndim}.{fmt}"
        sf.write(p, channels, sr, subtype="PCM_16")
        full, _ = sf.read(p, dtype="float32", always_2d=True)
        assert full.min() == -1.0 and (full == 32767 / 32768).any()
        for start, dur in [(0.0, 1.0), (1.2345, 0.321)]:
            y, _ = A.read_segment(p, start, dur)
            s0 = round(start * sr)
            want = full[s0 : s0 + len(y)].mean(axis=1, dtype=np.float32)
            assert y.dtype == np.float32 and y.flags.c_contiguous
            np.testing.assert_array_equal(y.view(np.int32), want.view(np.int32))


def test_read_segment_averages_stereo(tmp_path, test_signal):
    data, sr = test_signal
    p = tmp_path / "stereo.wav"
    sf.write(p, data, sr, subtype="FLOAT")
    y, _ = A.read_segment(p, 0.5, 1.0)
    s0 = round(0.5 * sr)
    np.testing.assert_allclose(y, data[s0 : s0 + sr].mean(axis=1), rtol=0, atol=1e-7)
    assert y.ndim == 1


def test_read_segment_pads_within_tolerance(tmp_path, test_signal):
    data, sr = test_signal
    p = tmp_path / "x.flac"
    sf.write(p, data[:, 0], sr)
    y, _ = A.read_segment(p, 2.5, 0.58)  # the file ends 0.08 s early
    assert len(y) == round(0.58 * sr)
    assert np.all(y[round(0.5 * sr) :] == 0) and np.any(y[: round(0.5 * sr)] != 0)
    with pytest.raises(A.AudioError, match=r"ends at 3\.000 s.*3\.300 s"):
        A.read_segment(p, 2.5, 0.8)
    y, _ = A.read_segment(p, 2.5, 0.8, tolerance=0.5)
    assert len(y) == round(0.8 * sr)


def test_read_segment_errors_name_the_file(tmp_path, test_signal):
    data, sr = test_signal
    good = tmp_path / "good_clip.wav"
    sf.write(good, data[:, 0], sr)
    garbage = tmp_path / "garbage_bytes.wav"
    garbage.write_bytes(np.random.default_rng(0).bytes(5000))
    empty = tmp_path / "empty_file.wav"
    empty.write_bytes(b"")
    no_samples = tmp_path / "no_samples.wav"
    sf.write(no_samples, np.zeros(0, np.float32), sr)
    nan_float = tmp_path / "nan_float.wav"
    sf.write(nan_float, np.where(np.arange(sr) == 500, np.nan, 0.1).astype(np.float32), sr, subtype="FLOAT")
    cases = [
        (tmp_path / "missing_file.wav", {}, "not found"),
        (garbage, {}, "cannot decode"),
        (empty, {}, "empty"),
        (no_samples, {}, "no audio"),
        (nan_float, {}, "NaN"),
        (good, {"start": 60.0, "duration": 1.0}, "file ends at 3.000 s"),
        (good, {"start": 1.0, "duration": 30.0}, "segment ends at 31.000 s"),
        (good, {"start": -1.0}, "negative"),
    ]
    for path, kw, reason in cases:
        with pytest.raises(A.AudioError) as err:
            A.read_segment(path, **kw)
        assert path.name in str(err.value) and reason in str(err.value), str(err.value)
        assert isinstance(err.value, ValueError)


# ---------------------------------------------------------------- silence


def _bursty(sr: int, spans: list[tuple[float, float]], total: float, quiet: float) -> np.ndarray:
    """Speech-like noise (low-passed, 4 Hz syllable envelope, -27 to -19 dBFS) in `spans`, else `quiet`."""
    rng = np.random.default_rng(7)
    n = round(total * sr)
    t = np.arange(n) / sr
    speech = np.convolve(rng.standard_normal(n), np.hanning(9) / 2.2, mode="same")
    speech *= 0.15 * (0.7 + 0.3 * np.sin(2 * np.pi * 4 * t))
    y = quiet * rng.standard_normal(n)
    for a, b in spans:
        i, j = round(a * sr), round(b * sr)
        y[i:j] = speech[i:j]
    return y.astype(np.float32)


@pytest.mark.parametrize("sr,quiet", [(16000, 0.0), (44100, 1e-4)])
def test_silence_flags_follow_known_gaps(sr, quiet):
    spans = [(0.5, 1.7), (2.4, 2.8), (4.0, 5.9)]
    total, fps = 6.5, 15.0
    y = _bursty(sr, spans, total, quiet)
    n = round(total * fps) + 3  # three frames past the audio
    flags = A.silence(y, sr, n, fps)
    assert flags.dtype == np.uint8 and flags.shape == (n,)
    start, end = np.arange(n) / fps, (np.arange(n) + 1) / fps
    inside = np.zeros(n, bool)
    near_edge = np.zeros(n, bool)
    for a, b in spans:
        inside |= (start >= a) & (end <= b)
        near_edge |= (end > a - 1 / fps) & (start < a + 1 / fps) | (end > b - 1 / fps) & (start < b + 1 / fps)
    expected = (~inside).astype(np.uint8)
    assert np.array_equal(flags[~near_edge], expected[~near_edge])
    assert flags[-3:].tolist() == [1, 1, 1]
    assert np.array_equal(A.silence(0.1 * y, sr, n, fps), flags)  # -20 dB changes nothing


def test_silence_rule_thresholds():
    """Levels near the two thresholds, in whole 1/15 s frames of 16 kHz audio."""
    sr, fps = 16000, 15.0
    frame = sr / fps

    def tone(db):
        t = np.arange(round(frame * 3)) / sr
        return (np.sqrt(2) * 10 ** (db / 20) * np.sin(2 * np.pi * 500 * t)).astype(np.float32)

    # Loud reference -10 dBFS, then -45 (within 40 dB: voiced), -52 (more than 40 dB below: silence).
    y = np.concatenate([tone(-10), tone(-45), tone(-52)])
    assert A.silence(y, sr, 9, fps).tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1]
    # Alone, -52 dBFS is above the -55 floor, and -60 is below it.
    assert A.silence(tone(-52), sr, 3, fps).tolist() == [0, 0, 0]
    assert A.silence(tone(-60), sr, 3, fps).tolist() == [1, 1, 1]
    assert A.silence(np.zeros(sr, np.float32), sr, 15, fps).tolist() == [1] * 15
    assert A.silence(tone(-20), sr, 0, fps).shape == (0,)
    with pytest.raises(ValueError):
        A.silence(tone(-20), sr, 3, fps=200.0)


def test_silence_at_most_half_voiced_is_silence():
    """At 16 kHz and 15 fps each pose frame holds six whole 10 ms sub-frames, from its first sample."""
    sr = 16000
    y = np.zeros(5 * 1067 + 200, np.float32)
    tone = (0.3 * np.sin(2 * np.pi * 1000 * np.arange(len(y)) / sr)).astype(np.float32)
    starts = [round(t * sr / 15) for t in range(5)]
    for t, voiced in [(1, 3), (3, 4), (4, 6)]:
        y[starts[t] : starts[t] + 160 * voiced] = tone[starts[t] : starts[t] + 160 * voiced]
    assert A.silence(y, sr, 5).tolist() == [1, 1, 1, 0, 0]


def test_silence_on_real_speech(shared_data):
    """MFA's cold_corpus has pauses and speech; acoustic_corpus's noise floor is < 40 dB below its peak."""
    y, sr = A.read_segment(_need(shared_data, MFA_WAV2))
    flags = A.silence(y, sr, int(len(y) / sr * 15))
    assert 0.03 < flags.mean() < 0.5
    y, sr = A.read_segment(_need(shared_data, MFA_WAV))
    n = int(len(y) / sr * 15)
    gap = np.zeros(sr, np.float32)  # a second of digital silence inserted at 10 s
    y2 = np.concatenate([y[: 10 * sr], gap, y[10 * sr :]])
    flags = A.silence(y2, sr, n + 15)
    assert flags[151:165].tolist() == [1] * 14
    assert flags.mean() < 0.2


def test_features_equal_the_separate_functions() -> None:
    rng = np.random.default_rng(7)
    y = (rng.standard_normal(44100 * 2) * 0.1).astype(np.float32)
    got = A.features(y, 44100, 30)
    assert np.array_equal(got["audio/log_mel_400"], A.log_mel_400(y, 44100))
    assert np.array_equal(got["audio/log_mel_512"], A.log_mel_512(y, 44100))
    assert np.array_equal(got["audio/silence"], A.silence(y, 44100, 30))


def test_subframe_energy_is_the_cumulative_sum_difference_to_the_bit():
    """The compiled sub-frame energies equal np.cumsum's differences, chunk restarts and zero padding included."""
    rng = np.random.default_rng(3)
    for n, fps, cover in ((1, 15.0, 1.0), (1500, 15.0, 0.7), (2500, 30.0, 1.1), (700, 7.5, 0.0)):
        edges = np.round(np.arange(n + 1) * (A.SILENCE_SR / fps)).astype(np.int64)
        k = int((np.diff(edges) // A.SILENCE_SUBFRAME).max())
        y = rng.normal(0, 0.1, int(edges[-1] * cover)).astype(np.float32)
        want = np.zeros((n, k))
        for a in range(0, n, 1024):  # the reference: np.cumsum restarting at every 1024th start
            s = edges[a : min(a + 1024, n)]
            hi = s[-1] + A.SILENCE_SUBFRAME * k
            c = np.zeros(hi - s[0] + 1)
            seg = y[s[0] : hi]
            np.cumsum(np.square(seg, dtype=np.float64), out=c[1 : len(seg) + 1])
            c[len(seg) + 1 :] = c[len(seg)]
            at = (s - s[0])[:, None] + A.SILENCE_SUBFRAME * np.arange(k + 1)
            want[a : a + len(s)] = np.diff(c[at], axis=1) / A.SILENCE_SUBFRAME
        assert A._subframe_energy(y, edges[:-1], k).tobytes() == want.tobytes()
    flat = np.full(3200, 0.5, np.float32)
    assert np.array_equal(A._subframe_energy(flat, np.array([0, 1600]), 10), np.full((2, 10), 0.25))
