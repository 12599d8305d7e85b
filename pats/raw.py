"""The raw corpus: the interval table, the videos table and where each interval's files are."""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .alignment import FPS
from .names import unsafe
from .openpose import DEFAULT_PATTERN
from .rejects import Reject

TABLE_NAMES = ("intervals.csv", "cmu_intervals_df.csv")
VIDEOS_TABLE = "videos.csv"
COLUMNS = ("interval_id", "speaker", "dataset", "start_time", "end_time", "delta_time", "video_fn", "video_link")
REQUIRED = ("interval_id", "speaker", "start_time", "end_time", "video_fn")
KEYPOINTS_DIR, AUDIO_DIR, TRANSCRIPTS_DIR = "keypoints", "audio", "transcripts"
#: Extensions tried in this order when several files share a stem.
AUDIO_EXTENSIONS = (".wav", ".flac", ".mp3")
TRANSCRIPT_EXTENSIONS = (".textgrid", ".json", ".csv")

_CLOCK = re.compile(r"^(?:(\d+):)?(\d+):(\d+(?:\.\d*)?)$")


class RawCorpusError(ValueError):
    """A raw corpus that cannot be read at all (no interval table, missing columns)."""


def parse_time(value: object) -> float:
    """Seconds from a number, `HH:MM:SS.f`, or the PATS timestamp form `2019-09-26 00:00:30.866666555`.

    In the PATS form the date is a placeholder and the time of day is the offset into the video.
    """
    text = str(value).strip()
    try:
        seconds = float(text)
    except ValueError:
        m = _CLOCK.match(text.split()[-1]) if text else None
        if m is None:
            raise ValueError(f"cannot read {text!r} as a time") from None
        h, mi, s = m.groups()
        seconds = int(h or 0) * 3600 + int(mi) * 60 + float(s)
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"time {text!r} is negative or not finite")
    return seconds


def format_time(ns: int, date: str) -> str:
    """The PATS timestamp `<date> HH:MM:SS.fffffffff` of an offset of `ns` nanoseconds into the video, the
    form `parse_time` reads (`date` is a placeholder)."""
    s, frac = divmod(int(ns), 10**9)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{date} {h:02d}:{m:02d}:{sec:02d}.{frac:09d}"


def video_key(video_fn: str) -> str:
    """The folder and file stem of a video: `video_fn` up to the first '.', spaces as '_' (the PATS convention)."""
    return video_fn.split(".")[0].replace(" ", "_")


@dataclass(frozen=True)
class Source:
    """A file used by an interval: its path relative to the raw folder and the file time at the interval start.

    A per-interval file starts at the interval start (offset 0); a per-video file runs on video time.
    """

    path: str
    offset: float
    per_interval: bool


@dataclass(frozen=True)
class Task:
    """Everything needed to ingest one interval, resolved from the tables and the folder listings."""

    row: int
    interval_id: str
    speaker: str
    dataset: str
    video: str
    start: float
    end: float
    fps: float
    keypoints: str  # relative to the raw folder, like the sources: the plan digest must not depend on where RAW is
    audio: Source | None
    transcript: Source | None
    table_row: dict  # the interval table's own fields (start_time, end_time, delta_time, video_fn, video_link)

    @property
    def duration(self) -> float:
        """Length of the interval in seconds."""
        return self.end - self.start


def _listing(folder: Path, extensions: tuple[str, ...]) -> dict[str, str]:
    """Stem → file name for the files of `folder` with one of `extensions`, the earlier extension winning."""
    found: dict[str, tuple[int, str]] = {}
    if not folder.is_dir():
        return {}
    for name in sorted(os.listdir(folder)):
        stem, ext = os.path.splitext(name)
        rank = extensions.index(ext.lower()) if ext.lower() in extensions else None
        if rank is not None and (stem not in found or rank < found[stem][0]):
            found[stem] = (rank, name)
    return {stem: name for stem, (_, name) in found.items()}


class RawCorpus:
    """A raw corpus folder: `intervals.csv` (PATS columns), optional `videos.csv`, keypoints/, audio/, transcripts/."""

    def __init__(self, root: str | os.PathLike, pattern: str = DEFAULT_PATTERN, fps: float | None = None):
        self.root = Path(root)
        self.pattern = pattern
        self.default_fps = fps
        table = next((self.root / n for n in TABLE_NAMES if (self.root / n).is_file()), None)
        if table is None:
            raise RawCorpusError(f"{self.root}: no interval table (looked for {' or '.join(TABLE_NAMES)})")
        self.table_path = table
        self.table = self._read_csv(table, REQUIRED)
        videos = self.root / VIDEOS_TABLE
        self.videos = self._read_csv(videos, ("video_fn",)) if videos.is_file() else None

    @staticmethod
    def _read_csv(path: Path, required: tuple[str, ...]) -> pd.DataFrame:
        try:
            df = pd.read_csv(path, dtype=str, keep_default_na=False)
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise RawCorpusError(f"{path}: cannot be read as CSV ({exc})") from None
        missing = [c for c in required if c not in df.columns]
        if missing:
            raise RawCorpusError(f"{path}: missing column(s) {', '.join(missing)}")
        return df

    def _video_fields(self) -> dict[str, dict[str, str]]:
        if self.videos is None:
            return {}
        return {r["video_fn"]: r for r in self.videos.to_dict("records")}

    def plan(self) -> tuple[list[Task], list[Reject]]:
        """Resolve every row of the interval table to a Task, or to the rejections that stop it."""
        keypoint_dirs = set(os.listdir(self.root / KEYPOINTS_DIR)) if (self.root / KEYPOINTS_DIR).is_dir() else set()
        audio = _listing(self.root / AUDIO_DIR, AUDIO_EXTENSIONS)
        transcripts = _listing(self.root / TRANSCRIPTS_DIR, TRANSCRIPT_EXTENSIONS)
        videos = self._video_fields()
        tasks: list[Task] = []
        rejects: list[Reject] = []
        seen: dict[str, int] = {}
        for row, rec in enumerate(self.table.to_dict("records")):
            iid = rec["interval_id"].strip()

            def reject(code: str, reason: str, action: str = "row rejected", file: str = "") -> None:
                rejects.append(Reject(row, iid, "interval", file, code, reason, action))  # noqa: B023  (this row's)

            bad = next(((f, why) for f in ("interval_id", "speaker") if (why := unsafe(rec[f].strip()))), None)
            if bad:
                reject("unsafe_name", f"{bad[0]} {rec[bad[0]]!r:.100} {bad[1]}", file=self.table_path.name)
                continue
            if iid in seen:
                reject("duplicate_id", f"interval_id {iid!r} is already used by row {seen[iid]}")
                continue
            seen[iid] = row
            video_fn = rec["video_fn"].strip()
            key = video_key(video_fn)
            if why := unsafe(key):
                reject("unsafe_name", f"video_fn {video_fn!r:.100} {why}", file=self.table_path.name)
                continue
            try:
                start, end = parse_time(rec["start_time"]), parse_time(rec["end_time"])
            except ValueError as exc:
                reject("bad_row", f"start_time/end_time: {exc}")
                continue
            if end - start < 1.0 / FPS:
                reject(
                    "too_short", f"lasts {end - start:.4f} s, less than one pose frame (1/15 s)", "interval rejected"
                )
                continue
            vrec = videos.get(video_fn, {})
            fps_text = (rec.get("fps") or vrec.get("fps") or "").strip()
            try:
                fps = float(fps_text) if fps_text else self.default_fps
            except ValueError:
                fps = None
            if not fps or not np.isfinite(fps) or fps <= 0:
                reject(
                    "no_fps",
                    f"no valid frame rate for video {video_fn!r} (fps column of {VIDEOS_TABLE} "
                    f"or of the interval table, or --fps)",
                    "interval rejected",
                )
                continue
            default = f"{KEYPOINTS_DIR}/{key}"
            kp_rel = (vrec.get("keypoints") or "").strip() or default
            if not (key in keypoint_dirs if kp_rel == default else self._inside_dir(kp_rel)):
                reject("keypoints_missing", f"no keypoint folder {kp_rel}/", "interval rejected", kp_rel)
                continue
            tasks.append(
                Task(
                    row,
                    iid,
                    rec["speaker"].strip(),
                    rec.get("dataset", "").strip(),
                    key,
                    start,
                    end,
                    fps,
                    kp_rel,
                    self._source(iid, key, start, vrec.get("audio"), AUDIO_DIR, audio),
                    self._source(iid, key, start, vrec.get("transcript"), TRANSCRIPTS_DIR, transcripts),
                    {c: rec.get(c, "") for c in COLUMNS if c not in ("interval_id", "speaker", "dataset")},
                )
            )
        return tasks, rejects

    def _inside_dir(self, rel: str) -> bool:
        path = (self.root / rel).resolve()
        return path.is_dir() and path.is_relative_to(self.root.resolve())

    def _source(
        self, iid: str, key: str, start: float, explicit: str | None, folder: str, listing: dict[str, str]
    ) -> Source | None:
        """A per-interval file (time 0 = interval start) wins over a per-video one (video time)."""
        if iid in listing:
            return Source(f"{folder}/{listing[iid]}", 0.0, True)
        if explicit and explicit.strip():
            rel = explicit.strip()
            resolved = (self.root / rel).resolve()
            return Source(rel, start, False) if resolved.is_relative_to(self.root.resolve()) else None
        if key in listing:
            return Source(f"{folder}/{listing[key]}", start, False)
        return None
