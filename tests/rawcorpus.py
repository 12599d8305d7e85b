"""A small hand-made raw corpus for ingest tests: one moving person, noise-burst audio, CSV words."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import soundfile as sf

HEADER = "interval_id,speaker,dataset,start_time,end_time,delta_time,video_fn,video_link\n"


def person(t: float, x0: float = 640.0) -> list[float]:
    """A BODY_25 person (75 numbers) whose right wrist moves with time; legs undetected."""
    body = np.zeros((25, 3))
    body[1] = [x0, 300, 0.9]  # neck
    body[2] = [x0 - 150, 310, 0.9]  # right shoulder
    body[3] = [x0 - 180, 420, 0.8]
    body[4] = [x0 - 170 + 40 * np.sin(2 * np.pi * t), 500, 0.7]  # right wrist
    body[5] = [x0 + 150, 310, 0.9]
    body[6] = [x0 + 180, 420, 0.8]
    body[7] = [x0 + 170, 500, 0.7]
    body[0] = [x0, 180, 0.95]
    body[15], body[16] = [x0 - 20, 160, 0.9], [x0 + 20, 160, 0.9]
    return np.round(body, 3).ravel().tolist()


def frame_json(people: list[list[float]]) -> bytes:
    """An OpenPose 1.3 frame file with these people (bodies only, hands empty)."""
    return json.dumps(
        {
            "version": 1.3,
            "people": [
                {
                    "person_id": [-1],
                    "pose_keypoints_2d": p,
                    "face_keypoints_2d": [],
                    "hand_left_keypoints_2d": [],
                    "hand_right_keypoints_2d": [],
                }
                for p in people
            ],
        }
    ).encode()


def video(
    raw: Path, name: str, seconds: float, fps: float = 30.0, sr: int = 16000, nobody: bool = False, words: bool = True
) -> None:
    """Frames, audio and a CSV transcript for one video."""
    folder = raw / "keypoints" / name
    folder.mkdir(parents=True)
    for n in range(int(seconds * fps)):
        (folder / f"{name}_{n:012d}_keypoints.json").write_bytes(frame_json([] if nobody else [person(n / fps)]))
    (raw / "audio").mkdir(exist_ok=True)
    t = np.arange(int(seconds * sr)) / sr
    rng = np.random.default_rng(len(name))
    y = (rng.standard_normal(len(t)) * 0.1 * (np.sin(2 * np.pi * 0.5 * t) > 0)).astype(np.float32)
    sf.write(raw / "audio" / f"{name}.wav", y, sr)
    if words:
        (raw / "transcripts").mkdir(exist_ok=True)
        rows = [f"w{i},{i * 0.5:.3f},{i * 0.5 + 0.4:.3f}" for i in range(int(seconds * 2))]
        (raw / "transcripts" / f"{name}.csv").write_text("Word,Start,End\n" + "\n".join(rows) + "\n")


def table(raw: Path, rows: list[tuple], fps: dict[str, float]) -> None:
    """intervals.csv from (id, speaker, dataset, start, end, video) rows, and videos.csv."""
    lines = [f"{i},{s},{d},{a},{b},{float(b) - float(a) if _num(a, b) else ''},{v}.mp4,x" for i, s, d, a, b, v in rows]
    (raw / "intervals.csv").write_text(HEADER + "\n".join(lines) + "\n")
    (raw / "videos.csv").write_text("video_fn,fps\n" + "".join(f"{v}.mp4,{f}\n" for v, f in fps.items()))


def _num(*xs) -> bool:
    try:
        [float(x) for x in xs]
        return True
    except ValueError:
        return False
