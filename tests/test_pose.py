import h5py
import numpy as np
import pytest

from pats import pose
from pats import skeleton as sk


def _skeleton(rng, n=5):
    kp = np.zeros((n, 52, 3))
    kp[:, :, :2] = rng.uniform(100, 700, size=(n, 52, 2))
    kp[:, :, 2] = rng.uniform(0.1, 1, size=(n, 52))
    return kp


def test_layout_is_x_block_then_y_block_with_absolute_neck():
    kp = _skeleton(np.random.default_rng(0))
    data, conf = pose.to_pats(kp)
    assert data.shape == conf.shape == (5, 104) and data.dtype == np.float32
    assert np.allclose(data[:, 0], kp[:, 0, 0]) and np.allclose(data[:, 52], kp[:, 0, 1])
    assert np.allclose(data[:, 3], kp[:, 3, 0] - kp[:, 0, 0], atol=1e-3)
    assert np.allclose(data[:, 52 + 40], kp[:, 40, 1] - kp[:, 0, 1], atol=1e-3)
    assert np.array_equal(conf[:, :52], conf[:, 52:]) and np.allclose(conf[:, 7], kp[:, 7, 2])
    assert np.allclose(pose.from_pats(data), kp[:, :, :2], atol=1e-3)


def test_normalize_fixes_the_right_shoulder_length_and_keeps_the_neck():
    data, _ = pose.to_pats(_skeleton(np.random.default_rng(1)))
    norm = pose.normalize(data.astype(np.float64))
    length = np.hypot(norm[:, sk.RSHOULDER], norm[:, 52 + sk.RSHOULDER])
    assert np.allclose(length, 167.0)
    assert np.array_equal(norm[:, [0, 52]], data[:, [0, 52]])
    ratio = norm[:, 5] / data[:, 5]
    assert np.allclose(ratio, 167.0 / np.hypot(data[:, 1], data[:, 53]))


def test_normalize_reproduces_the_released_pats_interval(shared_data):
    with h5py.File(shared_data / "pats/processed/noah/cmu0000033570.h5", "r") as f:
        data, released = f["pose/data"][()], f["pose/normalize"][()]
    assert np.allclose(pose.normalize(data), released, rtol=1e-9, atol=1e-6)


def test_fill_missing_interpolates_and_keeps_confidence_zero():
    times = np.arange(5) / 10
    kp = np.zeros((5, 52, 3))
    kp[:, :, 2] = 1.0
    kp[:, sk.RWRIST, 0] = [0, 0, 0, 30, 40]
    kp[[1, 2], sk.RWRIST, 2] = 0  # dropped: must become 10 and 20
    kp[:, sk.LHAND_ROOT, 2] = 0  # never seen: takes its parent, the left wrist
    kp[:, sk.LWRIST, :2] = [[5, 6]] * 5
    kp[:, sk.LHAND_ROOT, :2] = 999
    out = pose.fill_missing(times, kp)
    assert np.allclose(out[:, sk.RWRIST, 0], [0, 10, 20, 30, 40])
    assert out[:, sk.RWRIST, 2].tolist() == [1, 0, 0, 1, 1]
    assert np.array_equal(out[:, sk.LHAND_ROOT, :2], kp[:, sk.LWRIST, :2])
    assert (out[:, sk.LHAND_ROOT, 2] == 0).all()


@pytest.mark.parametrize("fps", [24.0, 25.0, 29.97, 30.0, 60.0])
def test_resample_to_15_fps_is_exact_for_linear_motion(fps):
    times = np.arange(int(fps * 2)) / fps
    kp = np.ones((len(times), 52, 3))
    kp[:, :, 0] = 100 + 50 * times[:, None]
    target = np.arange(25) / 15
    out = pose.resample(times, kp, target)
    assert out.shape == (25, 52, 3)
    assert np.allclose(out[:, 0, 0], 100 + 50 * target)
    assert (out[:, :, 2] == 1).all()


def test_resample_marks_interpolated_confidence_zero():
    times = np.arange(4) / 30
    kp = np.ones((4, 52, 3))
    kp[2, 5, 2] = 0
    out = pose.resample(times, kp, np.array([0.0, 1 / 15, 0.05, 0.02, 0.1]))
    assert out[0, 5, 2] == 1  # frame 0 exactly
    assert out[1, 5, 2] == 0  # exactly on the dropped frame 2
    assert out[2, 5, 2] == 0  # between frames 1 and 2: partly made up
    assert out[3, 5, 2] == 1  # between frames 0 and 1, both detected
    assert out[4, 5, 2] == 1  # exactly on frame 3, next to the dropped one
    assert (out[:, 4, 2] == 1).all()


def test_a_missed_hand_moves_and_turns_with_its_forearm():
    times = np.arange(5) / 10
    kp = np.ones((5, 52, 3))
    kp[:, sk.RWRIST, 0] = [0, 100, 200, 300, 400]
    kp[:, sk.RELBOW, :2] = kp[:, sk.RWRIST, :2] - [0, 50]  # forearm pointing down, translated
    kp[:, sk.RHAND_ROOT, :2] = kp[:, sk.RWRIST, :2] + [5, 10]
    kp[1:4, sk.RHAND_ROOT, 2] = 0  # missed while the arm sweeps
    out = pose.fill_missing(times, kp)
    assert np.allclose(out[:, sk.RHAND_ROOT, :2], kp[:, sk.RWRIST, :2] + [5, 10])
    # the forearm turns by 90 degrees in the middle frame: the hand turns with it
    kp[2, sk.RELBOW, :2] = kp[2, sk.RWRIST, :2] - [50, 0]
    out = pose.fill_missing(times, kp)
    assert np.allclose(out[2, sk.RHAND_ROOT, :2], kp[2, sk.RWRIST, :2] + [10, -5])


def _fill_with_np_interp(times: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """fill_missing as the docstring says it, one joint at a time with np.interp: the reference."""
    out = kp.astype(np.float64, copy=True)
    hands = {j: (sk.LELBOW, sk.LWRIST) for j in sk.LEFT_HAND} | {j: (sk.RELBOW, sk.RWRIST) for j in sk.RIGHT_HAND}
    for j in range(sk.N_JOINTS):  # the body joints come first in the PATS order
        seen = out[:, j, 2] > 0
        if seen.all() or not seen.any():
            continue
        if j not in hands:
            for c in (0, 1):
                out[~seen, j, c] = np.interp(times[~seen], times[seen], out[seen, j, c])
            continue
        elbow, wrist = hands[j]
        along = out[:, wrist, :2] - out[:, elbow, :2]
        along[(along == 0).all(axis=1)] = [0.0, 1.0]
        across = np.stack([-along[:, 1], along[:, 0]], axis=1)
        rel = out[:, j, :2] - out[:, wrist, :2]
        scale = (along**2).sum(axis=1)
        a, b = (
            np.interp(times[~seen], times[seen], ((rel * axis).sum(axis=1) / scale)[seen]) for axis in (along, across)
        )
        out[~seen, j, :2] = out[~seen, wrist, :2] + a[:, None] * along[~seen] + b[:, None] * across[~seen]
    out[:, :, 2][out[:, :, 2] <= 0] = 0.0
    for j in range(sk.N_JOINTS):
        if not (kp[:, j, 2] > 0).any():
            out[:, j, :2] = out[:, sk.PARENTS[j], :2] if sk.PARENTS[j] >= 0 else 0.0
    return out


def test_fill_missing_gives_np_interps_values_to_the_bit():
    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(1, 120))
        kp = rng.normal(300, 120, (n, sk.N_JOINTS, 3)).astype(np.float32)
        kp[:, :, 2] = rng.uniform(0.1, 1, (n, sk.N_JOINTS)) * (rng.random((n, sk.N_JOINTS)) > rng.choice([0, 0.3, 0.9]))
        kp[:, rng.choice(sk.N_JOINTS, int(rng.integers(0, 6)), replace=False), 2] = 0  # never seen
        if trial % 5 == 0:
            kp[:, sk.RWRIST, :2] = kp[:, sk.RELBOW, :2]  # a forearm without length
        times = np.cumsum(rng.uniform(0.01, 0.1, n)) + rng.uniform(0, 3600)
        assert pose.fill_missing(times, kp).tobytes() == _fill_with_np_interp(times, kp).tobytes(), trial
