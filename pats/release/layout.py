"""The released PATS layout's names, keys and dtypes, its interval tables, and its errors."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from .. import shards
from ..corpus import CorpusError
from ..raw import COLUMNS
from ..shards import SPLITS  # noqa: F401  (the splits the original loader knows; re-exported)
from .textmeta import META

RELEASE_TABLE = "cmu_intervals_df.csv"
TRANSFORMS_TABLE = "cmu_intervals_df_transforms.csv"
MISSING_FILE = "missing_intervals.h5"
MISSING_KEY = "intervals"
PROCESSED = "processed"
#: The 8 columns of the released interval tables, in the order of the real files (alphabetical).
RELEASE_COLUMNS: tuple[str, ...] = tuple(sorted(COLUMNS))
#: The released keys of each modality that an interval must have for the modality to count as present.
#: `text/bert` and `text/w2v` are optional (checked when present).
RELEASE_KEYS: dict[str, tuple[str, ...]] = {
    "pose": ("pose/data", "pose/normalize", "pose/confidence"),
    "audio": ("audio/log_mel_400", "audio/log_mel_512", "audio/silence"),
    "text": ("text/tokens", META),
}
OPTIONAL_KEYS = ("text/bert", "text/w2v")
#: dtypes written by `write_release`: those of the real release (float64, but `text/bert` float32; ints int64).
RELEASE_DTYPES: dict[str, type] = {
    "pose/data": np.float64,
    "pose/normalize": np.float64,
    "pose/confidence": np.float64,
    "audio/log_mel_400": np.float64,
    "audio/log_mel_512": np.float64,
    "audio/silence": np.int64,
    "text/tokens": np.int64,
    "text/bert": np.float32,
    "text/w2v": np.float64,
}
#: Placeholder date of the two-token timestamps written to the tables (PATS's date part is a placeholder too).
TIMESTAMP_DATE = "1970-01-01"
#: What an import's arrays are, for `corpus.json`'s params and the shards' attributes.
IMPORT_PARAMS: dict = {
    "schema_version": shards.SCHEMA_VERSION,
    "source": "pats-release",
    "dtypes": "as released (float64; text/bert float32; text/tokens int64)",
    "pose": {"fps": 15, "layout": "x block then y block; neck absolute"},
    "audio": {
        "log_mel_400": "as released",
        "log_mel_512": "as released",
        "silence": "every other entry of the released [flag, 0] array (1 = silence)",
    },
    "text": {
        "tokens": "BERT word-piece ids (bert-base-uncased), as released; vocab.txt has no word list",
        "bert": "as released",
        "w2v": "as released",
        "words": "text/meta; start/end = start_frame/end_frame / 15 (the release has no word times)",
    },
}
#: The same for `import_release(float32=True)`.
IMPORT_PARAMS_FLOAT32: dict = dict(IMPORT_PARAMS, dtypes="float arrays rounded to float32; text/tokens int64")
_OPEN_FILES = 32  # per-process LRU of open h5py interval files (words, fallbacks; a release has ~84,000 files)
_WORD_TABLES = 256  # per-process LRU of parsed text/meta frames
#: The released keys that are plain arrays (every key but text/meta).
ARRAY_KEYS: tuple[str, ...] = RELEASE_KEYS["pose"] + RELEASE_KEYS["audio"] + ("text/tokens",) + OPTIONAL_KEYS
_INDEX_VERSION = 1
_INDEX_ENV = "PATS_CACHE_DIR"


def _fd_budget() -> int:
    """Raw file descriptors a Release keeps open per process: a quarter of the soft limit, 16 to 4096."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):
        return 256
    return 4096 if soft == resource.RLIM_INFINITY else max(16, min(4096, soft // 4))


_OPEN_FDS = _fd_budget()


class ReleaseError(CorpusError):
    """A release folder or file that cannot be read or written, or a request for something it does not hold."""


class _BadFrames(ReleaseError):
    """A readable `text/meta` whose frames do not fit the interval."""


def _read_table(path: Path) -> pd.DataFrame:
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        return pd.DataFrame(columns=list(RELEASE_COLUMNS))
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ReleaseError(f"{path}: cannot be read as CSV ({exc})") from None
    missing = [c for c in ("interval_id", "speaker") if c not in df.columns]
    if missing:
        raise ReleaseError(f"{path}: missing column(s) {', '.join(missing)}")
    for col in RELEASE_COLUMNS:
        if col not in df.columns:
            df[col] = ""
    return df.apply(lambda c: c.str.strip())


def read_missing(path: str | os.PathLike) -> list[str]:
    """The ids of `missing_intervals.h5` (key `intervals`), as str (h5py 3 returns the vlen strings as bytes)."""
    try:
        with h5py.File(path, "r") as h5:
            if MISSING_KEY not in h5:
                return []
            values = np.atleast_1d(h5[MISSING_KEY][()])
    except OSError as exc:
        raise ReleaseError(f"{path}: cannot be read ({exc})") from None
    return [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in values.tolist()]


def _speaker_filter(speakers: str | Iterable[str] | None) -> set[str] | None:
    if speakers is None or speakers == "all":
        return None
    names = {speakers} if isinstance(speakers, str) else set(speakers)
    return None if "all" in names else names


def default_index_dir() -> Path:
    """Where `Release` keeps the indexes of release folders: $PATS_CACHE_DIR, else $XDG_CACHE_HOME/pats,
    else ~/.cache/pats."""
    if os.environ.get(_INDEX_ENV):
        return Path(os.environ[_INDEX_ENV])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pats"
