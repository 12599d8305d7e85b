"""Metrics against numbers worked out by hand on tiny arrays, including each compat="mixstage" difference."""

import math

import numpy as np
import pytest

from pats import metrics as m
from pats import skeleton as sk
from pats.models.priors import Priors, features

J = sk.N_JOINTS


def _frame(**joints):
    """One (104,) frame with the given joints at (x, y), everything else at 0: _frame(j1=(1, 0))."""
    f = np.zeros(sk.N_FEATURES)
    for name, (x, y) in joints.items():
        j = int(name[1:])
        f[j], f[J + j] = x, y
    return f


# ------------------------------------------------------------------------------------------------ PCK


def test_pck_point_at_threshold_counts_only_under_clean_le():
    gt = _frame(j1=(0, 0), j2=(10, 0))[None, None]  # box over joints 1-2 (and over all 52): size 10
    pred = _frame(j1=(1, 0), j2=(10, 0))[None, None]  # joint 1 exactly at 0.1 * 10 = 1 px
    clean = m.pck(pred, gt, joints=(1, 2))
    assert clean == pytest.approx({"pck_0.1": 1.0, "pck_0.2": 1.0, "pck": 1.0})
    strict = m.pck(pred, gt, joints=(1, 2), compat="mixstage")
    assert strict == pytest.approx({"pck_0.1": 0.5, "pck_0.2": 1.0, "pck": 0.75})


def test_pck_mixstage_box_spans_all_52_joints_and_is_root_relative():
    # The GT nose at y = -40 widens the all-joint box to 40 px; the chosen joints 1-2 span 10 px.
    gt = _frame(j0=(300, 200), j1=(0, 0), j2=(10, 0), j7=(0, -40))[None, None]
    pred = _frame(j0=(500, 100), j1=(0, 0), j2=(10, 3))[None, None]  # joint 2 is 3 px off; neck ignored
    assert m.pck(pred, gt, joints=(1, 2)) == pytest.approx({"pck_0.1": 0.5, "pck_0.2": 0.5, "pck": 0.5})
    assert m.pck(pred, gt, joints=(1, 2), compat="mixstage") == pytest.approx(
        {"pck_0.1": 1.0, "pck_0.2": 1.0, "pck": 1.0}
    )  # thresholds 4 and 8 px


def test_pck_default_joints_are_the_48_kept_ones():
    gt = np.stack([_frame(j1=(5, 5), j2=(20, 0), j7=(0, -30))] * 3)[None]
    pred = gt.copy()
    pred[..., 7] += 50  # the nose is wrong, but it is not evaluated
    assert m.pck(pred, gt)["pck"] == 1.0
    pred[..., 1] += 50  # joint 1 is: 1 of 48 joints wrong
    assert m.pck(pred, gt)["pck_0.2"] == pytest.approx(47 / 48)


def test_pck_running_average_differs_from_pooled_on_unequal_batches():
    gt = np.tile(_frame(j1=(0, 0), j2=(10, 0)), (4, 1, 1))  # 4 windows of 1 frame, box size 10
    pred = gt.copy()
    pred[0, 0, 1] = 0.5  # window 0: joint 1 hits at 0.1 and 0.2
    pred[1:, 0, 1] = 1.5  # windows 1-3: joint 1 misses at 0.1 (thr 1), hits at 0.2
    pooled = {"pck_0.1": 5 / 8, "pck_0.2": 1.0, "pck": 0.8125}
    assert m.pck(pred, gt, joints=(1, 2)) == pytest.approx(pooled)
    assert m.pck(pred, gt, joints=(1, 2), batch_size=1) == pytest.approx(pooled)  # clean: batches irrelevant
    assert m.pck(pred, gt, joints=(1, 2), compat="mixstage") == pytest.approx(pooled)  # one call
    # batch_size=1 gives 4 calls; the running averages after each are (1,1), (3/4,1), (4/6,1), (5/8,1),
    # and the meter averages their means with equal weights (2 joints x 1 frame per call).
    quirk = m.pck(pred, gt, joints=(1, 2), compat="mixstage", batch_size=1)
    expect = (1 + (0.75 + 1) / 2 + (4 / 6 + 1) / 2 + 0.8125) / 4
    assert quirk["pck_0.1"] == pytest.approx(5 / 8) and quirk["pck"] == pytest.approx(expect)
    assert quirk["pck"] != pytest.approx(pooled["pck"])


def test_pck_unequal_two_calls_by_hand():
    gt = np.tile(_frame(j1=(0, 0), j2=(10, 0)), (4, 1, 1))
    pred = gt.copy()
    pred[:3, 0, 1] = 1.5  # first call of 3 windows: (0.5, 1) each
    pred[3, 0, 1] = 0.5  # second call of 1 window: (1, 1)
    out = m.pck(pred, gt, joints=(1, 2), compat="mixstage", batch_size=3)
    # after call 1: (0.5, 1) -> 0.75, weight 6; after call 2: (5/8, 1) -> 0.8125, weight 2.
    assert out["pck"] == pytest.approx((0.75 * 6 + 0.8125 * 2) / 8)
    assert out["pck_0.1"] == pytest.approx(5 / 8)


def test_pck_running_average_over_calls_of_varying_size_by_hand():
    gt = np.tile(_frame(j1=(0, 0), j2=(10, 0)), (6, 1, 1))  # 6 windows of 1 frame; thresholds 1 and 2 px
    pred = gt.copy()
    # joint 1 off by 0.5 (hit, hit), 1.5 (miss, hit) or 2.5 (miss, miss); joint 2 always hits
    pred[:, 0, 1] += [2.5, 0.5, 0.5, 1.5, 1.5, 2.5]
    out = m.pck(pred, gt, joints=(1, 2), compat="mixstage", sizes=[1, 3, 2])
    # Hits (alpha 0.1, 0.2) per call, out of n = 2 x frames: (1, 1) of 2, (5, 6) of 6, (2, 3) of 4.
    # Running averages: (1/2, 1/2) -> 0.5; (6/8, 7/8) -> 0.8125; (8/12, 10/12) -> 0.75;
    # the meter weighs them by n: (2 * 0.5 + 6 * 0.8125 + 4 * 0.75) / 12 = 8.875 / 12.
    assert out["pck"] == pytest.approx(8.875 / 12, abs=1e-12)
    assert out["pck_0.1"] == pytest.approx(8 / 12) and out["pck_0.2"] == pytest.approx(10 / 12)
    assert m.pck(pred, gt, joints=(1, 2), compat="mixstage")["pck"] == pytest.approx(0.75)  # one call
    for b in (1, 2, 3):  # no equal-size cut gives it
        assert m.pck(pred, gt, joints=(1, 2), compat="mixstage", batch_size=b)["pck"] != pytest.approx(8.875 / 12)
    # frames of a flat (F, 104) array count the same; clean PCK is pooled whatever the calls
    assert m.pck(pred[:, 0], gt[:, 0], joints=(1, 2), compat="mixstage", sizes=(1, 3, 2)) == pytest.approx(out)
    assert m.pck(pred, gt, joints=(1, 2), sizes=[1, 3, 2]) == pytest.approx(m.pck(pred, gt, joints=(1, 2)))
    # batch_size is the equal-size shorthand
    assert m.pck(pred, gt, joints=(1, 2), compat="mixstage", batch_size=4) == pytest.approx(
        m.pck(pred, gt, joints=(1, 2), compat="mixstage", sizes=[4, 2])
    )


def test_pck_rejects_bad_sizes():
    x = np.zeros((4, 2, 104))
    for bad in ([1, 2], [2, 3], [0, 4], [1.5, 2.5], []):
        with pytest.raises(ValueError, match="sizes"):
            m.pck(x, x, compat="mixstage", sizes=bad)
    with pytest.raises(ValueError, match="not both"):
        m.pck(x, x, sizes=[4], batch_size=2)
    with pytest.raises(ValueError, match="batch_size"):
        m.pck(x, x, batch_size=0)


def test_pck_rejects_bad_input():
    with pytest.raises(ValueError):
        m.pck(np.zeros((2, 104)), np.zeros((3, 104)))
    with pytest.raises(ValueError):
        m.pck(np.zeros((2, 96)), np.zeros((2, 96)))
    with pytest.raises(ValueError):
        m.pck(np.zeros((2, 104)), np.zeros((2, 104)), compat="paper")


# -------------------------------------------------------------------------------------------- mode F1


def test_mode_f1_by_hand_and_against_sklearn():
    from sklearn.metrics import f1_score

    gt, pred = [0, 0, 1, 1], [0, 1, 1, 1]
    # class 0: P 1, R 1/2, F1 2/3; class 1: P 2/3, R 1, F1 0.8; weights 2 and 2.
    assert m.mode_f1(pred, gt) == pytest.approx((2 / 3 + 0.8) / 2)
    assert m.mode_f1(pred, gt) == pytest.approx(f1_score(gt, pred, average="weighted"))
    # Classes never predicted get F1 0 (0/0 -> 0), not NaN.
    assert m.mode_f1([0, 0, 0], [0, 1, 2]) == pytest.approx((0.5 * 1) / 3)
    assert m.mode_f1(np.array([[3, 3]]), np.array([[3, 3]])) == 1.0


def test_mode_labels_use_the_cached_centres_and_compat_velocity():
    A, B = np.zeros(96), np.full(96, 2.0)
    centres = features(np.stack([A, B, B])[None])  # rows: A still, B moving (from A), B still
    pri = Priors(centres)
    windows = np.stack([np.stack([A, A]), np.stack([B, B])])  # (2, 2, 96)
    assert m.mode_labels(windows, pri).tolist() == [[0, 0], [2, 2]]
    # Official: velocity over the flattened 4-frame sequence, so window 2 starts "moving".
    assert m.mode_labels(windows, pri, compat="mixstage").tolist() == [[0, 0], [1, 2]]
    full = np.full((2, 2, 104), 999.0)  # masked joints hold junk; they are dropped
    full[..., sk.feature_columns(m.KEPT_JOINTS)] = windows
    assert m.mode_labels(full, pri).tolist() == [[0, 0], [2, 2]]
    assert m.mode_labels(full[0], pri).tolist() == [0, 0]
    assert m.mode_f1(m.mode_labels(full, pri), m.mode_labels(windows, pri)) == 1.0


def test_mode_f1_compat_restarts_velocity_at_each_call_by_hand():
    A, B = np.zeros(96), np.full(96, 2.0)
    # centres: 0 A still, 1 B arriving from A, 2 B still, 3 A arriving from B
    pri = Priors(features(np.stack([A, B, B, A])[None]))
    gt = np.stack([A, B, A, A, B])  # 5 frames; two calls of 2 and 3 frames
    pred = np.stack([A, A, B, B, A])
    # Official: velocity 0 on the first frame of each call, so frame 2 (the start of call 2) is "still".
    g_lab = m.mode_labels(gt, pri, compat="mixstage", sizes=[2, 3])
    p_lab = m.mode_labels(pred, pri, compat="mixstage", sizes=[2, 3])
    assert g_lab.tolist() == [0, 1, 0, 0, 1] and p_lab.tolist() == [0, 0, 2, 2, 3]
    # (gt, pred) pairs (0,0) (1,0) (0,2) (0,2) (1,3): class 0 P 1/2, R 1/3, F1 2/5, support 3; class 1 F1 0,
    # support 2: weighted F1 = 3 * 0.4 / 5 = 0.24.
    assert m.mode_f1(p_lab, g_lab, n_classes=8) == pytest.approx(0.24)
    # One sequence: frame 2 moves (gt A from B: 3; pred B from A: 1); class 0 P 1/2, R 1/2, support 2 of 5.
    one = m.mode_f1(m.mode_labels(pred, pri, compat="mixstage"), m.mode_labels(gt, pri, compat="mixstage"))
    assert one == pytest.approx(0.2)
    # Windows count as rows too: 2 windows of 2 frames, one call each, are each window on its own.
    w = np.stack([np.stack([A, B]), np.stack([A, B])])
    assert m.mode_labels(w, pri, compat="mixstage", sizes=[1, 1]).tolist() == m.mode_labels(w, pri).tolist()
    assert m.mode_labels(w, pri, compat="mixstage").tolist() == [[0, 1], [3, 1]]
    with pytest.raises(ValueError, match="sizes"):
        m.mode_labels(gt, pri, compat="mixstage", sizes=[2, 2])


# ------------------------------------------------------------------------------------ inception score


def test_inception_score_by_hand():
    assert m.inception_score(np.eye(4), splits=1) == pytest.approx((4.0, 0.0))
    assert m.inception_score(np.full((6, 3), 1 / 3), splits=2)[0] == pytest.approx(1.0)
    p = np.array([[0.5, 0.5], [1.0, 0.0]])
    marg = np.array([0.75, 0.25])
    kl = 0.5 * (2 * 0.5 * math.log(0.5)) - (marg * np.log(marg)).sum()
    assert m.inception_score(p, splits=1)[0] == pytest.approx(math.exp(kl))
    assert m.inception_score(p, compat="mixstage")[0] == pytest.approx(math.exp(kl), rel=1e-5)


def test_inception_score_one_split_vs_ten():
    p = np.repeat(np.eye(2), 10, axis=0)  # 10 rows of class 0, then 10 of class 1
    assert m.inception_score(p, splits=10) == pytest.approx((1.0, 0.0))  # each split holds one class
    one, std = m.inception_score(p, splits=10, compat="mixstage")  # the official code ignores splits
    assert one == pytest.approx(2.0, rel=1e-5) and std == 0.0
    mean, std = m.inception_score(np.r_[np.eye(2), [[1.0, 0.0], [1.0, 0.0]]], splits=2)
    assert mean == pytest.approx((2 + 1) / 2) and std == pytest.approx(0.5)


def test_classifier_probs_runs_the_speaker_classifier():
    torch = pytest.importorskip("torch")
    from pats.models.classifier import SpeakerClassifier
    from pats.models.config import ClassifierConfig

    torch.manual_seed(0)
    model = SpeakerClassifier(ClassifierConfig(n_speakers=3, widths=(8, 8, 8, 8, 8)))
    x = np.random.default_rng(0).normal(size=(5, 64, 96)).astype(np.float32)
    probs = m.classifier_probs(model, x, batch_size=2)
    assert probs.shape == (5, 3) and np.allclose(probs.sum(1), 1)
    full = np.zeros((5, 64, 104), np.float32)
    full[..., sk.feature_columns(m.KEPT_JOINTS)] = x
    assert np.allclose(m.classifier_probs(model, torch.from_numpy(full)), probs, atol=1e-6)
    assert 1.0 <= m.inception_score(probs, splits=1)[0] <= 3.0


def test_inception_score_with_a_float64_classifier_matches_float32():
    torch = pytest.importorskip("torch")
    import copy

    from pats.models.classifier import SpeakerClassifier
    from pats.models.config import ClassifierConfig

    torch.manual_seed(0)
    model = SpeakerClassifier(ClassifierConfig(n_speakers=3, widths=(8, 8, 8, 8, 8)))
    x = np.random.default_rng(1).normal(size=(6, 64, 96))
    p32 = m.classifier_probs(model, x.astype(np.float32))
    model64 = copy.deepcopy(model).double()  # the official code runs in float64
    p64 = m.classifier_probs(model64, x)  # float64 windows
    assert np.allclose(m.classifier_probs(model64, torch.from_numpy(x.astype(np.float32))), p64, atol=1e-6)
    assert np.allclose(p64, p32, atol=1e-6)
    direct = model64.predict_proba(torch.from_numpy(x).float())  # a float32 tensor into the float64 module
    assert direct.dtype == torch.float64 and np.allclose(direct.numpy(), p64)
    for compat, splits in ((None, 2), ("mixstage", 10)):
        ref = m.inception_score(p32, splits=splits, compat=compat)
        assert m.inception_score(p64, splits=splits, compat=compat) == pytest.approx(ref, abs=1e-6)
        assert m.inception_score(direct, splits=splits, compat=compat) == pytest.approx(ref, abs=1e-6)


# ------------------------------------------------------------------------------ FID, L1, diversity


def test_fid_by_hand():
    # 1-d: means 3 and 1, unbiased variances 8 and 2: (3-1)^2 + 8 + 2 - 2 sqrt(16) = 6.
    assert m.fid([[1.0], [5.0]], [[0.0], [2.0]], joints=None) == pytest.approx(6.0)
    gt = np.random.default_rng(0).normal(size=(4, 60, 104))
    assert m.fid(gt, gt) == pytest.approx(0.0, abs=1e-6)
    shifted = gt.copy()
    shifted[..., sk.feature_columns(m.KEPT_JOINTS)] += 0.5
    shifted[..., 7] += 100  # a masked joint: ignored
    assert m.fid(shifted, gt) == pytest.approx(96 * 0.25, rel=1e-6)


def test_l1_and_velocity_l1_by_hand():
    gt = np.zeros((2, 3, 104))
    pred = gt.copy()
    pred[0, :, 1] = [0, 1, 2]  # joint 1 x ramps in window 0
    pred[1, :, 1] = 10  # and sits still at 10 in window 1
    pred[..., 0] = 100  # the neck is masked: ignored
    assert m.l1(pred, gt) == pytest.approx((0 + 1 + 2 + 30) / (6 * 96))
    # Differences within windows only: 1, 1 in window 0, nothing in window 1 (no 2 -> 10 jump).
    assert m.velocity_l1(pred, gt) == pytest.approx(2 / (4 * 96))
    assert m.l1(pred, gt, joints=(0,)) == pytest.approx(100 / 2)


def test_diversity_by_hand():
    pose = np.zeros((2, 104))
    pose[0, 1], pose[1, 1] = 2, -2
    assert m.diversity(pose) == pytest.approx(4 / (2 * 96))
    mean = np.zeros(104)
    mean[J + 1] = 3  # training-mean y of joint 1
    assert m.diversity(pose, mean) == pytest.approx((4 + 6) / (2 * 96))


# ------------------------------------------------------------------------------ bootstrap, seeds


def test_paired_bootstrap_identical_and_different():
    rng = np.random.default_rng(1)
    a = rng.normal(0.5, 0.2, size=40)
    same = m.paired_bootstrap(a, a.copy(), n=2000)
    assert same.diff == 0.0 and same.p_value == 1.0 and same.ci == (0.0, 0.0)
    b = a - 1.0 + rng.normal(0, 0.05, size=40)
    diff = m.paired_bootstrap(a, b, n=2000)
    assert diff.p_value == 0.0 and diff.ci[0] > 0.8 and diff.ci[1] < 1.2
    assert diff.ci[0] <= diff.diff <= diff.ci[1]


def test_paired_bootstrap_is_deterministic_per_seed():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=30), rng.normal(size=30)
    r1, r2 = m.paired_bootstrap(a, b, n=3000, seed=7), m.paired_bootstrap(a, b, n=3000, seed=7)
    assert r1 == r2 and 0.0 < r1.p_value <= 1.0
    assert m.paired_bootstrap(a, b, n=3000, seed=8).ci != r1.ci
    med = m.paired_bootstrap(a, b, n=500, seed=7, statistic=np.median)
    assert med.diff == pytest.approx(np.median(a) - np.median(b))
    with pytest.raises(ValueError):
        m.paired_bootstrap(a, b[:-1])


def test_mean_std_over_seeds():
    assert m.mean_std([1.0, 2.0, 3.0]) == pytest.approx((2.0, 1.0))
    out = m.mean_std([{"pck": 0.5, "f1": 1.0}, {"pck": 0.7, "f1": 1.0, "is": 2.0}])
    assert set(out) == {"pck", "f1"}
    assert out["pck"] == pytest.approx((0.6, math.sqrt(0.02))) and out["f1"] == pytest.approx((1.0, 0.0))
    mean, std = m.mean_std([4.0])
    assert mean == 4.0 and math.isnan(std)


def test_pck_frames_averages_to_the_pooled_pck_and_scores_each_frame():
    rng = np.random.default_rng(3)
    gt = rng.normal(0, 50, (3, 7, 104))
    pred = gt + rng.normal(0, 8, gt.shape)
    frames = m.pck_frames(pred, gt)
    assert frames.shape == (3, 7) and ((0 <= frames) & (frames <= 1)).all()
    assert frames.mean() == pytest.approx(m.pck(pred, gt)["pck"])
    assert (m.pck_frames(gt, gt) == 1).all()


# ------------------------------------------------------------------- macro F1, F1 and diversity by group


def test_mode_f1_macro_by_hand_and_against_sklearn():
    from sklearn.metrics import f1_score

    gt, pred = [0, 0, 0, 1], [0, 0, 1, 1]
    # class 0: P 1, R 2/3, F1 0.8; class 1: P 1/2, R 1, F1 2/3; supports 3 and 1.
    assert m.mode_f1(pred, gt, average="macro") == pytest.approx((0.8 + 2 / 3) / 2)
    assert m.mode_f1(pred, gt) == pytest.approx((3 * 0.8 + 2 / 3) / 4)  # weighted: unchanged default
    assert m.mode_f1(pred, gt, average="macro") == pytest.approx(f1_score(gt, pred, average="macro"))
    # Only classes seen in GT or prediction count: n_classes=8 adds no empty classes to the mean.
    assert m.mode_f1(pred, gt, n_classes=8, average="macro") == pytest.approx((0.8 + 2 / 3) / 2)
    # A class only predicted (never in the GT) counts, with F1 0.
    assert m.mode_f1([0, 2], [0, 0], average="macro") == pytest.approx((2 / 3 + 0) / 2)
    with pytest.raises(ValueError):
        m.mode_f1(pred, gt, average="micro")
    with pytest.raises(ValueError):
        m.mode_f1([0, 9], [0, 1], n_classes=8)


def test_static_output_scores_low_under_macro_f1_by_group():
    gt = np.tile(np.repeat(np.arange(8), 4), (3, 1))  # 3 windows of 32 frames, 8 balanced classes
    groups = ["a", "b", "c"]
    for mode in range(8):
        static = np.full_like(gt, mode)
        per_group = m.mode_f1_by_group(static, gt, groups)
        # its class: P 1/8, R 1, F1 2/9; the 7 others F1 0; macro over the 8 present classes.
        assert per_group == pytest.approx((2 / 9) / 8) and per_group <= 2 / 9
        assert m.mode_f1(static, gt, average="macro") == pytest.approx(1 / 36)
    assert m.mode_f1_by_group(gt, gt, groups) == 1.0


def test_mode_f1_by_group_weights_each_group_once():
    # Group "a": 3 windows, all right; group "b": 1 window, all wrong. Pooled F1 would lean to "a".
    gt = np.array([[0, 1], [0, 1], [0, 1], [0, 1]])
    pred = np.array([[0, 1], [0, 1], [0, 1], [1, 0]])
    groups = np.array(["a", "a", "a", "b"])
    assert m.mode_f1_by_group(pred, gt, groups) == pytest.approx((1.0 + 0.0) / 2)
    # Per-frame groups give the same; flat labels with per-frame groups too.
    frame_groups = np.repeat(groups, 2)
    assert m.mode_f1_by_group(pred, gt, frame_groups) == pytest.approx(0.5)
    assert m.mode_f1_by_group(pred.ravel(), gt.ravel(), frame_groups) == pytest.approx(0.5)
    assert m.mode_f1_by_group(pred, gt, groups, average="weighted") == pytest.approx(0.5)
    assert m.mode_f1(pred, gt, average="macro") == pytest.approx(0.75)  # pooled, for contrast
    with pytest.raises(ValueError):
        m.mode_f1_by_group(pred, gt, ["a", "b", "c"])


def test_diversity_within_held_pose_is_zero_and_by_hand():
    rng = np.random.default_rng(4)
    means = rng.normal(0, 50, (2, 104))  # two speakers with very different postures, each held still
    held = np.repeat(means[:, None], 5, axis=1)  # (2 windows, 5 frames, 104)
    assert m.diversity_within(held, ["s1", "s2"]) == 0.0
    assert m.diversity(held) > 10  # the pooled diversity counts the posture gap; within-group does not
    pose = np.zeros((3, 2, 104))
    pose[0, :, 1] = [1, -1]  # speaker A, window 0: joint 1 x at +-1 about A's mean 0
    pose[1, :, 1] = [3, -3]  # speaker A, window 1
    pose[2, :, 1] = [100, 100]  # speaker B: held still at 100
    pose[..., 0] = 1e3  # the neck is not a kept joint
    # A: |x - 0| = 1, 1, 3, 3 on one of 96 columns -> 8 / (4 * 96); B: 0; equal weight per speaker.
    assert m.diversity_within(pose, ["A", "A", "B"]) == pytest.approx((8 / (4 * 96) + 0) / 2)
    assert m.diversity_within(pose, np.repeat(["A", "A", "B"], 2)) == pytest.approx(8 / (4 * 96) / 2)
    assert m.diversity_within(pose, ["A", "A", "A"]) == pytest.approx(
        m.diversity(pose)
    )  # one group: the pooled diversity about the group's own mean
    with pytest.raises(ValueError):
        m.diversity_within(pose, ["A", "B"])


# ----------------------------------------------------------------------------------- motion features


def test_motion_features_by_hand_and_zero_for_a_held_window():
    x = np.zeros((2, 3, 5))
    x[0, :, 2] = [1.0, 4.0, 6.0]
    v = m.motion_features(x)
    assert v.shape == x.shape and v[0, :, 2].tolist() == [0.0, 3.0, 2.0] and not v[1].any()
    c = m.motion_features(x, kind="centered")
    assert c[0, :, 2] == pytest.approx([-8 / 3, 1 / 3, 7 / 3]) and np.allclose(c.mean(-2), 0)
    held = np.broadcast_to(np.random.default_rng(5).normal(size=(4, 1, 104)), (4, 64, 104))
    for kind in ("velocity", "centered"):
        assert not m.motion_features(held, kind).any()
        # Adding a constant posture to a window changes neither view.
        assert np.allclose(m.motion_features(x + 7.0, kind), m.motion_features(x, kind))
    with pytest.raises(ValueError):
        m.motion_features(x, kind="acceleration")


# ------------------------------------------------------------------------------------- stroke timing


def _wrist_window(centres, T=40, amp=50.0, joint=sk.RWRIST):
    """(T, 104) with one joint's x a sum of tanh steps centred at ``centres``: its speed peaks there."""
    t = np.arange(T, dtype=np.float64)
    w = np.zeros((T, sk.N_FEATURES))
    w[:, joint] = sum(amp * np.tanh((t - c) / 2) for c in centres)
    return w


def test_velocity_peaks_find_the_strokes_and_none_in_a_held_pose():
    w = _wrist_window([10, 25])
    w[:, 0] = np.linspace(0, 500, len(w))  # the neck drifting (absolute column) is not a stroke
    peaks = m.velocity_peaks(np.stack([w, np.zeros_like(w)]))
    assert [p.tolist() for p in peaks] == [[10, 25], []]
    assert [p.tolist() for p in m.velocity_peaks(w)] == [[10, 25]]  # one (T, 104) window
    left = _wrist_window([18], joint=sk.LWRIST)
    assert m.velocity_peaks(left)[0].tolist() == [18]  # either wrist
    assert m.velocity_peaks(_wrist_window([18], joint=sk.RELBOW))[0].tolist() == []  # not a wrist
    assert m.velocity_peaks(_wrist_window([18], joint=sk.RELBOW), joints=(sk.RELBOW,))[0].tolist() == [18]
    # The speed at the centre of a tanh step is (x[c+1] - x[c-1]) / 2 = amp * tanh(1/2) ~ 0.46 amp px/frame;
    # a tiny step (amp 1) is below the 2 px/frame prominence, so jitter is not a stroke.
    assert m.velocity_peaks(_wrist_window([18], amp=1.0))[0].tolist() == []
    assert m.velocity_peaks(_wrist_window([18], amp=1.0), min_prominence=0.1)[0].tolist() == [18]
    # Two strokes 2 frames apart merge (minimum distance 3 frames at 15 fps); 4 apart stay two, but not at
    # 30 fps, where the 0.2 s minimum distance is 6 frames.
    assert len(m.velocity_peaks(_wrist_window([16, 18], amp=20.0))[0]) == 1
    assert m.velocity_peaks(_wrist_window([16, 20], amp=30.0))[0].tolist() == [16, 20]
    assert len(m.velocity_peaks(_wrist_window([16, 20], amp=30.0), fps=30.0)[0]) == 1


def test_timing_f1_known_answers():
    exact = m.timing_f1([np.array([5, 20])], [np.array([5, 20])])
    assert exact == {"precision": 1.0, "recall": 1.0, "f1": 1.0, "n_pred": 2, "n_true": 2, "matched": 2}
    assert m.timing_f1([7], [5])["matched"] == 1  # off by 2 counts at tol 2
    assert m.timing_f1([8], [5])["matched"] == 0  # off by 3 does not
    assert m.timing_f1([8], [5], tol=3)["matched"] == 1
    # One true event cannot be matched twice: two predictions near one truth -> 1 match.
    two = m.timing_f1([4, 6], [5])
    assert two["matched"] == 1 and two["precision"] == 0.5 and two["recall"] == 1.0
    assert two["f1"] == pytest.approx(2 / 3)
    # Closest pairs first: pred 6 takes true 5 (distance 1) before pred 3 could; pred 3 then takes 1.
    assert m.timing_f1([3, 6], [1, 5])["matched"] == 2
    assert m.timing_f1([4], [2, 5])["matched"] == 1
    # Counts pool over windows, and events never match across windows.
    pooled = m.timing_f1([[10], [3, 30]], [[10, 40], [12]])
    assert (pooled["matched"], pooled["n_pred"], pooled["n_true"]) == (1, 3, 3)
    assert pooled["precision"] == pytest.approx(1 / 3) and pooled["recall"] == pytest.approx(1 / 3)
    static = m.timing_f1([[], []], [[4], [9]])  # a static output: no strokes
    assert static["f1"] == 0.0 and static["precision"] == 0.0 and static["recall"] == 0.0
    assert m.timing_f1([[]], [[]])["f1"] == 0.0
    with pytest.raises(ValueError):
        m.timing_f1([[1], [2]], [[1]])


def test_timing_f1_of_the_gt_strokes_with_themselves():
    w = np.stack([_wrist_window([8, 20, 31]), _wrist_window([12])])
    gt = m.velocity_peaks(w)
    assert m.timing_f1(gt, gt)["f1"] == 1.0
    late = m.velocity_peaks(np.stack([_wrist_window([10, 22, 33]), _wrist_window([14])]))  # 2 frames late
    assert m.timing_f1(late, gt)["f1"] == 1.0 and m.timing_f1(late, gt, tol=1)["f1"] == 0.0


# ------------------------------------------------------------------------------ onsets, beat consistency


def test_audio_onsets_by_hand():
    spec = np.full((40, 16), -10.0)
    spec[10] += 5.0  # a click: flux up at 10 (its fall at 11 is rectified away)
    spec[20:26] += 4.0  # a sound that starts at 20 and holds: one onset
    spec[33, :4] += 6.0  # a click in 4 of 16 bands
    assert m.audio_onsets(spec).tolist() == [10, 20, 33]
    assert m.audio_onsets(spec + 100.0).tolist() == [10, 20, 33]  # level does not matter
    assert m.audio_onsets(spec * 3.0).tolist() == [10, 20, 33]  # nor the scale of the log
    assert m.audio_onsets(np.full((40, 16), -10.0)).tolist() == []  # silence
    out = m.audio_onsets(np.stack([spec, np.full_like(spec, -3.0)]))
    assert [o.tolist() for o in out] == [[10, 20, 33], []]
    close = np.full((20, 8), 0.0)
    close[5], close[7] = 3.0, 6.0  # clicks 2 frames apart: two onsets at the default minimum distance 2
    assert m.audio_onsets(close).tolist() == [5, 7]
    assert m.audio_onsets(close, min_distance=3).tolist() == [7]  # closer than 3: the larger one stays


def test_beat_consistency_known_answers():
    assert m.beat_consistency([3, 9, 20], [3, 9, 20]) == 1.0  # coincident beats
    # A shift of sigma gives exp(-1/2): 1 frame at 10 fps is 0.1 s; 3 frames at 15 fps is 0.2 s.
    assert m.beat_consistency([4], [5], fps=10.0, sigma=0.1) == pytest.approx(math.exp(-0.5))
    assert m.beat_consistency([10], [13], sigma=0.2) == pytest.approx(math.exp(-0.5))
    # Each motion beat scores against its nearest audio beat; the mean pools over all motion beats.
    assert m.beat_consistency([[2, 10], [7]], [[2], [8]], fps=10.0, sigma=0.1) == pytest.approx(
        (1 + math.exp(-32) + math.exp(-0.5)) / 3
    )
    # Audio in another window does not count; a window without audio beats scores 0 per motion beat.
    assert m.beat_consistency([[5], [5]], [[], [5]]) == pytest.approx(0.5)
    # Windows without motion beats contribute nothing; no motion beats at all: undefined.
    assert m.beat_consistency([[], [5]], [[5], [5]]) == 1.0
    assert math.isnan(m.beat_consistency([[], []], [[4], [9]]))
    # BEAT's direction: the mean over audio onsets of the distance to the nearest motion beat.
    assert m.beat_consistency([10], [10, 13], sigma=0.2) == 1.0
    over_audio = m.beat_consistency([10], [10, 13], sigma=0.2, over="audio")
    assert over_audio == pytest.approx((1 + math.exp(-0.5)) / 2)
    assert m.beat_consistency([[]], [[4]], over="audio") == 0.0
    with pytest.raises(ValueError):
        m.beat_consistency([1], [1], over="both")


def test_beat_consistency_of_a_held_pose_is_nan_and_of_strokes_on_onsets_is_one():
    spec = np.full((40, 16), -10.0)
    for c in (10, 25):
        spec[c : c + 3] += 5.0
    onsets = m.audio_onsets(spec)
    strokes = m.velocity_peaks(_wrist_window([10, 25]))
    assert onsets.tolist() == [10, 25] and m.beat_consistency(strokes, [onsets]) == 1.0
    held = m.velocity_peaks(np.zeros((1, 40, 104)))
    assert math.isnan(m.beat_consistency(held, [onsets]))


# --------------------------------------------------------------- expressiveness (spatial, energy, power)


def _everywhere(x, y):
    """One (104,) frame with every joint at (x, y); the neck, nose and eyes are there too but never count."""
    f = np.zeros(sk.N_FEATURES)
    f[:J], f[J:] = x, y
    return f


def _walk(steps, start=(0.0, 0.0)):
    """A (len(steps) + 1, 104) window whose joints all start at ``start`` and move by each (dx, dy)."""
    pos = [np.asarray(start, dtype=float)]
    for s in steps:
        pos.append(pos[-1] + s)
    return np.stack([_everywhere(*p) for p in pos])


def test_expressiveness_by_hand():
    mean = _everywhere(1, 1)
    gt = np.stack([_everywhere(4, 5), _everywhere(1, 1), _everywhere(1, 1)])  # d(gt) = 5, 0, 0
    pred = np.stack([_everywhere(1, 1), _everywhere(7, 9), _everywhere(1, 1)])  # d(pred) = 0, 10, 0
    # spatial = sqrt((25 + 100 + 0) / 3); spatial_gt = sqrt(25 / 3); spatialNorm = sqrt(5).
    # Velocities: gt (-3, -4), (0, 0) -> speeds 5, 0; pred (6, 8), (-6, -8) -> 10, 10: energy = sqrt(125 / 2).
    # Accelerations: gt (3, 4) -> 5; pred (-12, -16) -> 20: power = 15.
    out = m.expressiveness(pred, gt, mean)
    assert out == pytest.approx(
        {
            "spatialNorm": math.sqrt(5),
            "spatial": math.sqrt(125 / 3),
            "spatial_gt": math.sqrt(25 / 3),
            "energy": math.sqrt(62.5),
            "power": 15.0,
        }
    )
    assert m.spatial(pred, gt, mean) == pytest.approx(math.sqrt(125 / 3))
    assert m.spatial_norm(pred, gt, mean) == m.spatialNorm(pred, gt, mean) == pytest.approx(math.sqrt(5))
    assert m.energy(pred, gt) == pytest.approx(math.sqrt(62.5)) and m.power(pred, gt) == pytest.approx(15.0)
    # One call of one window: the official per-call RMS is the pooled one.
    assert m.expressiveness(pred, gt, mean, compat="mixstage") == pytest.approx(out)
    # The neck's absolute position and the nose and eyes do not count.
    moved = pred.copy()
    moved[:, [sk.NECK, sk.NOSE, sk.REYE, sk.LEYE]] += 50.0
    moved[:, J + sk.NOSE] -= 80.0
    assert m.expressiveness(moved, gt, mean) == pytest.approx(out)


def test_expressiveness_distance_is_the_mean_over_joints_of_each_joints_distance():
    mean = np.zeros(sk.N_FEATURES)
    gt = np.stack([_frame(j1=(3, 4), j2=(0, 1))])  # distances 5 and 1: d = 3 (not |mean position| = 2.92)
    pred = np.stack([_frame(j1=(0, 0), j2=(0, 0))])
    assert m.spatial(pred, gt, mean, joints=(1, 2)) == pytest.approx(3.0)
    assert m.spatial_norm(pred, gt, mean, joints=(1, 2)) == pytest.approx(1.0)  # held at the mean: 3 / 3
    # Velocities about zero: joint 1 moves by (3, 4), joint 2 by (0, 1) -> mean speed 3; pred held -> 0.
    gt2 = np.stack([_frame(), _frame(j1=(3, 4), j2=(0, 1))])
    assert m.energy(np.zeros_like(gt2), gt2, joints=(1, 2)) == pytest.approx(3.0)
    # Over the 48 kept joints: 24 of them moving at speed 10 and 24 still give a mean speed of 5.
    kept = np.asarray(m.KEPT_JOINTS)
    half = np.zeros((2, sk.N_FEATURES))
    half[1, kept[:24]], half[1, J + kept[:24]] = 6.0, 8.0
    assert m.energy(np.zeros_like(half), half) == pytest.approx(5.0)


def test_expressiveness_calls_and_windows_by_hand():
    zero = np.zeros(sk.N_FEATURES)
    gt = np.stack([[_everywhere(3, 4), _everywhere(0, 0)], [_everywhere(0, 0), _everywhere(0, 0)]])
    pred = np.stack([[_everywhere(0, 0), _everywhere(0, 0)], [_everywhere(6, 8), _everywhere(0, 0)]])
    # d(gt) = 5, 0 | 0, 0 and d(pred) = 0, 0 | 10, 0 (2 windows of 2 frames).
    # Clean: spatial = sqrt((25 + 100) / 4), spatial_gt = sqrt(25 / 4) = 2.5, spatialNorm = sqrt(5);
    # velocities within windows: gt 5 | 0, pred 0 | 10 -> energy = sqrt((25 + 100) / 2); no accelerations.
    assert m.spatial(pred, gt, zero) == pytest.approx(math.sqrt(31.25))
    assert m.spatial_norm(pred, gt, zero) == pytest.approx(math.sqrt(5))
    assert m.energy(pred, gt) == pytest.approx(math.sqrt(62.5))
    with pytest.raises(ValueError, match="3 frames"):
        m.power(pred, gt)
    # The calls do not matter to the clean values.
    assert m.spatial(pred, gt, zero, sizes=[1, 1]) == pytest.approx(math.sqrt(31.25))
    # Official, one call: the 4 frames joined, so velocities cross the window boundary:
    # gt speeds 5, 0, 0, pred 0, 10, 10 -> energy = sqrt((25 + 100 + 100) / 3) = sqrt(75);
    # accelerations gt (3, 4), 0 -> 5, 0; pred (6, 8), (-12, -16) -> 10, 20: power = sqrt((25 + 400) / 2).
    one = m.expressiveness(pred, gt, zero, compat="mixstage")
    assert one == pytest.approx(
        {
            "spatialNorm": math.sqrt(5),
            "spatial": math.sqrt(31.25),
            "spatial_gt": 2.5,
            "energy": math.sqrt(75),
            "power": math.sqrt(212.5),
        }
    )
    # Official, one call per window: per-call RMS, then their frame-weighted mean.
    # spatial: call 1 sqrt(25 / 2), call 2 sqrt(100 / 2) = 2 sqrt(12.5), 2 frames each -> 1.5 sqrt(12.5);
    # spatial_gt: sqrt(12.5) and 0 -> 0.5 sqrt(12.5); spatialNorm = 3 (pooled: sqrt(5) = 2.24);
    # energy: one velocity per call, |0 - 5| = 5 and |10 - 0| = 10 -> 7.5; power: a 2-frame call has no
    # acceleration, which makes the official meter nan.
    per = m.expressiveness(pred, gt, zero, compat="mixstage", sizes=[1, 1])
    assert per["spatial"] == pytest.approx(1.5 * math.sqrt(12.5))
    assert per["spatial_gt"] == pytest.approx(0.5 * math.sqrt(12.5))
    assert per["spatialNorm"] == pytest.approx(3.0) and per["energy"] == pytest.approx(7.5)
    assert math.isnan(per["power"])
    # Frames of a flat (F, 104) array, calls of 1 and 3 frames: spatial = (1 * 5 + 3 * sqrt(100 / 3)) / 4,
    # spatial_gt = (1 * 5 + 3 * 0) / 4 = 1.25, spatialNorm = (5 + sqrt(300)) / 5 = 1 + sqrt(12);
    # the 1-frame call has no velocity: energy nan.
    flat = m.expressiveness(pred.reshape(4, -1), gt.reshape(4, -1), zero, compat="mixstage", sizes=[1, 3])
    assert flat["spatial"] == pytest.approx((5 + math.sqrt(300)) / 4) and flat["spatial_gt"] == 1.25
    assert flat["spatialNorm"] == pytest.approx(1 + math.sqrt(12)) and math.isnan(flat["energy"])
    with pytest.raises(ValueError, match="sizes"):
        m.spatial(pred, gt, zero, compat="mixstage", sizes=[1, 2])


def test_expressiveness_invariants():
    rng = np.random.default_rng(0)
    gt = rng.normal(0, 30, size=(3, 8, sk.N_FEATURES))
    mean = gt.reshape(-1, sk.N_FEATURES).mean(0)
    for compat, sizes in ((None, None), ("mixstage", None), ("mixstage", [2, 1])):
        same = m.expressiveness(gt, gt, mean, compat=compat, sizes=sizes)
        assert same["spatial"] == same["energy"] == same["power"] == same["spatialNorm"] == 0.0
    # An output held at the mean pose: spatial is the GT's own spread, spatialNorm 1.
    at_mean = np.broadcast_to(mean, gt.shape)
    held = m.expressiveness(at_mean, gt, mean)
    assert held["spatial"] == pytest.approx(held["spatial_gt"]) and held["spatialNorm"] == pytest.approx(1.0)
    # A held output has no velocity: energy is the RMS of the GT's mean joint speed, power of its mean
    # acceleration magnitude, wherever it is held.
    xy = gt.reshape(3, 8, 2, J)[..., list(m.KEPT_JOINTS)]
    speed = np.sqrt((np.diff(xy, axis=1) ** 2).sum(2)).mean(-1)
    acc = np.sqrt((np.diff(xy, 2, axis=1) ** 2).sum(2)).mean(-1)
    for pose in (at_mean, np.broadcast_to(gt[0, 0], gt.shape)):
        assert m.energy(pose, gt) == pytest.approx(np.sqrt((speed**2).mean()))
        assert m.power(pose, gt) == pytest.approx(np.sqrt((acc**2).mean()))
    # Held output and held GT: nothing moves.
    assert m.energy(at_mean, at_mean) == 0.0 and m.power(at_mean, at_mean) == 0.0
    # A GT at the mean pose throughout: spatialNorm is undefined (nan), 1000 in the official code.
    assert math.isnan(m.spatial_norm(gt, at_mean, mean))
    assert m.spatial_norm(gt, at_mean, mean, compat="mixstage") == 1000.0
    with pytest.raises(ValueError):
        m.spatial(gt, gt[:2], mean)
    with pytest.raises(ValueError, match="mean_pose"):
        m.spatial(gt, gt, gt[0])
    with pytest.raises(ValueError, match="compat"):
        m.energy(gt, gt, compat="paper")


# ------------------------------------------------------------------------------------------------- W1


def test_w1_velocity_and_acceleration_by_hand():
    # Steps of (0.63, 0.84) have speed 1.05, (1.83, 2.44) speed 3.05 (all joints alike, so the joint mean
    # is that speed): the histograms hold 1.05 in bin [1.0, 1.1) and 3.05 in [3.0, 3.1).
    gt = _walk([(0.63, 0.84), (0.63, 0.84)])  # speeds 1.05, 1.05
    pred = _walk([(0.63, 0.84), (1.83, 2.44)])  # speeds 1.05, 3.05
    # Half of pred's mass moves from bin 1.0 to bin 3.0: W1 = 0.5 * 2.0.
    for compat in (None, "mixstage"):
        assert m.w1(pred, gt, compat=compat) == pytest.approx(1.0)
        assert m.w1_velocity(gt, pred, compat=compat) == pytest.approx(1.0)  # symmetric
    # Acceleration: pred still, then a step of (1.23, 1.64): accelerations 2.05 (bin 2.0) against a still
    # GT (0, bin 0.0): W1_acc = 2.0; its speeds 0 and 2.05 against 0, 0: W1_vel = 0.5 * 2.0.
    jump, still = _walk([(0, 0), (1.23, 1.64)]), _walk([(0, 0), (0, 0)])
    for compat in (None, "mixstage"):
        assert m.w1_acceleration(jump, still, compat=compat) == pytest.approx(2.0)
        assert m.w1(jump, still, kind="acceleration", compat=compat) == pytest.approx(2.0)
        assert m.w1_velocity(jump, still, compat=compat) == pytest.approx(1.0)
    # Values within one 0.1 bin are the same value: 1.02 and 1.08 px/frame.
    slow, fast = _walk([(0.612, 0.816)] * 3), _walk([(0.648, 0.864)] * 3)
    assert m.w1(slow, fast) == 0.0
    # Windows: speeds are taken within each window, never across; pred and gt may hold different numbers of
    # windows. Two windows at 1.05 and 3.05 against one at 1.05: W1 = 0.5 * 2.0.
    two = np.stack([_walk([(0.63, 0.84)] * 2), _walk([(1.83, 2.44)] * 2, start=(100.0, 0.0))])
    assert m.w1(two, gt[None]) == pytest.approx(1.0)


def test_w1_range_clean_clips_and_mixstage_drops():
    gt = _walk([(0.63, 0.84), (0.63, 0.84)])  # speeds 1.05, 1.05
    runaway = _walk([(0.63, 0.84), (300.0, 400.0)])  # speeds 1.05, 500
    # Clean: 500 counts in the top bin [299.9, 300]: W1 = 0.5 * (299.9 - 1.0).
    assert m.w1(runaway, gt) == pytest.approx(0.5 * 298.9)
    # Official: edges np.arange(0, 300, 0.1) end at 299.9 and np.histogram drops 500: W1 = 0.
    assert m.w1(runaway, gt, compat="mixstage") == 0.0
    # Nothing in range on one side: the official except-branch value.
    assert m.w1(_walk([(300.0, 400.0)] * 2), gt, compat="mixstage") == 1000.0


def test_w1_invariants():
    rng = np.random.default_rng(3)
    gt = rng.normal(0, 20, size=(4, 10, sk.N_FEATURES))
    pred = rng.normal(0, 10, size=(3, 10, sk.N_FEATURES))
    for kind in m.W1_KINDS:
        for compat in (None, "mixstage"):
            assert m.w1(gt, gt, kind, compat=compat) == 0.0
            ab, ba = m.w1(pred, gt, kind, compat=compat), m.w1(gt, pred, kind, compat=compat)
            assert ab > 0 and ab == pytest.approx(ba)
    # The neck's absolute motion, the nose and the eyes do not count.
    moved = pred.copy()
    moved[..., [sk.NECK, J + sk.NECK, sk.NOSE, J + sk.LEYE]] += rng.normal(0, 50, size=(3, 10, 4))
    assert m.w1(moved, gt) == m.w1(pred, gt)
    # A held output has every speed 0: W1 is the GT's mean speed, rounded down to the 0.1 bins.
    held = np.broadcast_to(gt[0, 0], gt.shape)
    xy = gt.reshape(4, 10, 2, J)[..., list(m.KEPT_JOINTS)]
    speed = np.sqrt((np.diff(xy, axis=1) ** 2).sum(2)).mean(-1)
    assert m.w1(held, gt) == pytest.approx(np.mean(np.floor(speed * 10) / 10), abs=1e-9)
    with pytest.raises(ValueError, match="kind"):
        m.w1(gt, gt, kind="jerk")
    with pytest.raises(ValueError, match="3 frames"):
        m.w1(gt[:, :2], gt[:, :2], kind="acceleration")
