"""Evaluation metrics for generated gestures (reference section 9): PCK, mode-classification F1, inception
score, FID, L1, velocity L1, diversity, a paired bootstrap test and mean +/- std over seeds. The canonical pose
input is an array of shape (..., T, 104) in the PATS layout of ``pose/data``: the 52 x values, then the 52 y
values, each joint relative to the neck except the neck itself, which holds its absolute position (columns 0
and 52). Pixel metrics (PCK, diversity, the F1 features) expect ``pose/normalize``, i.e. pixels scaled so that
neck-to-right-shoulder is 167 px ("shoulder-normalised"); a z-normalised model output becomes pixels again as
``z * std + mean`` with the corpus statistics, and ``pats.pose.from_pats`` gives absolute image positions
(neck added back). Metrics are root-relative: the neck is set to (0, 0) before PCK. Unless told otherwise a
metric uses the 48 joints Mix-StAGE keeps (all but ``skeleton.MIXSTAGE_MASK``: neck, nose, eyes). The default
definitions are the clean ones; ``compat="mixstage"`` reproduces the official code where it differs (strict
``<`` in PCK, a PCK bounding box over all 52 joints, the running-average ``pck``, one-split IS, F1 velocities
over the flattened batch), so numbers can be compared with the paper.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from . import skeleton as sk

#: The 48 joints Mix-StAGE evaluates: every joint except the neck, nose and eyes.
KEPT_JOINTS: tuple[int, ...] = tuple(j for j in range(sk.N_JOINTS) if j not in sk.MIXSTAGE_MASK)
COMPATS = (None, "mixstage")


def _compat(compat):
    if compat not in COMPATS:
        raise ValueError(f"compat must be one of {COMPATS}, not {compat!r}")
    return compat == "mixstage"


def _pose(x, name="pose") -> np.ndarray:
    a = np.asarray(x.detach().cpu() if hasattr(x, "detach") else x, dtype=np.float64)
    if a.shape[-1] != sk.N_FEATURES:
        raise ValueError(f"{name}: expected the (..., {sk.N_FEATURES}) PATS layout, got shape {a.shape}")
    return a


def _xy(a: np.ndarray) -> np.ndarray:
    """(..., 104) -> (frames, 2, 52), root-relative (neck at the origin)."""
    f = a.reshape(-1, 2, sk.N_JOINTS).copy()
    f[:, :, sk.NECK] = 0.0
    return f


def _joints(joints) -> np.ndarray:
    return np.asarray(KEPT_JOINTS if joints is None else joints, dtype=np.int64)


# --------------------------------------------------------------------------------------------------- PCK

def _pck_frame_hits(pred: np.ndarray, gt: np.ndarray, alphas, joints: np.ndarray, mixstage: bool) -> np.ndarray:
    """Per alpha and frame, the hit rate over ``joints``: (len(alphas), frames)."""
    p, g = _xy(pred), _xy(gt)
    d = np.sqrt(((p[:, :, joints] - g[:, :, joints]) ** 2).sum(1))  # (frames, J)
    box = g if mixstage else g[:, :, joints]  # official: the GT box over all 52 joints, neck at (0, 0)
    size = (box.max(-1) - box.min(-1)).max(-1)  # (frames,): max(range_x, range_y)
    out = []
    for a in alphas:
        thr = (a * size)[:, None]
        out.append((d < thr if mixstage else d <= thr).mean(1))
    return np.asarray(out)


def _pck_hits(pred: np.ndarray, gt: np.ndarray, alphas, joints: np.ndarray, mixstage: bool) -> np.ndarray:
    """Per alpha, the mean hit rate over frames and ``joints`` of one call: (len(alphas),)."""
    return _pck_frame_hits(pred, gt, alphas, joints, mixstage).mean(1)


def pck_frames(pred, gt, alpha=(0.1, 0.2), joints=None, compat=None) -> np.ndarray:
    """Per-frame PCK (the mean over ``alpha`` of the frame's hit rate over ``joints``), shape ``pred.shape[:-1]``.

    The mean of the result is ``pck(pred, gt, ...)["pck"]`` (clean definition); per-interval sums of it feed
    :func:`paired_bootstrap`."""
    p, g = _pose(pred, "pred"), _pose(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred {p.shape} and gt {g.shape} differ")
    alphas = (alpha,) if np.isscalar(alpha) else tuple(alpha)
    hits = _pck_frame_hits(p.reshape(-1, sk.N_FEATURES), g.reshape(-1, sk.N_FEATURES), alphas, _joints(joints),
                           _compat(compat))
    return hits.mean(0).reshape(p.shape[:-1])


def pck(pred, gt, alpha=(0.1, 0.2), joints=None, compat=None, batch_size=None) -> dict:
    """Percentage of correct keypoints, in [0, 1].

    For frame f and joint j, ``d = ||ŷ_fj - y_fj||_2`` in shoulder-normalised pixels, root-relative (neck at
    0). A joint is correct when ``d <= alpha * max(range_x, range_y)`` of the GT bounding box of frame f over
    ``joints`` (default the 48 kept joints); ``pck_<alpha>`` is the mean over all frames and ``joints``
    (pooled), and ``pck`` the mean of the ``pck_<alpha>`` values.

    ``compat="mixstage"``: strict ``d < thr``; the box is over all 52 joints (with the neck at (0, 0) and the
    GT nose and eyes) whatever ``joints`` is; and ``pck`` emulates the official meter: the poses are cut along
    axis 0 into calls of ``batch_size`` windows (one call when None), and after each call k the ``pck`` meter
    is updated, with weight ``n_k = frames_k * len(joints)``, by the mean of the *running* (cumulative)
    averages of ``pck_<alpha>``, so ``pck`` leans toward the early calls. ``pck_<alpha>`` stay pooled.

    pred, gt: (..., 104) ``pose/normalize`` arrays of the same shape. Returns ``{"pck_0.1": .., "pck_0.2": ..,
    "pck": ..}`` (keys from ``alpha``).
    """
    mixstage = _compat(compat)
    p, g = _pose(pred, "pred"), _pose(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred {p.shape} and gt {g.shape} differ")
    alphas = (alpha,) if np.isscalar(alpha) else tuple(alpha)
    j = _joints(joints)
    if p.ndim < 3 or batch_size is None:
        calls = [(p, g)]
    else:
        calls = [(p[i:i + batch_size], g[i:i + batch_size]) for i in range(0, len(p), batch_size)]
    total = np.zeros(len(alphas))
    n_seen = 0.0
    meter, meter_n = 0.0, 0.0
    for cp, cg in calls:
        n = cp.reshape(-1, sk.N_FEATURES).shape[0] * len(j)
        total += _pck_hits(cp, cg, alphas, j, mixstage) * n
        n_seen += n
        meter += (total / n_seen).mean() * n
        meter_n += n
    pooled = total / n_seen
    out = {f"pck_{a:g}": float(v) for a, v in zip(alphas, pooled)}
    out["pck"] = float(meter / meter_n) if mixstage else float(pooled.mean())
    return out


# ------------------------------------------------------------------------------------------ mode F1

def mode_labels(pose, priors, compat=None) -> np.ndarray:
    """Per-frame mode labels: the nearest k-means centre of ``priors`` (a ``pats.models.priors.Priors``, e.g.
    from ``compute_priors(..., M=8)``) by squared Euclidean distance on the 240-d pose + velocity + speed
    features of the 48 kept joints.

    pose: (N, T, 104) or (T, 104) ``pose/normalize`` pixels (the masked joints are dropped here), or the same
    with 96 columns already dropped. Velocities are per window, 0 on each window's first frame;
    ``compat="mixstage"`` takes them over the flattened N*T sequence as the official code does, so a window's
    first frame differs from the previous window's last. Returns (N, T) (or (T,)) int64.
    """
    mixstage = _compat(compat)
    a = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
    if a.shape[-1] == sk.N_FEATURES:
        a = a[..., sk.feature_columns(KEPT_JOINTS)]
    elif a.shape[-1] != 2 * len(KEPT_JOINTS):
        raise ValueError(f"pose: expected 104 or 96 columns, got shape {a.shape}")
    shape = a.shape[:-1]
    w = a.reshape(1, -1, a.shape[-1]) if mixstage or a.ndim == 2 else a.reshape(-1, a.shape[-2], a.shape[-1])
    return priors.labels(w).reshape(shape)


def mode_f1(pred_labels, gt_labels, n_classes=None) -> float:
    """Support-weighted F1 of predicted vs GT mode labels (``f1_score(average="weighted")``).

    From the confusion matrix C (rows GT, columns predicted): per class c, ``P_c = C_cc / sum_r C_rc``,
    ``R_c = C_cc / sum_k C_ck``, ``F1_c = 2 P_c R_c / (P_c + R_c)`` with 0/0 -> 0, and
    ``F1 = sum_c s_c F1_c / sum_c s_c`` with ``s_c`` the GT support of class c. Official and clean agree.
    """
    p = np.asarray(pred_labels, dtype=np.int64).ravel()
    g = np.asarray(gt_labels, dtype=np.int64).ravel()
    if p.shape != g.shape:
        raise ValueError(f"pred_labels {p.shape} and gt_labels {g.shape} differ in size")
    if p.size == 0:
        raise ValueError("mode_f1: no labels")
    k = int(max(p.max(), g.max()) + 1 if n_classes is None else n_classes)
    cm = np.zeros((k, k), dtype=np.float64)
    np.add.at(cm, (g, p), 1.0)
    tp = np.diag(cm)
    with np.errstate(divide="ignore", invalid="ignore"):
        prec = np.nan_to_num(tp / cm.sum(0))
        rec = np.nan_to_num(tp / cm.sum(1))
        f1 = np.nan_to_num(2 * prec * rec / (prec + rec))
    support = cm.sum(1)
    return float((f1 * support).sum() / support.sum())


# ---------------------------------------------------------------------------------- inception score

def classifier_probs(model, windows, batch_size: int = 256) -> np.ndarray:
    """Run a speaker classifier (``pats.models.classifier.SpeakerClassifier`` or anything with
    ``predict_proba(tensor) -> probabilities``) over windows and return p(y|x) as (N, n_speakers) numpy.

    windows: (N, 64, 96) z-space poses as the classifier was trained on (Mix-StAGE: z-normalised
    ``pose/normalize``, masked joints dropped); (N, 64, 104) has the masked joints dropped here.
    """
    import torch
    w = windows.detach().cpu() if hasattr(windows, "detach") else torch.as_tensor(np.asarray(windows))
    w = w.float()
    if w.shape[-1] == sk.N_FEATURES:
        w = w[..., torch.from_numpy(sk.feature_columns(KEPT_JOINTS))]
    out = [model.predict_proba(w[i:i + batch_size]).detach().cpu().double().numpy()
           for i in range(0, len(w), batch_size)]
    return np.concatenate(out) if out else np.zeros((0, 0))


def _is_one(p: np.ndarray, eps: float) -> float:
    marg = p.mean(0)
    if eps:
        kl = (p * np.log(p + eps)).sum(1).mean() - (marg * np.log(marg + eps)).sum()
    else:
        from scipy.special import xlogy
        kl = xlogy(p, p).sum(1).mean() - xlogy(marg, marg).sum()
    return float(np.exp(kl))


def inception_score(probs, splits: int = 10, compat=None, eps: float = 0.0) -> tuple[float, float]:
    """Inception score from class probabilities p(y|x), (N, C) rows summing to 1.

    ``IS = exp( E_x KL(p(y|x) || p(y)) ) = exp( sum_c [ E_x p_c log p_c - pbar_c log pbar_c ] )`` with
    ``pbar = E_x p(y|x)``; 0 log 0 = 0. Clean: the usual estimate, the rows cut in order into ``splits``
    near-equal parts, IS computed on each, and returned as (mean, std) over the parts. ``compat="mixstage"``:
    one split over all windows (std 0) and ``eps = 1e-6`` inside the logs, as in the official code.
    IS lies in [1, C]; it is unitless.
    """
    mixstage = _compat(compat)
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2 or len(p) == 0:
        raise ValueError(f"probs: expected a non-empty (N, C) array, got shape {p.shape}")
    if mixstage:
        return _is_one(p, eps or 1e-6), 0.0
    splits = max(1, min(int(splits), len(p)))
    scores = [_is_one(part, eps) for part in np.array_split(p, splits)]
    return float(np.mean(scores)), float(np.std(scores))


# ---------------------------------------------------------------------------- FID, L1, diversity

def _frames(x, joints) -> np.ndarray:
    a = np.asarray(x.detach().cpu() if hasattr(x, "detach") else x, dtype=np.float64)
    if joints is None:
        return a.reshape(-1, a.shape[-1]) if a.ndim > 1 else a.reshape(-1, 1)
    if a.shape[-1] != sk.N_FEATURES:
        raise ValueError(f"expected the (..., 104) PATS layout with joints given, got shape {a.shape}")
    return a.reshape(-1, sk.N_FEATURES)[:, sk.feature_columns(joints)]


def fid(pred, gt, joints=KEPT_JOINTS) -> float:
    """Fréchet distance between Gaussian fits of per-frame pose vectors (no feature network, as in Mix-StAGE):
    ``||mu_p - mu_g||^2 + Tr(S_p + S_g - 2 (S_p S_g)^(1/2))`` with unbiased covariances.

    pred, gt: (..., 104) poses (the columns of ``joints`` used; the official code uses z-space and the 48 kept
    joints, so pass z-normalised poses for parity), or with ``joints=None`` any (..., d) feature arrays, one
    row per frame. Units: squared input units.
    """
    from scipy import linalg
    p, g = _frames(pred, joints), _frames(gt, joints)
    if len(p) < 2 or len(g) < 2:
        raise ValueError("fid needs at least two frames on each side")
    mp, mg = p.mean(0), g.mean(0)
    sp, sg = np.atleast_2d(np.cov(p, rowvar=False)), np.atleast_2d(np.cov(g, rowvar=False))
    root = linalg.sqrtm(sp @ sg)
    if not np.isfinite(root).all():  # near-singular product: regularise, as is usual for FID
        off = np.eye(len(sp)) * 1e-6
        root = linalg.sqrtm((sp + off) @ (sg + off))
    return float(((mp - mg) ** 2).sum() + np.trace(sp + sg - 2 * np.real(root)))


def l1(pred, gt, joints=KEPT_JOINTS) -> float:
    """Mean absolute error ``mean |ŷ - y|`` over frames, ``joints`` and both coordinates, in input units
    (the official code: z-space, 48 kept joints). pred, gt: (..., 104) of the same shape."""
    return float(np.abs(_frames(pred, joints) - _frames(gt, joints)).mean())


def velocity_l1(pred, gt, joints=KEPT_JOINTS) -> float:
    """Mean absolute error of frame differences, ``mean |(ŷ_t+1 - ŷ_t) - (y_t+1 - y_t)|``, taken within each
    window along the time axis (-2) of (..., T, 104) arrays; input units per frame."""
    p, g = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if p.ndim < 2 or p.shape[-2] < 2:
        raise ValueError("velocity_l1 needs (..., T, 104) with T >= 2")
    return l1(np.diff(p, axis=-2), np.diff(g, axis=-2), joints)


def diversity(pose, mean_pose=None, joints=KEPT_JOINTS) -> float:
    """Mean L1 distance from the training-mean pose, ``mean |ŷ - ybar|`` over frames, ``joints`` and both
    coordinates, in shoulder-normalised pixels when given ``pose/normalize`` (as in the official code).

    pose: (..., 104); mean_pose: (104,) training mean, or None for the mean of ``pose`` itself.
    """
    f = _frames(pose, joints)
    if mean_pose is None:
        m = f.mean(0)
    else:
        m = _frames(np.asarray(mean_pose, dtype=np.float64).reshape(1, -1), joints)[0]
    return float(np.abs(f - m).mean())


# --------------------------------------------------------------------------- significance, seeds

class Bootstrap(NamedTuple):
    diff: float
    p_value: float
    ci: tuple[float, float]


def paired_bootstrap(a_scores, b_scores, n: int = 10000, seed: int = 0, ci: float = 0.95,
                     statistic: Callable = np.mean) -> Bootstrap:
    """Paired percentile bootstrap of ``statistic(a) - statistic(b)`` over the same test intervals.

    a_scores, b_scores: per-interval scores of models A and B, aligned on axis 0 (one row per interval; a
    row may be an array that ``statistic`` reduces, e.g. per-interval hit counts). Each of ``n`` resamples
    draws intervals with replacement (``numpy.random.default_rng(seed)``, so a seed gives the same answer)
    and takes the same rows of both models: ``D* = statistic(a[idx]) - statistic(b[idx])``.
    Returns ``diff = statistic(a) - statistic(b)``, the two-sided
    ``p = min(1, 2 * min(P(D* <= 0), P(D* >= 0)))`` (the bootstrap probability that the sign of the
    difference is due to chance; 1 when A and B are identical, 0 when no resample crosses zero, so its
    resolution is 1/n) and the percentile ``ci`` interval of D*. The paper bolds at p < 0.1.
    """
    a, b = np.asarray(a_scores, dtype=np.float64), np.asarray(b_scores, dtype=np.float64)
    if a.shape != b.shape or a.ndim == 0 or len(a) == 0:
        raise ValueError(f"paired scores must have one matching non-empty axis 0: {a.shape} vs {b.shape}")
    rng = np.random.default_rng(seed)
    m = len(a)
    if statistic is np.mean and a.ndim == 1:
        d = a - b
        draws = np.empty(n)
        for i in range(0, n, 1000):  # chunks keep memory at 1000 x m
            idx = rng.integers(0, m, size=(min(1000, n - i), m))
            draws[i:i + len(idx)] = d[idx].mean(1)
    else:
        draws = np.empty(n)
        for i in range(n):
            idx = rng.integers(0, m, size=m)
            draws[i] = statistic(a[idx]) - statistic(b[idx])
    diff = float(statistic(a) - statistic(b))
    p = min(1.0, 2 * min((draws <= 0).mean(), (draws >= 0).mean()))
    lo, hi = np.quantile(draws, [(1 - ci) / 2, (1 + ci) / 2])
    return Bootstrap(diff, float(p), (float(lo), float(hi)))


def mean_std(values, ddof: int = 1):
    """Mean and sample standard deviation (``ddof=1``) over training seeds: ``(mean, std)``.

    values: a sequence of numbers, or of dicts of metrics (one per seed), giving ``{key: (mean, std)}`` for
    the keys all dicts share. std is nan with fewer than ``ddof + 1`` values.
    """
    vals = list(values.values()) if isinstance(values, Mapping) else list(values)
    if not vals:
        raise ValueError("mean_std: no values")
    if isinstance(vals[0], Mapping):
        keys = [k for k in vals[0] if all(k in v for v in vals)]
        return {k: mean_std([v[k] for v in vals], ddof) for k in keys}
    x = np.asarray(vals, dtype=np.float64)
    std = float(np.std(x, ddof=ddof)) if len(x) > ddof else float("nan")
    return float(x.mean()), std


__all__ = ["KEPT_JOINTS", "Bootstrap", "classifier_probs", "diversity", "fid", "inception_score", "l1",
           "mean_std", "mode_f1", "mode_labels", "paired_bootstrap", "pck", "pck_frames", "velocity_l1"]
