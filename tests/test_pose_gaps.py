"""Missing frame files and times that coincide up to round-off: issue 13."""

import json
from pathlib import Path

import numpy as np
import pytest

from pats import extract, pose
from pats import skeleton as sk
from pats.raw import Task

ELBOW = np.array([400.0, 300.0])
FOREARM = 100.0
# Right-hand points in the forearm frame (along, across elbow→wrist, in forearm lengths) at frame 9.
HAND_LOCAL = np.stack([np.linspace(0.0, 0.4, 21), 0.1 * (np.arange(21) % 3 - 1)], axis=1)


def _local(n: float) -> np.ndarray:
    """The hand in its forearm frame at (source) frame n: it opens as the arm turns."""
    return HAND_LOCAL * (n - 8)


def _right_arm(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elbow, wrist and the 21 right-hand points of source frame n: the forearm turns 45 degrees a frame."""
    a = np.deg2rad(45.0 * (n - 9))
    along = FOREARM * np.array([np.sin(a), np.cos(a)])
    across = np.array([-along[1], along[0]])
    wrist = ELBOW + along
    return ELBOW, wrist, wrist + _local(n)[:, :1] * along + _local(n)[:, 1:] * across


def _person(n: int) -> dict:
    body = np.zeros((25, 3))
    body[0], body[1] = [500, 150, 0.9], [500, 250, 0.9]  # nose, neck
    body[2], body[5] = [420, 260, 0.9], [580, 260, 0.9]  # shoulders
    elbow, wrist, hand = _right_arm(n)
    body[3], body[4] = [*elbow, 0.8], [*wrist, 0.8]
    body[6], body[7] = [600, 350, 0.8], [610, 450, 0.8]
    body[15], body[16] = [490, 140, 0.9], [510, 140, 0.9]
    right = np.concatenate([hand, np.full((21, 1), 0.6)], axis=1)
    return {
        "person_id": [-1],
        "pose_keypoints_2d": body.ravel().tolist(),
        "face_keypoints_2d": [],
        "hand_left_keypoints_2d": [],
        "hand_right_keypoints_2d": right.ravel().tolist(),
    }


def _pose_arrays(root: Path, frames: dict[int, bool], start: float, end: float, fps: float = 30.0) -> dict:
    """Extract one interval from frame files `frames` (number → somebody in it, else `"people": []`)."""
    folder = root / "keypoints" / "v"
    folder.mkdir(parents=True)
    for n, somebody in frames.items():
        doc = {"version": 1.3, "people": [_person(n)] if somebody else []}
        (folder / f"v_{n:012d}_keypoints.json").write_text(json.dumps(doc))
    task = Task(0, "i", "s", "train", "v", start, end, fps, "keypoints/v", None, None, {})
    out = extract.extract(task, root, extract.Settings())
    assert out.record["status"] != "rejected", out.record["rejects"]
    return {k: v for k, v in out.arrays.items() if k.startswith("pose/")}


def test_a_missing_frame_number_is_a_frame_with_nobody(tmp_path):
    # 30 fps, [1/3 s, 0.4 s): one pose frame, on source frame 10, whose file is missing
    gap = _pose_arrays(tmp_path / "gap", {9: True, 11: True}, 1 / 3, 0.4)
    empty = _pose_arrays(tmp_path / "empty", {9: True, 10: False, 11: True}, 1 / 3, 0.4)
    assert gap["pose/confidence"].shape == (1, 104) and (gap["pose/confidence"] == 0).all()
    for key in empty:
        assert np.array_equal(gap[key], empty[key]), key
    # the hand is filled in the forearm frame (the filled forearm of frame 10, the hand's forearm coordinates
    # interpolated), not half-way between frames 9 and 11 in image coordinates
    xy = pose.from_pats(gap["pose/data"].astype(np.float64))[0]
    elbow = (_right_arm(9)[0] + _right_arm(11)[0]) / 2
    wrist = (_right_arm(9)[1] + _right_arm(11)[1]) / 2
    along = wrist - elbow
    across = np.array([-along[1], along[0]])
    expect = wrist + _local(10)[:, :1] * along + _local(10)[:, 1:] * across
    assert np.allclose(xy[list(sk.RIGHT_HAND)], expect, atol=1e-3)
    halfway = (_right_arm(9)[2] + _right_arm(11)[2]) / 2
    assert np.abs(xy[list(sk.RIGHT_HAND)] - halfway).max() > 10


@pytest.mark.parametrize(
    "fps, missing, start, end",
    [
        (30.0, {10, 20, 21, 22, 33}, 0.2, 1.3),  # pose frames on, between and beside missing frames
        (30.0, {5, 6}, 0.2, 1.3),  # the margin frame and the first frame of the interval
        (30.0, {0, 1, 2}, 0.0, 1.0),  # the video's first files
        (25.0, {9, 10, 11, 30}, 0.3, 1.5),  # pose frames between source frames
        (29.97, {12, 13, 25}, 0.25, 1.2),
    ],
)
def test_missing_frames_give_the_arrays_of_frames_with_nobody(tmp_path, fps, missing, start, end):
    numbers = range(int(1.6 * fps))
    gap = _pose_arrays(tmp_path / "gap", {n: True for n in numbers if n not in missing}, start, end, fps)
    empty = _pose_arrays(tmp_path / "empty", {n: n not in missing for n in numbers}, start, end, fps)
    for key in empty:
        assert np.array_equal(gap[key], empty[key]), key
    assert (gap["pose/confidence"] == 0).any()


def test_frames_past_the_last_file_are_not_frames_with_nobody(tmp_path):
    # frames 0-10 only; the last pose frame, at source frame 10.3, holds frame 10 and keeps its confidence
    out = _pose_arrays(tmp_path, {n: True for n in range(11)}, 0.01, 0.4)
    conf = out["pose/confidence"]
    assert conf.shape == (6, 104) and (conf[-1, :10] > 0).all()


def test_resample_recognises_times_that_coincide_up_to_round_off():
    times = np.array([123, 124, 125]) / 30
    kp = np.ones((3, 52, 3))
    kp[:, :, 0] = [[1.0], [2.0], [3.0]]
    kp[0, :, 2] = 0  # frame 123: nobody
    kp[2, 7, 2] = 0  # frame 125: nose missed
    exact = pose.resample(times, kp, np.array([124 / 30]))
    assert (exact[0, :, 2] == 1).all()
    t = 124 / 30
    for target in (2.0 + 32 / 15, np.nextafter(t, 0), np.nextafter(t, 9)):  # one ulp off frame 124
        assert np.array_equal(pose.resample(times, kp, np.array([target])), exact), target
    for target in (t - pose.TIME_TOLERANCE / 2, t + pose.TIME_TOLERANCE / 2):
        assert np.array_equal(pose.resample(times, kp, np.array([target])), exact), target
    # beyond the tolerance a neighbour with any weight counts: its confidence 0 wins
    before = pose.resample(times, kp, np.array([t - 2 * pose.TIME_TOLERANCE]))
    after = pose.resample(times, kp, np.array([t + 2 * pose.TIME_TOLERANCE]))
    assert (before[0, :, 2] == 0).all() and (after[0, 7, 2] == 0) and (after[0, 8, 2] > 0.99)


def test_a_pats_timestamp_off_a_frame_time_by_round_off_takes_that_frame(tmp_path):
    # PATS tables write frame times up to 0.11 us off (926/30 s as 30.866666555): here 124/30 s as
    # 4.133333254, 0.08 us early; source frame 123 shows nobody
    frames = {n: n != 123 for n in range(118, 134)}
    off = _pose_arrays(tmp_path / "off", frames, 4.133333254, 4.43)
    exact = _pose_arrays(tmp_path / "exact", frames, 124 / 30, 4.43)
    detected = list(range(10)) + list(sk.RIGHT_HAND)
    assert (off["pose/confidence"][0, detected] > 0).all()
    assert np.allclose(off["pose/data"], exact["pose/data"], atol=1e-3)
    assert np.array_equal(off["pose/confidence"], exact["pose/confidence"])
