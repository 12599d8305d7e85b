"""Motion statistics of `pose/normalize`, measured alike on real PATS data and on a generated corpus.

The generator is calibrated against these (docs/synth.md, "Calibration"): per-joint spread of the arms and
hands, wrist speed and acceleration, hand-point jitter, how far a still pose is from the motion of a
64-frame window (the PCK of the window's own mean pose held still) and posture shifts between windows.
Every statistic is in shoulder-normalised pixels (neck-to-right-shoulder = 167 px) at 15 fps.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, cast

import h5py
import numpy as np

from .. import metrics as pm
from .. import skeleton as sk

if TYPE_CHECKING:
    from ..corpus import Corpus

WINDOW = 64
#: Joints whose spread the calibration holds: elbows, wrists and a few hand points of each hand.
SPREAD_JOINTS: tuple[str, ...] = (
    "RElbow",
    "RWrist",
    "LElbow",
    "LWrist",
    "RHandRoot",
    "RHandIndex4",
    "RHandThumb4",
    "LHandRoot",
    "LHandIndex4",
    "LHandThumb4",
)
_J = {name: i for i, name in enumerate(sk.JOINTS)}


def _xy(pose: np.ndarray) -> np.ndarray:
    """(T, 104) PATS layout -> (T, 52, 2), neck-relative (the neck at the origin)."""
    a = np.asarray(pose, dtype=np.float64)
    xy = np.stack([a[:, : sk.N_JOINTS], a[:, sk.N_JOINTS :]], axis=-1).copy()
    xy[:, sk.NECK] = 0.0
    return xy


def window_mean_pck(intervals: Sequence[np.ndarray], window: int = WINDOW, hop: int = 16) -> np.ndarray:
    """PCK (mean of alpha 0.1 and 0.2, ``compat="mixstage"``) of each window's own mean pose held still
    against the window, for every ``window``-frame window at ``hop`` of every interval; an interval shorter
    than a window counts as one window of its own length."""
    out = []
    for p in intervals:
        p = np.asarray(p, dtype=np.float64)
        starts = range(0, len(p) - window + 1, hop) if len(p) >= window else [0]
        for s in starts:
            w = p[s : s + window]
            out.append(pm.pck(np.broadcast_to(w.mean(0), w.shape), w, compat="mixstage")["pck"])
    return np.asarray(out)


def muvar_std(path: str | os.PathLike) -> dict[str, tuple[float, float]]:
    """Per-joint (x, y) std of ``pose/normalize`` from a real PATS muvar file, pixels."""
    with h5py.File(path, "r") as f:
        sd = np.sqrt(f["pose/normalize/var"][()].reshape(2, sk.N_JOINTS))
    return {name: (float(sd[0, j]), float(sd[1, j])) for name, j in _J.items() if j != sk.NECK}


def joint_std(intervals: Sequence[np.ndarray]) -> dict[str, tuple[float, float]]:
    """Per-joint (x, y) std over every frame of ``intervals`` (the muvar statistic), pixels."""
    xy = np.concatenate([_xy(p) for p in intervals])
    sd = xy.std(axis=0)
    return {name: (float(sd[j, 0]), float(sd[j, 1])) for name, j in _J.items() if j != sk.NECK}


def _pcts(x: np.ndarray, q: Sequence[float] = (10, 50, 90)) -> list[float]:
    x = np.asarray(x, dtype=np.float64)
    return [float(v) for v in np.percentile(x, q)] if x.size else [float("nan")] * len(q)


def motion_statistics(intervals: Sequence[np.ndarray], window: int = WINDOW) -> dict:
    """The calibration statistics of a set of ``pose/normalize`` intervals (each (T, 104), 15 fps)."""
    xys = [_xy(p) for p in intervals if len(p) >= 3]
    speed: dict[str, list[np.ndarray]] = {w: [] for w in ("RWrist", "LWrist")}
    acc: dict[str, list[np.ndarray]] = {w: [] for w in ("RWrist", "LWrist")}
    jitter: dict[str, list[np.ndarray]] = {"R": [], "L": []}
    shifts: dict[str, list[np.ndarray]] = {w: [] for w in ("RWrist", "LWrist")}
    for xy in xys:
        for w in speed:
            p = xy[:, _J[w]]
            speed[w].append(np.linalg.norm(np.diff(p, axis=0), axis=1))
            acc[w].append(np.linalg.norm(np.diff(p, 2, axis=0), axis=1))
            n = len(p) // window
            if n >= 1:
                shifts[w].append(p[: n * window].reshape(n, window, 2).mean(1))
        for side, hand, wrist in (("R", sk.RIGHT_HAND, "RWrist"), ("L", sk.LEFT_HAND, "LWrist")):
            rel = xy[:, list(hand[1:])] - xy[:, [_J[wrist]]]
            jitter[side].append(np.linalg.norm(np.diff(rel, 2, axis=0), axis=-1).ravel())
    pck = window_mean_pck(intervals, window)
    out = {
        "frames": int(sum(len(p) for p in intervals)),
        "intervals": len(intervals),
        "joint_std": joint_std(intervals),
        "wrist_speed_p10_50_90": {w: _pcts(np.concatenate(v)) for w, v in speed.items()},
        "wrist_acc_p10_50_90": {w: _pcts(np.concatenate(v)) for w, v in acc.items()},
        "hand_jitter_p50_90": {s: _pcts(np.concatenate(v), (50, 90)) for s, v in jitter.items()},
        "window_mean_pck": {
            "min": float(pck.min()),
            "median": float(np.median(pck)),
            "max": float(pck.max()),
            "windows": int(len(pck)),
        },
    }
    # posture shifts: the spread of 64-frame window means of the wrists around the speaker's overall mean
    out["posture_shift_std"] = {
        w: (float(np.concatenate(v).std(0).mean()) if v else float("nan")) for w, v in shifts.items()
    }
    return out


def corpus_intervals(
    corpus: Corpus | str | os.PathLike, speakers: Sequence[str] | None = None, split: str | None = None
) -> dict[str, list[np.ndarray]]:
    """Per speaker, the ``pose/normalize`` arrays of a corpus' complete intervals."""
    from ..corpus import Corpus

    c = corpus if isinstance(corpus, Corpus) else Corpus(corpus)
    m = c.manifest
    m = m[m["status"] == "ok"]
    if split is not None:
        m = m[m["split"] == split]
    out: dict[str, list[np.ndarray]] = {}
    for spk, rows in m.groupby("speaker", sort=True):
        if speakers is not None and spk not in speakers:
            continue
        out[str(spk)] = [np.asarray(c.read(i, "pose/normalize"), np.float64) for i in rows["interval_id"]]
    return out


def std_ratios(
    generated: Mapping[str, tuple[float, float]],
    real: Mapping[str, tuple[float, float]],
    joints: Sequence[str] = SPREAD_JOINTS,
) -> dict[str, tuple[float, float]]:
    """generated / real std per joint and axis."""
    return {j: (generated[j][0] / real[j][0], generated[j][1] / real[j][1]) for j in joints}


def _log_mel_at_pose_frames(log_mel: np.ndarray, n: int) -> np.ndarray:
    """Mean log-mel over the bands (``audio/log_mel_400``, frame i centred at (160 i + 256) / 16000 s),
    interpolated at the pose frame times k / 15."""
    lm = np.asarray(log_mel, dtype=np.float64)
    centres = (160.0 * np.arange(len(lm)) + 256.0) / 16000.0
    return np.interp(np.arange(n) / 15.0, centres, lm.mean(axis=1))


def loudness_speed_correlation(pairs: Sequence[tuple[np.ndarray, np.ndarray]], lag: int = 0) -> float:
    """Pearson correlation, pooled over intervals, of the loudness (mean log-mel over the bands at each
    pose frame) with the summed frame-to-frame speed of both wrists ``lag`` frames later; ``pairs`` holds
    (pose/normalize (T, 104), audio/log_mel_400 (F, 64)) per interval."""
    xs, ys = [], []
    for pose, log_mel in pairs:
        xy = _xy(pose)
        speed = cast(
            np.ndarray, sum(np.linalg.norm(np.diff(xy[:, _J[w]], axis=0), axis=1) for w in ("RWrist", "LWrist"))
        )  # the sum of two arrays
        loud = _log_mel_at_pose_frames(log_mel, len(pose))[1:]
        if lag:
            loud, speed = loud[:-lag], speed[lag:]
        xs.append(loud)
        ys.append(speed)
    x, y = np.concatenate(xs), np.concatenate(ys)
    return float(np.corrcoef(x, y)[0, 1])


def _fmt_pair(v: Sequence[float]) -> str:
    return f"{v[0]:.0f}, {v[1]:.0f}"


def calibration_rows(
    real: dict,
    generated: dict,
    real_oliver: Mapping[str, tuple[float, float]] | None = None,
    generated_oliver: Mapping[str, tuple[float, float]] | None = None,
) -> list[tuple[str, str, str]]:
    """Rows (statistic, real, generated) of `motion_statistics` results, as text; with the oliver spreads,
    one row per `SPREAD_JOINTS` joint of real muvar/oliver.h5 against the generated oliver."""
    rows = []
    wm_r, wm_g = real["window_mean_pck"], generated["window_mean_pck"]
    rows.append(
        (
            "PCK of a 64-frame window's own mean pose held still: min / median / max",
            f"{wm_r['min']:.2f} / {wm_r['median']:.2f} / {wm_r['max']:.2f}",
            f"{wm_g['min']:.2f} / {wm_g['median']:.2f} / {wm_g['max']:.2f}",
        )
    )
    for key, label in (
        ("wrist_speed_p10_50_90", "speed, px/frame, p10 / p50 / p90"),
        ("wrist_acc_p10_50_90", "acceleration, px/frame², p10 / p50 / p90"),
    ):
        for w in ("RWrist", "LWrist"):
            rows.append(
                (
                    f"{w} {label}",
                    " / ".join(f"{x:.1f}" for x in real[key][w]),
                    " / ".join(f"{x:.1f}" for x in generated[key][w]),
                )
            )
    for side in ("R", "L"):
        rows.append(
            (
                f"{side} hand points about the wrist, |2nd difference| px, p50 / p90",
                " / ".join(f"{x:.1f}" for x in real["hand_jitter_p50_90"][side]),
                " / ".join(f"{x:.1f}" for x in generated["hand_jitter_p50_90"][side]),
            )
        )
    for j in SPREAD_JOINTS:
        rows.append(
            (
                f"{j} std x, y px (the interval / the corpus)",
                _fmt_pair(real["joint_std"][j]),
                _fmt_pair(generated["joint_std"][j]),
            )
        )
    if real_oliver is not None and generated_oliver is not None:
        for j in SPREAD_JOINTS:
            r, g = real_oliver[j], generated_oliver[j]
            rows.append(
                (
                    f"oliver {j} std x, y px (muvar / generated oliver; ratio)",
                    _fmt_pair(r),
                    f"{_fmt_pair(g)} ({g[0] / r[0]:.2f}, {g[1] / r[1]:.2f})",
                )
            )
    rows.append(
        (
            "posture shifts: std of 64-frame window means, wrists, px",
            "n/a (one 109-frame interval)"
            if not np.isfinite(real["posture_shift_std"]["RWrist"]) or real["posture_shift_std"]["RWrist"] == 0
            else " / ".join(f"{v:.0f}" for v in real["posture_shift_std"].values()),
            " / ".join(f"{v:.0f}" for v in generated["posture_shift_std"].values()),
        )
    )
    return rows
