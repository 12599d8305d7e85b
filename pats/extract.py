"""Per-interval extraction: one interval's raw files (OpenPose JSON, audio, words) into aligned arrays."""

from __future__ import annotations

import os
import zlib
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import alignment, audio, openpose, pose, transcripts
from . import skeleton as sk
from .raw import Task
from .rejects import Reject

#: Word times of a per-interval transcript may overrun the interval by this much before it is rejected.
WORD_TOLERANCE = 0.1


@dataclass(frozen=True)
class Settings:
    """What changes the arrays of an interval, beyond its files."""

    pattern: str = openpose.DEFAULT_PATTERN
    min_detected: float = 0.5
    resample: str = "soxr_hq"

    def as_dict(self) -> dict:
        """The settings as plain JSON values."""
        return asdict(self)


@dataclass
class Extracted:
    """One interval's record (manifest fields, sources, rejections) and arrays keyed by shard key."""

    record: dict
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    rejects: list[Reject] = field(default_factory=list)


@lru_cache(maxsize=64)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    crc = 0
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            crc = zlib.crc32(block, crc)
    return f"{crc:08x}"


@lru_cache(maxsize=8)
def _transcript(path: str, size: int, mtime_ns: int) -> transcripts.Transcript:
    return transcripts.read_transcript(path)


def read_transcript(path: str | os.PathLike) -> transcripts.Transcript:
    """A transcript's words and warnings, parsed once per process for an unchanged file (a per-video one
    serves many intervals)."""
    try:
        st = os.stat(path)
    except OSError:
        return transcripts.read_transcript(path)  # raises the reader's own message
    return _transcript(str(path), st.st_size, st.st_mtime_ns)


def read_words(path: str | os.PathLike) -> transcripts.Words:
    """A transcript's words, parsed once per process for an unchanged file."""
    return read_transcript(path).words


def file_digest(path: str | os.PathLike) -> str:
    """CRC-32 of a file's bytes (hex), computed once per process for an unchanged file."""
    st = os.stat(path)
    return _file_digest(str(path), st.st_size, st.st_mtime_ns)


class _Rejector:
    def __init__(self, task: Task, out: list[Reject]):
        self.task, self.out = task, out

    def __call__(self, modality: str, file: str, code: str, reason: str, action: str) -> None:
        self.out.append(Reject(self.task.row, self.task.interval_id, modality, file, code, reason, action))


def _pose(task: Task, raw: Path, settings: Settings, reject: _Rejector, sources: list) -> dict | None:
    folder = task.keypoints
    try:
        index = openpose.index_frames(raw / task.keypoints, settings.pattern)
    except openpose.OpenPoseError as exc:
        reject("pose", folder, "keypoints_missing", str(exc), "interval rejected")
        return None
    lo, hi = alignment.source_frame_range(task.start, task.end, task.fps)
    positions = index.between(lo, hi)
    core_lo, core_hi = alignment.source_frames_inside(task.start, task.end, task.fps)
    numbers = index.numbers[positions.start : positions.stop]
    expected = core_hi - core_lo
    if not ((numbers >= core_lo) & (numbers < core_hi)).any():
        reject(
            "pose",
            folder,
            "keypoints_missing",
            f"no frame files for source frames {core_lo}-{core_hi - 1} ({task.start:.3f}-{task.end:.3f} s "
            f"at {task.fps:g} fps) matching {settings.pattern!r}",
            "interval rejected",
        )
        return None
    # The time axis holds every source frame number of the range, not only those with a file: a frame number
    # without one is a frame with nobody (DATASET.md 1.3), filled and resampled like a `"people": []` frame.
    # The range stops at the video's last frame file, past which there are no frames (the video has ended).
    frames = np.arange(lo, min(hi, int(index.numbers[-1])) + 1, dtype=np.int64)
    nobody = np.zeros((0, sk.N_JOINTS, 3), np.float32)
    people = [nobody] * len(frames)
    names = index.names[positions.start : positions.stop]
    paths = index.paths(positions)
    with openpose.read_ahead(paths):
        parsed, blobs = openpose.read_frames(paths)
    # CRC-32 over every read frame file's name and bytes: cheap next to parsing, enough to see a change
    checked: list[bytes] = []
    for slot, name, path, kp, blob in zip((numbers - lo).tolist(), names, paths, parsed, blobs):
        if isinstance(kp, openpose.OpenPoseError):
            reject("pose", os.path.relpath(path, raw), "json_invalid", str(kp).split(": ", 1)[-1], "frame dropped")
            kp = nobody
        else:
            checked += (name.encode(), blob)
        people[slot] = kp
    crc = zlib.crc32(b"".join(checked))
    sources.append(
        {"role": "keypoints", "path": folder, "frames": [int(numbers[0]), int(numbers[-1])], "crc32": f"{crc:08x}"}
    )
    tracked = openpose.track_speaker(people)
    core = (frames >= core_lo) & (frames < core_hi)
    seen = int((tracked[core, :, 2].max(axis=1) > 0).sum())
    if seen < settings.min_detected * expected or seen == 0:
        reason = (
            f"nobody is detected in any of the {expected} frames"
            if seen == 0
            else f"a person is detected in only {seen} of {expected} frames, fewer than {settings.min_detected:.0%}"
        )
        reject("pose", folder, "no_person", reason, "interval rejected")
        return None
    for j, name in ((sk.NECK, "neck"), (sk.RSHOULDER, "right shoulder")):
        if not (tracked[:, j, 2] > 0).any():
            reject(
                "pose",
                folder,
                "pose_unusable",
                f"the {name} is never detected, so the pose cannot be normalised",
                "interval rejected",
            )
            return None
    times = frames / task.fps
    filled = pose.fill_missing(times, tracked)
    n = alignment.n_pose_frames(task.duration)
    kp = pose.resample(times, filled, alignment.pose_times(task.start, n))
    data, conf = pose.to_pats(kp)
    return {"pose/data": data, "pose/normalize": pose.normalize(data), "pose/confidence": conf}


def _audio(
    task: Task, raw: Path, settings: Settings, n: int, reject: _Rejector, sources: list, record: dict
) -> dict | None:
    if task.audio is None:
        reject(
            "audio",
            "",
            "audio_missing",
            f"no audio file audio/{task.interval_id}.* or audio/{task.video}.*",
            "modality missing",
        )
        return None
    path = raw / task.audio.path
    try:
        y, sr = audio.read_segment(path, task.audio.offset, task.duration)
        sources.append(
            {"role": "audio", "path": task.audio.path, "offset": task.audio.offset, "crc32": file_digest(path)}
        )
        out = audio.features(y, sr, n, alignment.FPS, settings.resample)
    except (audio.AudioError, OSError) as exc:
        reject(
            "audio", task.audio.path, "audio_undecodable", str(exc).replace(str(path) + ": ", ""), "modality missing"
        )
        return None
    record["audio_sr"] = sr
    return out


def _text(task: Task, raw: Path, n: int, reject: _Rejector, sources: list) -> dict | None:
    if task.transcript is None:
        words = transcripts.Words.empty()
    else:
        path = raw / task.transcript.path
        try:
            transcript = read_transcript(path)
            sources.append(
                {
                    "role": "transcript",
                    "path": task.transcript.path,
                    "offset": task.transcript.offset,
                    "crc32": file_digest(path),
                }
            )
        except (transcripts.TranscriptError, OSError) as exc:
            code = exc.code if isinstance(exc, transcripts.TranscriptError) else transcripts.UNREADABLE
            reject("text", task.transcript.path, code, str(exc).replace(str(path) + ": ", ""), "modality missing")
            return None
        words = transcript.words
        for warning in transcript.warnings:  # read on a guess: recorded, nothing dropped
            reject("text", task.transcript.path, warning.code, warning.message.replace(str(path) + ": ", ""), "warning")
        if task.transcript.per_interval:
            bad = (words.start < -WORD_TOLERANCE) | (words.end > task.duration + WORD_TOLERANCE)
            if bad.any():
                i = int(np.argmax(bad))
                reject(
                    "text",
                    task.transcript.path,
                    "words_out_of_range",
                    f"{int(bad.sum())} word(s) lie outside the interval's 0-{task.duration:.3f} s, e.g. "
                    f"{str(words.word[i])!r} at {words.start[i]:.3f}-{words.end[i]:.3f} s",
                    "modality missing",
                )
                return None
        else:
            words = words.select_by_end(task.start, task.end).shifted(-task.start)
    start_frame, end_frame = alignment.word_frames(words.start, n)
    return {
        "text/words/word": words.word.astype(object),
        "text/words/start": words.start.astype(np.float64),
        "text/words/end": words.end.astype(np.float64),
        "text/words/start_frame": start_frame,
        "text/words/end_frame": end_frame,
    }


def _frames_collide(task: Task, raw: Path, settings: Settings, reject: _Rejector) -> bool:
    """Whether two frame files of the video give one frame number (recorded): its intervals are rejected."""
    try:
        openpose.index_frames(raw / task.keypoints, settings.pattern)  # cached: _pose gets the same index
    except openpose.FrameCollisionError as exc:
        reject(
            "pose",
            task.keypoints,
            exc.code,
            str(exc).replace(str(raw / task.keypoints) + ": ", ""),
            "interval rejected",
        )
        return True
    except openpose.OpenPoseError:
        pass  # reported by _pose
    return False


def prepare() -> None:
    """Load in this process what extraction otherwise loads on first use: the compiled readers (built on a new
    installation, about 15 s, then read from numba's cache) and librosa's lazily imported parts. Worker
    processes forked afterwards inherit them, instead of each loading them (about 2 s) on its first interval."""
    openpose.parse_frames([b'{"people":[]}'], ["prepare"])
    pose.fill_missing(np.arange(2.0), np.ones((2, sk.N_JOINTS, 3), np.float32))
    audio.features(np.zeros(audio.SR_400 // 10, np.float32), audio.SR_400, 1)


def extract(task: Task, raw: Path, settings: Settings) -> Extracted:
    """Compute every modality of one interval; a bad modality is recorded and left out, never raised.

    `text/tokens` needs the corpus vocabulary and is added by ingest from the word arrays.
    """
    rejects: list[Reject] = []
    reject = _Rejector(task, rejects)
    sources: list[dict] = []
    n = alignment.n_pose_frames(task.duration)
    record = {
        "row": task.row,
        "interval_id": task.interval_id,
        "speaker": task.speaker,
        "video": task.video,
        "dataset": task.dataset,
        "split": task.dataset,
        "start": task.start,
        "end": task.end,
        "duration": task.duration,
        "fps_source": task.fps,
        "n_frames": n,
        "audio_sr": 0,
        "sources": sources,
        "table_row": task.table_row,
    }
    arrays: dict[str, np.ndarray] = {}
    pose_arrays = None if _frames_collide(task, raw, settings, reject) else _pose(task, raw, settings, reject, sources)
    if pose_arrays is None:
        record.update(status="rejected", missing="pose;audio;text", n_frames=0)
    else:
        arrays.update(pose_arrays)
        missing = []
        for modality, part in (
            ("audio", _audio(task, raw, settings, n, reject, sources, record)),
            ("text", _text(task, raw, n, reject, sources)),
        ):
            if part is None:
                missing.append(modality)
            else:
                arrays.update(part)
        record.update(status="partial" if missing else "ok", missing=";".join(missing))
    record["rejects"] = [asdict(r) for r in rejects]
    return Extracted(record, arrays, rejects)
