"""Evaluation metrics for generated gestures (paper Sec. 5.2; the official code's src/evaluation/metrics.py): PCK, mode-classification F1 (pooled and
per group), inception score, FID, L1, velocity L1, diversity (about one mean and within groups),
Mix-StAGE's expressiveness (spatial, spatialNorm, energy, power) and W1 of speeds and accelerations, motion
features, stroke timing (wrist-speed peaks and their F1), acoustic onsets and beat consistency, a paired
bootstrap test and mean +/- std over seeds. The canonical pose input is an array of shape (..., T, 104) in
the PATS layout of ``pose/data``: the 52 x values, then the 52 y values, each joint relative to the neck
except the neck itself, which holds its absolute position (columns 0 and 52), at 15 fps. Pixel metrics
(PCK, diversity, the F1 features, wrist speeds, expressiveness, W1) expect ``pose/normalize``, i.e. pixels
scaled so that neck-to-right-shoulder is 167 px ("shoulder-normalised"); a z-normalised model output
becomes pixels again as ``z * std + mean`` with the corpus statistics, and ``pats.pose.from_pats`` gives
absolute image positions (neck added back). Metrics are root-relative: the neck is set to (0, 0) before
PCK. Unless told otherwise a metric uses the 48 joints Mix-StAGE keeps (all but ``skeleton.MIXSTAGE_MASK``:
neck, nose, eyes). The default definitions are the clean ones; ``compat="mixstage"`` reproduces the
official code where it differs (strict ``<`` in PCK, a PCK bounding box over all 52 joints, the
running-average ``pck``, one-split IS, F1 and energy/power velocities over the flattened batch, per-call
RMS in the expressiveness metrics, W1's bins), so numbers can be compared with the paper. The official code
scores one call at a time (a batch of windows in the training-time test pass, one whole test interval at
sample time), and several of its metrics depend on where the calls start: give them as ``sizes``, the
number of rows along axis 0 (windows of an (N, T, 104) array, frames of a (F, 104) one) of each call, in
order (:func:`pck`, :func:`mode_labels`, and the expressiveness metrics :func:`spatial`,
:func:`spatial_norm`, :func:`energy`, :func:`power`).
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, TypeAlias, cast

import numpy as np

from . import skeleton as sk

if TYPE_CHECKING:  # torch is imported only where a metric needs it
    import numpy.typing as npt
    import torch

    from .models.priors import Priors

    #: Poses or scores as the metrics take them: numpy arrays, nested sequences of numbers, or torch tensors.
    PoseLike: TypeAlias = "npt.ArrayLike | torch.Tensor"
    #: Event frames: one array (or flat sequence of numbers), or one array of frame indices per window.
    Events: TypeAlias = "np.ndarray | torch.Tensor | Iterable[npt.ArrayLike]"

    class _ProbaModel(Protocol):
        def predict_proba(self, x: torch.Tensor) -> torch.Tensor: ...


#: The 48 joints Mix-StAGE evaluates: every joint except the neck, nose and eyes.
KEPT_JOINTS: tuple[int, ...] = tuple(j for j in range(sk.N_JOINTS) if j not in sk.MIXSTAGE_MASK)
COMPATS = (None, "mixstage")


def _compat(compat: str | None) -> bool:
    if compat not in COMPATS:
        raise ValueError(f"compat must be one of {COMPATS}, not {compat!r}")
    return compat == "mixstage"


def _pose(x: PoseLike, name: str = "pose") -> np.ndarray:
    a = np.asarray(x.detach().cpu() if hasattr(x, "detach") else x, dtype=np.float64)
    if a.shape[-1] != sk.N_FEATURES:
        raise ValueError(f"{name}: expected the (..., {sk.N_FEATURES}) PATS layout, got shape {a.shape}")
    return a


def _xy(a: np.ndarray) -> np.ndarray:
    """(..., 104) -> (frames, 2, 52), root-relative (neck at the origin)."""
    f = a.reshape(-1, 2, sk.N_JOINTS).copy()
    f[:, :, sk.NECK] = 0.0
    return f


def _joints(joints: Sequence[int] | np.ndarray | None) -> np.ndarray:
    return np.asarray(KEPT_JOINTS if joints is None else joints, dtype=np.int64)


def _call_sizes(n: int, sizes: npt.ArrayLike | None = None, batch_size: int | None = None) -> list[int]:
    """Rows along axis 0 of each official metrics call: ``sizes`` as given, ``batch_size`` rows at a time (the
    last call takes what is left), or one call of all ``n`` rows."""
    if sizes is not None and batch_size is not None:
        raise ValueError("give sizes or batch_size, not both")
    if batch_size is not None:
        if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, not {batch_size!r}")
        return [min(int(batch_size), n - i) for i in range(0, n, int(batch_size))]
    if sizes is None:
        return [n]
    try:
        s = [operator.index(k) for k in np.asarray(sizes).ravel()]
    except TypeError:
        raise ValueError(f"sizes must be a sequence of integers, not {sizes!r}") from None
    if not s or min(s) < 1 or sum(s) != n:
        raise ValueError(f"sizes must be positive and sum to the {n} rows along axis 0; got {s} (sum {sum(s)})")
    return s


# --------------------------------------------------------------------------------------------------- PCK


def _pck_frame_hits(
    pred: np.ndarray, gt: np.ndarray, alphas: Sequence[float], joints: np.ndarray, mixstage: bool
) -> np.ndarray:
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


def _pck_hits(
    pred: np.ndarray, gt: np.ndarray, alphas: Sequence[float], joints: np.ndarray, mixstage: bool
) -> np.ndarray:
    """Per alpha, the mean hit rate over frames and ``joints`` of one call: (len(alphas),)."""
    return _pck_frame_hits(pred, gt, alphas, joints, mixstage).mean(1)


def pck_frames(
    pred: PoseLike,
    gt: PoseLike,
    alpha: float | Iterable[float] = (0.1, 0.2),
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
) -> np.ndarray:
    """Per-frame PCK (the mean over ``alpha`` of the frame's hit rate over ``joints``), shape ``pred.shape[:-1]``.

    The mean of the result is ``pck(pred, gt, ...)["pck"]`` (clean definition); per-interval sums of it feed
    :func:`paired_bootstrap`."""
    p, g = _pose(pred, "pred"), _pose(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred {p.shape} and gt {g.shape} differ")
    # np.isscalar is typed as a TypeGuard, which narrows neither branch to what `alpha` is there
    alphas = (cast(float, alpha),) if np.isscalar(alpha) else tuple(cast("Iterable[float]", alpha))
    hits = _pck_frame_hits(
        p.reshape(-1, sk.N_FEATURES), g.reshape(-1, sk.N_FEATURES), alphas, _joints(joints), _compat(compat)
    )
    return hits.mean(0).reshape(p.shape[:-1])


def pck(
    pred: PoseLike,
    gt: PoseLike,
    alpha: float | Iterable[float] = (0.1, 0.2),
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    batch_size: int | None = None,
    sizes: npt.ArrayLike | None = None,
) -> dict[str, float]:
    """Percentage of correct keypoints, in [0, 1].

    For frame f and joint j, ``d = ||ŷ_fj - y_fj||_2`` in shoulder-normalised pixels, root-relative (neck at
    0). A joint is correct when ``d <= alpha * max(range_x, range_y)`` of the GT bounding box of frame f over
    ``joints`` (default the 48 kept joints); ``pck_<alpha>`` is the mean over all frames and ``joints``
    (pooled), and ``pck`` the mean of the ``pck_<alpha>`` values.

    ``compat="mixstage"``: strict ``d < thr``; the box is over all 52 joints (with the neck at (0, 0) and the
    GT nose and eyes) whatever ``joints`` is; and ``pck`` is the official running meter (``PCK.__call__``):
    the poses are cut along axis 0 into the official calls (``sizes``; one call when None), and after call k
    the meter takes, with weight ``n_k = frames_k * len(joints)``, the mean over alpha of the *running*
    averages ``R_a,k = (hits_a,1 + .. + hits_a,k) / (n_1 + .. + n_k)``:
    ``pck = sum_k n_k mean_a(R_a,k) / sum_k n_k``, which leans toward the early calls and so depends on the
    call boundaries. ``pck_<alpha>`` stay pooled (``R_a`` after the last call), as in the official code.
    The clean ``pck`` does not depend on the calls.

    pred, gt: (..., 104) ``pose/normalize`` arrays of the same shape. sizes: the rows along axis 0 of each
    call, in order, summing to ``len(pred)``: windows of (N, T, 104) poses (one call per batch in the official
    training-time test pass), frames of (F, 104) ones (one call per whole test interval at sample time);
    ``batch_size=b`` is short for calls of b rows (the last takes what is left). Returns
    ``{"pck_0.1": .., "pck_0.2": .., "pck": ..}`` (keys from ``alpha``).
    """
    mixstage = _compat(compat)
    p, g = _pose(pred, "pred"), _pose(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred {p.shape} and gt {g.shape} differ")
    if p.ndim == 1:
        p, g = p[None], g[None]
    # np.isscalar is typed as a TypeGuard, which narrows neither branch to what `alpha` is there
    alphas = (cast(float, alpha),) if np.isscalar(alpha) else tuple(cast("Iterable[float]", alpha))
    j = _joints(joints)
    total = np.zeros(len(alphas))
    n_seen = 0.0
    meter, meter_n = 0.0, 0.0
    start = 0
    for size in _call_sizes(len(p), sizes, batch_size):
        cp, cg = p[start : start + size], g[start : start + size]
        start += size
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


def mode_labels(
    pose: PoseLike, priors: Priors, compat: str | None = None, sizes: npt.ArrayLike | None = None
) -> np.ndarray:
    """Per-frame mode labels: the nearest k-means centre of ``priors`` (a ``pats.models.priors.Priors``, e.g.
    from ``compute_priors(..., M=8)``, or the released caches via ``read_priors``) by squared Euclidean
    distance on the priors' features of the 48 kept joints: pose + velocity + speed (240-d) by default, pose +
    velocity (192-d) for the released ``8_pose_velocity_...`` centres.

    pose: (N, T, 104) or (T, 104) ``pose/normalize`` pixels (the masked joints are dropped here), or the same
    with 96 columns already dropped. Velocities are per window, 0 on each window's first frame.
    ``compat="mixstage"``, as the official code (``KMeans.get_feats`` on each ``calculate_metrics`` call's
    poses flattened to one sequence): the rows of each call are joined into one sequence, and velocity and
    speed are taken along it, 0 on its first frame, so within a call a window's first frame is compared with
    the previous window's last, while every call starts again from 0. sizes: the rows along axis 0 of each
    call, in order, summing to ``len(pose)`` (windows of (N, T, ·), frames of (T, ·)); one call when None.
    The clean labels do not depend on it. Returns (N, T) (or (T,)) int64.

    The official F1 adds up the confusion matrices of all calls, so ``mode_f1`` of the labels of all calls
    pooled is the official F1; the calls matter only through these velocities.
    """
    mixstage = _compat(compat)
    a = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
    if a.shape[-1] == sk.N_FEATURES:
        a = a[..., sk.feature_columns(KEPT_JOINTS)]
    elif a.shape[-1] != 2 * len(KEPT_JOINTS):
        raise ValueError(f"pose: expected 104 or 96 columns, got shape {a.shape}")
    shape = a.shape[:-1]
    calls = _call_sizes(len(a) if a.ndim > 1 else 1, sizes)
    if not mixstage:
        w = a.reshape(1, -1, a.shape[-1]) if a.ndim <= 2 else a.reshape(-1, a.shape[-2], a.shape[-1])
        return priors.labels(w).reshape(shape)
    if a.ndim == 1:
        a = a[None]
    out, start = [], 0
    for size in calls:
        out.append(priors.labels(a[start : start + size].reshape(1, -1, a.shape[-1])).ravel())
        start += size
    return np.concatenate(out).reshape(shape)


AVERAGES = ("weighted", "macro")


def _label_arrays(pred_labels: npt.ArrayLike, gt_labels: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pred_labels, dtype=np.int64).ravel()
    g = np.asarray(gt_labels, dtype=np.int64).ravel()
    if p.shape != g.shape:
        raise ValueError(f"pred_labels {p.shape} and gt_labels {g.shape} differ in size")
    if p.size == 0:
        raise ValueError("mode_f1: no labels")
    if min(p.min(), g.min()) < 0:
        raise ValueError("mode_f1: labels must be >= 0")
    return p, g


def _n_classes(p: np.ndarray, g: np.ndarray, n_classes: int | None) -> int:
    k = int(max(p.max(), g.max()) + 1 if n_classes is None else n_classes)
    if max(p.max(), g.max()) >= k:
        raise ValueError(f"mode_f1: a label is >= n_classes = {k}")
    return k


def _f1(p: np.ndarray, g: np.ndarray, k: int, average: str) -> float:
    """F1 of flat labels ``p`` vs ``g`` over ``k`` classes, weighted by GT support or macro over the classes
    present in either."""
    cm = np.zeros((k, k), dtype=np.float64)
    np.add.at(cm, (g, p), 1.0)
    tp = np.diag(cm)
    with np.errstate(divide="ignore", invalid="ignore"):
        prec = np.nan_to_num(tp / cm.sum(0))
        rec = np.nan_to_num(tp / cm.sum(1))
        f1 = np.nan_to_num(2 * prec * rec / (prec + rec))
    support = cm.sum(1)
    if average == "weighted":
        return float((f1 * support).sum() / support.sum())
    present = (support > 0) | (cm.sum(0) > 0)
    return float(f1[present].mean())


def _average(average: str) -> str:
    if average not in AVERAGES:
        raise ValueError(f"average must be one of {AVERAGES}, not {average!r}")
    return average


def mode_f1(
    pred_labels: npt.ArrayLike, gt_labels: npt.ArrayLike, n_classes: int | None = None, average: str = "weighted"
) -> float:
    """F1 of predicted vs GT mode labels, support-weighted (``f1_score(average="weighted")``, the paper's) or
    macro.

    From the confusion matrix C (rows GT, columns predicted): per class c, ``P_c = C_cc / sum_r C_rc``,
    ``R_c = C_cc / sum_k C_ck``, ``F1_c = 2 P_c R_c / (P_c + R_c)`` with 0/0 -> 0. ``average="weighted"``:
    ``F1 = sum_c s_c F1_c / sum_c s_c`` with ``s_c`` the GT support of class c (official and clean agree).
    ``average="macro"``: the unweighted mean of ``F1_c`` over the classes that occur in the GT or in the
    prediction (so ``n_classes`` never adds empty classes), each class counting once whatever its support.

    Labels: any shape, flattened (all frames pooled), ints in ``[0, n_classes)``; ``n_classes`` defaults to
    the largest label + 1. A static output (one mode for every frame) gets ``F1 = 2 q / (1 + q)`` on its one
    class, q that class's GT share, and 0 elsewhere: with 8 balanced classes 2/9 on the class and
    ``(2/9) / 8 = 1/36`` overall under either average.
    """
    p, g = _label_arrays(pred_labels, gt_labels)
    return _f1(p, g, _n_classes(p, g, n_classes), _average(average))


def _frame_groups(groups: npt.ArrayLike, n_frames: int, frames_per_window: int, name: str) -> np.ndarray:
    """One group label per frame: ``groups`` as given (one per frame) or repeated over each window."""
    grp = np.asarray(groups).ravel()
    if grp.size == n_frames:
        return grp
    if frames_per_window > 0 and grp.size * frames_per_window == n_frames:
        return np.repeat(grp, frames_per_window)
    raise ValueError(
        f"{name}: groups has {grp.size} labels; expected one per window "
        f"({n_frames // max(frames_per_window, 1)}) or one per frame ({n_frames})"
    )


def mode_f1_by_group(
    pred_labels: npt.ArrayLike,
    gt_labels: npt.ArrayLike,
    groups: npt.ArrayLike,
    n_classes: int | None = None,
    average: str = "macro",
) -> float:
    """Mode F1 within each group (e.g. speaker), averaged over groups with equal weight:
    ``F1 = (1/G) sum_g mode_f1(pred[g], gt[g], average)`` (see :func:`mode_f1` for the per-group formula;
    unitless, in [0, 1]).

    pred_labels, gt_labels: (N, T) per-frame mode labels (or flat arrays); groups: one label per window (N,),
    repeated over the window's T frames, or one per frame (any hashable, sortable labels: speaker names,
    ids). Each group counts once however many frames it has, so a speaker with many test windows cannot
    carry the score, and with ``average="macro"`` each mode counts once within a group, so a static output
    (one mode everywhere) scores low: ``2 q / (1 + q)`` on its one class, at most 2/9 per group with 8
    balanced classes (1/36 under the macro mean over the 8 classes).
    """
    p, g = _label_arrays(pred_labels, gt_labels)
    k = _n_classes(p, g, n_classes)
    average = _average(average)
    shape = np.shape(pred_labels)
    per_window = shape[-1] if len(shape) >= 2 else p.size
    grp = _frame_groups(groups, p.size, per_window, "mode_f1_by_group")
    _, idx = np.unique(grp, return_inverse=True)
    idx = idx.ravel()
    return float(np.mean([_f1(p[idx == u], g[idx == u], k, average) for u in range(idx.max() + 1)]))


# ---------------------------------------------------------------------------------- inception score


def _param_dtype(model: object) -> torch.dtype | None:
    """The floating dtype of a torch module's parameters, or None (no parameters, or not a module)."""
    params = getattr(model, "parameters", None)
    if callable(params):
        for prm in params():
            if prm.is_floating_point():
                return prm.dtype
    return None


def classifier_probs(model: _ProbaModel, windows: PoseLike, batch_size: int = 256) -> np.ndarray:
    """Run a speaker classifier (``pats.models.classifier.SpeakerClassifier`` or anything with
    ``predict_proba(tensor) -> probabilities``) over windows and return p(y|x) as (N, n_speakers) float64 numpy.

    windows: (N, 64, 96) z-space poses as the classifier was trained on (Mix-StAGE: z-normalised
    ``pose/normalize``, masked joints dropped); (N, 64, 104) has the masked joints dropped here. They are cast
    to the dtype of the model's parameters (float32 for a model without any), so a float64 classifier, as the
    official code runs, gets float64 windows.
    """
    import torch

    w = windows.detach().cpu() if hasattr(windows, "detach") else torch.as_tensor(np.asarray(windows))
    w = w.to(_param_dtype(model) or torch.float32)
    if w.shape[-1] == sk.N_FEATURES:
        w = w[..., torch.from_numpy(sk.feature_columns(KEPT_JOINTS))]
    out = [
        model.predict_proba(w[i : i + batch_size]).detach().cpu().double().numpy() for i in range(0, len(w), batch_size)
    ]
    return np.concatenate(out) if out else np.zeros((0, 0))


def _is_one(p: np.ndarray, eps: float) -> float:
    marg = p.mean(0)
    if eps:
        kl = (p * np.log(p + eps)).sum(1).mean() - (marg * np.log(marg + eps)).sum()
    else:
        from scipy.special import xlogy

        kl = xlogy(p, p).sum(1).mean() - xlogy(marg, marg).sum()
    return float(np.exp(kl))


def inception_score(
    probs: PoseLike, splits: int = 10, compat: str | None = None, eps: float = 0.0
) -> tuple[float, float]:
    """Inception score from class probabilities p(y|x), (N, C) rows summing to 1.

    ``IS = exp( E_x KL(p(y|x) || p(y)) ) = exp( sum_c [ E_x p_c log p_c - pbar_c log pbar_c ] )`` with
    ``pbar = E_x p(y|x)``; 0 log 0 = 0. Clean: the usual estimate, the rows cut in order into ``splits``
    near-equal parts, IS computed on each, and returned as (mean, std) over the parts. ``compat="mixstage"``:
    one split over all windows (std 0) and ``eps = 1e-6`` inside the logs, as in the official code
    (``InceptionScoreStyle``: running means of ``p`` and ``p log(p + eps)`` weighted by the windows of each
    call, which are the means over all windows, so the calls do not matter). IS lies in [1, C]; it is
    unitless. probs: numpy or torch (any float dtype, any device), computed in float64 here.
    """
    mixstage = _compat(compat)
    p = np.asarray(probs.detach().cpu().double() if hasattr(probs, "detach") else probs, dtype=np.float64)
    if p.ndim != 2 or len(p) == 0:
        raise ValueError(f"probs: expected a non-empty (N, C) array, got shape {p.shape}")
    if mixstage:
        return _is_one(p, eps or 1e-6), 0.0
    splits = max(1, min(int(splits), len(p)))
    scores = [_is_one(part, eps) for part in np.array_split(p, splits)]
    return float(np.mean(scores)), float(np.std(scores))


# ---------------------------------------------------------------------------- FID, L1, diversity


def _frames(x: PoseLike, joints: tuple[int, ...] | list[int] | None) -> np.ndarray:
    a = np.asarray(x.detach().cpu() if hasattr(x, "detach") else x, dtype=np.float64)
    if joints is None:
        return a.reshape(-1, a.shape[-1]) if a.ndim > 1 else a.reshape(-1, 1)
    if a.shape[-1] != sk.N_FEATURES:
        raise ValueError(f"expected the (..., 104) PATS layout with joints given, got shape {a.shape}")
    return a.reshape(-1, sk.N_FEATURES)[:, sk.feature_columns(joints)]


def fid(pred: PoseLike, gt: PoseLike, joints: tuple[int, ...] | list[int] | None = KEPT_JOINTS) -> float:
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


def l1(pred: PoseLike, gt: PoseLike, joints: tuple[int, ...] | list[int] | None = KEPT_JOINTS) -> float:
    """Mean absolute error ``mean |ŷ - y|`` over frames, ``joints`` and both coordinates, in input units
    (the official code: z-space, 48 kept joints). pred, gt: (..., 104) of the same shape."""
    return float(np.abs(_frames(pred, joints) - _frames(gt, joints)).mean())


def velocity_l1(
    pred: npt.ArrayLike, gt: npt.ArrayLike, joints: tuple[int, ...] | list[int] | None = KEPT_JOINTS
) -> float:
    """Mean absolute error of frame differences, ``mean |(ŷ_t+1 - ŷ_t) - (y_t+1 - y_t)|``, taken within each
    window along the time axis (-2) of (..., T, 104) arrays; input units per frame."""
    p, g = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if p.ndim < 2 or p.shape[-2] < 2:
        raise ValueError("velocity_l1 needs (..., T, 104) with T >= 2")
    return l1(np.diff(p, axis=-2), np.diff(g, axis=-2), joints)


def diversity(
    pose: PoseLike, mean_pose: npt.ArrayLike | None = None, joints: tuple[int, ...] | list[int] | None = KEPT_JOINTS
) -> float:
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


def diversity_within(
    pose: PoseLike, groups: npt.ArrayLike, joints: tuple[int, ...] | list[int] | None = KEPT_JOINTS
) -> float:
    """Diversity of each group about its own mean frame, averaged over groups with equal weight:
    ``(1/G) sum_g mean_{f in g, c} |y_fc - ybar_gc|``, ``ybar_g`` the mean frame of group g, the inner mean
    over the group's frames and the columns of ``joints`` (x and y; default the 48 kept joints), in
    shoulder-normalised pixels when given ``pose/normalize``.

    pose: (N, T, 104) windows (or (..., T, 104); a 2-D array is one window); groups: one label per window
    (N,), repeated over its T frames, or one per frame (e.g. the speaker). Unlike :func:`diversity` about
    one pooled mean, the differences *between* speakers' postures do not count: a model that gives every
    speaker their own still mean pose scores exactly 0.
    """
    a = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
    f = _frames(a, joints)
    per_window = a.shape[-2] if a.ndim >= 3 else len(f)
    grp = _frame_groups(groups, len(f), per_window, "diversity_within")
    if len(f) == 0:
        raise ValueError("diversity_within: no frames")
    _, idx = np.unique(grp, return_inverse=True)
    idx = idx.ravel()
    out = []
    for u in range(idx.max() + 1):
        d = f[idx == u]
        d = d - d[0]  # about the first frame, so that a held pose gives exactly 0
        out.append(np.abs(d - d.mean(0)).mean())
    return float(np.mean(out))


# --------------------------------------------------- expressiveness (spatial, energy, power) and W1

#: Bin width and upper end of the W1 histograms, in px per frame (speeds) or px per frame^2 (accelerations).
W1_BIN: float = 0.1
W1_MAX: float = 300.0
W1_KINDS = ("velocity", "acceleration")


def _window_xy(a: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(..., T, 104) -> (windows, T, 2, J) root-relative positions of ``joints``; (T, 104) is one window."""
    t = a.shape[-2] if a.ndim >= 2 else 1
    return _xy(a).reshape(-1, t, 2, sk.N_JOINTS)[..., joints]


def _mean_dist(xy: np.ndarray, ref: float | np.ndarray) -> np.ndarray:
    """Per frame, the mean over joints of the Euclidean distance to ``ref``: (..., 2, J) -> (...)."""
    return np.sqrt(((xy - ref) ** 2).sum(-2)).mean(-1)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def _expressive(
    pred: PoseLike,
    gt: PoseLike,
    mean_pose: PoseLike | None,
    orders: Iterable[int],
    joints: Sequence[int] | np.ndarray | None,
    compat: str | None,
    sizes: npt.ArrayLike | None,
) -> dict[int, tuple[float, float]]:
    """Per difference order (0: positions about ``mean_pose``; 1, 2: velocities, accelerations about 0), the
    pair (RMS of d(pred) - d(gt), RMS of d(gt)), clean or as the official meters average them over calls."""
    mixstage = _compat(compat)
    a, b = _pose(pred, "pred"), _pose(gt, "gt")
    if a.shape != b.shape:
        raise ValueError(f"pred {a.shape} and gt {b.shape} differ")
    j = _joints(joints)
    ref = 0.0
    if mean_pose is not None:
        m = _pose(mean_pose, "mean_pose").reshape(-1, sk.N_FEATURES)
        if len(m) != 1:
            raise ValueError(f"mean_pose: expected one (104,) pose, got shape {np.shape(mean_pose)}")
        ref = _xy(m)[0][:, j]
    rows = len(a) if a.ndim > 1 else 1
    calls = _call_sizes(rows, sizes)
    if mixstage:  # each call's frames joined into one sequence, differences taken along it
        per_row = a.size // sk.N_FEATURES // rows
        p, g = _xy(a)[..., j], _xy(b)[..., j]
        edges = np.cumsum([0] + calls) * per_row
        groups = [(p[None, lo:hi], g[None, lo:hi]) for lo, hi in zip(edges[:-1], edges[1:])]
    else:
        groups = [(_window_xy(a, j), _window_xy(b, j))]
    out = {}
    for order in orders:
        r = ref if order == 0 else 0.0
        vals, norms, weights = [], [], []
        for gp, gg in groups:
            dp = _mean_dist(np.diff(gp, order, axis=1), r)
            dg = _mean_dist(np.diff(gg, order, axis=1), r)
            vals.append(_rms(dp - dg))
            norms.append(_rms(dg))
            weights.append(dp.size)
        if not mixstage:
            if not weights[0]:
                raise ValueError(
                    f"{('spatial', 'energy', 'power')[order]} needs windows of at least "
                    f"{order + 1} frames, got shape {a.shape}"
                )
            out[order] = (vals[0], norms[0])
            continue
        w = np.asarray(weights, dtype=np.float64)
        # The official meters weigh each call by its frames (minus the differences lost); a call too short
        # for a difference adds nan * 0 = nan, which stays nan, as there.
        with np.errstate(invalid="ignore"):
            out[order] = cast(
                "tuple[float, float]",
                tuple(
                    float(np.dot(w, v) / w.sum()) if w.sum() else float("nan")
                    for v in (np.asarray(vals), np.asarray(norms))
                ),
            )
    return out


def _spatial_ratio(s: float, n: float, mixstage: bool) -> float:
    if n > 0:
        return s / n
    return 1000.0 if mixstage else float("nan")


def expressiveness(
    pred: PoseLike,
    gt: PoseLike,
    mean_pose: PoseLike | None,
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    sizes: npt.ArrayLike | None = None,
) -> dict[str, float]:
    """Mix-StAGE's ``Expressiveness`` metrics at once: ``{"spatialNorm", "spatial", "spatial_gt", "energy",
    "power"}``, as defined in :func:`spatial`, :func:`spatial_norm`, :func:`energy` and :func:`power`
    (``spatial_gt`` is spatialNorm's denominator)."""
    mixstage = _compat(compat)
    parts = _expressive(pred, gt, mean_pose, (0, 1, 2), joints, compat, sizes)
    s, n = parts[0]
    return {
        "spatialNorm": _spatial_ratio(s, n, mixstage),
        "spatial": s,
        "spatial_gt": n,
        "energy": parts[1][0],
        "power": parts[2][0],
    }


def spatial(
    pred: PoseLike,
    gt: PoseLike,
    mean_pose: PoseLike | None,
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    sizes: npt.ArrayLike | None = None,
) -> float:
    """How far the output strays from the mean pose, compared with how far the GT does, in px.

    Per frame f, ``d_f(x) = mean_{j in joints} ||x_fj - m_j||_2``, with ``m`` the training-mean pose
    (``mean_pose``, (104,) ``pose/normalize`` pixels as :func:`diversity` takes it), root-relative, over the
    48 kept joints by default. Clean: ``spatial = sqrt(mean_f (d_f(pred) - d_f(gt))^2)``, the RMS over all
    frames. 0 when pred = gt; an output held at the mean pose scores the GT's own spread, ``spatial_gt``.

    ``compat="mixstage"`` (``Expressiveness.__call__``): the RMS is taken per official call (``sizes``, the
    rows along axis 0 of each call as for :func:`pck`; one call when None) and the calls' values are
    averaged with weight = frames per call: ``sum_k F_k RMS_k / sum_k F_k``, which is at most the pooled RMS
    and equal to it with one call.

    pred, gt: (..., 104) ``pose/normalize`` arrays of the same shape, (N, T, 104) windows or (F, 104) frames.
    """
    return _expressive(pred, gt, mean_pose, (0,), joints, compat, sizes)[0][0]


def spatial_norm(
    pred: PoseLike,
    gt: PoseLike,
    mean_pose: PoseLike | None,
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    sizes: npt.ArrayLike | None = None,
) -> float:
    """``spatialNorm``, the official model-selection key (lowest dev value kept): :func:`spatial` divided by
    ``spatial_gt``, the RMS of ``d_f(gt)`` (the GT's own distance from the mean pose), unitless.

    Clean: both RMS over all frames of the given poses; nan when ``spatial_gt`` is 0. ``compat="mixstage"``:
    both averaged over the calls as in :func:`spatial`, and 1000 when the denominator is not positive, as
    in ``Expressiveness.get_averages``. The official ``reset()`` never resets the denominator's meter
    (also named ``spatial_norm`` there), so the official value divides this pass's ``spatial`` by the
    average of the per-call RMS of ``d(gt)`` over every call since the trainer was built (the train, dev
    and test passes of all epochs so far, during training); it equals this one only on the first pass of a
    fresh trainer (the sample-time test pass). That denominator depends only on the GT and drifts little
    from epoch to epoch, so the official selection is in effect by dev ``spatial``. Here the denominator
    always comes from the calls given.
    """
    mixstage = _compat(compat)
    s, n = _expressive(pred, gt, mean_pose, (0,), joints, compat, sizes)[0]
    return _spatial_ratio(s, n, mixstage)


spatialNorm = spatial_norm


def energy(
    pred: PoseLike,
    gt: PoseLike,
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    sizes: npt.ArrayLike | None = None,
) -> float:
    """:func:`spatial` on velocities about zero velocity, px/frame: with ``v_t = x_t - x_{t-1}`` and
    ``e_t(x) = mean_{j in joints} ||v_tj||_2`` (the mean joint speed of frame t),
    ``energy = sqrt(mean_t (e_t(pred) - e_t(gt))^2)``. 0 when pred = gt or both are held still; a held
    output scores the RMS of the GT's mean joint speed.

    Clean: velocities within each window (axis -2; a (F, 104) array is one window), the RMS over all of
    them. ``compat="mixstage"``: velocities along each call's frames joined into one sequence (so, within a
    call, across window boundaries), the RMS per call, averaged with weight ``F_k - 1``; a call of one frame
    makes it nan, as in the official meter.
    """
    return _expressive(pred, gt, None, (1,), joints, compat, sizes)[1][0]


def power(
    pred: PoseLike,
    gt: PoseLike,
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
    sizes: npt.ArrayLike | None = None,
) -> float:
    """:func:`energy` on accelerations ``a_t = v_t - v_{t-1}`` (second differences, px/frame^2): the RMS of
    the difference of the mean joint acceleration magnitudes; per call with weight ``F_k - 2`` under
    ``compat="mixstage"`` (nan if a call has fewer than 3 frames)."""
    return _expressive(pred, gt, None, (2,), joints, compat, sizes)[2][0]


def _w1_values(x: PoseLike, order: int, joints: np.ndarray, name: str) -> np.ndarray:
    """Per frame of every window, the mean over joints of the speed (order 1) or acceleration magnitude."""
    return _mean_dist(np.diff(_window_xy(_pose(x, name), joints), order, axis=1), 0.0).ravel()


def w1(
    pred: PoseLike,
    gt: PoseLike,
    kind: str = "velocity",
    joints: Sequence[int] | np.ndarray | None = None,
    compat: str | None = None,
) -> float:
    """Wasserstein-1 distance between the distributions of the per-frame mean joint speed (``kind=
    "velocity"``, px/frame) or mean joint acceleration magnitude (``"acceleration"``, px/frame^2) of the
    output and of the GT.

    Per window and frame, ``s_t = mean_{j in joints} ||x_tj - x_{t-1,j}||_2`` (``kind="acceleration"``: of
    the second difference), root-relative, 48 kept joints by default; the values of all frames of all windows
    go into a histogram of bins ``W1_BIN = 0.1`` wide from 0 to ``W1_MAX = 300``, and W1 is
    ``scipy.stats.wasserstein_distance`` between the bins' left edges weighted by the two histograms' counts
    (normalised by scipy), i.e. ``0.1 * sum_bins |CDF_pred - CDF_gt|``: the W1 of the values rounded down to
    0.1. Clean: values above 300 count in the top bin. ``compat="mixstage"`` (``W1``): the official bins
    ``np.arange(0, 300, 0.1)`` as edges, 2999 bins from 0 to 299.9, values above 299.9 dropped, and 1000
    when one side has no value in range. The official code adds up per-call histograms of values taken
    within each window, which are these histograms, so the calls do not matter. Symmetric; 0 when the two
    distributions agree (pred = gt); a held output has every value 0.

    pred, gt: (N, T, 104) ``pose/normalize`` windows (or one (T, 104) window); their numbers of windows may
    differ, as only the distributions are compared.
    """
    if kind not in W1_KINDS:
        raise ValueError(f"kind must be one of {W1_KINDS}, not {kind!r}")
    mixstage = _compat(compat)
    order = W1_KINDS.index(kind) + 1
    j = _joints(joints)
    vp, vg = _w1_values(pred, order, j, "pred"), _w1_values(gt, order, j, "gt")
    if not vp.size or not vg.size:
        raise ValueError(f"w1 {kind} needs windows of at least {order + 1} frames")
    if mixstage:
        edges = np.arange(0.0, W1_MAX, W1_BIN)
    else:
        edges = np.linspace(0.0, W1_MAX, int(round(W1_MAX / W1_BIN)) + 1)
        vp, vg = np.minimum(vp, W1_MAX), np.minimum(vg, W1_MAX)
    hp, hg = np.histogram(vp, edges)[0], np.histogram(vg, edges)[0]
    if not hp.sum() or not hg.sum():
        return 1000.0
    from scipy.stats import wasserstein_distance

    return float(wasserstein_distance(edges[:-1], edges[:-1], hp, hg))


def w1_velocity(
    pred: PoseLike, gt: PoseLike, joints: Sequence[int] | np.ndarray | None = None, compat: str | None = None
) -> float:
    """:func:`w1` of the per-frame mean joint speeds (official key ``W1_vel``), px/frame."""
    return w1(pred, gt, "velocity", joints, compat)


def w1_acceleration(
    pred: PoseLike, gt: PoseLike, joints: Sequence[int] | np.ndarray | None = None, compat: str | None = None
) -> float:
    """:func:`w1` of the per-frame mean joint acceleration magnitudes (key ``W1_acc``), px/frame^2."""
    return w1(pred, gt, "acceleration", joints, compat)


# ------------------------------------------------------------------ motion features, strokes, beats

MOTION_KINDS = ("velocity", "centered")
#: The wrists, whose speed peaks mark gesture strokes.
WRISTS: tuple[int, ...] = (sk.RWRIST, sk.LWRIST)
#: Defaults of :func:`velocity_peaks` at 15 fps: a peak must rise 2 px/frame (30 px/s) above its
#: surroundings (real PATS wrists move at a median of about 7-10 px/frame) and lie 3 frames (0.2 s) from
#: the next one.
PEAK_PROMINENCE: float = 2.0
PEAK_DISTANCE: int = 3
#: Defaults of :func:`audio_onsets` at 15 fps: a flux peak must exceed the flux's median by 0.5 of its
#: standard deviation and lie 2 frames (0.13 s) from the next one.
ONSET_THRESHOLD: float = 0.5
ONSET_DISTANCE: int = 2
BC_OVER = ("motion", "audio")
_REF_FPS = 15.0


def motion_features(pose: PoseLike, kind: str = "velocity") -> np.ndarray:
    """Motion-only view of windows (..., T, D), any D (104 PATS columns, 96 kept columns, z-space or
    pixels), in input units: what the style-transfer classifier sees when style must be recognised from motion
    alone, with the posture a speaker holds (which identifies the speaker without any gesture) taken away.

    ``kind="velocity"``: ``v_t = x_t - x_{t-1}`` along the time axis -2 within each window, ``v_0 = 0``
    (shape kept; input units per frame). ``kind="centered"``: ``x_t - mean_t x_t``, each window minus its
    own mean frame. A window held still gives all zeros under both.
    """
    if kind not in MOTION_KINDS:
        raise ValueError(f"kind must be one of {MOTION_KINDS}, not {kind!r}")
    a = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
    if a.ndim < 2:
        raise ValueError(f"motion_features needs (..., T, D) windows, got shape {a.shape}")
    if kind == "centered":
        d = a - a[..., :1, :]  # about the first frame, so that a held window is exactly 0
        return d - d.mean(-2, keepdims=True)
    out = np.zeros_like(a)
    out[..., 1:, :] = np.diff(a, axis=-2)
    return out


def _speed(pose: PoseLike, joints: Sequence[int] | np.ndarray) -> np.ndarray:
    """(N, T) speed of (N, T, 104) windows: per frame the largest over ``joints`` of the root-relative
    central-difference velocity norm, px/frame."""
    a = _pose(pose)
    if a.ndim == 2:
        a = a[None]
    a = a.reshape(-1, a.shape[-2], sk.N_FEATURES)
    n, t = a.shape[:2]
    if t < 2:
        return np.zeros((n, t))
    xy = _xy(a).reshape(n, t, 2, sk.N_JOINTS)[..., np.asarray(joints, dtype=np.int64)]
    vel = np.gradient(xy, axis=1)  # (N, T, 2, J): central differences, one-sided at the ends
    return np.sqrt((vel**2).sum(2)).max(-1)


def velocity_peaks(
    pose: PoseLike, joints: Sequence[int] | np.ndarray = WRISTS, fps: float = 15.0, min_prominence: float | None = None
) -> list[np.ndarray]:
    """Stroke times: per window, the frame indices of the peaks of the wrist speed.

    The speed of frame t is ``s_t = max_{j in joints} ||(y_{t+1,j} - y_{t-1,j}) / 2||_2`` (``np.gradient``
    along time, one-sided on the first and last frames), root-relative (joints relative to the neck, as in
    ``pose/normalize``), px/frame; default joints: the two wrists (``skeleton.RWRIST``, ``LWRIST``). Peaks
    are ``scipy.signal.find_peaks(s, prominence=min_prominence, distance=d)``: a peak must stand
    ``min_prominence`` px/frame above the higher of the minima that separate it from a higher peak (default
    ``PEAK_PROMINENCE = 2`` px/frame at 15 fps, i.e. 30 px/s, scaled to ``30 / fps`` px/frame at another
    rate; an explicit value is px/frame as given), and peaks closer than ``d = PEAK_DISTANCE = 3`` frames at
    15 fps (0.2 s, ``round(0.2 * fps)`` elsewhere) keep the higher one. The first and last frames are never
    peaks. A held pose has no peaks.

    pose: (N, T, 104) ``pose/normalize`` windows, or one (T, 104) window. Returns a list of N int64 arrays.
    """
    speed = _speed(pose, joints)
    prom = PEAK_PROMINENCE * _REF_FPS / fps if min_prominence is None else float(min_prominence)
    dist = max(1, int(round(PEAK_DISTANCE * fps / _REF_FPS)))
    from scipy.signal import find_peaks

    return [find_peaks(s, prominence=prom, distance=dist)[0].astype(np.int64) for s in speed]


def _events(x: Events, name: str) -> list[np.ndarray]:
    """A per-window list of event-frame arrays; one array (or a flat list of numbers) is one window."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    if isinstance(x, np.ndarray) and x.dtype != object and x.ndim <= 1:
        return [x.astype(np.int64).ravel()]
    items = list(x)
    if all(np.ndim(e) == 0 for e in items):
        return [np.asarray(items, dtype=np.int64).ravel()]
    out = [np.asarray(e, dtype=np.int64).ravel() for e in items]
    if any(np.ndim(e) > 1 for e in items):
        raise ValueError(f"{name}: expected a list of 1-d arrays of frame indices")
    return out


def _paired_events(a: Events, b: Events, na: str, nb: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    ea, eb = _events(a, na), _events(b, nb)
    if len(ea) != len(eb):
        raise ValueError(f"{na} has {len(ea)} windows and {nb} {len(eb)}")
    return ea, eb


def _greedy_matches(p: np.ndarray, t: np.ndarray, tol: int) -> int:
    """Number of one-to-one pairs within ``tol`` frames, closest pairs first (ties: earlier frames)."""
    if p.size == 0 or t.size == 0:
        return 0
    d = np.abs(p[:, None] - t[None, :])
    i, j = np.nonzero(d <= tol)
    used_p, used_t = np.zeros(p.size, bool), np.zeros(t.size, bool)
    n = 0
    for k in np.lexsort((t[j], p[i], d[i, j])):
        if not used_p[i[k]] and not used_t[j[k]]:
            used_p[i[k]] = used_t[j[k]] = True
            n += 1
    return n


def timing_f1(pred_frames: Events, true_frames: Events, tol: int = 2) -> dict[str, float]:
    """Precision, recall and F1 of predicted event frames (e.g. :func:`velocity_peaks` of a model's output)
    against true ones (the same of the GT), with a tolerance of ``tol`` frames (2 = 0.13 s at 15 fps).

    Within each window, predicted and true events are paired one to one, greedily, closest pairs first,
    a pair allowed when ``|p - t| <= tol``; no event is used twice. Counts are pooled over windows:
    ``precision = matched / n_pred``, ``recall = matched / n_true`` (0 when the count is 0),
    ``f1 = 2 P R / (P + R)`` (0 when both are 0). A static output (no events) scores 0.

    pred_frames, true_frames: per-window lists of frame-index arrays of the same length, or one array each.
    Returns ``{"precision", "recall", "f1", "n_pred", "n_true", "matched"}``.
    """
    pe, te = _paired_events(pred_frames, true_frames, "pred_frames", "true_frames")
    matched = sum(_greedy_matches(p, t, int(tol)) for p, t in zip(pe, te))
    n_pred, n_true = sum(p.size for p in pe), sum(t.size for t in te)
    prec = matched / n_pred if n_pred else 0.0
    rec = matched / n_true if n_true else 0.0
    f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
    return {
        "precision": float(prec),
        "recall": float(rec),
        "f1": float(f1),
        "n_pred": int(n_pred),
        "n_true": int(n_true),
        "matched": int(matched),
    }


def _onsets_one(s: np.ndarray, threshold: float, dist: int) -> np.ndarray:
    from scipy.signal import find_peaks

    flux = np.zeros(len(s))
    if len(s) > 1:
        flux[1:] = np.maximum(np.diff(s, axis=0), 0.0).sum(1)
    height = np.median(flux) + threshold * flux.std()
    return find_peaks(flux, height=max(height, np.finfo(float).tiny), distance=dist)[0].astype(np.int64)


def audio_onsets(
    log_mel: npt.ArrayLike, fps: float = 15.0, threshold: float = ONSET_THRESHOLD, min_distance: int | None = None
) -> np.ndarray | list[np.ndarray]:
    """Acoustic onset frames of a log-mel spectrogram sampled at the pose frame rate (e.g.
    ``audio/log_mel_400`` resampled to 15 fps, as the models see it).

    Onset strength is the half-wave-rectified spectral flux summed over mel bands,
    ``d_t = sum_m max(0, S_{t,m} - S_{t-1,m})`` (``d_0 = 0``; log-mel units per frame, so a rise by a
    factor counts the same at any level). Onsets are ``scipy.signal.find_peaks(d, height=h, distance=k)``
    with ``h = median(d) + threshold * std(d)`` over the window (default ``ONSET_THRESHOLD = 0.5``: relative
    to the flux's own spread, so the loudness and the mel scaling of a recording do not matter) and
    ``k = min_distance`` frames (default ``ONSET_DISTANCE = 2`` at 15 fps, 0.13 s, ``round(0.133 * fps)``
    elsewhere). A sound that starts and holds gives one onset, at its first frame; a constant spectrogram
    (silence) gives none.

    log_mel: (T, n_mels), or (N, T, n_mels) windows. Returns an int64 array of frame indices, or a list of
    N of them.
    """
    a = np.asarray(log_mel, dtype=np.float64)
    if min_distance is None:
        dist = max(1, int(round(ONSET_DISTANCE * fps / _REF_FPS)))
    else:
        dist = max(1, int(min_distance))
    if a.ndim == 2:
        return _onsets_one(a, threshold, dist)
    if a.ndim == 3:
        return [_onsets_one(w, threshold, dist) for w in a]
    raise ValueError(f"audio_onsets: expected (T, n_mels) or (N, T, n_mels), got shape {a.shape}")


def beat_consistency(
    motion_beats: Events, audio_beats: Events, fps: float = 15.0, sigma: float = 0.1, over: str = "motion"
) -> float:
    """Beat consistency (BC) of motion beats with audio beats, unitless in [0, 1]:

    ``BC = (1/|B|) sum_{b in B} exp(-min_{a in A} (b - a)^2 / (2 sigma^2))``, times in seconds
    (``frame / fps``), each beat compared only with the beats of its own window, the mean pooled over all
    beats of all windows. ``over="motion"`` (default): B the motion beats, A the audio beats, the direction
    of BeatAlign in AI Choreographer (Li et al. 2021; google-research/mint
    ``tools/calculate_beat_scores.py`` averages over the kinematic beats). ``over="audio"``: B the audio
    onsets, A the motion beats, the direction of the BEAT code (Liu et al. 2022; PantoMatrix
    ``scripts/BEAT_2022/utils/metric.py``, ``alignment.GAHR`` averages over the onsets, with sigma = 0.3 s).

    Why motion, and why 0.1 s: speech has an onset every few frames (syllables) while strokes are sparse,
    and a speaker does not gesture on every syllable; averaging over onsets rewards a model for moving all
    the time, averaging over motion beats asks whether each stroke it makes lands on an onset. Onsets being
    dense, that question is easy to pass by chance when sigma is wide, so sigma is kept small: 0.1 s, 1.5
    frames at 15 fps, the smallest that still forgives the 67 ms frame grid (one frame off scores 0.80, two
    0.41, three 0.14; mint uses 3 frames at 60 fps = 0.05 s, BEAT 0.3 s). Compare a model's BC with that of
    the GT motion (and of GT motion against other windows' audio, the chance level) rather than with 1.

    Conventions: a beat of B in a window where A is empty scores 0; windows with no beat of B contribute
    nothing (with ``over="motion"`` a held pose adds nothing); when B is empty in every window, BC is
    undefined and nan is returned (mint returns 0 for a clip without motion beats; report such outputs
    separately). Both literature codes take motion beats at local minima of the joint speed; pass those, or
    the stroke peaks of :func:`velocity_peaks`, as the scientific question requires.

    motion_beats, audio_beats: per-window lists of frame-index arrays (same length), or one array each.
    """
    if over not in BC_OVER:
        raise ValueError(f"over must be one of {BC_OVER}, not {over!r}")
    if not sigma > 0 or not fps > 0:
        raise ValueError("beat_consistency: sigma and fps must be > 0")
    me, ae = _paired_events(motion_beats, audio_beats, "motion_beats", "audio_beats")
    total, count = 0.0, 0
    for mb, ab in zip(me, ae):
        b, a = (mb, ab) if over == "motion" else (ab, mb)
        if b.size == 0:
            continue
        count += b.size
        if a.size == 0:
            continue
        d = np.abs(b[:, None] - a[None, :]).min(1) / fps
        total += float(np.exp(-(d**2) / (2 * sigma**2)).sum())
    return total / count if count else float("nan")


# --------------------------------------------------------------------------- significance, seeds


class Bootstrap(NamedTuple):
    diff: float
    p_value: float
    ci: tuple[float, float]


def paired_bootstrap(
    a_scores: npt.ArrayLike,
    b_scores: npt.ArrayLike,
    n: int = 10000,
    seed: int = 0,
    ci: float = 0.95,
    statistic: Callable = np.mean,
) -> Bootstrap:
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
            draws[i : i + len(idx)] = d[idx].mean(1)
    else:
        draws = np.empty(n)
        for i in range(n):
            idx = rng.integers(0, m, size=m)
            draws[i] = statistic(a[idx]) - statistic(b[idx])
    diff = float(statistic(a) - statistic(b))
    p = min(1.0, 2 * min((draws <= 0).mean(), (draws >= 0).mean()))
    lo, hi = np.quantile(draws, [(1 - ci) / 2, (1 + ci) / 2])
    return Bootstrap(diff, float(p), (float(lo), float(hi)))


def mean_std(
    values: Iterable[float] | Iterable[Mapping[str, Any]] | Mapping[Any, Any], ddof: int = 1
) -> tuple[float, float] | dict[str, Any]:
    """Mean and sample standard deviation (``ddof=1``) over training seeds: ``(mean, std)``.

    values: a sequence of numbers, or of dicts of metrics (one per seed), giving ``{key: (mean, std)}`` for
    the keys all dicts share. std is nan with fewer than ``ddof + 1`` values.
    """
    vals: list[Any] = list(values.values()) if isinstance(values, Mapping) else list(values)
    if not vals:
        raise ValueError("mean_std: no values")
    if isinstance(vals[0], Mapping):
        keys = [k for k in vals[0] if all(k in v for v in vals)]
        return {k: mean_std([v[k] for v in vals], ddof) for k in keys}
    x = np.asarray(vals, dtype=np.float64)
    std = float(np.std(x, ddof=ddof)) if len(x) > ddof else float("nan")
    return float(x.mean()), std


__all__ = [
    "BC_OVER",
    "KEPT_JOINTS",
    "W1_BIN",
    "W1_KINDS",
    "W1_MAX",
    "WRISTS",
    "Bootstrap",
    "audio_onsets",
    "beat_consistency",
    "classifier_probs",
    "diversity",
    "diversity_within",
    "energy",
    "expressiveness",
    "fid",
    "inception_score",
    "l1",
    "mean_std",
    "mode_f1",
    "mode_f1_by_group",
    "mode_labels",
    "motion_features",
    "paired_bootstrap",
    "pck",
    "pck_frames",
    "power",
    "spatial",
    "spatialNorm",
    "spatial_norm",
    "timing_f1",
    "velocity_l1",
    "velocity_peaks",
    "w1",
    "w1_acceleration",
    "w1_velocity",
]
