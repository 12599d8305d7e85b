"""Rejections: what went wrong with which input, in words a person understands, and what was done about it."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import pandas as pd

#: Every rejection code, with what it means. Tests and the synthetic faults refer to these codes.
CODES: dict[str, str] = {
    "bad_row": "the interval table row cannot be read (missing or malformed field)",
    "unsafe_name": "an id, speaker or file name that could reach outside the corpus folders",
    "duplicate_id": "an interval_id already used by an earlier row",
    "too_short": "the interval is shorter than one 15 fps pose frame",
    "no_fps": "no source frame rate for the video",
    "keypoints_missing": "no OpenPose keypoint folder, or no frame files in the interval",
    "frame_number_collision": "two frame files of the video's keypoint folder give one frame number under --pattern",
    "json_invalid": "an OpenPose frame file that cannot be parsed",
    "no_person": "too few frames of the interval show anybody",
    "pose_unusable": "the pose cannot be normalised (no neck or right shoulder ever detected)",
    "audio_missing": "no audio file for the interval",
    "audio_undecodable": "the audio file cannot be decoded or does not cover the interval",
    "transcript_unreadable": "the transcript file cannot be read",
    "no_word_timings": "the TextGrid tier read for words holds utterances (several words a label), not words",
    "words_tier_guessed": "no TextGrid tier is named 'words' or 'word': the words were taken from the first interval tier",
    "words_out_of_range": "the transcript's words lie outside the interval",
    # Reading the released PATS layout (pats.release):
    "release_listed_missing": "the interval is listed in the release's missing_intervals.h5",
    "release_file_missing": "no processed/<speaker>/<interval_id>.h5 for a row of the release's interval tables",
    "release_unreadable": "a release file that cannot be read (not HDF5, damaged, or a refused text/meta pickle)",
    "release_key_missing": "a released interval file lacks a key of a modality",
    "release_bad_array": "a released array has the wrong shape or values (e.g. text rows != pose frames)",
}

#: What a rejection did: the table row was skipped, the whole interval, one modality, or one frame; or
#: nothing ("warning": the input was used, on a guess a person should check).
ACTIONS = ("row rejected", "interval rejected", "modality missing", "frame dropped", "warning")
COLUMNS = ("row", "interval_id", "modality", "file", "code", "reason", "action")


@dataclass(frozen=True)
class Reject:
    """One rejection: the input-table row, interval, modality (interval, pose, audio, text), file, code, reason, action."""

    row: int
    interval_id: str
    modality: str
    file: str
    code: str
    reason: str
    action: str

    def __post_init__(self) -> None:
        if self.code not in CODES or self.action not in ACTIONS:
            raise ValueError(f"unknown rejection code {self.code!r} or action {self.action!r}")

    def message(self) -> str:
        """One line for a person: row, interval, file and reason."""
        where = f" ({self.file})" if self.file else ""
        return f"row {self.row}, interval {self.interval_id!r}{where}: {self.reason} [{self.code}; {self.action}]"


def table(rejects: list[Reject]) -> pd.DataFrame:
    """The rejects as a DataFrame with the documented columns, sorted by row."""
    df = pd.DataFrame([asdict(r) for r in rejects], columns=list(COLUMNS))
    return df.sort_values(["row", "modality", "file"], kind="stable").reset_index(drop=True)
