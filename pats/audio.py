"""Audio decoding and the PATS audio features: log_mel_400, log_mel_512 and the silence flags."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
from collections.abc import Iterator
from functools import lru_cache
from pathlib import Path
from typing import Literal

import librosa
import librosa.filters  # eager: librosa's lazy loader would import these (about 1 s) in every worker
import librosa.util
import numba
import numpy as np
import scipy
import scipy.fft
import scipy.sparse
import soundfile as sf
import soxr
from numpy.lib.stride_tricks import sliding_window_view

from .alignment import HOP_400, HOP_512, N_FFT_400, N_FFT_512, SR_400, WIN_400, frame_times_400, frame_times_512  # noqa: F401  (interface)


class AudioError(ValueError):
    """Audio that cannot be used; the message names the file and the problem."""


#: Seconds decoded and discarded before an MP3 segment: after a seek, mpg123 lacks the bit
#: reservoir of earlier frames, and at low bitrates the first ~0.3 s it decodes are wrong.
MP3_PREROLL = 1.0

LOG_MEL_400: dict = {
    "sr": SR_400,
    "resample": "soxr_hq",
    "length": "round(len(y) * 16000 / sr) samples after resampling (cut or zero-padded)",
    "n_fft": N_FFT_400,
    "hop_length": HOP_400,
    "win_length": WIN_400,
    "window": "hann, periodic, zero-padded centrally to n_fft",
    "center": False,
    "spectrum": "magnitude",
    "n_mels": 64,
    "fmin": 125.0,
    "fmax": 7500.0,
    "mel_scale": "slaney",
    "mel_norm": None,
    "zero_to": 1e-6,
    "log": "natural",
    "frames": "1 + (N16 - 512) // 160, 0 when N16 < 512",
    "frame_centre_s": "(160 * i + 256) / 16000",
}
LOG_MEL_512: dict = {
    "sr": "native",
    "n_fft": N_FFT_512,
    "hop_length": HOP_512,
    "win_length": N_FFT_512,
    "window": "hann, periodic",
    "center": True,
    "pad_mode": "reflect",
    "spectrum": "power",
    "n_mels": 128,
    "fmin": 0.0,
    "fmax": "sr / 2",
    "mel_scale": "slaney",
    "mel_norm": "slaney",
    "zero_to": 1e-10,
    "log": "natural",
    "frames": "1 + N // 512",
    "frame_centre_s": "512 * i / sr",
}

#: Silence rule, an energy rule rather than a VAD: silence() takes audio at any rate and resamples
#: it to 16 kHz as log_mel_400 does; 10 ms sub-frames; a sub-frame is voiced when its RMS level
#: exceeds both SILENCE_FLOOR_DBFS and (the loudest sub-frame of the segment - SILENCE_RANGE_DB).
SILENCE_SR = 16000
SILENCE_SUBFRAME = 160
SILENCE_FLOOR_DBFS = -55.0
SILENCE_RANGE_DB = 40.0
SILENCE_RULE: dict = {
    "sr": SILENCE_SR,
    "resample": "the 16 kHz signal of log_mel_400 (same resampler; soxr_hq by default)",
    "subframe_samples": SILENCE_SUBFRAME,
    "subframe_grid": "from the first sample of each pose frame; a trailing partial sub-frame is dropped",
    "pose_frame": "16 kHz samples [round(t * 16000 / fps), round((t + 1) * 16000 / fps))",
    "level": "RMS in dBFS, 20 * log10(sqrt(mean(x ** 2))), full scale = 1.0",
    "floor_dbfs": SILENCE_FLOOR_DBFS,
    "range_db": SILENCE_RANGE_DB,
    "voiced": "level > floor_dbfs and level > (loudest sub-frame of the segment - range_db)",
    "past_end": "the audio is zero-padded to cover all n_frames, so frames past it are silence",
    "flag": "1 (silence) when at most half of the frame's whole sub-frames are voiced",
    "dtype": "uint8",
}

_CHUNK_400 = 1024
_CHUNK_512 = 256
_PCM16_SCALE = np.float32(2.0**-15)


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence file descriptor 2: mpg123 prints harmless "part2_3_length" notes there after a seek."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_segment(
    path: str | os.PathLike, start: float = 0.0, duration: float | None = None, tolerance: float = 0.1
) -> tuple[np.ndarray, int]:
    """Decode [start, start+duration) seconds of an audio file (wav, flac, mp3, any sample rate) as mono float32 at its native rate."""
    path = Path(path)
    if start < 0 or (duration is not None and duration < 0):
        raise AudioError(f"{path}: negative start ({start}) or duration ({duration})")
    if not path.exists():
        raise AudioError(f"{path}: file not found")
    if not path.is_file():
        raise AudioError(f"{path}: not a regular file")
    if path.stat().st_size == 0:
        raise AudioError(f"{path}: file is empty (0 bytes)")
    try:
        with sf.SoundFile(path) as f:
            sr, total = f.samplerate, f.frames
            if total <= 0:
                raise AudioError(f"{path}: file has no audio samples")
            s0 = round(start * sr)
            if s0 >= total:
                raise AudioError(f"{path}: segment starts at {start:.3f} s but the file ends at {total / sr:.3f} s")
            n = total - s0 if duration is None else round(duration * sr)
            pre = min(s0, round(MP3_PREROLL * sr)) if f.format == "MP3" else 0
            # Uncompressed 16-bit PCM is read as int16 and scaled here: libsndfile's own float conversion takes
            # three times as long, and int16 x 2**-15 is exact in float32, the value libsndfile gives. (FLAC
            # decodes no faster as int16, and the scaling would be one more pass.)
            pcm16 = f.subtype == "PCM_16" and f.format != "FLAC"
            with _quiet_stderr() if f.format == "MP3" else contextlib.nullcontext():
                f.seek(s0 - pre)
                data = f.read(pre + min(n, total - s0), dtype="int16" if pcm16 else "float32", always_2d=True)[pre:]
            if f.subtype in ("FLOAT", "DOUBLE") and not np.isfinite(data).all():
                raise AudioError(f"{path}: the segment contains NaN or infinite samples")
    except AudioError:
        raise
    except (sf.LibsndfileError, RuntimeError, OSError) as e:
        raise AudioError(f"{path}: cannot decode audio, not a supported format or corrupt (libsndfile: {e})") from e
    if data.shape[1] == 1:
        y = np.multiply(data[:, 0], _PCM16_SCALE, dtype=np.float32) if pcm16 else data[:, 0].copy()
    else:
        if pcm16:
            data = np.multiply(data, _PCM16_SCALE, dtype=np.float32)
        y = data.mean(axis=1, dtype=np.float32)
    if len(y) < n:
        missing = n - len(y)
        if missing > tolerance * sr:
            raise AudioError(
                f"{path}: file ends at {(s0 + len(y)) / sr:.3f} s but the segment ends at "
                f"{(s0 + n) / sr:.3f} s ({missing / sr:.3f} s short, tolerance {tolerance} s)"
            )
        y = np.concatenate([y, np.zeros(missing, np.float32)])
    return y, sr


def _as_mono(y: np.ndarray, sr: int) -> np.ndarray:
    y = np.asarray(y, dtype=np.float32)
    if y.ndim != 1:
        raise ValueError(f"expected mono audio as a 1-D array, got shape {y.shape}")
    if not sr > 0:
        raise ValueError(f"sample rate must be positive, got {sr}")
    return y


def _finite(x: np.ndarray) -> np.ndarray:
    # Checking the (small) output is cheaper than the input; NaN or inf samples always reach it.
    if not np.isfinite(x).all():
        raise ValueError("audio contains NaN or infinite samples")
    return x


_LIBROSA_RESAMPLERS_BUILTIN = ("fft", "scipy", "polyphase")
_LIBROSA_RESAMPLERS_SAMPLERATE = ("linear", "zero_order_hold", "sinc_best", "sinc_medium", "sinc_fastest")


def _to_16k(y: np.ndarray, sr: int, resample: str) -> np.ndarray:
    """Resample to 16 kHz, then cut or zero-pad to exactly round(len(y) * 16000 / sr) samples."""
    y = _as_mono(y, sr)
    n16 = round(len(y) * SR_400 / sr)
    if sr == SR_400 or len(y) == 0:
        y16 = y
    elif resample.startswith("soxr"):
        y16 = soxr.resample(y, sr, SR_400, quality=resample)
    else:
        if resample not in _LIBROSA_RESAMPLERS_BUILTIN:
            package = "samplerate" if resample in _LIBROSA_RESAMPLERS_SAMPLERATE else "resampy"
            if importlib.util.find_spec(package) is None:
                raise ImportError(
                    f"resample={resample!r} needs the {package!r} package, which is not installed "
                    f"(pip install {package}); the default 'soxr_hq' needs nothing extra"
                )
        y16 = librosa.resample(y, orig_sr=sr, target_sr=SR_400, res_type=resample)
    y16 = np.asarray(y16, dtype=np.float32)
    if len(y16) >= n16:
        return y16[:n16]
    return np.concatenate([y16, np.zeros(n16 - len(y16), np.float32)])


@lru_cache(maxsize=16)
def _window(n: int, dtype: type = np.float32) -> np.ndarray:
    return librosa.filters.get_window("hann", n, fftbins=True).astype(dtype)


@lru_cache(maxsize=32)
def _mel(
    sr: int,
    n_fft: int,
    n_mels: int,
    fmin: float,
    fmax: float,
    norm: Literal["slaney"] | float | None,
    dtype: type = np.float32,
) -> scipy.sparse.csr_matrix:
    m = librosa.filters.mel(
        sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax, htk=False, norm=norm, dtype=np.float64
    )
    return scipy.sparse.csr_matrix(m.astype(dtype))


def _mel_400(dtype: type = np.float32) -> scipy.sparse.csr_matrix:
    return _mel(SR_400, N_FFT_400, 64, 125.0, 7500.0, None, dtype)


@lru_cache(maxsize=1)
def _band_weight_400() -> np.ndarray:
    return np.asarray(_mel_400().sum(axis=1), dtype=np.float32).ravel()


def n_frames_400(duration: float) -> int:
    """Number of log_mel_400 frames for `duration` seconds; pass len(y) / sr to match an array exactly."""
    return _n_frames_400_16k(round(duration * SR_400))


def _n_frames_400_16k(n16: int) -> int:
    return 0 if n16 < N_FFT_400 else 1 + (n16 - N_FFT_400) // HOP_400


def n_frames_512(duration: float, sr: int) -> int:
    """Number of log_mel_512 frames for a segment of `duration` seconds at `sr` Hz."""
    return 1 + round(duration * sr) // HOP_512


#: A log_mel_400 frame is recomputed in float64 when some band's value is below this fraction of
#: (band weight x frame RMS spectrum); there float32 FFT rounding (about 1e-7 of the frame's RMS per
#: bin) would exceed ~6e-5 in log units. Happens on band-limited audio, e.g. an 8 kHz source.
_F32_RESOLUTION_400 = 2e-3


def log_mel_400(y: np.ndarray, sr: int, resample: str = "soxr_hq") -> np.ndarray:
    """PATS `audio/log_mel_400`: (frames, 64) float32."""
    return _log_mel_400_16k(_to_16k(y, sr, resample))


def _log_mel_400_16k(y16: np.ndarray) -> np.ndarray:
    n = _n_frames_400_16k(len(y16))
    out = np.empty((n, 64), np.float32)
    if n == 0:
        return out
    resolution = _F32_RESOLUTION_400 * _band_weight_400()
    # The 400-sample window sits centrally in each 512-sample frame, at offset 56.
    frames = sliding_window_view(y16[(N_FFT_400 - WIN_400) // 2 :], WIN_400)[::HOP_400][:n]
    dtype = np.float32
    for a in range(0, n, _CHUNK_400):
        xw = frames[a : a + _CHUNK_400] * _window(WIN_400, dtype)
        m = (_mel_400(dtype) @ np.abs(scipy.fft.rfft(xw, n=N_FFT_400, axis=-1, workers=1)).T).T
        # By Parseval, the frame's L2 norm is the RMS of its 512-point spectrum.
        rms = np.sqrt(np.einsum("ij,ij->i", xw, xw))
        unresolved = (m < rms[:, None] * resolution).any(axis=1)
        redo = np.flatnonzero(unresolved) if dtype == np.float32 else np.empty(0, np.intp)
        if len(redo):
            xw64 = frames[a + redo].astype(np.float64) * _window(WIN_400, np.float64)
            spec64 = np.abs(scipy.fft.rfft(xw64, n=N_FFT_400, axis=-1, workers=1))
            m[redo] = (_mel_400(np.float64) @ spec64.T).T
        out[a : a + len(m)] = m
        # Band-limited audio needs float64 nearly everywhere: skip the float32 pass while it does.
        dtype = np.float64 if unresolved.mean() > 0.5 else np.float32
    out[out == 0] = 1e-6
    return _finite(np.log(out, out=out))


def _frames_512(y: np.ndarray, n: int) -> list[tuple[int, np.ndarray]]:
    """The n centred 2048-sample frames of y (reflect padding), as (first frame index, frames view) pieces."""
    # written out for N_FFT_512 = 2048 and HOP_512 = 512: 1024 is half a frame and two hops, 4096 two frames
    if len(y) <= 4096:
        # numpy's reflect padding also handles arrays shorter than the pad, as librosa 0.7 relied on.
        ypad = np.pad(y, 1024, mode="reflect") if len(y) else np.zeros(2048, y.dtype)
        return [(0, sliding_window_view(ypad, 2048)[::512][:n])]
    # Pad only the edges: frames 2..last_inner lie wholly inside y and are viewed in place.
    last_inner = (len(y) - 1024) // 512
    head = np.pad(y[:4096], (1024, 0), mode="reflect")
    tail = np.pad(y[-4096:], (0, 1024), mode="reflect")
    tail_starts = 512 * np.arange(last_inner + 1, n) - 1024 - (len(y) - 4096)
    return [
        (0, sliding_window_view(head, 2048)[:1024:512]),
        (2, sliding_window_view(y, 2048)[::512][: last_inner - 1]),
        (last_inner + 1, sliding_window_view(tail, 2048)[tail_starts]),
    ]


def log_mel_512(y: np.ndarray, sr: int) -> np.ndarray:
    """PATS `audio/log_mel_512`: (frames, 128) float32 at the native rate."""
    y = _as_mono(y, sr)
    n = 1 + len(y) // HOP_512
    out = np.empty((n, 128), np.float32)
    win = _window(2048)
    mel = _mel(int(sr), 2048, 128, 0.0, sr / 2.0, "slaney")
    xw = np.empty((_CHUNK_512, 2048), np.float32)
    power = np.empty((_CHUNK_512, 1025), np.float32)
    im2 = np.empty((_CHUNK_512, 1025), np.float32)
    for first, frames in _frames_512(y, n):
        for a in range(0, len(frames), _CHUNK_512):
            k = min(_CHUNK_512, len(frames) - a)
            np.multiply(frames[a : a + k], win, out=xw[:k])
            spec = scipy.fft.rfft(xw[:k], axis=-1, workers=1)
            np.square(spec.real, out=power[:k])
            power[:k] += np.square(spec.imag, out=im2[:k])
            out[first + a : first + a + k] = (mel @ power[:k].T).T
    out[out == 0] = 1e-10
    return _finite(np.log(out, out=out))


@numba.njit(cache=True, nogil=True)
def _subframe_energy(y16: np.ndarray, starts: np.ndarray, k: int) -> np.ndarray:
    """Mean square of the k consecutive 160-sample sub-frames from each start; zeros past the end.

    Differences of a running sum of squares (float64, added in sample order like np.cumsum) that restarts
    at every 1024th start: compiled, one pass over the samples instead of four array passes.
    """
    n = len(starts)
    e = np.zeros((n, k))
    for a in range(0, n, 1024):
        b = min(a + 1024, n)
        lo, hi = starts[a], starts[b - 1] + SILENCE_SUBFRAME * k
        c = np.empty(hi - lo + 1)
        c[0] = total = 0.0
        for i in range(hi - lo):
            if lo + i < len(y16):
                x = np.float64(y16[lo + i])
                total += x * x
            c[i + 1] = total
        for f in range(a, b):
            at = starts[f] - lo
            for j in range(k):
                e[f, j] = (c[at + SILENCE_SUBFRAME * (j + 1)] - c[at + SILENCE_SUBFRAME * j]) / SILENCE_SUBFRAME
    return e


def silence(y: np.ndarray, sr: int, n_frames: int, fps: float = 15.0) -> np.ndarray:
    """`audio/silence`: one flag per pose frame, 1 = silence, uint8."""
    if not 0 < fps <= SILENCE_SR / SILENCE_SUBFRAME:
        raise ValueError(f"fps must be in (0, {SILENCE_SR // SILENCE_SUBFRAME}], got {fps}")
    return _silence_16k(_to_16k(y, sr, "soxr_hq"), n_frames, fps)


def _silence_16k(y16: np.ndarray, n_frames: int, fps: float) -> np.ndarray:
    if n_frames <= 0:
        return np.zeros(0, np.uint8)
    edges = np.round(np.arange(n_frames + 1) * (SILENCE_SR / fps)).astype(np.int64)
    whole = np.diff(edges) // SILENCE_SUBFRAME
    k = int(whole.max())
    e = _finite(_subframe_energy(y16, edges[:-1], k))
    e[np.arange(k) >= whole[:, None]] = 0.0
    floor = 10.0 ** (SILENCE_FLOOR_DBFS / 10.0)
    voiced = (e > floor) & (e > e.max() * 10.0 ** (-SILENCE_RANGE_DB / 10.0))
    return (2 * voiced.sum(axis=1) <= whole).astype(np.uint8)


def features(y: np.ndarray, sr: int, n_frames: int, fps: float = 15.0, resample: str = "soxr_hq") -> dict:
    """All three PATS audio arrays of a segment, resampling to 16 kHz once for log_mel_400 and silence."""
    y16 = _to_16k(y, sr, resample)
    return {
        "audio/log_mel_400": _log_mel_400_16k(y16),
        "audio/log_mel_512": log_mel_512(y, sr),
        "audio/silence": _silence_16k(y16, n_frames, fps),
    }


def feature_params() -> dict:
    """Everything that changes the feature values: both mel definitions, the silence rule, versions."""
    return {
        "log_mel_400": dict(LOG_MEL_400),
        "log_mel_512": dict(LOG_MEL_512),
        "silence": dict(SILENCE_RULE),
        "implementation": {
            "code": "pats.audio",
            "arithmetic": "float32 scipy.fft and sparse mel; log_mel_400 frames that float32 cannot "
            "resolve are recomputed in float64",
            "mp3_preroll_s": MP3_PREROLL,
        },
        "versions": {
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "librosa": librosa.__version__,  # type: ignore[attr-defined]  # set at runtime; its __init__.pyi omits it
            "soxr": soxr.__version__,
            "libsoxr": getattr(soxr, "__libsoxr_version__", None),
            "soundfile": sf.__version__,
            "libsndfile": sf.__libsndfile_version__,
        },
    }
