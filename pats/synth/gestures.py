"""Gestures driven by the audio: strokes at loudness peaks, then the clean 52-joint pose in pixels.

Body model, in shoulder units (1 = neck-to-shoulder length) and body coordinates X (image right when
frontal), Y (down), Z (towards the camera), projected orthographically after a yaw of the whole body:
x = X cos(yaw) + Z sin(yaw). Wrist targets are the speaker's hold/rest position plus one displacement
per stroke; elbows come from two-link IK in 3-D; hands are a 21-point template laid along the projected
forearm, with finger curl, spread and roll.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from .. import skeleton as sk
from .speech import ENVELOPE_RATE, SpeechPlan, spectral_brightness
from .styles import Style

UPPER_ARM = 1.42
FOREARM = 1.25
HAND_LENGTH = 1.2
HEAD_DROP = 0.95

#: BODY_25 keypoints outside the PATS skeleton (the 10 PATS body joints come from `skeleton.OPENPOSE_BODY`).
BODY25_EXTRA: dict[str, int] = {
    "MidHip": 8,
    "RHip": 9,
    "RKnee": 10,
    "RAnkle": 11,
    "LHip": 12,
    "LKnee": 13,
    "LAnkle": 14,
    "REar": 17,
    "LEar": 18,
    "LBigToe": 19,
    "LSmallToe": 20,
    "LHeel": 21,
    "RBigToe": 22,
    "RSmallToe": 23,
    "RHeel": 24,
}
BODY25_SIZE = 25


@dataclass(frozen=True)
class Shape:
    """A gesture shape: wrist wind-up point, stroke end point and path bulge (arm-local out/down/fwd), and hand."""

    wind: tuple[float, float, float]
    apex: tuple[float, float, float]
    bulge: tuple[float, float, float] = (0.0, 0.0, 0.0)
    curl: tuple[float, float, float, float, float] = (0.3, 0.4, 0.5, 0.55, 0.6)
    roll: float = 0.5
    spread: float = 0.0


#: The gesture shapes a repertoire draws from; displacements in shoulder units, arm-local (out, down, fwd).
SHAPES: dict[str, Shape] = {
    "beat": Shape((0.0, -0.5, 0.0), (0.05, 0.45, 0.08), curl=(0.3, 0.5, 0.6, 0.65, 0.7), roll=0.3),
    "sweep": Shape((-0.65, -0.08, 0.0), (0.9, -0.18, -0.15), curl=(0.1, 0.15, 0.2, 0.25, 0.3), roll=1.2),
    "circle": Shape(
        (0.38, -0.38, 0.0), (-0.33, 0.38, 0.0), bulge=(0.38, 0.36, 0.15), curl=(0.3, 0.35, 0.4, 0.45, 0.5), roll=0.8
    ),
    "point": Shape((-0.15, 0.3, -0.3), (0.38, -0.75, 0.5), curl=(0.8, 0.0, 0.95, 0.95, 0.95), roll=0.2),
    "open_palm": Shape((-0.3, 0.38, -0.15), (0.68, -0.45, 0.3), curl=(0.0, 0.0, 0.0, 0.0, 0.0), roll=1.45, spread=1.0),
    "chop": Shape((-0.08, -0.68, 0.15), (0.12, 0.52, 0.15), curl=(0.1, 0.05, 0.05, 0.05, 0.05), roll=0.0),
    "raise": Shape((0.08, 0.22, 0.0), (0.18, -1.1, 0.15), curl=(0.2, 0.1, 0.1, 0.15, 0.2), roll=1.0),
}

# Wrist rest positions relative to the shoulder, arm-local (out, down, fwd).
_REST_POSITIONS = {
    "desk": (-0.2, 1.65, 1.15),
    "lap": (-0.35, 1.9, 0.9),
    "hanging": (0.12, 2.45, 0.3),
    "clasped": (-0.78, 2.05, 0.75),
}


@dataclass
class Strokes:
    """The strokes of one video: times in video seconds."""

    time: np.ndarray  # time of peak wrist speed (= peak_time + lag)
    peak_time: np.ndarray  # the loudness peak that triggered it
    shape: np.ndarray  # index into the style's repertoire
    amplitude: np.ndarray  # relative size, follows the peak's loudness
    half_width: np.ndarray  # half-width of the stroke's time window, s
    audio: np.ndarray  # bool: caused by the audio at its time (False: the independent share of `coupling`)


_STROKE_FIELDS = ("time", "peak_time", "shape", "amplitude", "half_width", "audio")


@dataclass
class GestureTrack:
    """Clean (noise-free) motion of one video at the source frame rate, image pixels."""

    strokes: Strokes
    pose: np.ndarray  # (N, 52, 2) PATS joints
    body25: np.ndarray  # (N, 25, 2) BODY_25, PATS joints included
    body25_visible: np.ndarray  # (N, 25) bool: detectable at all (in frame, not hidden)
    face: np.ndarray  # (N, 70, 2)
    wrist_speed: np.ndarray  # (N, 2) right, left; shoulder lengths per second
    shoulder_px: float
    neck_offset: tuple[float, float]
    activity: np.ndarray  # (N,) gesture-space engagement in [0, 1]
    oracle: np.ndarray  # (N, 52, 2) the pose the audio determines (see render_gestures)


def _minjerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


#: Default duration of the stroke phase proper (the fast part), s; preparation and retraction fill the rest.
STROKE_PHASE_S = 0.2


def _phases(half_width: float, stroke_s: float = STROKE_PHASE_S) -> tuple[float, float, float]:
    """Normalised times (stroke start = -end, stroke end, retraction start) for a window of this half-width."""
    s = min(0.5 * stroke_s / half_width, 0.55)
    return s, s, min(s + 0.12, 0.6)


def shape_displacement(
    shape: Shape, u: np.ndarray, half_width: float = 0.3, stroke_s: float = STROKE_PHASE_S
) -> np.ndarray:
    """Arm-local wrist displacement (len(u), 3) of a stroke at normalised time u in [-1, 1]; fastest at u=0.

    Preparation (rest of the window before the stroke) winds up to `wind`; the stroke phase
    (`stroke_s` long, centred on u=0) moves to `apex`; a short hold; the retraction returns.
    """
    p1, p2, bulge = np.array(shape.wind), np.array(shape.apex), np.array(shape.bulge)
    s0, s1, r0 = _phases(half_width, stroke_s)
    u = np.asarray(u, dtype=np.float64)[:, None]
    prep = p1 * _minjerk((u + 1.0) / (1.0 - s0))
    s = _minjerk((u + s0) / (s0 + s1))
    stroke = p1 + (p2 - p1) * s + bulge * np.sin(np.pi * s)
    retract = p2 * (1.0 - _minjerk((u - r0) / (1.0 - r0)))
    out = np.where(u < -s0, prep, np.where(u < s1, stroke, np.where(u < r0, p2, retract)))
    return np.where(np.abs(u) <= 1.0, out, 0.0)


def _engagement(u: np.ndarray, half_width: float = 0.3, stroke_s: float = STROKE_PHASE_S) -> np.ndarray:
    """1 around the stroke and hold, ramping in over the preparation and out over the retraction."""
    s0, _, r0 = _phases(half_width, stroke_s)
    ramp_in = _minjerk((u + 1.0) / (1.0 - s0))
    ramp_out = 1.0 - _minjerk((u - r0) / (1.0 - r0))
    return np.where(u < -s0, ramp_in, np.where(u < r0, 1.0, ramp_out)) * (np.abs(u) <= 1)


def detect_strokes(
    envelope: np.ndarray,
    audio: np.ndarray,
    sr: int,
    style: Style,
    duration: float,
    rng: np.random.Generator,
    rate: float = ENVELOPE_RATE,
) -> Strokes:
    """Strokes at the loudness peaks of `envelope`: selection by the style's frequency, lag, amplitude, shape."""
    win = np.hanning(7)
    env = np.convolve(envelope.astype(np.float64), win / win.sum(), mode="same")
    peaks, _ = signal.find_peaks(env, height=0.25, prominence=0.03)
    empty = Strokes(
        np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool)
    )
    if len(peaks) == 0:
        return empty
    heights = env[peaks]
    thr = np.quantile(heights, style.effective_quantile)
    cand = peaks[heights >= thr]
    order = cand[np.argsort(-env[cand], kind="stable")]
    gap = style.effective_min_gap_s * rate
    chosen: list[int] = []
    for p in order:
        if all(abs(p - q) >= gap for q in chosen):
            chosen.append(int(p))
    chosen_arr = np.array(sorted(chosen), dtype=np.int64)
    keep = rng.random(len(chosen_arr)) >= style.stroke_skip
    chosen_arr = chosen_arr[keep]
    peak_time = chosen_arr / rate
    time = peak_time + style.lag_s
    ok = time < duration - 0.05
    chosen_arr, peak_time, time = chosen_arr[ok], peak_time[ok], time[ok]
    if len(time) == 0:
        return empty
    h = env[chosen_arr]
    lo, hi = np.quantile(heights, 0.1), max(heights.max(), np.quantile(heights, 0.1) + 1e-6)
    amplitude = 0.45 + 0.55 * np.clip((h - lo) / (hi - lo), 0.0, 1.0)
    # the shape follows the brightness of the vowel at the peak (audible), with probability shape_coupling
    n_shapes = len(style.repertoire)
    bright = spectral_brightness(audio, sr, peak_time)
    edges = np.quantile(bright, np.linspace(0, 1, n_shapes + 1)[1:-1]) if len(bright) > 1 else np.zeros(0)
    by_audio = np.searchsorted(edges, bright, side="right")
    random_pick = rng.integers(0, n_shapes, len(time))
    coupled = rng.random(len(time)) < style.shape_coupling
    shape = np.where(coupled, by_audio, random_pick).astype(np.int64)
    gaps = np.diff(time)
    left = np.concatenate([[np.inf], gaps])
    right = np.concatenate([gaps, [np.inf]])
    half_width = np.maximum(np.minimum(style.effective_half_width_s, 0.5 * np.minimum(left, right)), 0.12)
    return Strokes(
        time=time,
        peak_time=peak_time,
        shape=shape,
        amplitude=amplitude,
        half_width=half_width,
        audio=np.ones(len(time), dtype=bool),
    )


def _smooth_noise(rng: np.random.Generator, n: int, fps: float, cutoff_hz: float, dims: int) -> np.ndarray:
    """Unit-variance low-pass noise (n, dims)."""
    width = max(int(fps / cutoff_hz), 3)
    k = np.hanning(2 * width + 1)
    k /= np.sqrt((k * k).sum())
    x = rng.standard_normal((n + 2 * width, dims))
    out = np.stack([np.convolve(x[:, d], k, mode="valid") for d in range(dims)], axis=1)
    return out[:n]


def activity_curve(plan: SpeechPlan, times: np.ndarray, lag: float, fps: float) -> np.ndarray:
    """Gesture-space engagement: 1 while speaking (pauses under 0.6 s bridged), 0 in pauses, smoothed."""
    ind = np.zeros(len(times))
    phrases = plan.phrases
    merged: list[list[float]] = []
    for a, b in phrases:
        if merged and a - merged[-1][1] < 0.6:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    for a, b in merged:
        ind[(times >= a + lag - 0.1) & (times < b + lag + 0.1)] = 1.0
    width = max(int(round(1.0 * fps)), 3)
    k = np.hanning(width)
    k /= k.sum()
    return np.convolve(ind, k, mode="same")


def _two_link_ik(shoulder: np.ndarray, target: np.ndarray, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and reached wrist (n, 3) for a shoulder->target chain, the elbow bending towards `pole`."""
    d = target - shoulder
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    reach = np.clip(dist, abs(UPPER_ARM - FOREARM) + 0.05, 0.985 * (UPPER_ARM + FOREARM))
    u = d / np.maximum(dist, 1e-9)
    wrist = shoulder + u * reach
    a = (UPPER_ARM**2 - FOREARM**2 + reach**2) / (2.0 * reach)
    r = np.sqrt(np.maximum(UPPER_ARM**2 - a**2, 0.0))
    v = pole - (pole * u).sum(axis=1, keepdims=True) * u
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    elbow = shoulder + a * u + r * v
    return elbow, wrist


# Hand template, units of hand length, local axes (along forearm, width towards the thumb, palm normal).
_FINGER_BASES = np.array(
    [
        [0.10, 0.12, 0.0],  # thumb CMC
        [0.45, 0.12, 0.0],  # index MCP
        [0.47, 0.03, 0.0],  # middle
        [0.45, -0.06, 0.0],  # ring
        [0.41, -0.14, 0.0],  # little
    ]
)
_FINGER_SEGMENTS = np.array(
    [
        [0.14, 0.11, 0.10],
        [0.22, 0.13, 0.10],
        [0.24, 0.14, 0.10],
        [0.22, 0.13, 0.10],
        [0.17, 0.10, 0.09],
    ]
)
_FINGER_SPLAY = np.array([0.75, 0.08, 0.0, -0.08, -0.18])
_CURL_ANGLES = np.array([0.9, 1.4, 0.9])


def hand_points(curl: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """Hand points (n, 21, 3) in local hand coordinates for per-frame finger curls (n, 5) and spread (n,)."""
    n = curl.shape[0]
    pts = np.zeros((n, 21, 3))
    for f in range(5):
        ang = _FINGER_SPLAY[f] * (1.0 + 0.8 * spread)
        direction = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=-1)
        cum = np.zeros(n)
        pos = np.broadcast_to(_FINGER_BASES[f], (n, 3)).copy()
        pts[:, 1 + 4 * f] = pos
        for j in range(3):
            cum = cum + curl[:, f] * _CURL_ANGLES[j] * (0.6 if f == 0 else 1.0)
            step = _FINGER_SEGMENTS[f, j] * (
                np.cos(cum)[:, None] * direction + np.sin(cum)[:, None] * np.array([0.0, 0.0, -1.0])
            )
            pos = pos + step
            pts[:, 2 + 4 * f + j] = pos
    return pts


def _face_template() -> np.ndarray:
    """70 OpenPose face points in head coordinates (shoulder units): jaw, brows, nose, eyes, lips, pupils."""
    pts = []
    for k in range(17):  # jaw, from the face's right (image left) round the chin to its left
        a = np.pi * (k / 16.0)
        pts.append((-0.4 * np.cos(a) * (1.0 - 0.12 * np.sin(a)), -0.18 + 0.52 * np.sin(a), 0.1 + 0.25 * np.sin(a)))
    for side in (-1.0, 1.0):  # brows
        for k in range(5):
            x = side * (0.33 - 0.065 * k) if side < 0 else 0.07 + 0.065 * k
            pts.append((x, -0.29 - 0.03 * np.sin(np.pi * k / 4), 0.38))
    for k in range(4):  # nose bridge
        pts.append((0.0, -0.2 + 0.065 * k, 0.42 + 0.03 * k))
    for k in range(5):  # nostrils
        pts.append((-0.08 + 0.04 * k, 0.07 - 0.01 * (2 - abs(k - 2)), 0.44))
    for cx in (-0.2, 0.2):  # eyes
        for k in range(6):
            a = 2 * np.pi * k / 6
            pts.append((cx - 0.07 * np.cos(a), -0.14 - 0.025 * np.sin(a), 0.37))
    for k in range(12):  # outer lips
        a = 2 * np.pi * k / 12
        pts.append((-0.14 * np.cos(a), 0.2 - 0.05 * np.sin(a), 0.4))
    for k in range(8):  # inner lips
        a = 2 * np.pi * k / 8
        pts.append((-0.09 * np.cos(a), 0.2 - 0.02 * np.sin(a), 0.41))
    pts.append((-0.2, -0.14, 0.38))
    pts.append((0.2, -0.14, 0.38))
    return np.array(pts)


_FACE = _face_template()
_MOUTH = np.arange(48, 68)


def _rotate_head(p: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate head-local points p (k, 3) per frame by pitch (nod) then yaw; returns (n, k, 3)."""
    cp, spch = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y, z = p[None, :, 0], p[None, :, 1], p[None, :, 2]
    y2 = y * cp - z * spch
    z2 = y * spch + z * cp
    x3 = x * cy + z2 * sy
    z3 = -x * sy + z2 * cy
    return np.stack([np.broadcast_to(x3, y2.shape), y2, z3], axis=-1)


def independent_strokes(strokes: Strokes, shift_s: float, duration: float, lag_s: float) -> Strokes:
    """The same strokes moved in time by ``shift_s`` (wrapping round the video): a stroke train with the
    statistics of the audio-driven one (rate, sizes, shapes, widths) that the audio at its times did not cause."""
    time = np.mod(strokes.time + shift_s, duration)
    order = np.argsort(time, kind="stable")
    time = time[order]
    return Strokes(
        time=time,
        peak_time=time - lag_s,
        shape=strokes.shape[order],
        amplitude=strokes.amplitude[order],
        half_width=strokes.half_width[order],
        audio=np.zeros(len(time), dtype=bool),
    )


def mix_strokes(
    audio: Strokes, other: Strokes, coupling: float, rng: np.random.Generator, max_half_width: float
) -> Strokes:
    """Each audio-driven stroke kept with probability ``coupling``, each independent one with 1 - coupling;
    the half-widths shrink where strokes of the two trains come close, as in `detect_strokes`."""
    keep_a = rng.random(len(audio.time)) < coupling
    keep_o = rng.random(len(other.time)) >= coupling
    parts = [(audio, keep_a), (other, keep_o)]
    cat = {
        f: np.concatenate([getattr(s, f)[k] for s, k in parts])
        for f in ("time", "peak_time", "shape", "amplitude", "half_width", "audio")
    }
    order = np.argsort(cat["time"], kind="stable")
    cat = {f: v[order] for f, v in cat.items()}
    gaps = np.diff(cat["time"])
    near = np.minimum(np.concatenate([[np.inf], gaps]), np.concatenate([gaps, [np.inf]]))
    cat["half_width"] = np.maximum(np.minimum(cat["half_width"], np.minimum(max_half_width, 0.5 * near)), 0.12)
    return Strokes(**cat)


#: sd of the free elbow rise and drop about the shoulder-wrist line (pole units)
_ELBOW_FLARE = 0.5


@dataclass
class _Drive:
    """What moves the body in one rendering: strokes, engagement, and whether the free motion is on."""

    strokes: Strokes
    gain: np.ndarray  # per-stroke size jitter
    act: np.ndarray
    free: bool


def render_gestures(
    style: Style,
    plan: SpeechPlan,
    envelope: np.ndarray,
    audio: np.ndarray,
    sr: int,
    fps: float,
    n_frames: int,
    rng: np.random.Generator,
    frame_size: tuple[int, int],
    coupling: float = 1.0,
) -> GestureTrack:
    """The clean motion of one video: strokes from the audio, then the 52-joint pose and the OpenPose extras.

    ``coupling`` (0-1) is the share of the strokes and of the gesture-space engagement that the audio
    determines; the rest comes from the same stroke train moved in time (same statistics, independent of
    the audio at its times). ``oracle`` is the pose the audio determines: the audio-driven strokes and
    engagement (the independent engagement at its mean), without the free wander and posture shifts.
    """
    if not 0.0 <= coupling <= 1.0:
        raise ValueError(f"coupling must lie in [0, 1], got {coupling}")
    duration = n_frames / fps
    driven = detect_strokes(envelope, audio, sr, style, duration, rng)
    t = np.arange(n_frames) / fps
    n = n_frames
    act_audio = activity_curve(plan, t, style.lag_s, fps)
    shift = float(rng.uniform(0.3, 0.7)) * duration
    other = independent_strokes(driven, shift, duration, style.lag_s)
    act_other = np.roll(act_audio, int(round(shift * fps)))
    strokes = mix_strokes(driven, other, coupling, rng, style.effective_half_width_s)
    act = coupling * act_audio + (1.0 - coupling) * act_other
    act_oracle = coupling * act_audio + (1.0 - coupling) * float(act_other.mean() if n else 0.0)

    # per-video framing: the camera is never placed twice the same way
    scale = style.shoulder_px * float(np.exp(rng.normal(0.0, 0.035)))
    off = (float(rng.normal(0.0, 18.0)), float(rng.normal(0.0, 10.0)))
    yaw_drift = 2.5 * _smooth_noise(rng, n, fps, 0.1, 1)[:, 0]
    sway = 0.03 * _smooth_noise(rng, n, fps, 0.2, 2)
    arms = {"R": -1.0, "L": 1.0}
    primary = {"R": style.primary_arm in ("right", "both"), "L": style.primary_arm in ("left", "both")}
    rest = np.array(_REST_POSITIONS[style.effective_rest])
    hold = np.array([-0.15, style.gesture_height, 1.3])
    sec_gain = style.effective_secondary_gain
    shapes = [SHAPES[name] for name in style.repertoire]
    stroke_jitter = 1.0 + 0.1 * rng.standard_normal(len(strokes.time))
    # free motion (never audio-determined): slow posture shifts of the gesture space, gesticulation wander
    sec_axes = style.effective_secondary_axes
    axes = {arm: np.array(style.wander_axes if primary[arm] else sec_axes) for arm in arms}
    free_noise = {
        arm: (
            style.posture_shift * axes[arm] * _smooth_noise(rng, n, fps, 0.08, 3),
            style.wander * axes[arm] * _smooth_noise(rng, n, fps, 0.5, 3),
            0.035 * _smooth_noise(rng, n, fps, 0.2, 3),
            np.deg2rad(style.hand_flex_deg) * _smooth_noise(rng, n, fps, 0.8, 1)[:, 0],
            _ELBOW_FLARE * _smooth_noise(rng, n, fps, 0.3, 1)[:, 0],
        )
        for arm in arms
    }
    head_noise = (0.08 * _smooth_noise(rng, n, fps, 0.15, 1)[:, 0], 0.03 * _smooth_noise(rng, n, fps, 0.3, 1)[:, 0])

    def render(drive: _Drive) -> dict:
        yaw = np.deg2rad(style.effective_yaw_deg + (yaw_drift if drive.free else np.zeros(n)))
        sw = sway if drive.free else np.zeros_like(sway)
        neck_px = np.stack(
            [style.neck_xy[0] + off[0] + scale * sw[:, 0], style.neck_xy[1] + off[1] + scale * 0.5 * sw[:, 1]], axis=1
        )
        return _render_body(
            style,
            drive,
            t,
            fps,
            n,
            scale,
            neck_px,
            yaw,
            envelope,
            shapes,
            arms,
            primary,
            rest,
            hold,
            sec_gain,
            free_noise,
            head_noise,
            frame_size,
        )

    full = render(_Drive(strokes, stroke_jitter, act, True))
    driven_only = Strokes(**{f: getattr(strokes, f)[strokes.audio] for f in _STROKE_FIELDS})
    oracle = render(_Drive(driven_only, stroke_jitter[strokes.audio], act_oracle, False))
    return GestureTrack(
        strokes=strokes,
        pose=full["pose"],
        body25=full["body25"],
        body25_visible=full["visible"],
        face=full["face"],
        wrist_speed=full["wrist_speed"],
        shoulder_px=scale,
        neck_offset=off,
        activity=act,
        oracle=oracle["pose"],
    )


def _render_body(
    style: Style,
    drive: _Drive,
    t: np.ndarray,
    fps: float,
    n: int,
    scale: float,
    neck_px: np.ndarray,
    yaw: np.ndarray,
    envelope: np.ndarray,
    shapes: list[Shape],
    arms: dict[str, float],
    primary: dict[str, bool],
    rest: np.ndarray,
    hold: np.ndarray,
    sec_gain: float,
    free_noise: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    head_noise: tuple[np.ndarray, np.ndarray],
    frame_size: tuple[int, int],
) -> dict:
    """Pose, BODY_25, visibility, face and wrist speed of one rendering of a video's motion."""
    strokes, act = drive.strokes, drive.act
    # per-stroke displacement (arm-local) and engagement, evaluated once on each stroke's window
    disp = np.zeros((n, 3))
    engage = np.zeros(n)
    curl = np.full((n, 5), 0.0)
    roll_add = np.zeros(n)
    spread = np.zeros(n)
    nod = np.zeros(n)
    for k in range(len(strokes.time)):
        tk, w = strokes.time[k], strokes.half_width[k]
        i0 = max(int(np.floor((tk - w) * fps)), 0)
        i1 = min(int(np.ceil((tk + w) * fps)) + 1, n)
        if i1 <= i0:
            continue
        u = (t[i0:i1] - tk) / w
        sh = shapes[strokes.shape[k]]
        a = strokes.amplitude[k] * style.amplitude * style.effective_stroke_gain * drive.gain[k]
        disp[i0:i1] += a * shape_displacement(sh, u, w, style.stroke_phase_s)
        e = _engagement(u, w, style.stroke_phase_s)
        engage[i0:i1] = np.maximum(engage[i0:i1], e)
        curl[i0:i1] += e[:, None] * np.array(sh.curl)
        roll_add[i0:i1] += e * sh.roll
        spread[i0:i1] += e * sh.spread
        nod[i0:i1] += 0.06 * strokes.amplitude[k] * e
    idle_curl = 0.55 + 0.15 * (1.0 - act)
    curl = curl + (1.0 - engage)[:, None] * idle_curl[:, None]
    curl += 0.06 * np.sin(2 * np.pi * 0.8 * t[:, None] + np.arange(5)[None, :] * 1.3)  # finger motion
    curl = np.clip(curl, 0.0, 1.2)

    body: dict[str, np.ndarray] = {}
    body["Neck"] = np.zeros((n, 3))
    shrug = 0.04 * engage
    wrist_speed = np.zeros((n, 2))
    for ai, (arm, side) in enumerate(arms.items()):
        gain = 1.0 if primary[arm] else sec_gain
        target_hold = hold if primary[arm] else rest + style.secondary_hold * (hold - rest)
        shift, wander, idle, _, flare = free_noise[arm]
        free = (act[:, None] * (shift + wander) + idle) if drive.free else 0.0
        local = rest[None, :] + act[:, None] * (target_hold - rest)[None, :] + gain * disp + free
        shoulder = np.stack([np.full(n, side), -shrug * (1.0 if primary[arm] else 0.3), np.zeros(n)], axis=1)
        target = shoulder + local * np.array([side, 1.0, 1.0])
        pole = np.broadcast_to(np.array([side * 0.3, 0.8, -0.5]), (n, 3)).copy()
        if drive.free:  # the elbow rises and drops about the shoulder-wrist line
            pole[:, 1] += flare
        elbow, wrist = _two_link_ik(shoulder, target, pole)
        body[f"{arm}Shoulder"], body[f"{arm}Elbow"], body[f"{arm}Wrist"] = shoulder, elbow, wrist
        v = np.gradient(wrist, 1.0 / fps, axis=0) if n > 1 else np.zeros_like(wrist)
        wrist_speed[:, ai] = np.linalg.norm(v[:, :2], axis=1)

    # head: nods with the strokes, slow looking around
    head_yaw = head_noise[0] if drive.free else np.zeros(n)
    pitch = nod + (head_noise[1] if drive.free else 0.0)
    head_pts = np.array(
        [[0.0, 0.05, 0.5], [-0.2, -0.14, 0.38], [0.2, -0.14, 0.38], [-0.46, -0.06, -0.05], [0.46, -0.06, -0.05]]
    )
    head = _rotate_head(head_pts, pitch, head_yaw) + np.array([0.0, -HEAD_DROP, 0.05])
    body["Nose"], body["REye"], body["LEye"], body["REar"], body["LEar"] = (head[:, i] for i in range(5))
    face3 = _rotate_head(_FACE, pitch, head_yaw) + np.array([0.0, -HEAD_DROP, 0.05])
    mouth_open = 0.03 * np.interp(t, np.arange(len(envelope)) / ENVELOPE_RATE, envelope)
    lower_lip = _FACE[_MOUTH, 1] > 0.2
    face3[:, _MOUTH[lower_lip], 1] += mouth_open[:, None]

    standing = style.posture == "standing"
    hip_y = 3.0
    legs = {
        "MidHip": (0.0, hip_y, 0.0),
        "RHip": (-0.58, hip_y, 0.0),
        "LHip": (0.58, hip_y, 0.0),
        "RKnee": (-0.55, 5.2, 0.05) if standing else (-0.62, 3.15, 1.6),
        "LKnee": (0.55, 5.2, 0.05) if standing else (0.62, 3.15, 1.6),
        "RAnkle": (-0.55, 7.3, -0.05) if standing else (-0.6, 5.0, 1.7),
        "LAnkle": (0.55, 7.3, -0.05) if standing else (0.6, 5.0, 1.7),
    }
    for leg, sx in (("L", 1.0), ("R", -1.0)):
        ax, ay, az = legs[f"{leg}Ankle"]
        legs[f"{leg}BigToe"] = (ax + 0.05 * sx, ay + 0.35, az + 0.5)
        legs[f"{leg}SmallToe"] = (ax + 0.25 * sx, ay + 0.33, az + 0.4)
        legs[f"{leg}Heel"] = (ax, ay + 0.3, az - 0.15)
    for name, p in legs.items():
        body[name] = np.broadcast_to(np.array(p), (n, 3)).copy()

    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]

    def project(p3: np.ndarray) -> np.ndarray:
        x = p3[:, 0] * cy[:, 0] + p3[:, 2] * sy[:, 0]
        return np.stack([neck_px[:, 0] + scale * x, neck_px[:, 1] + scale * p3[:, 1]], axis=1)

    img = {name: project(p) for name, p in body.items()}
    fx = face3[..., 0] * cy + face3[..., 2] * sy
    face_px = np.stack([neck_px[:, None, 0] + scale * fx, neck_px[:, None, 1] + scale * face3[..., 1]], axis=-1)

    # hands along the projected forearm
    pose = np.zeros((n, sk.N_JOINTS, 2))
    for arm, side in arms.items():
        elbow, wrist = img[f"{arm}Elbow"], img[f"{arm}Wrist"]
        d = wrist - elbow
        length = np.linalg.norm(d, axis=1, keepdims=True)
        d = d / np.maximum(length, 1e-9)
        if drive.free:  # wrist flexion: the hand turns away from the forearm's line
            flex = free_noise[arm][3]
            c_, s_ = np.cos(flex), np.sin(flex)
            d = np.stack([c_ * d[:, 0] - s_ * d[:, 1], s_ * d[:, 0] + c_ * d[:, 1]], axis=1)
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) * (-side)
        fore = np.clip(length[:, 0] / (FOREARM * scale), 0.6, 1.0)
        roll = 0.6 + (roll_add if primary[arm] else 0.3 * roll_add) + 0.1 * np.sin(2 * np.pi * 0.3 * t + side)
        c = curl if primary[arm] else 0.7 * curl + 0.3 * 0.6
        local = hand_points(c, spread if primary[arm] else 0.3 * spread)
        root = wrist + 0.03 * scale * d
        h = HAND_LENGTH * scale
        along = local[..., 0] * fore[:, None]
        across = local[..., 1] * np.cos(roll)[:, None] + local[..., 2] * np.sin(roll)[:, None]
        pts = root[:, None, :] + h * (along[..., None] * d[:, None, :] + across[..., None] * nrm[:, None, :])
        pts[:, 0] = root
        joints = sk.RIGHT_HAND if arm == "R" else sk.LEFT_HAND
        pose[:, list(joints)] = pts
    for name, j in zip(sk.BODY_JOINTS, sk.BODY):
        pose[:, j] = img[name]

    body25 = np.zeros((n, BODY25_SIZE, 2))
    for pats_j, op_j in zip(sk.BODY, sk.OPENPOSE_BODY["BODY_25"]):
        body25[:, op_j] = pose[:, pats_j]
    for name, op_j in BODY25_EXTRA.items():
        body25[:, op_j] = img[name]
    W, H = frame_size
    visible = (body25[..., 0] >= 0) & (body25[..., 0] < W) & (body25[..., 1] >= 0) & (body25[..., 1] < H - 4)
    visible[:, [sk.OPENPOSE_BODY["BODY_25"][j] for j in sk.BODY]] = True
    if not standing:
        legs_idx = [BODY25_EXTRA[k] for k in BODY25_EXTRA if not k.endswith("Ear")]
        visible[:, legs_idx] = False  # behind the desk
    yaw_deg = style.effective_yaw_deg
    if yaw_deg <= -25:
        visible[:, BODY25_EXTRA["REar"]] = False
    elif yaw_deg >= 25:
        visible[:, BODY25_EXTRA["LEar"]] = False
    return {"pose": pose, "body25": body25, "visible": visible, "face": face_px, "wrist_speed": wrist_speed}
