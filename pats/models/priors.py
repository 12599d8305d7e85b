"""Mixture-prior labels from k-means (reference section 6), cached with the corpus.

Per-frame 240-d features of the raw (not z-normalised) ``pose/normalize`` with the Mix-StAGE joints dropped:
pose (96) + velocity (96, first frame of a window 0) + per-joint speed (48). ``MiniBatchKMeans(M)`` with one
pass of ``partial_fit`` over the training windows (hop 5) in loader order, 32 windows per call, pooled over
the speaker set. Cached in ``<corpus>/kmeans/<speakers joined by _>.h5`` (a digest of the set where that is
no safe file name) under ``centers/<M>_pose_velocity_speed_0_7_8_9_pose_normalize`` (the official key). The
same cached centres give the per-frame labels for L_mix and, with M = 8, the mode-classification F1 clusters.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from ..names import unsafe

FEATS = ("pose", "velocity", "speed")
POSE_KEY = "pose/normalize"


def features(pose) -> np.ndarray:
    """(B, T, 2J) raw pose, layout [x_0..x_J-1, y_0..y_J-1] -> (B*T, 5J) = pose, velocity, speed."""
    p = np.asarray(pose, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    B, T, F = p.shape
    v = np.concatenate([np.zeros((B, 1, F)), np.diff(p, axis=1)], axis=1)
    J = F // 2
    speed = np.sqrt(v[..., :J] ** 2 + v[..., J:] ** 2)
    return np.concatenate([p, v, speed], axis=-1).reshape(B * T, -1)


def key(M: int, mask=(0, 7, 8, 9), pose_key: str = POSE_KEY) -> str:
    return f"centers/{M}_{'_'.join(FEATS)}_{'_'.join(map(str, mask))}_{pose_key.replace('/', '_')}"


def cache_file(root, speakers) -> Path:
    """The k-means cache of a speaker set: `kmeans/<speakers joined by _>.h5`, a digest where that is no safe name."""
    name = "_".join(str(s) for s in speakers).replace("|", "-")
    if unsafe(name):  # too long (many speakers), or a speaker that is no file name: name the set by its digest
        digest = hashlib.sha256(json.dumps([str(s) for s in speakers]).encode()).hexdigest()[:16]
        name = f"{len(speakers)}_speakers_{digest}"
    return Path(root) / "kmeans" / f"{name}.h5"


class Priors:
    """k-means centres (M, 240) and the per-frame nearest-centre labels."""

    def __init__(self, centers, mean=None, std=None):
        self.centers = np.asarray(centers, dtype=np.float64)
        self.mean, self.std = mean, std  # optional z-normalisation (96,) to undo in __call__

    @property
    def M(self) -> int:
        return len(self.centers)

    def labels(self, pose) -> np.ndarray:
        """raw pose (B, T, 96) -> (B, T) int64: nearest centre by squared Euclidean distance."""
        p = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
        if p.ndim == 2:
            p = p[None]
        f = features(p)
        d = (f ** 2).sum(1)[:, None] - 2 * f @ self.centers.T + (self.centers ** 2).sum(1)[None]
        return d.argmin(1).reshape(p.shape[:2]).astype(np.int64)

    def __call__(self, pose_z):
        """z-space pose (torch, B x T x 96) -> labels tensor: for ``model.priors`` (needs mean/std)."""
        import torch
        p = pose_z.detach().cpu().numpy().astype(np.float64)
        if self.mean is not None:
            p = p * np.asarray(self.std) + np.asarray(self.mean)
        return torch.from_numpy(self.labels(p))


def fit(windows, M: int = 8, seed: int = 0, batch: int = 32) -> np.ndarray:
    """One pass of MiniBatchKMeans.partial_fit over an iterable of (T, 96) raw windows, ``batch`` at a time."""
    from sklearn.cluster import MiniBatchKMeans
    km = MiniBatchKMeans(n_clusters=M, random_state=seed, n_init=3)
    buf, n = [], 0
    for w in windows:
        buf.append(np.asarray(w, dtype=np.float64))
        if len(buf) == batch:
            km.partial_fit(features(np.stack(buf)))
            n += len(buf)
            buf = []
    if buf and (n == 0 or len(buf) * buf[0].shape[0] >= M):
        km.partial_fit(features(np.stack(buf)))
        n += len(buf)
    if n == 0:
        raise ValueError("k-means priors: no training windows")
    return km.cluster_centers_


def compute_priors(source, speakers, M: int = 8, seed: int = 0, split="train", window: int = 64, hop: int = 5,
                   cache_dir=None, refresh: bool = False) -> Priors:
    """Fit (or load the cached) k-means centres of ``speakers``' training windows. ``cache_dir`` defaults to
    the corpus folder (``source`` a path, or an object with ``.path``); the file is ``kmeans/<speakers>.h5``."""
    import h5py

    from ..dataset import PATSDataset
    root = cache_dir if cache_dir is not None else (getattr(source, "path", None) or
                                                    (source if isinstance(source, (str, os.PathLike)) else None))
    speakers = [speakers] if isinstance(speakers, str) else list(speakers)
    path = cache_file(root, speakers) if root is not None else None
    k = key(M)
    if path is not None and path.is_file() and not refresh:
        with h5py.File(path, "r") as f:
            if k in f:
                return Priors(f[k][()])
    ds = PATSDataset(source, speakers, split=split, modalities=(POSE_KEY,), window=window, hop=hop,
                     drop_joints="mixstage", stats=None)
    centers = fit((ds[i][POSE_KEY] for i in range(len(ds))), M=M, seed=seed)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".h5.tmp")
        if path.is_file():
            os.replace(path, tmp)
        with h5py.File(tmp, "a") as f:
            if k in f:
                del f[k]
            d = f.create_dataset(k, data=centers)
            d.attrs.update({"seed": seed, "n_windows": len(ds), "split": str(split), "hop": hop,
                            "speakers": "_".join(speakers), "feats": ",".join(FEATS)})
        os.replace(tmp, path)
    return Priors(centers)
