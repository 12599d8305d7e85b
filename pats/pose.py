"""Pose frames: gap filling, resampling by time, the PATS (T, 104) layout and shoulder normalisation."""

from __future__ import annotations

import numba
import numpy as np

from . import skeleton as sk

#: `pose/normalize` scales every frame so that the neck-to-right-shoulder length is this many pixels.
REF_LEN: float = 167.0
#: `resample` takes a target time within this many seconds of a source frame's time as that frame's time.
# 10 us: well above the round-off of start + k/15 against n/fps (an ulp: 1e-12 s even hours in), of the PATS
# tables' timestamps (up to 0.11 us off the 30 fps frame times) and of times cut to whole microseconds, yet 400
# times below the shortest frame period (1/240 s): two frames are never confused, and snapping moves x, y by at
# most 10 us x fps of a frame's motion (0.03 % at 30 fps).
TIME_TOLERANCE: float = 1e-5


def _forearm(j: int) -> tuple[int, int] | None:
    """The (elbow, wrist) a hand point moves with, or None for a body joint."""
    if j in sk.LEFT_HAND:
        return sk.LELBOW, sk.LWRIST
    if j in sk.RIGHT_HAND:
        return sk.RELBOW, sk.RWRIST
    return None


@numba.njit(cache=True, nogil=True)
def _fill_gaps(times: np.ndarray, values: np.ndarray, seen: np.ndarray) -> None:
    """In place: the entries of values (F,) not seen, linearly interpolated in time between the seen ones,
    the nearest seen value before the first and after the last. The arithmetic is np.interp's, term by term
    (its slope, then slope x (t - t0) + v0), so each value is the one np.interp gives."""
    last = -1
    for f in range(values.shape[0]):
        if not seen[f]:
            continue
        if last < 0:
            values[:f] = values[f]
        elif f > last + 1:
            slope = (values[f] - values[last]) / (times[f] - times[last])
            for g in range(last + 1, f):
                values[g] = slope * (times[g] - times[last]) + values[last]
        last = f
    if last >= 0:
        values[last + 1 :] = values[last]


@numba.njit(cache=True, nogil=True)
def _fill_hand(
    times: np.ndarray, out: np.ndarray, seen: np.ndarray, joints: np.ndarray, elbow: int, wrist: int
) -> None:
    """In place: a hand's points filled in the frame of its forearm (wrist origin; axes along and across
    elbow→wrist, in forearm lengths; image axes where the forearm has no length)."""
    n = out.shape[0]
    ox, oy, dx, dy = out[:, wrist, 0], out[:, wrist, 1], np.empty(n), np.empty(n)
    for f in range(n):
        dx[f] = out[f, wrist, 0] - out[f, elbow, 0]
        dy[f] = out[f, wrist, 1] - out[f, elbow, 1]
        if dx[f] == 0.0 and dy[f] == 0.0:
            dx[f], dy[f] = 0.0, 1.0
    scale = dx * dx + dy * dy
    a, b = np.empty(n), np.empty(n)
    for j in joints:
        if seen[:, j].all() or not seen[:, j].any():
            continue
        for f in range(n):
            rx, ry = out[f, j, 0] - ox[f], out[f, j, 1] - oy[f]
            a[f] = (rx * dx[f] + ry * dy[f]) / scale[f]
            b[f] = (rx * -dy[f] + ry * dx[f]) / scale[f]
        _fill_gaps(times, a, seen[:, j])
        _fill_gaps(times, b, seen[:, j])
        for f in range(n):
            if not seen[f, j]:
                out[f, j, 0] = ox[f] + a[f] * dx[f] + b[f] * -dy[f]
                out[f, j, 1] = oy[f] + a[f] * dy[f] + b[f] * dx[f]


_BODY = np.array([j for j in range(sk.N_JOINTS) if _forearm(j) is None])
_HANDS = ((np.array(sk.LEFT_HAND), sk.LELBOW, sk.LWRIST), (np.array(sk.RIGHT_HAND), sk.RELBOW, sk.RWRIST))


def fill_missing(times: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """Fill keypoints of confidence 0 by linear interpolation over time, their confidence kept at 0.

    `kp` is (F, 52, 3) at `times` (F,). Body joints are interpolated in image coordinates; hand points
    in the frame of their forearm (origin the wrist, axes along and across elbow→wrist, in forearm
    lengths; body joints are filled first), so a hand missed for a while moves and turns with the arm.
    Before the first and after the last detection a joint holds its nearest detected value; a joint
    never detected takes its parent's filled position.
    """
    out = kp.astype(np.float64, copy=True)
    times = np.ascontiguousarray(times, np.float64)
    seen = out[:, :, 2] > 0
    for j in _BODY:  # body joints first: the hands' forearm frames are made of filled wrists and elbows
        for c in (0, 1):
            _fill_gaps(times, out[:, j, c], seen[:, j])
    for joints, elbow, wrist in _HANDS:
        _fill_hand(times, out, seen, joints, elbow, wrist)
    out[:, :, 2][~seen] = 0.0
    for j in np.flatnonzero(~seen.any(axis=0)):  # parents precede children in the PATS order: one pass
        parent = sk.PARENTS[j]
        out[:, j, :2] = out[:, parent, :2] if parent >= 0 else 0.0
    return out


def resample(times: np.ndarray, kp: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Resample filled keypoints (F, 52, 3) from `times` to `target` times by linear interpolation.

    A target within `TIME_TOLERANCE` of a source time is taken at that time exactly: it gets that frame's
    values and its neighbours carry no weight. A resampled confidence is the interpolated confidence, or 0
    where a bracketing source frame with weight > 0 has confidence 0 (a value made up by filling stays
    marked as such). Targets outside the source times hold the edge frame, with confidence 0 unless within
    half a source frame of it.
    """
    f = len(times)
    if f == 1:
        out = np.repeat(kp[:1], len(target), axis=0)
        return out
    near = np.clip(np.searchsorted(times, target), 1, f - 1)
    near = np.where(target - times[near - 1] < times[near] - target, near - 1, near)
    target = np.where(np.abs(target - times[near]) <= TIME_TOLERANCE, times[near], target)
    hi = np.clip(np.searchsorted(times, target, side="right"), 1, f - 1)
    lo = hi - 1
    w = ((target - times[lo]) / (times[hi] - times[lo]))[:, None]
    inside = (w >= 0) & (w <= 1)
    w = np.clip(w, 0.0, 1.0)
    out = kp[lo] * (1 - w[:, :, None]) + kp[hi] * w[:, :, None]
    conf_lo, conf_hi = kp[lo, :, 2], kp[hi, :, 2]
    # A bracket frame only counts when it carries weight: an exact hit on a frame ignores its neighbour.
    zero = ((conf_lo <= 0) & (w < 1)) | ((conf_hi <= 0) & (w > 0))
    out[:, :, 2] = np.where(zero, 0.0, out[:, :, 2])
    step = np.median(np.diff(times))
    outside = ~inside[:, 0] & (np.minimum(np.abs(target - times[0]), np.abs(target - times[-1])) > step / 2)
    out[outside, :, 2] = 0.0
    return out


def to_pats(kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 52, 3) absolute keypoints to `pose/data` and `pose/confidence`, each (T, 104) float32.

    `pose/data` is the x block then the y block; the neck keeps its absolute position, every other
    joint is relative to the neck. `pose/confidence` holds the 52 confidences twice (x half, y half).
    """
    xy = kp[:, :, :2].astype(np.float64)
    rel = xy - xy[:, sk.NECK : sk.NECK + 1]
    rel[:, sk.NECK] = xy[:, sk.NECK]
    data = np.concatenate([rel[:, :, 0], rel[:, :, 1]], axis=1)
    conf = np.concatenate([kp[:, :, 2], kp[:, :, 2]], axis=1)
    return data.astype(np.float32), conf.astype(np.float32)


def from_pats(data: np.ndarray) -> np.ndarray:
    """`pose/data` (T, 104) back to absolute pixel positions (T, 52, 2)."""
    xy = np.stack([data[:, : sk.N_JOINTS], data[:, sk.N_JOINTS :]], axis=-1).astype(np.float64)
    neck = xy[:, sk.NECK : sk.NECK + 1].copy()
    xy += neck
    xy[:, sk.NECK] = neck[:, 0]
    return xy


def normalize(data: np.ndarray, ref_len: float = REF_LEN) -> np.ndarray:
    """`pose/normalize`: every frame of `pose/data` scaled so that neck-to-right-shoulder is `ref_len`, neck unchanged.

    A frame whose right shoulder sits exactly on the neck cannot be scaled and is left unscaled.
    """
    d = data.astype(np.float64)
    length = np.hypot(d[:, sk.RSHOULDER], d[:, sk.N_JOINTS + sk.RSHOULDER])
    ratio = np.divide(ref_len, length, out=np.ones_like(length), where=length > 0)
    out = d * ratio[:, None]
    neck = [sk.NECK, sk.N_JOINTS + sk.NECK]
    out[:, neck] = d[:, neck]
    return out.astype(data.dtype)
