"""The ground truth of a generated corpus: the oracle control and the true strokes."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .core import _KEEP, normalize_pose, sha256_file

if TYPE_CHECKING:
    import numpy.typing as npt

    from .core import _Data

# ------------------------------------------------------------------------------------- ground truth


def windows_from_intervals(data: _Data, per_interval: Mapping[str, npt.ArrayLike], split: str = "test") -> np.ndarray:
    """Cut per-interval ``pose/normalize`` arrays ``{interval_id: (n_frames, 104)}`` into the split's
    non-overlapping windows (the rows of ``window_table()``, in order), drop the masked joints and z-normalise
    with the run's statistics: (N, 64, 96) float32, aligned with ``data.windows(split)``."""
    ds = data.splits[split] if split != "train" else data.train
    table = ds.window_table()
    W = ds.window
    out = np.empty((len(table), W, len(_KEEP)), np.float32)
    for k, (iid, s0) in enumerate(zip(table["interval_id"].astype(str), table["start_frame"].astype(int))):
        x = np.asarray(per_interval[iid])[s0 : s0 + W]
        if len(x) != W:
            raise ValueError(f"interval {iid}: {len(x)} frames from frame {s0}, not a whole window of {W}")
        out[k] = x[:, _KEEP]
    return normalize_pose(data, out)


def _oracle_pose(oracle: np.ndarray, fps: float, start: float, n: int) -> np.ndarray:
    """(F, 52, 2) absolute pixels, source frame f at f / fps -> (n, 104) ``pose/normalize`` at the pose
    times ``start + k / 15`` (linear interpolation, edges held, as the ingest resamples keypoints)."""
    from .. import pose as ps
    from ..alignment import pose_times

    kp = np.concatenate([np.asarray(oracle, np.float64), np.ones(oracle.shape[:2] + (1,))], axis=-1)
    kp = ps.resample(np.arange(len(kp)) / float(fps), kp, pose_times(float(start), int(n)))
    data, _ = ps.to_pats(kp)
    return ps.normalize(data)


def read_truth(path: str | os.PathLike, data: _Data) -> dict:
    """The ground truth of a synthetic corpus (``pats synth``'s ``truth/truth.h5``) on the run's test windows:
    ``strokes`` (per test window the frames, 0-63, of its audio-caused strokes: ``strokes/time`` where
    ``strokes/audio``, at ``round((t - window start) * 15)``), ``oracle`` ((N, 64, 96) z-space windows of the
    audio-determined pose, or None for a speaker set with virtual speakers, whose transforms the oracle lacks)
    and ``note``. ValueError naming the file when it does not fit: no ``videos`` group, a test interval's video
    missing, or no ``oracle`` dataset (a corpus written by an older ``pats synth``)."""
    import h5py

    path = Path(path)
    _check_truth_file(path)
    ds = data.splits["test"]
    table = ds.window_table()
    W = ds.window
    iid = table["interval_id"].astype(str).to_numpy()
    src = np.array([i.split("|")[0] for i in iid], dtype=object)
    virtual = any(i != s for i, s in zip(iid, src))
    man = data.train.source.manifest
    man = man.set_index(man["interval_id"].astype(str))
    stroke_times, per_interval = {}, {}
    with h5py.File(path, "r") as f:
        if "videos" not in f:
            raise ValueError(f"{path}: no 'videos' group; not a truth file of pats synth")
        for sid in dict.fromkeys(src):
            if sid not in man.index:
                raise ValueError(f"{path}: test interval {sid} is not in the corpus manifest")
            row = man.loc[sid]
            video = str(row["video"])
            if video not in f["videos"]:
                raise ValueError(
                    f"{path}: no videos/{video} (test interval {sid}); is this the truth of the "
                    "corpus that was ingested?"
                )
            g = f["videos"][video]
            if "oracle" not in g:
                raise ValueError(
                    f"{path}: videos/{video} has no 'oracle' dataset (a truth file written by an "
                    "older pats synth); re-run pats synth and ingest to get the oracle"
                )
            times = np.asarray(g["strokes/time"][()], np.float64) if "strokes" in g else np.zeros(0)
            caused = (
                np.asarray(g["strokes/audio"][()], bool)
                if "strokes" in g and "audio" in g["strokes"]
                else np.ones(len(times), bool)
            )
            stroke_times[sid] = times[caused]
            if not virtual:
                n = row["pose_length"] if "pose_length" in row and row["pose_length"] > 0 else row["n_frames"]
                per_interval[sid] = _oracle_pose(g["oracle"][()], float(g.attrs["fps"]), float(row["start"]), int(n))
    strokes = []
    for k in range(len(table)):
        fr = np.round((stroke_times[src[k]] - float(table["start"].iloc[k])) * 15.0).astype(np.int64)
        strokes.append(np.unique(fr[(fr >= 0) & (fr < W)]))
    oracle = windows_from_intervals(data, per_interval) if not virtual else None
    note = None if not virtual else "no oracle: the speaker set has virtual speakers (pats.transforms)"
    return {"path": str(path), "sha256": sha256_file(path), "strokes": strokes, "oracle": oracle, "note": note}


def _check_truth_file(path: str | os.PathLike) -> None:
    """ValueError naming ``path`` unless it is an HDF5 file with pats synth's ``videos`` group."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"truth: {path} is not a file (give RAW/truth/truth.h5, written by pats synth)")
    try:
        with h5py.File(path, "r") as f:
            if "videos" not in f:
                raise ValueError(f"{path}: no 'videos' group; not a truth file of pats synth (give RAW/truth/truth.h5)")
    except OSError:
        raise ValueError(f"{path}: not an HDF5 file; give RAW/truth/truth.h5, written by pats synth") from None
