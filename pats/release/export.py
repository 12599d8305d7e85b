"""A corpus (or a release) written in the released PATS layout: `write_release`."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from .. import atomic, shards
from ..corpus import Corpus
from ..names import UnsafeNameError, safe_component
from ..raw import format_time, parse_time
from .layout import (
    MISSING_FILE,
    MISSING_KEY,
    OPTIONAL_KEYS,
    PROCESSED,
    RELEASE_COLUMNS,
    RELEASE_DTYPES,
    RELEASE_KEYS,
    RELEASE_TABLE,
    SPLITS,
    TIMESTAMP_DATE,
    TRANSFORMS_TABLE,
    ReleaseError,
    _speaker_filter,
)
from .read import Release
from .textmeta import META, pytables_group, write_meta

# --------------------------------------------------------------------------------------------------------
# Export: a corpus (or a release) in the released layout.
# --------------------------------------------------------------------------------------------------------


@dataclass
class ExportSummary:
    """What `write_release` wrote."""

    intervals: int = 0
    missing: int = 0
    keys: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def lines(self) -> list[str]:
        """The closing summary, for people."""
        return [
            f"intervals written: {self.intervals} ({self.missing} listed in {MISSING_FILE}: a key missing)",
            f"keys: {', '.join(self.keys)}",
            f"time: {self.seconds:.1f} s",
        ]


def export_rows(
    source: Corpus | Release | str | os.PathLike,
    speakers: str | Iterable[str] | None,
    error: type[Exception] = ReleaseError,
) -> tuple[Corpus | Release, pd.DataFrame]:
    """The source to export (a Corpus or Release, or the folder of either) and its usable manifest rows of
    `speakers` (None or "all": every speaker); `error` names a speaker the source does not hold."""
    if not isinstance(source, (Corpus, Release)):
        folder = Path(source)
        source = Corpus(folder) if (folder / shards.CORPUS_JSON).is_file() else Release(folder)
    m = source.manifest
    m = m[m["status"] != "rejected"]
    wanted = _speaker_filter(speakers)
    if wanted is not None:
        unknown = sorted(wanted - set(m["speaker"]))
        if unknown:
            raise error(
                f"no interval of speaker {', '.join(map(repr, unknown))} to export; the source has "
                f"{', '.join(sorted(set(m['speaker'])))}"
            )
        m = m[m["speaker"].isin(wanted)]
    return source, m


def timestamp(seconds: float) -> str:
    """The two-token timestamp of the released tables, `<date> <HH:MM:SS.fffffffff>` (date a placeholder)."""
    return format_time(round(float(seconds) * 1e9), TIMESTAMP_DATE)


def _keys_of(row: pd.Series) -> list[str]:
    """The released keys an interval can be written with, from its manifest lengths."""
    n = int(row["n_frames"])
    lengths = {g: int(row[f"{g}_length"]) for g in shards.GROUPS}
    keys = list(RELEASE_KEYS["pose"]) if lengths["pose"] == n > 0 else []
    keys += [k for k in RELEASE_KEYS["audio"] if lengths[shards.KEYS[k][0]] > 0]
    if lengths["tokens"] == n:
        keys.append("text/tokens")
    if lengths["words"] > 0:
        keys.append(META)
    keys += [k for k in OPTIONAL_KEYS if lengths[shards.KEYS[k][0]] == n]
    return keys


def _original_fields(source: Corpus | Release, ids: set[str]) -> tuple[dict[str, dict], dict[str, dict]]:
    """The released table fields of each interval and how its arrays were released (dtypes, silence), where
    the source kept them (a release; an import keeps both in its shard records)."""
    if isinstance(source, Release):
        table = source.table
        return {r["interval_id"]: r for r in table[table["interval_id"].isin(ids)].to_dict("records")}, {}
    fields: dict[str, dict] = {}
    released: dict[str, dict] = {}
    m = source.manifest
    for name in sorted(set(m.loc[m["interval_id"].isin(ids), "shard"]) - {""}):
        try:
            _, records = shards.read_shard_index(source.path / shards.SHARDS_DIR / name)
        except (OSError, KeyError, ValueError):
            continue
        fields.update({r["interval_id"]: r["table_row"] for r in records if isinstance(r.get("table_row"), dict)})
        released.update({r["interval_id"]: r["release"] for r in records if isinstance(r.get("release"), dict)})
    return fields, released


def _table_row(row: pd.Series, orig: dict | None) -> dict[str, str]:
    orig = orig or {}
    split = str(row["split"]) if str(row["split"]) in SPLITS else str(row["dataset"])
    start, end = float(row["start"]), float(row["end"])
    # keep the table's strings only in the two-token PATS form and where they still say the same times
    keep_times = all(len(str(orig.get(k, "")).split()) == 2 for k in ("start_time", "end_time"))
    try:
        keep_times = (
            keep_times
            and abs(parse_time(orig["start_time"]) - start) < 1e-6
            and abs(parse_time(orig["end_time"]) - end) < 1e-6
        )
    except ValueError:
        keep_times = False
    delta = orig.get("delta_time", "")
    try:
        float(delta)
    except ValueError:
        delta = repr(end - start)
    return {
        "dataset": split,
        "delta_time": delta,
        "end_time": orig["end_time"] if keep_times else timestamp(end),
        "interval_id": str(row["interval_id"]),
        "speaker": str(row["speaker"]),
        "start_time": orig["start_time"] if keep_times else timestamp(start),
        "video_fn": orig.get("video_fn") or f"{row['video']}.mp4",
        "video_link": orig.get("video_link", ""),
    }


def _release_arrays(
    source: Corpus | Release, interval_id: str, keys: list[str], released: dict | None = None
) -> tuple[dict[str, np.ndarray], pd.DataFrame | None]:
    arrays: dict[str, np.ndarray] = {}
    words: pd.DataFrame | None = None
    released = released or {}
    dtypes = released.get("dtypes") or {}
    for key in keys:
        if key == META:
            if isinstance(source, Release):
                words = source.meta(interval_id)
            else:
                w = source.words(interval_id)
                words = pd.DataFrame(
                    {
                        "Word": [str(x) for x in w["word"]],
                        "start_frame": w["start_frame"].astype(np.float64),
                        "end_frame": w["end_frame"].astype(np.float64),
                    }
                )
        elif isinstance(source, Release):
            arrays[key] = np.asarray(source.native(interval_id, key)).astype(RELEASE_DTYPES[key], copy=False)
        elif key == "audio/silence" and "silence" in released:
            arrays[key] = np.asarray(released["silence"], dtype=np.dtype(dtypes.get(key, np.int64)))
        elif key == "audio/silence":
            flags = source.read(interval_id, key)
            doubled = np.zeros(2 * len(flags), dtype=np.dtype(dtypes.get(key, np.int64)))
            doubled[::2] = flags
            entries = released.get("silence_entries")
            arrays[key] = doubled[:entries] if entries in (2 * len(flags) - 1, 2 * len(flags)) else doubled
        else:
            arrays[key] = source.read(interval_id, key).astype(np.dtype(dtypes.get(key, RELEASE_DTYPES[key])))
    return arrays, words


def _write_interval(path: Path, arrays: dict[str, np.ndarray], words: pd.DataFrame | None) -> None:
    with atomic.replacing(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key in RELEASE_KEYS["pose"] + RELEASE_KEYS["audio"]:
                if key in arrays:
                    h5.create_dataset(key, data=arrays[key])
            if words is not None or any(k.startswith("text/") for k in arrays):
                text = h5.create_group("text")
                pytables_group(text)
                if words is not None:  # PyTables wrote text/meta first: it made the text group
                    write_meta(text, words["Word"], words["start_frame"], words["end_frame"])
                for key in ("text/tokens",) + OPTIONAL_KEYS:
                    if key in arrays:
                        h5.create_dataset(key, data=arrays[key])


def _write_missing(path: Path, ids: list[str]) -> None:
    with atomic.replacing(path) as tmp, h5py.File(tmp, "w") as h5:
        h5.create_dataset(
            MISSING_KEY, data=np.array(ids, dtype=object), shape=(len(ids),), dtype=h5py.string_dtype("utf-8")
        )


def _check_names(m: pd.DataFrame, table: Path) -> None:
    """Refuse, before anything is written, a speaker or interval_id that is not one safe file name."""
    for row in m[["row", "speaker", "interval_id"]].itertuples(index=False):
        for what in ("speaker", "interval_id"):
            try:
                safe_component(str(getattr(row, what)), what)
            except UnsafeNameError as exc:
                raise ReleaseError(f"{table}: row {row.row}: {exc}; nothing was exported") from None


def write_release(
    source: Corpus | Release | str | os.PathLike,
    out: str | os.PathLike,
    speakers: str | Iterable[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ExportSummary:
    """Write `source` (a Corpus, a Release, or the folder of either) in the released PATS layout in `out`.

    Follows the compatibility checklist of the original loader (`chahuja/pats` `Data`):
    - `cmu_intervals_df.csv` with the 8 columns, one row per interval written (ids with `|`, virtual
      speakers, go to `cmu_intervals_df_transforms.csv`, which is otherwise header-only); `dataset` is the
      manifest's split; times in the two-token form `1970-01-01 HH:MM:SS.fffffffff` (the date is a
      placeholder; the release's own strings are kept when the source kept them and they agree);
      `delta_time` a float; `video_fn`/`video_link` as released where known, else `<video>.mp4` and empty;
    - `missing_intervals.h5`: key `intervals`, 1-D vlen str, every interval written that lacks any key
      written for another (an audio or text modality missing, no words, no BERT where others have it);
    - `processed/<speaker>/<interval_id>.h5` with `pose/data`, `pose/normalize`, `pose/confidence`,
      `audio/log_mel_400`, `audio/log_mel_512`, `audio/silence` (back in the doubled `[flag, 0]` int64
      layout), `text/tokens` (int64), `text/bert`/`text/w2v` where present, and `text/meta` in pandas'
      fixed format (`write_meta`; its Word column is a pickle, as in the release; written without PyTables).
    dtypes are the release's: float64, but `text/bert` float32 (float32 values of an ingested corpus widen
    exactly). A corpus imported from the release gives back each interval's released dtypes and silence
    length, so import then export writes the released arrays bit for bit (with `import --float32`: the
    released values rounded to float32, in the released dtypes). A Release source is copied with its
    stored arrays. Rejected intervals are not written.
    """
    t0 = time.perf_counter()
    source, m = export_rows(source, speakers)
    out = Path(out)
    bad = m[~m["split"].isin(SPLITS) & ~m["dataset"].isin(SPLITS)]
    if len(bad):
        raise ReleaseError(
            f"interval {bad['interval_id'].iloc[0]!r} has split {bad['split'].iloc[0]!r}: the "
            f"released tables allow only {', '.join(SPLITS)} (run `pats split` first)"
        )
    _check_names(m, source.path / (shards.MANIFEST if isinstance(source, Corpus) else RELEASE_TABLE))
    plan = [(row, _keys_of(row)) for _, row in m.iterrows()]
    written = sorted(
        {k for _, keys in plan for k in keys},
        key=lambda k: list(RELEASE_DTYPES).index(k) if k in RELEASE_DTYPES else len(RELEASE_DTYPES),
    )
    missing = [str(row["interval_id"]) for row, keys in plan if set(keys) != set(written)]
    originals, released = _original_fields(source, set(m["interval_id"]))
    try:
        (out / PROCESSED).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReleaseError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if progress:
        progress(0, len(plan))
    main: list[dict[str, str]] = []
    transforms: list[dict[str, str]] = []
    for i, (row, keys) in enumerate(plan):
        iid, speaker = str(row["interval_id"]), str(row["speaker"])
        folder = out / PROCESSED / speaker
        folder.mkdir(exist_ok=True)
        arrays, words = _release_arrays(source, iid, keys, released.get(iid))
        _write_interval(folder / f"{iid}.h5", arrays, words)
        (transforms if "|" in iid else main).append(_table_row(row, originals.get(iid)))
        if progress:
            progress(i + 1, len(plan))
    for rows, name in ((main, RELEASE_TABLE), (transforms, TRANSFORMS_TABLE)):
        shards.write_csv_atomic(pd.DataFrame(rows, columns=list(RELEASE_COLUMNS)), out / name)
    _write_missing(out / MISSING_FILE, missing)
    return ExportSummary(intervals=len(plan), missing=len(missing), keys=written, seconds=time.perf_counter() - t0)
