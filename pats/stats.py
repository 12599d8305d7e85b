"""Normalisation statistics of a speaker set: per-feature mean and variance, cached with the corpus."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np

from . import atomic, shards
from .selection import DEFAULT_MODALITIES, FPS, FRAME_KEYS, INT_KEYS, Selection, Source, _group, _splits, open_source


class _Moments:
    """Streaming mean and variance (Chan et al.'s merge of Welford accumulators), float64."""

    def __init__(self, features: int):
        self.n, self.mean, self.m2 = 0, np.zeros(features), np.zeros(features)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64).reshape(len(x), -1)
        nb = len(x)
        if nb == 0:
            return
        mb = x.mean(axis=0)
        m2b = ((x - mb) ** 2).sum(axis=0)
        n = self.n + nb
        delta = mb - self.mean
        self.mean = self.mean + delta * (nb / n)
        self.m2 = self.m2 + m2b + delta**2 * (self.n * nb / n)
        self.n = n

    @property
    def var(self) -> np.ndarray:
        return self.m2 / self.n if self.n else np.full_like(self.m2, np.nan)


def stats_frames(sel: Selection, u: int, key: str, window: int) -> tuple[int, int]:
    """Rows [0, stop) of `key` of unit u that its non-overlapping windows cover: pose frames
    [0, (T // window) * window), audio frames whose centres lie in that span."""
    T = int(sel.n_frames[u])
    span = (T // window) * window if T >= window else 0
    if key in FRAME_KEYS:
        return 0, min(span, int(sel.length[key][u]))
    return 0, min(sel.first_at(u, key, span / FPS), int(sel.length[key][u]))


def _compute(sel: Selection, window: int) -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    keys = [k for k in sel.keys if k not in INT_KEYS]
    acc: dict[str, _Moments | None] = {k: None for k in keys}
    for u in range(len(sel)):
        for key in keys:
            a, b = stats_frames(sel, u, key, window)
            if b <= a:
                continue
            x = sel.rows(u, key, a, b)
            x = x.reshape(len(x), -1)
            m = acc[key]
            if m is None:
                m = acc[key] = _Moments(x.shape[1])
            m.add(x)
    out = {}
    for key, m in acc.items():
        if m is None:
            continue
        out[key] = (m.mean.astype(np.float32).reshape(1, 1, -1), m.var.astype(np.float32).reshape(1, 1, -1), m.n)
    return out


def _stats_digest(source: Source, sel: Selection, split: str | Iterable[str] | None, window: int) -> str:
    m = source.manifest
    cols = ["interval_id", "speaker", "split", "status", "n_frames"]
    cols += [c for c in dict.fromkeys(f"{_group(k)}_length" for k in sel.keys) if c in m]
    table = m[[c for c in cols if c in m]].astype(str)
    manifest_digest = hashlib.sha256(table.to_csv(index=False).encode()).hexdigest()
    splits = _splits(split)
    request = {
        "version": 1,
        "speakers": sorted(sel.speakers),
        "modalities": sorted(sel.keys),
        "split": sorted(splits) if splits is not None else None,
        "window": int(window),
        "manifest": manifest_digest,
    }
    return hashlib.sha256(json.dumps(request, sort_keys=True).encode()).hexdigest()[:24]


def _cache_dir(source: Source, cache_dir: str | os.PathLike | None) -> Path | None:
    if cache_dir is not None:
        return Path(cache_dir)
    path = getattr(source, "path", None)
    if path is not None and (Path(path) / shards.CORPUS_JSON).is_file():
        return Path(path) / "stats"
    return None


def stats_path(
    source: str | os.PathLike | Source,
    speakers: str | Iterable[str] = "all",
    modalities: str | Iterable[str] = DEFAULT_MODALITIES,
    split: str | Iterable[str] | None = "train",
    window: int = 64,
    cache_dir: str | os.PathLike | None = None,
) -> Path | None:
    """Where compute_stats caches these statistics (None: not cached)."""
    source = open_source(source, speakers, modalities)
    folder = _cache_dir(source, cache_dir)
    if folder is None:
        return None
    sel = Selection(source, speakers, split, modalities)
    return folder / f"{_stats_digest(source, sel, split, window)}.h5"


def read_stats(path: str | os.PathLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A statistics file (ours or a Mix-StAGE muvar file): key -> (mean, var), as float32 (1, 1, F)."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    with h5py.File(path, "r") as f:

        def visit(name: str, obj: h5py.Group | h5py.Dataset) -> None:
            if isinstance(obj, h5py.Group) and "mean" in obj and "var" in obj:
                out[name] = (obj["mean"][()].astype(np.float32), obj["var"][()].astype(np.float32))

        f.visititems(visit)
    return out


def compute_stats(
    source: str | os.PathLike | Source,
    speakers: str | Iterable[str] = "all",
    modalities: str | Iterable[str] = DEFAULT_MODALITIES,
    split: str | Iterable[str] | None = "train",
    window: int = 64,
    cache_dir: str | os.PathLike | None = None,
    recompute: bool = False,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-feature mean and (population) variance of each float modality, key -> (mean, var), float32 arrays
    of shape (1, 1, F) over the full F features (the layout of Mix-StAGE's muvar files).

    Frames: the rows of the intervals of `speakers` in `split` covered by their non-overlapping windows of
    `window` pose frames (each frame once; audio frames whose centres lie in the windows' span), with each
    virtual speaker's transform applied; accumulated in one streaming pass (Welford / Chan merge, float64).
    Mix-StAGE instead averaged over its hop-5 training windows, which counts a frame once per window holding
    it: the same frames, weighted slightly differently near interval edges.

    Cached in `<corpus>/stats/<hash>.h5` (datasets `<key>/mean`, `<key>/var`) for a pats corpus, or under
    `cache_dir` when given (the only way to cache for a release); the hash covers the speakers,
    modalities, split, window and the manifest's ids, speakers, split column, status and lengths, so a
    re-split or a re-ingest gives a new file. `recompute=True` ignores an existing file.
    """
    source = open_source(source, speakers, modalities)
    sel = Selection(source, speakers, split, modalities)
    folder = _cache_dir(source, cache_dir)
    path = None if folder is None else folder / f"{_stats_digest(source, sel, split, window)}.h5"
    if path is not None and path.is_file() and not recompute:
        cached = read_stats(path)
        if set(cached) >= {k for k in sel.keys if k not in INT_KEYS}:
            return cached
    result = _compute(sel, window)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic.replacing(path, unique=True) as tmp, h5py.File(tmp, "w") as f:
            f.attrs["request"] = json.dumps(
                {"speakers": sel.speakers, "modalities": list(sel.keys), "split": _splits(split), "window": int(window)}
            )
            for key, (mean, var, n) in result.items():
                f.create_dataset(f"{key}/mean", data=mean)
                f.create_dataset(f"{key}/var", data=var)
                f[key].attrs["frames"] = int(n)
    return {key: (mean, var) for key, (mean, var, _) in result.items()}
