"""Deliberately broken inputs, each in an extra small video so that nothing else in the corpus is harmed."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .styles import Style

if TYPE_CHECKING:
    from .corpus import CorpusWriter

#: code -> what ingest is expected to do about it.
FAULT_EXPECT: dict[str, str] = {
    "json_invalid": "frame dropped",
    "audio_missing": "modality missing",
    "audio_undecodable": "modality missing",
    "words_out_of_range": "modality missing",
    "transcript_unreadable": "modality missing",
    "no_person": "interval rejected",
    "duplicate_id": "row rejected",
    "unsafe_name": "row rejected",
    "too_short": "interval rejected",
    "keypoints_missing": "interval rejected",
}
FAULT_DESCRIPTION: dict[str, str] = {
    "json_invalid": "one keypoint JSON of the interval truncated half-way",
    "audio_missing": "the video has no audio file",
    "audio_undecodable": "the audio file holds random bytes",
    "words_out_of_range": "per-interval transcript whose words run past the interval's end",
    "transcript_unreadable": "the transcript file holds random bytes",
    "no_person": "every frame of the video has people: []",
    "duplicate_id": "a second row re-uses an existing interval_id",
    "unsafe_name": "interval_id '../escape' / a speaker name with '/'",
    "too_short": "end - start shorter than one 15 fps frame",
    "keypoints_missing": "the video has no keypoints folder",
}
FAULT_CODES: tuple[str, ...] = tuple(FAULT_EXPECT)


@dataclass(frozen=True)
class FaultPlan:
    """One fault video: its code, speaker style, frame rate and length."""

    index: int
    code: str
    style: Style
    seed: int
    fps: float


def plan_faults(style: Style, seed: int) -> list[FaultPlan]:
    """One small video per fault code, all of the first speaker."""
    fps_cycle = (25.0, 29.97, 30.0)
    return [FaultPlan(i, code, style, seed, fps_cycle[i % 3]) for i, code in enumerate(FAULT_CODES)]


def _rel(writer: CorpusWriter, path: os.PathLike | str) -> str:
    return os.path.relpath(path, writer.out).replace(os.sep, "/")


def apply_fault(writer: CorpusWriter, fp: FaultPlan) -> list[dict]:
    """Render the fault's video, break it, add its intervals.csv rows; returns its faults.csv rows."""
    from .corpus import VideoSpec

    rng = np.random.default_rng([fp.seed, 5, fp.index])
    fps = fp.fps
    n_frames = int(round(8.0 * fps))
    a, b = int(round(1.0 * fps)), int(round(5.5 * fps))
    video = f"{fp.style.name}_fault{fp.index:02d}"
    spec = VideoSpec(
        0, fp.style, video, f"{video}.mp4", "train", fps, n_frames, [(a, b)], (fp.seed, 1000, fp.index), fault=fp.code
    )
    writer.render(spec, nobody=fp.code == "no_person")
    code = fp.code
    rows: list[dict] = []

    def fault(row: int, file: str, what: str | None = None) -> None:
        rows.append(
            {
                "row": row,
                "interval_id": writer.interval_rows[row]["interval_id"],
                "fault": what or FAULT_DESCRIPTION[code],
                "file": file,
                "code": code,
                "expect": FAULT_EXPECT[code],
            }
        )

    if code == "json_invalid":
        r = writer.add_row(spec, a, b)
        frame = (a + b) // 2
        path = writer.keypoint_dir(spec) / f"{video}_{frame:012d}_keypoints.json"
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        fault(r, _rel(writer, path))
    elif code == "audio_missing":
        r = writer.add_row(spec, a, b)
        path = writer.audio_path(spec)
        path.unlink()
        fault(r, _rel(writer, path))
    elif code == "audio_undecodable":
        r = writer.add_row(spec, a, b)
        path = writer.audio_path(spec)
        path.write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
        fault(r, _rel(writer, path))
    elif code == "words_out_of_range":
        r = writer.add_row(spec, a, b)
        iid = writer.interval_rows[r]["interval_id"]
        writer.transcript_path(spec).unlink()  # only the per-interval transcript remains
        t0, dur = a / fps, (b - a) / fps
        words = [(w, s - t0, e - t0) for w, s, e in writer_words(writer, video) if s >= t0 and e <= t0 + dur]
        last = words[-1][2] if words else 0.0
        words += [("overtime", last + 0.1, dur + 1.5), ("beyond", dur + 1.6, dur + 2.4)]
        path = writer.out / "transcripts" / f"{iid}.csv"
        path.write_text("Word,Start,End\n" + "".join(f"{w},{s:.2f},{e:.2f}\n" for w, s, e in words), encoding="utf-8")
        fault(r, _rel(writer, path))
    elif code == "transcript_unreadable":
        r = writer.add_row(spec, a, b)
        path = writer.transcript_path(spec)
        path.write_bytes(b"\x00\xff\xfe" + rng.integers(0, 256, 2048, dtype=np.uint8).tobytes())
        fault(r, _rel(writer, path))
    elif code == "no_person":
        r = writer.add_row(spec, a, b)
        fault(r, _rel(writer, writer.keypoint_dir(spec)))
    elif code == "duplicate_id":
        first = writer.add_row(spec, a, (a + b) // 2)
        iid = writer.interval_rows[first]["interval_id"]
        r = writer.add_row(spec, (a + b) // 2 + int(fps), b + int(fps), interval_id=iid)
        fault(r, "intervals.csv")
    elif code == "unsafe_name":
        mid = (a + b) // 2
        r1 = writer.add_row(spec, a, mid, interval_id="../escape")
        fault(r1, "intervals.csv", "interval_id '../escape' would reach outside the corpus folders")
        r2 = writer.add_row(spec, mid + int(fps * 0.5), b, speaker=f"{fp.style.name}/evil")
        fault(r2, "intervals.csv", "speaker name with a '/'")
    elif code == "too_short":
        r = writer.add_row(spec, a, a + 1)
        fault(r, "intervals.csv")
    elif code == "keypoints_missing":
        r = writer.add_row(spec, a, b)
        shutil.rmtree(writer.keypoint_dir(spec))
        fault(r, _rel(writer, writer.keypoint_dir(spec)))
    else:  # pragma: no cover
        raise ValueError(code)
    return rows


def writer_words(writer: CorpusWriter, video: str) -> list[tuple[str, float, float]]:
    """The words of a rendered video, read back from the truth file."""
    g = writer.truth["videos"][video]["words"]
    texts = [t.decode() if isinstance(t, bytes) else str(t) for t in g["text"][()]]
    times = g["times"][()]
    return [(t, float(s), float(e)) for t, (s, e) in zip(texts, times)]
