"""The inception-score speaker classifiers and the style-transfer scores."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .. import metrics as pm
from .core import AUDIO, MOTION_VIEW, POSE, _stack, sha256_file, transfer_pairs
from .training import _generate, _seed_step

if TYPE_CHECKING:
    import numpy.typing as npt

    from .core import Model, Progress, _Data

# -------------------------------------------------------------------------------------- classifier


def _view(features: str | None) -> Callable[[Any], Any]:
    """The classifier's input view of z-space windows: themselves, or ``pm.motion_features`` of them."""
    if features is None:
        return lambda x: x
    if features not in pm.MOTION_KINDS:
        raise ValueError(f"classifier features: None or one of {pm.MOTION_KINDS}, not {features!r}")
    return lambda x: torch.from_numpy(pm.motion_features(x, features).astype(np.float32))


def train_classifier(
    data: _Data,
    cdir: str | os.PathLike,
    preset: str,
    steps: int,
    seed: int = 0,
    device: str | torch.device | None = "cpu",
    features: str | None = None,
    progress: Progress | None = None,
    **settings: Any,
) -> tuple[Model, dict]:
    """Train (once per folder ``cdir``) the speaker classifier for the inception score; returns (model, info).
    ``features="velocity"`` trains the motion classifier on ``pm.motion_features(window, "velocity")`` of the
    same batches instead, cached beside it (``classifier_velocity.pt``, ``info_velocity.json``). ``progress``
    gets the training's ``step`` events (run ``classifier`` or ``classifier_<features>``)."""
    from ..models import build, checkpoint
    from ..samplers import BalancedBatchSampler

    cdir = Path(cdir)
    view = _view(features)
    path = cdir / ("classifier" if features is None else f"classifier_{features}")
    meta = cdir / ("info.json" if features is None else f"info_{features}.json")
    if meta.is_file() and path.with_suffix(".pt").is_file():
        info = json.loads(meta.read_text())
        if (
            info.get("steps") == steps
            and info.get("speakers") == data.speakers
            and info.get("features", "pose") == (features or "pose")
            and info.get("protocol", "paper") == data.protocol
        ):  # the protocols' train windows differ
            return checkpoint.load(path, device=device), info
    t0 = time.perf_counter()
    model: Model = build(
        "classifier", preset=preset, n_speakers=len(data.speakers), seed=seed, device=device, **settings
    )
    sampler = BalancedBatchSampler(data.train, data.batch_size, seed=seed)
    step = 0
    while step < steps:
        sampler.set_epoch(step // max(1, len(sampler)))
        for idx in sampler:
            _seed_step(seed, step)
            b = _stack(data.train, idx)
            b[POSE] = view(b[POSE])
            model.train_step(b)
            step += 1
            if progress:
                progress({"event": "step", "run": path.name, "step": step, "steps": steps})
            if step >= steps:
                break
        else:
            model.end_epoch()
    cdir.mkdir(parents=True, exist_ok=True)
    checkpoint.save(model, path)
    test = data.windows("test")
    p = pm.classifier_probs(model, view(test[POSE]))
    acc = float((p.argmax(1) == test["style"].numpy()).mean()) if len(p) else float("nan")
    info = {
        "path": str(path.with_suffix(".pt")),
        "sha256": sha256_file(path.with_suffix(".pt")),
        "steps": steps,
        "speakers": data.speakers,
        "seed": seed,
        "features": features or "pose",
        "protocol": data.protocol,
        "test_acc": acc,
        "seconds": time.perf_counter() - t0,
    }
    meta.write_text(json.dumps(info, indent=1))
    return model, info


def _transfer_scores(
    make: Callable[[np.ndarray, int], npt.ArrayLike], clf: Model, data: _Data, clf_motion: Model | None = None
) -> dict[str, dict]:
    """Style transfer of the outputs ``make(src_mask, j)`` ((n, T, 96) z-space windows for the test windows of
    ``src_mask`` in the style of speaker j) for each pair of :func:`transfer_pairs` (every ordered pair, or
    (s, s + 1 mod N) under the official protocol, whose IS is then the official one-split estimate), per pair
    and pooled; with ``clf_motion`` also the motion classifier's ``is_motion`` and ``transfer_acc_motion``."""
    st = data.windows("test")["style"].numpy()
    motion = _view(MOTION_VIEW)
    res, probs_all, motion_all = {}, [], []
    for i, j in transfer_pairs(len(data.speakers), data.protocol):
        m = st == i
        if not m.any():
            continue
        pred = np.array(make(m, j), np.float32)  # a copy: torch wants a writable array
        p = pm.classifier_probs(clf, torch.from_numpy(pred))
        is_m, is_s = pm.inception_score(p, compat=data.compat)
        d = {"is": is_m, "is_std": is_s, "transfer_acc": float((p.argmax(1) == j).mean())}
        probs_all.append((p, j))
        if clf_motion is not None:
            q = pm.classifier_probs(clf_motion, motion(pred))
            q_m, q_s = pm.inception_score(q, compat=data.compat)
            d.update(is_motion=q_m, is_motion_std=q_s, transfer_acc_motion=float((q.argmax(1) == j).mean()))
            motion_all.append((q, j))
        res[f"{data.speakers[i]}->{data.speakers[j]}"] = d
    pooled = pooled_transfer(probs_all, compat=data.compat)
    if motion_all:
        qp = pooled_transfer(motion_all, compat=data.compat)
        pooled.update(is_motion=qp["is"], is_motion_std=qp["is_std"], transfer_acc_motion=qp["transfer_acc"])
    return {"pairs": res, "pooled": pooled}


def _transfer(
    model: Model,
    clf: Model,
    data: _Data,
    style_of_global: Callable[[torch.Tensor], torch.Tensor],
    clf_motion: Model | None = None,
) -> dict[str, dict]:
    test = data.windows("test")
    return _transfer_scores(
        lambda m, j: _generate(
            model, test[AUDIO][m], style_of_global(torch.full((int(m.sum()),), j)), sizes=data.calls("test", m)
        ),
        clf,
        data,
        clf_motion,
    )


def _transfer_controls(data: _Data, seed: int, clf: Model, clf_motion: Model | None = None) -> dict[str, dict]:
    """The style-transfer controls: ``target_mean_pose`` (the target's mean training pose held still) and
    ``target_random_window`` (for each source window a random training window of the target, rng seeded by
    (seed, 2)), scored like the model's transfer outputs."""
    train = data.windows("train")
    tr_pose, tr_style = train[POSE].numpy(), train["style"].numpy()
    T = data.windows("test")[POSE].shape[1]
    means = {j: tr_pose[tr_style == j].mean((0, 1)) for j in np.unique(tr_style)}
    rng = np.random.default_rng([int(seed), 2])

    def held(m: np.ndarray, j: int) -> np.ndarray:
        return np.broadcast_to(means[j], (int(m.sum()), T, tr_pose.shape[-1]))

    def window(m: np.ndarray, j: int) -> np.ndarray:
        return tr_pose[rng.choice(np.flatnonzero(tr_style == j), size=int(m.sum()))]

    return {
        "target_mean_pose": _transfer_scores(held, clf, data, clf_motion),
        "target_random_window": _transfer_scores(window, clf, data, clf_motion),
    }


def pooled_transfer(probs_by_target: list[tuple[np.ndarray, int]], compat: str | None = None) -> dict[str, float]:
    """IS (10 splits, mean and std; ``compat="mixstage"``: the official one split) and the fraction classified
    as the target, over the style-transfer outputs of every pair: ``probs_by_target`` holds each pair's
    classifier probabilities (n, C) and its target."""
    if not probs_by_target:
        return {}
    P = np.concatenate([p for p, _ in probs_by_target])
    target = np.concatenate([np.full(len(p), j) for p, j in probs_by_target])
    # the rows come pair by pair: shuffled (fixed seed), each of the 10 IS splits mixes every target style
    order = np.random.default_rng(0).permutation(len(P))
    is_m, is_s = pm.inception_score(P[order], compat=compat)
    return {"is": is_m, "is_std": is_s, "transfer_acc": float((P.argmax(1) == target).mean())}
