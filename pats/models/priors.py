"""Mixture-prior labels from k-means (paper Sec. 4.1; docs/models.md, k-means priors), cached with the corpus; the released caches read too.

Per-frame features of the raw (not z-normalised) ``pose/normalize`` with the Mix-StAGE joints dropped, from
``feats``: pose (96), velocity (96, first frame of a window 0), per-joint speed (48), acceleration (96).
``compute_priors`` fits pose + velocity + speed (240-d) by default: ``MiniBatchKMeans(M)`` with one pass of
``partial_fit`` over the training windows (hop 5) in loader order, 32 windows per call, pooled over the
speaker set. Cached in ``<corpus>/kmeans/<speakers joined by _>.h5`` (a digest of the set where that is no
safe file name) under the official key layout ``centers/<M>_<feats joined by _>_0_7_8_9_pose_normalize``.
The same cached centres give the per-frame labels for L_mix and, with M = 8, the mode-classification F1 clusters.

The k-means caches of the official code (Mix-StAGE's ``preprocessing/kmeans/<speakers>.h5``, whose
``KMeans`` defaults to ``feats=['pose', 'velocity']``) hold ``centers/8_pose_velocity_0_7_8_9_pose_normalize``,
(8, 192): ``read_priors`` reads them with the features their key names, so their labels are the official ones.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import atomic
from ..names import unsafe

if TYPE_CHECKING:
    import numpy.typing as npt
    import torch

    from ..dataset import Source

#: The features `compute_priors` fits by default.
FEATS = ("pose", "velocity", "speed")
#: The features of the official code's default, and of its released caches.
OFFICIAL_FEATS = ("pose", "velocity")
#: Every feature a key may name, and its width per pose column (speed: one per joint, i.e. half).
FEATURE_WIDTH: dict[str, float] = {"pose": 1.0, "velocity": 1.0, "speed": 0.5, "acceleration": 1.0}
POSE_KEY = "pose/normalize"
_KEY = re.compile(r"^(?:centers/)?(\d+)_((?:[a-z]+_)*?[a-z]+)_((?:\d+_)*\d+)_([a-z0-9_]+)$")


def features(pose: npt.ArrayLike, feats: Iterable[str] = FEATS) -> np.ndarray:
    """(B, T, 2J) raw pose, layout [x_0..x_J-1, y_0..y_J-1] -> (B*T, width) of `feats` in order: pose,
    velocity (0 on each window's first frame), speed (per joint), acceleration (of the velocity, likewise)."""
    p = np.asarray(pose, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    B, T, F = p.shape
    v = np.concatenate([np.zeros((B, 1, F)), np.diff(p, axis=1)], axis=1)
    J = F // 2
    parts = []
    for feat in feats:
        if feat == "pose":
            parts.append(p)
        elif feat == "velocity":
            parts.append(v)
        elif feat == "speed":
            parts.append(np.sqrt(v[..., :J] ** 2 + v[..., J:] ** 2))
        elif feat == "acceleration":
            parts.append(np.concatenate([np.zeros((B, 1, F)), np.diff(v, axis=1)], axis=1))
        else:
            raise ValueError(f"unknown k-means feature {feat!r}; features are {', '.join(FEATURE_WIDTH)}")
    return np.concatenate(parts, axis=-1).reshape(B * T, -1)


def width(feats: Iterable[str], n_pose: int) -> int:
    """The width of the features `feats` of poses with `n_pose` columns."""
    return int(sum(FEATURE_WIDTH[f] * n_pose for f in feats))


def key(M: int, mask: Iterable[int] = (0, 7, 8, 9), pose_key: str = POSE_KEY, feats: Iterable[str] = FEATS) -> str:
    """The official name of a centres dataset: ``centers/<M>_<feats>_<mask>_<pose key with _>``."""
    return f"centers/{M}_{'_'.join(feats)}_{'_'.join(map(str, mask))}_{pose_key.replace('/', '_')}"


def parse_key(name: str) -> tuple[int, tuple[str, ...], tuple[int, ...], str]:
    """(M, feats, mask, pose key) of a centres dataset's name; ValueError for a name of another form."""
    m = _KEY.match(name)
    feats = tuple(m.group(2).split("_")) if m else ()
    if m is None or not all(f in FEATURE_WIDTH for f in feats):
        raise ValueError(
            f"{name!r} is not a k-means centres key of the form "
            "centers/<M>_<features>_<joints>_<pose key> "
            f"(features: {', '.join(FEATURE_WIDTH)})"
        )
    pose_key = m.group(4).replace("_", "/", 1)
    return int(m.group(1)), feats, tuple(int(j) for j in m.group(3).split("_")), pose_key


def cache_file(root: str | os.PathLike[str], speakers: Sequence[object]) -> Path:
    """The k-means cache of a speaker set: `kmeans/<speakers joined by _>.h5`, a digest where that is no safe name."""
    name = "_".join(str(s) for s in speakers).replace("|", "-")
    if unsafe(name):  # too long (many speakers), or a speaker that is no file name: name the set by its digest
        digest = hashlib.sha256(json.dumps([str(s) for s in speakers]).encode()).hexdigest()[:16]
        name = f"{len(speakers)}_speakers_{digest}"
    return Path(root) / "kmeans" / f"{name}.h5"


class Priors:
    """k-means centres (M, width) and the per-frame nearest-centre labels.

    `feats`: the features the centres were fitted on (`features`): pose + velocity + speed by default (what
    `compute_priors` fits), OFFICIAL_FEATS for the official code's caches (`read_priors` takes them from the
    key). `name` names the centres in errors (`read_priors`: file and key).
    """

    def __init__(
        self,
        centers: npt.ArrayLike,
        mean: npt.ArrayLike | None = None,
        std: npt.ArrayLike | None = None,
        feats: Iterable[str] = FEATS,
        name: str | None = None,
    ) -> None:
        self.centers = np.asarray(centers, dtype=np.float64)
        what = f"k-means centres {name}" if name else "k-means centres"
        if self.centers.ndim != 2 or not len(self.centers):
            raise ValueError(f"{what}: shape {self.centers.shape}, expected (M, width)")
        self.mean, self.std = mean, std  # optional z-normalisation (96,) to undo in __call__
        self.feats = tuple(feats)
        self.name = name
        features(np.zeros((1, 1, 2)), self.feats)  # unknown feature names fail here

    @property
    def M(self) -> int:
        """The number of centres."""
        return len(self.centers)

    def _check(self, n_pose: int) -> None:
        """ValueError naming the centres, their width and the width poses of `n_pose` columns give."""
        W, want = self.centers.shape[1], width(self.feats, n_pose)
        if W == want:
            return
        what = f"k-means centres {self.name}" if self.name else "k-means centres"
        per = sum(FEATURE_WIDTH[f] for f in self.feats)
        fits = [f for f in (FEATS, OFFICIAL_FEATS, ("pose",)) if width(f, n_pose) == W]
        hint = (
            (
                f"; {W} is {'+'.join(fits[0])} of {n_pose} columns: Priors(centers, feats={fits[0]}) (read_priors "
                "takes the features from the cache's key)"
            )
            if fits
            else f"; the centres fit poses of {W / per:g} columns with {'+'.join(self.feats)}"
        )
        raise ValueError(
            f"{what} are {W} wide, but {'+'.join(self.feats)} features of poses of {n_pose} columns "
            f"are {want} wide{hint}"
        )

    def labels(self, pose: npt.ArrayLike | torch.Tensor) -> np.ndarray:
        """raw pose (B, T, F) -> (B, T) int64: nearest centre by squared Euclidean distance."""
        p = np.asarray(pose.detach().cpu() if hasattr(pose, "detach") else pose, dtype=np.float64)
        if p.ndim == 2:
            p = p[None]
        if p.ndim != 3:
            raise ValueError(f"pose: expected (B, T, F) or (T, F), got shape {p.shape}")
        self._check(p.shape[-1])
        f = features(p, self.feats)
        d = (f**2).sum(1)[:, None] - 2 * f @ self.centers.T + (self.centers**2).sum(1)[None]
        return d.argmin(1).reshape(p.shape[:2]).astype(np.int64)

    def __call__(self, pose_z: torch.Tensor) -> torch.Tensor:
        """z-space pose (torch, B x T x 96) -> labels tensor: for ``model.priors`` (needs mean/std)."""
        import torch

        p = pose_z.detach().cpu().numpy().astype(np.float64)
        if self.mean is not None:
            p = p * np.asarray(self.std) + np.asarray(self.mean)
        return torch.from_numpy(self.labels(p))

    def __repr__(self) -> str:
        return f"Priors(M={self.M}, width={self.centers.shape[1]}, feats={self.feats}, name={self.name!r})"


def read_priors(path: str | os.PathLike[str], M: int | None = None, key_name: str | None = None) -> Priors:
    """The centres of a k-means cache (ours, or a released `kmeans/<speakers>.h5` of the official code) as
    Priors with the features their key names. `key_name` picks a dataset (`centers/...`); else `M` (the one
    key with M centres), else the file's only key. ValueError names the file and the keys it holds."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            names: list[str] = []
            f.visititems(
                lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) and n.startswith("centers/") else None
            )
            if key_name is not None:
                chosen = key_name if key_name.startswith("centers/") else f"centers/{key_name}"
                if chosen not in names:
                    raise ValueError(f"{path}: no {chosen} (keys: {', '.join(names) or 'none'})")
            else:
                fits = [n for n in names if M is None or n.startswith(f"centers/{M}_")]
                if len(fits) != 1:
                    raise ValueError(
                        f"{path}: {len(fits)} k-means keys{f' with M = {M}' if M else ''} "
                        f"({', '.join(names) or 'none'}): name one (key_name=)"
                    )
                chosen = fits[0]
            centers = f[chosen][()]
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read as HDF5 ({exc})") from None
    M_key, feats, _, _ = parse_key(chosen)
    if centers.ndim != 2 or len(centers) != M_key:
        raise ValueError(f"{path}: {chosen} has shape {centers.shape}, expected ({M_key}, width)")
    return Priors(centers, feats=feats, name=f"{path}:{chosen}")


def fit(
    windows: Iterable[npt.ArrayLike], M: int = 8, seed: int = 0, batch: int = 32, feats: Sequence[str] = FEATS
) -> np.ndarray:
    """One pass of MiniBatchKMeans.partial_fit over an iterable of (T, 96) raw windows, ``batch`` at a time."""
    from sklearn.cluster import MiniBatchKMeans

    km = MiniBatchKMeans(n_clusters=M, random_state=seed, n_init=3)
    buf: list[np.ndarray] = []
    n = 0
    for w in windows:
        buf.append(np.asarray(w, dtype=np.float64))
        if len(buf) == batch:
            km.partial_fit(features(np.stack(buf), feats))
            n += len(buf)
            buf = []
    if buf and (n == 0 or len(buf) * buf[0].shape[0] >= M):
        km.partial_fit(features(np.stack(buf), feats))
        n += len(buf)
    if n == 0:
        raise ValueError("k-means priors: no training windows")
    return km.cluster_centers_


def compute_priors(
    source: str | os.PathLike[str] | Source,
    speakers: str | Iterable[str],
    M: int = 8,
    seed: int = 0,
    split: str | Iterable[str] | None = "train",
    window: int = 64,
    hop: int = 5,
    cache_dir: str | os.PathLike[str] | None = None,
    refresh: bool = False,
    feats: Iterable[str] = FEATS,
) -> Priors:
    """Fit (or load the cached) k-means centres of ``speakers``' training windows on ``feats``. ``cache_dir``
    defaults to the corpus folder (``source`` a path, or an object with ``.path``); the file is
    ``kmeans/<speakers>.h5``, which may be a released one (``feats=OFFICIAL_FEATS`` reads its centres)."""
    import h5py

    from ..dataset import PATSDataset

    root = (
        cache_dir
        if cache_dir is not None
        else (getattr(source, "path", None) or (source if isinstance(source, (str, os.PathLike)) else None))
    )
    speakers = [speakers] if isinstance(speakers, str) else list(speakers)
    path = cache_file(root, speakers) if root is not None else None
    feats = tuple(feats)
    k = key(M, feats=feats)
    if path is not None and path.is_file() and not refresh:
        with h5py.File(path, "r") as f:
            if k in f:
                return Priors(f[k][()], feats=feats, name=f"{path}:{k}")
    ds = PATSDataset(
        source,
        speakers,
        split=split,
        modalities=(POSE_KEY,),
        window=window,
        hop=hop,
        drop_joints="mixstage",
        stats=None,
    )
    centers = fit((ds[i][POSE_KEY] for i in range(len(ds))), M=M, seed=seed, feats=feats)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic.replacing(path) as tmp:
            if path.is_file():  # the cache holds other keys too: they are kept
                shutil.copyfile(path, tmp)
            with h5py.File(tmp, "a") as f:
                if k in f:
                    del f[k]
                d = f.create_dataset(k, data=centers)
                d.attrs.update(
                    {
                        "seed": seed,
                        "n_windows": len(ds),
                        "split": str(split),
                        "hop": hop,
                        "speakers": "_".join(speakers),
                        "feats": ",".join(feats),
                    }
                )
    return Priors(centers, feats=feats, name=f"{path}:{k}" if path is not None else k)
