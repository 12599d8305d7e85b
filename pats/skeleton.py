"""The 52-joint PATS skeleton, as data: joint names, parents, groups and OpenPose index maps.

Everything that needs a joint index (parsing, normalisation, masks, mirroring, drawing) reads it
from here, so the magic numbers of the original code appear in one place only.
"""

from __future__ import annotations

import numpy as np

_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Little")


def _hand(side: str) -> tuple[str, ...]:
    return (f"{side}HandRoot",) + tuple(f"{side}Hand{f}{k}" for f in _FINGERS for k in range(1, 5))


BODY_JOINTS: tuple[str, ...] = (
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "Nose",
    "REye",
    "LEye",
)
#: The 52 joint names in PATS order: 10 body joints, 21 left-hand points, 21 right-hand points.
JOINTS: tuple[str, ...] = BODY_JOINTS + _hand("L") + _hand("R")
N_JOINTS: int = len(JOINTS)
#: Features per frame of `pose/data`: 52 x values, then 52 y values.
N_FEATURES: int = 2 * N_JOINTS

BODY = tuple(range(0, 10))
LEFT_HAND = tuple(range(10, 31))
RIGHT_HAND = tuple(range(31, 52))

NECK, RSHOULDER, RELBOW, RWRIST, LSHOULDER, LELBOW, LWRIST, NOSE, REYE, LEYE = BODY
LHAND_ROOT, RHAND_ROOT = LEFT_HAND[0], RIGHT_HAND[0]


def _hand_parents(root: int, wrist: int) -> list[int]:
    parents = [wrist]
    for f in range(5):
        base = root + 1 + 4 * f
        parents += [root, base, base + 1, base + 2]
    return parents


#: Parent of each joint (-1 for the root, the neck); used for drawing and for filling joints never seen.
PARENTS: tuple[int, ...] = tuple(
    [-1, NECK, RSHOULDER, RELBOW, NECK, LSHOULDER, LELBOW, NECK, NOSE, NOSE]
    + _hand_parents(LHAND_ROOT, LWRIST)
    + _hand_parents(RHAND_ROOT, RWRIST)
)

#: OpenPose body keypoint index of each PATS body joint (PATS 0-9), per body model.
OPENPOSE_BODY: dict[str, tuple[int, ...]] = {
    "BODY_25": (1, 2, 3, 4, 5, 6, 7, 0, 15, 16),
    "COCO_18": (1, 2, 3, 4, 5, 6, 7, 0, 14, 15),
}
#: Number of keypoints of each OpenPose body model (told apart by array length).
OPENPOSE_BODY_SIZE: dict[int, str] = {25: "BODY_25", 18: "COCO_18"}
#: OpenPose hand keypoints 0-20 map one for one onto the 21 PATS hand points (wrist, then finger bases to tips).
OPENPOSE_HAND_SIZE: int = 21

#: Joints the Mix-StAGE trainer drops before the model sees the pose: neck, nose and eyes.
MIXSTAGE_MASK: tuple[int, ...] = (NECK, NOSE, REYE, LEYE)
#: The 49-joint subset of Speech2Gesture / `Skeleton2D.joint_subset`: nose and eyes removed, neck kept.
JOINTS_49: tuple[int, ...] = tuple(range(7)) + tuple(range(10, 52))
#: Joints whose confidence seeds the choice of the speaker among several people.
UPPER_BODY: tuple[int, ...] = (NECK, RSHOULDER, RELBOW, RWRIST, LSHOULDER, LELBOW, LWRIST, NOSE)


def _mirror_map() -> tuple[int, ...]:
    index = {name: i for i, name in enumerate(JOINTS)}
    swap = []
    for name in JOINTS:
        if name.startswith("R") and name[1:2].isupper():
            other = "L" + name[1:]
        elif name.startswith("L") and name[1:2].isupper():
            other = "R" + name[1:]
        else:
            other = name
        swap.append(index[other])
    return tuple(swap)


#: For each joint, its left/right counterpart (itself for the neck and nose).
MIRROR: tuple[int, ...] = _mirror_map()


def feature_columns(joints: tuple[int, ...] | list[int]) -> np.ndarray:
    """Column indices in the (T, 104) layout of the x and then the y of the given joints."""
    j = np.asarray(joints, dtype=np.int64)
    return np.concatenate([j, j + N_JOINTS])
