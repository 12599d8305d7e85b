"""Statistics that ground the synthetic corpus in real PATS data: body size, arm and hand ranges, confidences."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import h5py
import numpy as np

from .. import skeleton as sk

_PCTS = (5, 50, 95)
_REPORTED_JOINTS = ("RElbow", "RWrist", "LElbow", "LWrist", "Nose")


def pose_statistics(xy: np.ndarray, conf: np.ndarray) -> dict:
    """Statistics of PATS poses: xy (T, 52, 2) absolute pixels, conf (T, 52); zero confidence = undetected."""
    rel = xy - xy[:, :1]
    seen = conf > 0
    both = seen[:, sk.NECK] & seen[:, sk.RSHOULDER]
    shoulder = np.linalg.norm(rel[:, sk.RSHOULDER], axis=1)
    sh = shoulder[both]
    out: dict = {"frames": int(len(xy))}
    out["shoulder_px"] = _summary(sh)
    out["neck_xy_px"] = (
        [float(np.mean(xy[seen[:, 0], 0, 0])), float(np.mean(xy[seen[:, 0], 0, 1]))]
        if seen[:, 0].any()
        else [np.nan, np.nan]
    )
    # positions relative to the neck in shoulder lengths (PATS pose/normalize divided by 167)
    scale = np.where(both, shoulder, np.nan)[:, None]
    joints = {name: i for i, name in enumerate(sk.JOINTS)}
    rel_s = rel / np.where(scale > 0, scale, np.nan)[..., None]
    positions = {}
    for name in _REPORTED_JOINTS:
        j = joints[name]
        ok = both & seen[:, j]
        positions[name] = {"x": _summary(rel_s[ok, j, 0]), "y": _summary(rel_s[ok, j, 1])}
    out["position_in_shoulders"] = positions
    hands = {}
    for side, hand in (("left", sk.LEFT_HAND), ("right", sk.RIGHT_HAND)):
        idx = list(hand)
        c = conf[:, idx]
        full = (c > 0).all(axis=1) & both
        pts = rel_s[full][:, idx]
        if len(pts):
            ext = np.ptp(pts, axis=1)
            wrist = sk.LWRIST if side == "left" else sk.RWRIST
            spread = np.std(pts - rel_s[full][:, [wrist]], axis=(0, 1))
            hands[side] = {
                "extent_x": float(np.mean(ext[:, 0])),
                "extent_y": float(np.mean(ext[:, 1])),
                "spread_about_wrist": [float(spread[0]), float(spread[1])],
            }
        else:
            hands[side] = {"extent_x": np.nan, "extent_y": np.nan, "spread_about_wrist": [np.nan, np.nan]}
    out["hands_in_shoulders"] = hands
    body_c = conf[:, list(sk.BODY)]
    hand_l, hand_r = conf[:, list(sk.LEFT_HAND)], conf[:, list(sk.RIGHT_HAND)]
    out["confidence"] = {
        "body": _summary(body_c[body_c > 0]),
        "left_hand": _summary(hand_l[hand_l > 0]),
        "right_hand": _summary(hand_r[hand_r > 0]),
        "body_zero_fraction": float(np.mean(body_c == 0)),
        "hand_zero_fraction": float(np.mean(np.concatenate([hand_l, hand_r], axis=1) == 0)),
        "frames_left_hand_missing": float(np.mean((hand_l == 0).all(axis=1))),
        "frames_right_hand_missing": float(np.mean((hand_r == 0).all(axis=1))),
    }
    return out


def _summary(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": np.nan, "std": np.nan, "p5": np.nan, "p50": np.nan, "p95": np.nan}
    p = np.percentile(x, _PCTS)
    return {"mean": float(x.mean()), "std": float(x.std()), "p5": float(p[0]), "p50": float(p[1]), "p95": float(p[2])}


def real_pose(real_h5: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """PATS processed interval -> (xy (T, 52, 2) absolute pixels, conf (T, 52))."""
    with h5py.File(real_h5, "r") as f:
        data = f["pose/data"][()]
        conf = f["pose/confidence"][()][:, : sk.N_JOINTS]
    t = data.shape[0]
    xy = np.stack([data[:, : sk.N_JOINTS], data[:, sk.N_JOINTS :]], axis=-1).reshape(t, sk.N_JOINTS, 2).copy()
    xy[:, 1:] += xy[:, :1]  # joints are stored relative to the absolute neck
    return xy, conf


def _pick_person(people: list) -> dict | None:
    """The speaker among the detected people: highest mean confidence over the upper body."""
    best, best_c = None, -1.0
    body_idx = [sk.OPENPOSE_BODY["BODY_25"][j] for j in sk.UPPER_BODY]
    for p in people:
        a = p.get("pose_keypoints_2d") or []
        if len(a) < 75:
            continue
        c = float(np.mean([a[3 * i + 2] for i in body_idx]))
        if c > best_c:
            best, best_c = p, c
    return best


def _person_to_pats(p: dict) -> np.ndarray:
    """(52, 3) x, y, confidence of one OpenPose BODY_25 person in PATS joint order."""
    out = np.zeros((sk.N_JOINTS, 3))
    body = np.asarray(p["pose_keypoints_2d"], dtype=np.float64).reshape(-1, 3)
    out[list(sk.BODY)] = body[list(sk.OPENPOSE_BODY["BODY_25"])]
    for key, idx in (("hand_left_keypoints_2d", sk.LEFT_HAND), ("hand_right_keypoints_2d", sk.RIGHT_HAND)):
        h = np.asarray(p.get(key) or [], dtype=np.float64)
        if h.size == 63:
            out[list(idx)] = h.reshape(21, 3)
    return out


def corpus_pose(corpus_dir: str | os.PathLike, max_frames: int = 4000) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per speaker, the observed PATS poses in the corpus' intervals (faults excluded), read from the JSON."""
    root = Path(corpus_dir)
    fps = {}
    with open(root / "videos.csv", newline="") as f:
        for r in csv.DictReader(f):
            fps[r["video_fn"]] = float(r["fps"])
    bad_rows = set()
    if (root / "faults.csv").exists():
        with open(root / "faults.csv", newline="") as f:
            bad_rows = {int(r["row"]) for r in csv.DictReader(f)}
    with open(root / "intervals.csv", newline="") as f:
        rows = [r for i, r in enumerate(csv.DictReader(f)) if i not in bad_rows]
    frames: dict[str, list[tuple[str, int]]] = {}
    for r in rows:
        video = r["video_fn"].split(".")[0].replace(" ", "_")
        rate = fps[r["video_fn"]]
        a = int(round(_seconds(r["start_time"]) * rate))
        b = int(round(_seconds(r["end_time"]) * rate))
        frames.setdefault(r["speaker"], []).extend((video, k) for k in range(a, b + 1))
    out = {}
    for spk, items in frames.items():
        stride = max(1, len(items) // max_frames)
        poses = []
        for video, k in items[::stride]:
            path = root / "keypoints" / video / f"{video}_{k:012d}_keypoints.json"
            try:
                people = json.loads(path.read_text())["people"]
            except (OSError, ValueError, KeyError):
                continue
            p = _pick_person(people)
            if p is not None:
                poses.append(_person_to_pats(p))
        arr = np.array(poses).reshape(-1, sk.N_JOINTS, 3)
        out[spk] = (arr[..., :2], arr[..., 2])
    return out


def _seconds(ts: str) -> float:
    h, m, s = ts.split()[-1].split(":")
    return int(h) * 3600 + int(m) * 60 + float(s)


def muvar_statistics(muvar_h5: str | os.PathLike) -> dict:
    """Per-joint mean and sd of a PATS `muvar` file's `pose/normalize`, in shoulder lengths (divided by 167)."""
    with h5py.File(muvar_h5, "r") as f:
        mean = f["pose/normalize/mean"][()].reshape(-1)
        sd = np.sqrt(f["pose/normalize/var"][()].reshape(-1))
    joints = {name: i for i, name in enumerate(sk.JOINTS)}
    return {
        name: {
            "mean": [float(mean[joints[name]] / 167), float(mean[sk.N_JOINTS + joints[name]] / 167)],
            "std": [float(sd[joints[name]] / 167), float(sd[sk.N_JOINTS + joints[name]] / 167)],
        }
        for name in _REPORTED_JOINTS
    }


def _mean_sd_in_shoulders(xy: np.ndarray, conf: np.ndarray) -> dict:
    rel = xy - xy[:, :1]
    ok = (conf[:, sk.NECK] > 0) & (conf[:, sk.RSHOULDER] > 0)
    scale = np.linalg.norm(rel[:, sk.RSHOULDER], axis=1)
    joints = {name: i for i, name in enumerate(sk.JOINTS)}
    out = {}
    for name in _REPORTED_JOINTS:
        j = joints[name]
        sel = ok & (conf[:, j] > 0)
        v = rel[sel, j] / scale[sel, None]
        out[name] = (
            {"mean": v.mean(axis=0).tolist(), "std": v.std(axis=0).tolist()}
            if len(v)
            else {"mean": [np.nan] * 2, "std": [np.nan] * 2}
        )
    return out


def compare_with_real(
    corpus_dir: str | os.PathLike, real_h5: str | os.PathLike, muvar: dict[str, str | os.PathLike] | None = None
) -> dict:
    """Statistics of a synthetic corpus (its JSON keypoints, all speakers and each) and of a real PATS interval.

    `muvar` optionally maps a speaker of the corpus to a real PATS muvar file (e.g. {"oliver": ".../oliver.h5"})
    to compare that speaker's mean and spread of arm positions with the real speaker's.
    """
    real_xy, real_c = real_pose(real_h5)
    per = corpus_pose(corpus_dir)
    all_xy = np.concatenate([v[0] for v in per.values()]) if per else np.zeros((0, sk.N_JOINTS, 2))
    all_c = np.concatenate([v[1] for v in per.values()]) if per else np.zeros((0, sk.N_JOINTS))
    result = {
        "real": pose_statistics(real_xy, real_c),
        "synthetic": pose_statistics(all_xy, all_c),
        "synthetic_per_speaker": {k: pose_statistics(*v) for k, v in per.items()},
        "real_file": str(real_h5),
    }
    result["table"] = comparison_table(result)
    if muvar:
        result["muvar"] = {
            spk: {"real": muvar_statistics(path), "synthetic": _mean_sd_in_shoulders(*per[spk]) if spk in per else None}
            for spk, path in muvar.items()
        }
    return result


def comparison_table(result: dict) -> list[tuple[str, float, float]]:
    """Rows (statistic, real, synthetic) of the headline numbers."""
    r, s = result["real"], result["synthetic"]
    rows = [
        ("shoulder length px, mean", r["shoulder_px"]["mean"], s["shoulder_px"]["mean"]),
        ("shoulder length px, p5", r["shoulder_px"]["p5"], s["shoulder_px"]["p5"]),
        ("shoulder length px, p95", r["shoulder_px"]["p95"], s["shoulder_px"]["p95"]),
    ]
    for j in _REPORTED_JOINTS:
        for ax in ("x", "y"):
            a, b = r["position_in_shoulders"][j][ax], s["position_in_shoulders"][j][ax]
            rows.append((f"{j} {ax} / shoulder, p50", a["p50"], b["p50"]))
            rows.append((f"{j} {ax} / shoulder, std", a["std"], b["std"]))
    for side in ("left", "right"):
        rows.append(
            (
                f"{side} hand extent x / shoulder",
                r["hands_in_shoulders"][side]["extent_x"],
                s["hands_in_shoulders"][side]["extent_x"],
            )
        )
        rows.append(
            (
                f"{side} hand extent y / shoulder",
                r["hands_in_shoulders"][side]["extent_y"],
                s["hands_in_shoulders"][side]["extent_y"],
            )
        )
    for key in ("body", "left_hand", "right_hand"):
        for stat in ("mean", "p5", "p50", "p95"):
            rows.append((f"confidence {key}, {stat}", r["confidence"][key][stat], s["confidence"][key][stat]))
    rows.append(
        ("hand points with confidence 0", r["confidence"]["hand_zero_fraction"], s["confidence"]["hand_zero_fraction"])
    )
    return rows


def format_table(rows: list[tuple[str, float, float]]) -> str:
    """Markdown table of `comparison_table` rows."""
    lines = ["| statistic | real PATS | synthetic |", "|---|---|---|"]
    lines += [f"| {name} | {a:.3g} | {b:.3g} |" for name, a, b in rows]
    return "\n".join(lines)
