"""OpenPose-like observation of the clean motion: confidences, noise, detection failures, and the JSON files.

The files look like OpenPose 1.3+ `--write_json` output: one file per source frame, BODY_25 (75 numbers),
face (210, or zeros, or an empty list), both hands (63 each), numbers printed like a C++ ostream
(6 significant digits), undetected points as 0,0,0.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace

import numpy as np

from .. import skeleton as sk
from .gestures import BODY25_EXTRA, BODY25_SIZE, GestureTrack


@dataclass(frozen=True)
class Noise:
    """How imperfect the OpenPose observation is; every amount can be 0 (`Noise.none()`)."""

    #: Gaussian pixel jitter (sd, px) on body, hand and face points; grows as confidence falls.
    body_jitter_px: float = 1.2
    hand_jitter_px: float = 6.0
    face_jitter_px: float = 0.8
    #: Probability that a body joint is undetected (confidence 0, coordinates 0) in a frame, in bursts.
    joint_drop: float = 0.01
    drop_burst_frames: float = 3.0
    #: Probability that a whole hand is undetected in a frame (its 63 numbers all 0), in bursts.
    hand_missing: float = 0.06
    hand_burst_frames: float = 6.0
    #: Probability that a single detected hand point is undetected.
    hand_point_drop: float = 0.02
    #: Probability of a frame with nobody detected (`"people": []`).
    no_person: float = 0.004
    #: Probability of a frame with a second, less confident person elsewhere, in bursts; listed first or second.
    second_person: float = 0.01
    second_burst_frames: float = 12.0
    #: Spread of the confidences around their per-joint means: 1 like real OpenPose, 0 constant.
    confidence_spread: float = 1.0

    @classmethod
    def none(cls) -> Noise:
        """No noise at all: the JSON holds the clean pose (to 6 significant digits), every PATS joint detected."""
        return cls(**{k: 0.0 for k in asdict(cls())})

    @classmethod
    def heavy(cls) -> Noise:
        """Several times the default amounts, for robustness tests."""
        d = cls()
        return replace(
            d,
            body_jitter_px=3.0,
            hand_jitter_px=5.0,
            joint_drop=0.04,
            hand_missing=0.2,
            hand_point_drop=0.06,
            no_person=0.02,
            second_person=0.05,
        )

    def is_none(self) -> bool:
        """True when every noise amount is zero."""
        return all(v == 0 for v in asdict(self).values())


# Mean confidences, read off real OpenPose output (PATS pose/confidence: body about 0.7-0.9, hands lower).
_BODY_MEAN = {
    "Neck": 0.82,
    "RShoulder": 0.70,
    "RElbow": 0.71,
    "RWrist": 0.74,
    "LShoulder": 0.70,
    "LElbow": 0.69,
    "LWrist": 0.68,
    "Nose": 0.89,
    "REye": 0.89,
    "LEye": 0.88,
}
_EXTRA_MEAN = {"MidHip": 0.55, "RHip": 0.52, "LHip": 0.52, "RKnee": 0.45, "LKnee": 0.45, "REar": 0.78, "LEar": 0.78}
_HAND_MEAN = {"R": 0.66, "L": 0.52}
# per hand point: the root and the palm are seen best, finger tips worst
_HAND_POINT_OFFSET = np.array([0.08] + [0.04, 0.0, -0.04, -0.1] * 5)


def _body_means() -> np.ndarray:
    m = np.full(BODY25_SIZE, 0.35)
    for name, op in zip(sk.BODY_JOINTS, sk.OPENPOSE_BODY["BODY_25"]):
        m[op] = _BODY_MEAN[name]
    for name, op in BODY25_EXTRA.items():
        m[op] = _EXTRA_MEAN.get(name, 0.35)
    return m


def _ar1(rng: np.random.Generator, n: int, dims: int, rho: float) -> np.ndarray:
    """Unit-variance AR(1) noise (n, dims)."""
    from scipy.signal import lfilter

    e = rng.standard_normal((n, dims)) * np.sqrt(1 - rho * rho)
    x = lfilter([1.0], [1.0, -rho], e, axis=0)
    x[0] = rng.standard_normal(dims)
    return x


def _bursts(rng: np.random.Generator, n: int, dims: int, p: float, mean_len: float) -> np.ndarray:
    """Boolean (n, dims): about a fraction p of frames covered by bursts of mean length mean_len."""
    out = np.zeros((n, dims), dtype=bool)
    if p <= 0 or n == 0:
        return out
    mean_len = max(mean_len, 1.0)
    starts = np.argwhere(rng.random((n, dims)) < p / mean_len)
    lengths = rng.geometric(1.0 / mean_len, len(starts))
    for (i, j), L in zip(starts, lengths):
        out[i : i + L, j] = True
    return out


@dataclass
class Observation:
    """What OpenPose reports for one video: per frame and person, x, y, confidence."""

    body: np.ndarray  # (N, 25, 3)
    face: np.ndarray | None  # (N, 70, 3) or None when the face is off
    hand_left: np.ndarray  # (N, 21, 3)
    hand_right: np.ndarray  # (N, 21, 3)
    no_person: np.ndarray  # (N,) bool
    second: np.ndarray  # (N,) bool
    second_first: np.ndarray  # (N,) bool: the second person is listed first
    second_person: tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray] | None


def observe(
    track: GestureTrack, noise: Noise, rng: np.random.Generator, face_mode: str, frame_size: tuple[int, int]
) -> Observation:
    """Confidences and noise for the clean track: what the JSON of each frame will say."""
    n = track.pose.shape[0]
    W, H = frame_size
    spread = noise.confidence_spread
    pose = track.pose

    # body confidences: per-joint mean, slow wander, frame noise, lower for the far side of a turned body
    means = _body_means()
    conf = means[None, :] + spread * (
        0.05 * _ar1(rng, n, BODY25_SIZE, 0.95) + 0.045 * rng.standard_normal((n, BODY25_SIZE))
    )
    body = np.concatenate([track.body25, np.clip(conf, 0.05, 0.98)[..., None]], axis=-1)
    wrists = [sk.OPENPOSE_BODY["BODY_25"][sk.RWRIST], sk.OPENPOSE_BODY["BODY_25"][sk.LWRIST]]
    body[:, wrists, 2] -= spread * 0.03 * np.minimum(track.wrist_speed, 4.0)  # motion blur
    body[..., 2] = np.clip(body[..., 2], 0.05, 0.98)

    hands = {}
    for ai, (side, joints) in enumerate((("R", sk.RIGHT_HAND), ("L", sk.LEFT_HAND))):
        quality = _HAND_MEAN[side] + spread * (
            0.14 * _ar1(rng, n, 1, 0.9)[:, 0] - 0.04 * np.minimum(track.wrist_speed[:, ai], 4.0)
        )
        c = quality[:, None] + spread * (_HAND_POINT_OFFSET[None, :] + 0.16 * rng.standard_normal((n, 21)))
        hands[side] = np.concatenate([pose[:, list(joints)], np.clip(c, 0.02, 0.95)[..., None]], axis=-1)

    face = None
    if face_mode != "off":
        fc = 0.72 + spread * (0.08 * _ar1(rng, n, 1, 0.9) + 0.1 * rng.standard_normal((n, 70)))
        face = np.concatenate([track.face, np.clip(fc, 0.05, 0.95)[..., None]], axis=-1)

    # pixel jitter, larger where the detector is unsure
    def jitter(arr: np.ndarray, sd: float) -> None:
        if sd > 0:
            arr[..., :2] += sd * (0.5 + (1.0 - arr[..., 2:3])) * rng.standard_normal(arr[..., :2].shape)

    jitter(body, noise.body_jitter_px)
    jitter(hands["R"], noise.hand_jitter_px)
    jitter(hands["L"], noise.hand_jitter_px)
    if face is not None:
        jitter(face, noise.face_jitter_px)

    # detection failures
    hidden = ~track.body25_visible
    if not noise.is_none():
        hidden = hidden | _bursts(rng, n, BODY25_SIZE, noise.joint_drop, noise.drop_burst_frames)
        # a sitting speaker's hips are sometimes found behind the desk, with low confidence
        ghost = (~track.body25_visible) & (rng.random((n, BODY25_SIZE)) < 0.04)
        ghost[:, [BODY25_EXTRA[k] for k in BODY25_EXTRA if "Hip" not in k]] = False
        ghost &= (track.body25[..., 1] < H) & (track.body25[..., 1] >= 0)
        hidden &= ~ghost
        body[ghost, 2] = 0.05 + 0.15 * rng.random(int(ghost.sum()))
        outside = (body[..., 0] < 0) | (body[..., 0] >= W) | (body[..., 1] < 0) | (body[..., 1] >= H)
        hidden |= outside
    body[hidden] = 0.0
    if face_mode == "zeros":
        assert face is not None  # made for every face_mode but "off"
        face[:] = 0.0
    for side in ("R", "L"):
        h = hands[side]
        if not noise.is_none():
            missing = _bursts(rng, n, 1, noise.hand_missing, noise.hand_burst_frames)[:, 0]
            drop = rng.random((n, 21)) < noise.hand_point_drop
            drop |= missing[:, None]
            out = (h[..., 0] < 0) | (h[..., 0] >= W) | (h[..., 1] < 0) | (h[..., 1] >= H)
            h[drop | out] = 0.0
    no_person = np.zeros(n, dtype=bool)
    second = np.zeros(n, dtype=bool)
    second_first = np.zeros(n, dtype=bool)
    other = None
    if not noise.is_none():
        no_person = _bursts(rng, n, 1, noise.no_person, 1.5)[:, 0]
        second = _bursts(rng, n, 1, noise.second_person, noise.second_burst_frames)[:, 0] & ~no_person
        # each burst of the second person keeps one listing order
        starts = np.flatnonzero(second & ~np.concatenate([[False], second[:-1]]))
        order = rng.random(len(starts)) < 0.5
        for s0, first in zip(starts, order):
            s1 = s0
            while s1 < n and second[s1]:
                s1 += 1
            second_first[s0:s1] = first
        other = _second_person(body, hands, face, rng, frame_size)
    for arr in [body, hands["R"], hands["L"]] + ([face] if face is not None else []):
        arr[no_person] = 0.0
    return Observation(
        body=body,
        face=face,
        hand_left=hands["L"],
        hand_right=hands["R"],
        no_person=no_person,
        second=second,
        second_first=second_first,
        second_person=other,
    )


def _second_person(
    body: np.ndarray,
    hands: dict[str, np.ndarray],
    face: np.ndarray | None,
    rng: np.random.Generator,
    frame_size: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
    """Someone else in the frame: a smaller, dimmer copy of the speaker on the other side, nearly still."""
    W, H = frame_size
    neck_op = sk.OPENPOSE_BODY["BODY_25"][sk.NECK]
    neck = body[:, neck_op, :2].copy()
    nx = float(np.median(neck[:, 0][neck[:, 0] > 0])) if (neck[:, 0] > 0).any() else W / 2
    target_x = W - nx + float(rng.uniform(-120, 120))
    if abs(target_x - nx) < 250:
        target_x = nx + (350 if nx < W / 2 else -350)
    s = float(rng.uniform(0.55, 0.85))
    dy = float(rng.uniform(-40, 60))

    def move(arr: np.ndarray, conf_scale: float) -> np.ndarray:
        a = arr.copy()
        present = a[..., 2] > 0
        ref = neck.mean(axis=0)
        a[..., 0] = target_x + s * (a[..., 0] - ref[0])
        a[..., 1] = ref[1] + dy + s * (a[..., 1] - ref[1])
        a[..., 2] *= conf_scale
        out = (a[..., 0] < 0) | (a[..., 0] >= W) | (a[..., 1] < 0) | (a[..., 1] >= H) | ~present
        a[out] = 0.0
        return a

    b2 = move(body, 0.55)
    f2 = move(face, 0.5) if face is not None else None
    hr = move(hands["R"], 0.4) if rng.random() < 0.4 else np.zeros_like(hands["R"])
    hl = move(hands["L"], 0.4) if rng.random() < 0.4 else np.zeros_like(hands["L"])
    # reverse time so the second person's motion is not the speaker's
    return b2[::-1].copy(), (f2[::-1].copy() if f2 is not None else None), hl[::-1].copy(), hr[::-1].copy()


# ---------------------------------------------------------------- JSON
_EMPTY_FRAME = '{"version":1.3,"people":[]}'


def _person_template(face: str) -> str:
    def block(k: int) -> str:
        return ",".join(["%.6g"] * k)

    face_block = block(210) if face != "off" else ""
    return (
        '{"person_id":[-1],"pose_keypoints_2d":['
        + block(75)
        + '],"face_keypoints_2d":['
        + face_block
        + '],"hand_left_keypoints_2d":['
        + block(63)
        + '],"hand_right_keypoints_2d":['
        + block(63)
        + '],"pose_keypoints_3d":[],"face_keypoints_3d":[],"hand_left_keypoints_3d":[],"hand_right_keypoints_3d":[]}'
    )


def _rows(body: np.ndarray, face: np.ndarray | None, hl: np.ndarray, hr: np.ndarray) -> list[list[float]]:
    n = body.shape[0]
    parts = [body.reshape(n, -1)]
    if face is not None:
        parts.append(face.reshape(n, -1))
    parts += [hl.reshape(n, -1), hr.reshape(n, -1)]
    # round to 6 significant digits first would cost more; "%.6g" does it; +0.0 turns -0.0 into 0
    return (np.concatenate(parts, axis=1) + 0.0).tolist()


def frame_name(video: str, frame: int) -> str:
    """File name of one frame's JSON, as OpenPose names it for a video called `video`."""
    return f"{video}_{frame:012d}_keypoints.json"


def format_frames(obs: Observation, face_mode: str) -> list[str]:
    """The JSON text of every frame."""
    tpl = _person_template(face_mode)
    one = '{"version":1.3,"people":[' + tpl + "]}"
    two = '{"version":1.3,"people":[' + tpl + "," + tpl + "]}"
    face = obs.face if face_mode != "off" else None
    rows = _rows(obs.body, face, obs.hand_left, obs.hand_right)
    other_rows = None
    if obs.second.any():
        assert obs.second_person is not None  # `observe` makes one wherever there are second-person frames
        b2, f2, hl2, hr2 = obs.second_person
        other_rows = _rows(b2, f2 if face_mode != "off" else None, hl2, hr2)
    out = []
    for i, row in enumerate(rows):
        if obs.no_person[i]:
            out.append(_EMPTY_FRAME)
        elif other_rows is not None and obs.second[i]:
            pair = other_rows[i] + row if obs.second_first[i] else row + other_rows[i]
            out.append(two % tuple(pair))
        else:
            out.append(one % tuple(row))
    return out


def write_frames(folder: str, video: str, texts: list[str]) -> None:
    """Write one JSON file per frame into `folder`."""
    os.makedirs(folder, exist_ok=True)
    for i, text in enumerate(texts):
        with open(os.path.join(folder, frame_name(video, i)), "w", encoding="ascii", newline="") as f:
            f.write(text)


def empty_frames(n: int) -> list[str]:
    """JSON text of n frames in which nobody was detected."""
    return [_EMPTY_FRAME] * n
