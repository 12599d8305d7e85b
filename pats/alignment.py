"""Alignment of the modalities on one time axis: pose frame times, source frames, word frames and tokens."""

from __future__ import annotations

import math

import numpy as np

#: The rate of `pose/*`, `audio/silence` and `text/*`: PATS's 15 frames a second.
FPS: float = 15.0
#: The audio features' frame geometry, the one definition (DATASET.md, audio; pats.audio.LOG_MEL_400/512):
#: log_mel_400 takes a 512-sample frame every 160 samples of 16 kHz audio, uncentred, so frame i is centred at
#: (160 i + 256) / 16000 s (100 frames a second); log_mel_512 takes a centred 2048-sample frame every 512
#: samples of the native rate sr, frame i at 512 i / sr s.
SR_400 = 16000
N_FFT_400 = 512
WIN_400 = 400
HOP_400 = 160
RATE_400 = SR_400 / HOP_400
N_FFT_512 = 2048
HOP_512 = 512
# Guards float round-off in t * fps (e.g. 0.2 * 15 = 3.0000000000000004, 7/15 * 15 = 6.999999999999999).
_EPS = 1e-6


def n_pose_frames(duration: float, fps: float = FPS) -> int:
    """Number of pose frames of an interval: the frames at times k/fps that lie in [0, duration)."""
    return max(0, math.ceil(duration * fps - _EPS))


def pose_times(start: float, n: int, fps: float = FPS) -> np.ndarray:
    """Times in seconds of n pose frames starting at `start`."""
    return start + np.arange(n, dtype=np.float64) / fps


def source_frame_range(start: float, end: float, fps: float) -> tuple[int, int]:
    """Source frame numbers [first, last] needed to interpolate [start, end): one frame of margin each side."""
    first = max(0, math.floor(start * fps + _EPS) - 1)
    last = math.ceil(end * fps - _EPS) + 1
    return first, last


def source_frames_inside(start: float, end: float, fps: float) -> tuple[int, int]:
    """Source frame numbers [first, stop) whose times n / fps lie in [start, end)."""
    return math.ceil(start * fps - _EPS), math.ceil(end * fps - _EPS)


def frame_of(t: np.ndarray | float, fps: float = FPS) -> np.ndarray:
    """Index of the frame at or before time t (seconds from the interval start): floor(t * fps)."""
    return np.floor(np.asarray(t, dtype=np.float64) * fps + _EPS).astype(np.int64)


def word_frames(start: np.ndarray, n_frames: int, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
    """PATS `text/meta` frames: words tile [0, T) contiguously.

    `start` holds the word start times in seconds from the interval start, sorted. The first word starts
    at frame 0, word i > 0 at min(floor(start_i * fps), T), and each word ends where the next begins;
    the last ends at T. Zero-length words are possible, as in PATS.
    """
    n = len(start)
    if n == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    s = np.clip(frame_of(start, fps), 0, n_frames)
    s[0] = 0
    s = np.maximum.accumulate(s)
    e = np.append(s[1:], n_frames)
    return s.astype(np.int32), e.astype(np.int32)


def frame_tokens(ids: np.ndarray, start_frame: np.ndarray, end_frame: np.ndarray, n_frames: int) -> np.ndarray:
    """`text/tokens`: each word's vocabulary id repeated over its frames, 0 where there is no word."""
    out = np.zeros(n_frames, dtype=np.int32)
    if len(ids):
        out[start_frame[0] :] = np.repeat(ids, end_frame - start_frame)
    return out


def frame_times_400(n: int) -> np.ndarray:
    """Centre time in seconds of each of `n` log_mel_400 frames, relative to the segment start (16 kHz, hop 160)."""
    return (float(HOP_400) * np.arange(n) + N_FFT_400 / 2) / float(SR_400)


def frame_times_512(n: int, sr: int) -> np.ndarray:
    """Centre time in seconds of each of `n` log_mel_512 frames at `sr` Hz, relative to the segment start."""
    return float(HOP_512) * np.arange(n) / sr
