"""The PATS transforms as virtual speakers: `name|mirror`, `name|leftarm`, `name|rightarm`, `name|botharm`.

A virtual speaker is made on the fly from its base speaker's pose: same intervals, same audio and text,
pose transformed. The functions work on (T, 104) arrays in the PATS layout (52 x values then 52 y values;
the neck, joint 0, absolute; every other joint relative to the neck), i.e. `pose/data` and
`pose/normalize`; `pose/confidence` (the 52 confidences twice) is permuted the same way, not negated.

* **mirror** — a left/right flip about the neck: every joint's relative x is negated and each joint
  takes the place of its counterpart (`skeleton.MIRROR`: RWrist <-> LWrist, right hand <-> left hand...).
  The neck's absolute x is left as it is: the frame width, which a flip of the image would need
  (x -> width - x), is not stored, and every model of the project drops the neck anyway. Mirroring twice
  is the identity.
* **rightarm / leftarm / botharm** — the primary-arm variants of the Mix-StAGE paper (`lec_cosmic|leftarm`
  vs `lec_cosmic|rightarm`). The recipe PATS used is not public; **this recipe is ours**. Per interval,
  the *active arm* is the arm whose wrist moves more (mean frame-to-frame speed of the wrist relative to
  its own shoulder, over the whole interval, measured on `pose/normalize`; the right arm on a tie). An
  arm is the elbow, the wrist and the 21 hand points of one side; the shoulders, neck and head are never
  changed. Then:

  - `rightarm`: the right arm performs the active arm's motion (itself if the right arm is the active
    one, else the left arm's motion mirrored onto the right shoulder); the left arm is **held still at a
    rest pose**: the per-interval median of the other (less active) arm's shoulder-relative position,
    mirrored to the left side if needed, attached to the left shoulder in every frame.
  - `leftarm`: the same with the sides exchanged.
  - `botharm`: both arms perform the active arm's motion, one of them mirrored (symmetric two-handed
    gestures).

  Motion moves between sides relative to the shoulders (offset from the source shoulder, x negated,
  added to the target shoulder), so a transferred arm stays attached to its shoulder even for a speaker
  turned away from the camera. Confidences follow the joints they came from.
"""

from __future__ import annotations

import numpy as np

from . import skeleton as sk

#: The transforms a speaker name may carry after `|`.
TRANSFORMS: tuple[str, ...] = ("mirror", "leftarm", "rightarm", "botharm")
#: Pose keys that transforms apply to, and whether the array holds positions (False: confidences).
POSITION_KEYS: dict[str, bool] = {"pose/data": True, "pose/normalize": True, "pose/confidence": False}
#: The key on which the active arm of an interval is measured (the same for every pose key).
ACTIVITY_KEY = "pose/normalize"

_J = sk.N_JOINTS
_MIRROR = np.asarray(sk.MIRROR)
_ARM = {"R": np.array((sk.RELBOW, sk.RWRIST) + sk.RIGHT_HAND), "L": np.array((sk.LELBOW, sk.LWRIST) + sk.LEFT_HAND)}
_SHOULDER = {"R": sk.RSHOULDER, "L": sk.LSHOULDER}
_WRIST = {"R": sk.RWRIST, "L": sk.LWRIST}
_OTHER = {"R": "L", "L": "R"}


def check(transform: str) -> str:
    """The transform name itself, or a ValueError listing the known ones."""
    if transform not in TRANSFORMS:
        raise ValueError(f"unknown speaker transform {transform!r}; transforms are {', '.join(TRANSFORMS)}")
    return transform


def mirror(pose: np.ndarray, positions: bool = True) -> np.ndarray:
    """Left/right flip of (..., 104) pose rows about the neck (see the module doc); a new array."""
    pose = np.asarray(pose)
    out = np.empty_like(pose)
    out[..., :_J] = pose[..., _MIRROR]
    out[..., _J:] = pose[..., _J + _MIRROR]
    if positions:
        out[..., 1:_J] *= -1
    return out


def active_side(pose: np.ndarray) -> str:
    """ "R" or "L": the arm whose wrist moves more relative to its shoulder over (T, 104) positions."""
    speed = {}
    for side in "RL":
        w, s = _WRIST[side], _SHOULDER[side]
        rel = np.stack([pose[:, w] - pose[:, s], pose[:, _J + w] - pose[:, _J + s]], axis=1).astype(np.float64)
        speed[side] = float(np.hypot(*np.diff(rel, axis=0).T).mean()) if len(rel) > 1 else 0.0
    return "L" if speed["L"] > speed["R"] else "R"


def _offsets(pose: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """x and y of an arm's joints relative to its shoulder: two (T, 23) arrays."""
    arm, s = _ARM[side], _SHOULDER[side]
    return pose[:, arm] - pose[:, [s]], pose[:, _J + arm] - pose[:, [_J + s]]


def arm_plan(activity_pose: np.ndarray) -> tuple[str, str]:
    """(active side, rest side) of an interval, from its whole `pose/normalize`."""
    a = active_side(activity_pose)
    return a, _OTHER[a]


def rest_offsets(pose: np.ndarray, rest_side: str) -> tuple[np.ndarray, np.ndarray]:
    """The rest pose: the per-interval median shoulder-relative x and y of the rest side's arm, (23,) each."""
    dx, dy = _offsets(pose, rest_side)
    return np.median(dx, axis=0), np.median(dy, axis=0)


def _put_arm(out: np.ndarray, side: str, dx: np.ndarray, dy: np.ndarray) -> None:
    arm, s = _ARM[side], _SHOULDER[side]
    out[:, arm] = out[:, [s]] + dx
    out[:, _J + arm] = out[:, [_J + s]] + dy


def _moved(pose: np.ndarray, source: str, target: str) -> tuple[np.ndarray, np.ndarray]:
    dx, dy = _offsets(pose, source)
    return (dx, dy) if source == target else (-dx, dy)


def arm_variant(
    pose: np.ndarray,
    transform: str,
    plan: tuple[str, str],
    rest: tuple[np.ndarray, np.ndarray] | None = None,
    positions: bool = True,
) -> np.ndarray:
    """Rows of one interval under `rightarm`, `leftarm` or `botharm` (see the module doc); a new array.

    `plan` is `arm_plan(...)` of the whole interval; `rest` is `rest_offsets(...)` of the whole interval's
    rows of the same key (positions only; a window alone would give a different median).
    """
    active, rest_side = plan
    out = np.array(pose, copy=True)
    targets: tuple[str, ...]
    still: str | None
    if transform == "botharm":
        targets, still = ("R", "L"), None
    elif transform == "rightarm":
        targets, still = ("R",), "L"
    elif transform == "leftarm":
        targets, still = ("L",), "R"
    else:
        raise ValueError(f"not an arm transform: {transform!r}")
    if not positions:  # confidences: each target joint takes its source joint's confidence
        for t in targets:
            src = _ARM[active]
            out[:, _ARM[t]] = pose[:, src]
            out[:, _J + _ARM[t]] = pose[:, _J + src]
        if still is not None:
            src = _ARM[rest_side]
            out[:, _ARM[still]] = pose[:, src]
            out[:, _J + _ARM[still]] = pose[:, _J + src]
        return out
    for t in targets:
        _put_arm(out, t, *_moved(pose, active, t))
    if still is not None:
        if rest is None:
            raise ValueError("an arm variant with a still arm needs the interval's rest offsets")
        rx, ry = rest
        if rest_side != still:
            rx = -rx
        n = len(out)
        _put_arm(out, still, np.broadcast_to(rx, (n, len(rx))), np.broadcast_to(ry, (n, len(ry))))
    return out
