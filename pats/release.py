"""The released PATS layout, read and written: `Release`, `import_release`, `write_release`.

A PATS release folder (Ahuja et al., ECCV 2020; `chahuja/pats`) holds

```
cmu_intervals_df.csv              the interval table (8 columns)
cmu_intervals_df_transforms.csv   the same columns; rows of virtual speakers `<spk>|<t>`, ids `<id>|<t>`
missing_intervals.h5              key `intervals`: 1-D vlen str, the ids the loader must skip
processed/<speaker>/<interval_id>.h5
```

and each interval file the keys `pose/data`, `pose/normalize`, `pose/confidence` (T, 104) float64,
`audio/log_mel_400` (A, 64), `audio/log_mel_512` (A', 128) float64, `audio/silence` (2T',) int64 in the
doubled `[flag, 0]` layout, `text/bert` (T, 768) float32, `text/w2v` (T, 300) float64, `text/tokens` (T,)
int64 BERT word-piece ids, and `text/meta`, a pandas frame that PyTables wrote in pandas' *fixed* format.

`Release` reads such a folder through the same interface as `pats.Corpus` (`manifest`, `intervals()`,
`row()`, `read()`, `words()`, `close()`, picklable), in the corpus layout: float arrays as float32,
`audio/silence` as one uint8 flag per frame (every other entry of the released array), `text/tokens` as
int32, and the `text/meta` words as the `text/words/*` arrays (start/end = frames / 15: the release has no
word times). PyTables is not needed: `read_meta` reads the fixed-format frame with h5py, and its pickled
`Word` column with a restricted unpickler that runs no code from the file (`unpickle_words`).

`import_release` turns a release into a corpus of shards (DATASET.md section 3); `write_release` writes a
corpus (or a release) back in the released layout, `text/meta` included, without PyTables.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np
import pandas as pd

from . import __version__, shards
from .alignment import FPS
from .corpus import Corpus, CorpusError, IntervalSource
from .textmeta import (  # noqa: F401  (UnsafePickleError, pickle_words, unpickle_words: re-exported)
    META, TextMetaError, UnsafePickleError, pickle_words, pytables_group, read_meta, unpickle_words, word_count,
    write_meta,
)
from .names import UnsafeNameError, safe_component, unsafe
from .raw import parse_time, video_key
from .rejects import Reject
from .rejects import table as rejects_table
from .vocab import Vocabulary

if TYPE_CHECKING:  # pats.ingest imports the audio stack (librosa); it is imported only when importing a release
    from .ingest import Summary

RELEASE_TABLE = "cmu_intervals_df.csv"
TRANSFORMS_TABLE = "cmu_intervals_df_transforms.csv"
MISSING_FILE = "missing_intervals.h5"
MISSING_KEY = "intervals"
PROCESSED = "processed"
#: The 8 columns of the released interval tables, in the order of the real files.
RELEASE_COLUMNS: tuple[str, ...] = (
    "dataset", "delta_time", "end_time", "interval_id", "speaker", "start_time", "video_fn", "video_link",
)
#: Splits the original loader knows.
SPLITS = ("train", "dev", "test")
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
    "pose/data": np.float64, "pose/normalize": np.float64, "pose/confidence": np.float64,
    "audio/log_mel_400": np.float64, "audio/log_mel_512": np.float64, "audio/silence": np.int64,
    "text/tokens": np.int64, "text/bert": np.float32, "text/w2v": np.float64,
}
#: Placeholder date of the two-token timestamps written to the tables (PATS's date part is a placeholder too).
TIMESTAMP_DATE = "1970-01-01"
#: What an import's arrays are, for `corpus.json`'s params and the shards' attributes.
IMPORT_PARAMS: dict = {
    "schema_version": shards.SCHEMA_VERSION,
    "source": "pats-release",
    "pose": {"fps": 15, "layout": "x block then y block; neck absolute", "dtype": "float64 in the release"},
    "audio": {"log_mel_400": "as released", "log_mel_512": "as released",
              "silence": "every other entry of the released [flag, 0] array (1 = silence)"},
    "text": {"tokens": "BERT word-piece ids (bert-base-uncased), as released; vocab.txt has no word list",
             "bert": "as released", "w2v": "as released",
             "words": "text/meta; start/end = start_frame/end_frame / 15 (the release has no word times)"},
}
_OPEN_FILES = 32  # per-process LRU of open interval files (a release has ~84,000 of them)
_WORD_TABLES = 256  # per-process LRU of parsed text/meta frames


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


@dataclass
class _Scan:
    lengths: dict[str, int]
    missing: list[str]
    rejects: list[Reject] = field(default_factory=list)


class Release(IntervalSource):
    """A released PATS folder, read through the interface of `pats.Corpus`.

    `manifest` has one row per row of the two interval tables (`cmu_intervals_df.csv`, then
    `cmu_intervals_df_transforms.csv`; column `row` numbers them in that order) of the selected
    speakers, with the columns of a corpus manifest (`shards.MANIFEST_COLUMNS`): `status` ok, partial
    (a modality missing) or rejected; `shard` holds the interval file's path relative to the folder;
    every `<group>_offset` is 0 and `<group>_length` the rows `read` returns (`silence`: half the
    released entries, rounded up); `fps_source` is unknown (empty) and `audio_sr` 0. An interval is
    listed by `intervals()` only when its file exists, it is not in `missing_intervals.h5` (nor, for
    `<id>|<t>`, is `<id>`, as the original loader has it), and its pose is readable; every other row is
    rejected with its reasons in `rejects`.

    The constructor opens every interval file once to learn the lengths and check the keys and shapes,
    and with `check_words` (the default) also reads and checks every `text/meta`, its pickle included:
    about 4 ms an interval, some 6 minutes for the 84,000 of the full release. `check_words=False`
    only counts the words (about 1 ms an interval); a bad `text/meta` then raises ReleaseError when read.
    """

    _per_process = ("_files", "_words")
    _noun = "readable"
    _error = ReleaseError

    def __init__(self, path: str | os.PathLike, speakers: str | Iterable[str] | None = None,
                 check_words: bool = True):
        self.path = Path(path)
        self.check_words = check_words
        table_path = self.path / RELEASE_TABLE
        if not table_path.is_file():
            raise ReleaseError(f"{self.path}: not a PATS release (no {RELEASE_TABLE})")
        parts = [_read_table(table_path)]
        if (self.path / TRANSFORMS_TABLE).is_file():
            parts.append(_read_table(self.path / TRANSFORMS_TABLE))
        table = pd.concat(parts, ignore_index=True)
        table.insert(0, "row", np.arange(len(table), dtype=np.int64))
        wanted = _speaker_filter(speakers)
        if wanted is not None:
            unknown = sorted(wanted - set(table["speaker"]))
            if unknown:
                raise ReleaseError(f"{self.path}: no speaker {', '.join(map(repr, unknown))} in the interval tables "
                                   f"(speakers: {', '.join(sorted(set(table['speaker'])))})")
            table = table[table["speaker"].isin(wanted)].reset_index(drop=True)
        #: The rows of the interval tables read, as str, with their `row` number.
        self.table: pd.DataFrame = table
        missing_path = self.path / MISSING_FILE
        self.missing_ids: set[str] = set(read_missing(missing_path)) if missing_path.is_file() else set()
        self.info: dict = {"format": "pats-release", "source": "pats-release", "params": IMPORT_PARAMS}
        records, self._rejects = self._scan_all()
        self.manifest = shards.manifest_frame(records)
        self._index_rows()
        self._files: OrderedDict[str, h5py.File] = OrderedDict()
        self._words: OrderedDict[str, dict[str, np.ndarray]] = OrderedDict()

    # -- scanning ---------------------------------------------------------------------------------------
    def _scan_all(self) -> tuple[list[dict], list[Reject]]:
        records, rejects = [], []
        seen: dict[str, int] = {}
        for rec in self.table.to_dict("records"):
            row, iid, speaker = int(rec["row"]), rec["interval_id"], rec["speaker"]
            base = {"row": row, "interval_id": iid, "speaker": speaker, "video": video_key(rec["video_fn"]),
                    "dataset": rec["dataset"], "split": rec["dataset"], "status": "rejected",
                    "missing": "pose;audio;text", "shard": "", "n_frames": 0, "audio_sr": 0}
            records.append(base)

            def reject(code: str, reason: str, action: str = "interval rejected", file: str = "") -> None:
                rejects.append(Reject(row, iid, "interval", file, code, reason, action))

            bad = next(((f, why) for f in ("interval_id", "speaker") if (why := unsafe(rec[f]))), None)
            if bad:
                reject("unsafe_name", f"{bad[0]} {rec[bad[0]]!r:.100} {bad[1]}", "row rejected")
                continue
            if iid in seen:
                reject("duplicate_id", f"interval_id {iid!r} is already used by row {seen[iid]}", "row rejected")
                continue
            seen[iid] = row
            try:
                start, end = parse_time(rec["start_time"]), parse_time(rec["end_time"])
            except ValueError:
                start = 0.0
                try:
                    end = float(rec["delta_time"])
                except ValueError:
                    reject("bad_row", "neither start_time/end_time nor delta_time can be read", "row rejected")
                    continue
            base.update(start=start, end=end, duration=end - start)
            source = iid.partition("|")[0]
            if iid in self.missing_ids or source in self.missing_ids:
                why = "listed" if iid in self.missing_ids else f"its source interval {source!r} is listed"
                reject("release_listed_missing", f"{why} in {MISSING_FILE}", file=MISSING_FILE)
                continue
            rel = f"{PROCESSED}/{speaker}/{iid}.h5"
            if not (self.path / rel).is_file():
                reject("release_file_missing", f"no file {rel}", file=rel)
                continue
            scan = self._scan_file(row, iid, rel)
            rejects += scan.rejects
            if scan.lengths["pose"] == 0:
                continue
            base.update({f"{g}_length": n for g, n in scan.lengths.items()}, shard=rel,
                        n_frames=scan.lengths["pose"], missing=";".join(scan.missing),
                        status="partial" if scan.missing else "ok")
        return records, rejects

    def _scan_file(self, row: int, iid: str, rel: str) -> _Scan:
        scan = _Scan({g: 0 for g in shards.GROUPS}, [])

        def reject(modality: str, code: str, reason: str, action: str = "modality missing") -> None:
            scan.rejects.append(Reject(row, iid, modality, rel, code, reason, action))

        try:
            with h5py.File(self.path / rel, "r") as h5:
                self._check(h5, rel, scan, reject)
        except (OSError, KeyError, ValueError, RuntimeError) as exc:  # a damaged file, whatever h5py makes of it
            reject("interval", "release_unreadable", f"cannot be read as HDF5 ({exc})", "interval rejected")
            scan.lengths = {g: 0 for g in shards.GROUPS}
        return scan

    def _check(self, h5: h5py.File, rel: str, scan: _Scan, reject: Callable) -> None:
        def dataset(key: str) -> h5py.Dataset | None:
            node = h5.get(key)
            return node if isinstance(node, h5py.Dataset) else None

        lost = [k for k in RELEASE_KEYS["pose"] if dataset(k) is None]
        if lost:
            reject("pose", "release_key_missing", f"no {', '.join(lost)}", "interval rejected")
            return
        n = len(h5["pose/data"]) if h5["pose/data"].ndim else 0
        wrong = [k for k in RELEASE_KEYS["pose"] if h5[k].shape != (n, 104)]
        if wrong or n == 0:
            reject("pose", "release_bad_array", f"{', '.join(wrong) or 'pose/data'}: shape "
                   f"{h5[(wrong or ['pose/data'])[0]].shape}, expected (T, 104) with T > 0", "interval rejected")
            return
        lengths = {"pose": n}

        problems = []
        for key, cols in (("audio/log_mel_400", 64), ("audio/log_mel_512", 128), ("audio/silence", None)):
            ds = dataset(key)
            if ds is None:
                problems.append(("release_key_missing", f"no {key}"))
            elif ds.shape[1:] != ((cols,) if cols else ()) or ds.ndim != (2 if cols else 1):
                problems.append(("release_bad_array", f"{key}: shape {ds.shape}"))
            else:
                group = shards.KEYS[key][0]
                lengths[group] = (len(ds) + 1) // 2 if key == "audio/silence" else len(ds)
        if problems:
            reject("audio", problems[0][0], "; ".join(p for _, p in problems))
            scan.missing.append("audio")
            lengths = {g: v for g, v in lengths.items() if shards.MODALITY[g] != "audio"}

        problems = []
        text = {}
        tokens = dataset("text/tokens")
        if tokens is None:
            problems.append(("release_key_missing", "no text/tokens"))
        elif tokens.shape != (n,):
            problems.append(("release_bad_array", f"text/tokens: shape {tokens.shape}, expected ({n},)"))
        else:
            text["tokens"] = n
        for key, cols in (("text/bert", 768), ("text/w2v", 300)):
            ds = dataset(key)
            if ds is not None and ds.shape != (n, cols):
                problems.append(("release_bad_array", f"{key}: shape {ds.shape}, expected ({n}, {cols})"))
            elif ds is not None:
                text[shards.KEYS[key][0]] = n
        if not isinstance(h5.get(META), h5py.Group):
            problems.append(("release_key_missing", f"no {META}"))
        else:
            try:
                if self.check_words:
                    text["words"] = len(_word_table(h5, n, f"{self.path / rel}")["word"])
                else:
                    text["words"] = word_count(h5, f"{self.path / rel}")
            except (ReleaseError, TextMetaError) as exc:  # a refused pickle included
                code = "release_bad_array" if isinstance(exc, _BadFrames) else "release_unreadable"
                problems.append((code, str(exc).replace(f"{self.path / rel}: ", "")))
        if problems:
            reject("text", problems[0][0], "; ".join(p for _, p in problems))
            scan.missing.append("text")
        else:
            lengths.update(text)
        scan.lengths.update(lengths)

    # -- the Corpus interface ---------------------------------------------------------------------------
    @property
    def rejects(self) -> pd.DataFrame:
        """Every row or interval left out and every modality missing: row, interval_id, modality, file, code,
        reason, action (the columns of a corpus's rejects.csv)."""
        return rejects_table(self._rejects)

    @property
    def reject_list(self) -> list[Reject]:
        """The rejections as `Reject` objects."""
        return list(self._rejects)

    @property
    def params(self) -> dict:
        """What the arrays are (see IMPORT_PARAMS)."""
        return self.info["params"]

    @property
    def vocab(self) -> Vocabulary:
        """An empty vocabulary (`<pad>`, `<unk>`): `text/tokens` of a release are BERT word-piece ids."""
        return Vocabulary([])

    def _file(self, rel: str) -> h5py.File:
        self._same_process()
        f = self._files.get(rel)
        if f is None:
            f = self._files[rel] = h5py.File(self.path / rel, "r")
            while len(self._files) > _OPEN_FILES:
                self._files.popitem(last=False)[1].close()
        else:
            self._files.move_to_end(rel)
        return f

    def _word_frame(self, interval_id: str) -> dict[str, np.ndarray]:
        self._same_process()
        table = self._words.get(interval_id)
        if table is None:
            row = self.row(interval_id)
            table = _word_table(self._file(row["shard"]), int(row["n_frames"]), str(self.path / row["shard"]))
            self._words[interval_id] = table
            while len(self._words) > _WORD_TABLES:
                self._words.popitem(last=False)
        return table

    def _check_request(self, interval_id: str, key: str) -> tuple[pd.Series, int]:
        if key not in shards.KEYS:
            raise ReleaseError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        row = self.row(interval_id)
        group = shards.KEYS[key][0]
        length = int(row[f"{group}_length"])
        if length == 0 and shards.MODALITY[group] in str(row["missing"]).split(";"):
            raise ReleaseError(f"interval {interval_id!r} has no {shards.MODALITY[group]} (see rejects)")
        if length == 0 and group in shards.OPTIONAL_GROUPS:
            raise ReleaseError(f"{self.path}: interval {interval_id!r} has no {key} in the release")
        return row, length

    def read(self, interval_id: str, key: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows [start, stop) of `key` of one interval, in the corpus layout (see the module docstring).

        Float arrays come as float32 (released: float64); `audio/silence` as uint8, row i being entry 2i of
        the released `[flag, 0]` array; `text/tokens` as int32; `text/words/*` from `text/meta`.
        """
        row, length = self._check_request(interval_id, key)
        stop = length if stop is None else min(stop, length)
        stop = max(start, stop)
        if key.startswith("text/words/"):
            table = self._word_frame(interval_id)
            return table[key.rsplit("/", 1)[1]][start:stop]
        ds = self._file(row["shard"])[key]
        if key == "audio/silence":
            return ds[2 * start: 2 * stop: 2].astype(np.uint8)
        return ds[start:stop].astype(shards.KEYS[key][2], copy=False)

    def native(self, interval_id: str, key: str) -> np.ndarray:
        """A released array exactly as stored (dtype and layout of the release: float64, `[flag, 0]` silence...)."""
        row, _ = self._check_request(interval_id, key)
        if key.startswith("text/words/"):
            raise ReleaseError(f"{key} is not a released key (see meta())")
        return self._file(row["shard"])[key][()]

    def meta(self, interval_id: str) -> pd.DataFrame:
        """The released `text/meta` frame (Word, start_frame, end_frame as float64), read safely."""
        self._check_request(interval_id, "text/words/word")
        row = self.row(interval_id)
        return read_meta(self._file(row["shard"]), str(self.path / row["shard"]))


def _word_table(h5: h5py.File, n_frames: int, where: str) -> dict[str, np.ndarray]:
    """`text/meta` as the corpus word arrays, checked: integral frames in [0, T], each word's start <= end."""
    meta = read_meta(h5, where)
    s, e = meta["start_frame"].to_numpy(), meta["end_frame"].to_numpy()
    if not (np.isfinite(s).all() and np.isfinite(e).all() and (s == np.round(s)).all() and (e == np.round(e)).all()
            and (s >= 0).all() and (e <= n_frames).all() and (s <= e).all()):
        raise _BadFrames(f"{where}: {META} frames are not whole frames with 0 <= start <= end <= {n_frames}")
    words = np.array([str(w) for w in meta["Word"]], dtype=str) if len(meta) else np.zeros(0, dtype=str)
    return {"word": words, "start": s / FPS, "end": e / FPS,
            "start_frame": s.astype(np.int32), "end_frame": e.astype(np.int32)}


# --------------------------------------------------------------------------------------------------------
# Import: a release into a corpus of shards.
# --------------------------------------------------------------------------------------------------------

def _group_arrays(source: Corpus | Release, interval_id: str, row: pd.Series) -> dict[str, np.ndarray]:
    arrays = {}
    for group in shards.GROUPS:
        if int(row[f"{group}_length"]) > 0:
            for key in shards.GROUP_KEYS[group]:
                arrays[key] = source.read(interval_id, key)
    if "text/words/word" in arrays:
        arrays["text/words/word"] = arrays["text/words/word"].astype(object)
    return arrays


def import_release(pats_dir: str | os.PathLike, out: str | os.PathLike,
                   speakers: str | Iterable[str] | None = None,
                   progress: Callable[[int, int], None] | None = None) -> "Summary":
    """A PATS release (or some of its speakers; None or "all" = every speaker of its tables) into a corpus.

    Writes `out` in the corpus layout of DATASET.md: `shards/NNNNN.h5` (one speaker per shard, in (video,
    start) order, about an hour each), `manifest.csv` with one row per row of the interval tables of
    those speakers (rows the release cannot serve are rejected, with their reasons in `rejects.csv`),
    `vocab.txt` with only `<pad>` and `<unk>` (`text/tokens` of an import are the released BERT
    word-piece ids; no word list comes with them), and `corpus.json` with `"source": "pats-release"`.
    Every released key is kept: `pose/*`, `audio/*`, `text/tokens`, `text/bert`, `text/w2v`, and
    `text/meta` as `text/words/*` (start/end = frames / 15). dtypes change to the corpus's: float64 →
    float32 (pose, mel spectra, w2v: values rounded to float32), `audio/silence` int64 `[flag, 0]` →
    uint8 one flag per frame (entries 0, 2, 4...), `text/tokens` int64 → int32. The released table's
    fields (start_time, end_time, delta_time, video_fn, video_link) are kept in each shard record under
    `table_row` (as ingest keeps them), so that `write_release` gives them back.
    """
    from .extract import file_digest
    from .ingest import SHARD_SECONDS, Summary, plan_shards, write_corpus_files

    t0 = time.perf_counter()
    release = Release(pats_dir, speakers)
    out = Path(out)
    shard_dir = out / shards.SHARDS_DIR
    try:
        shard_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReleaseError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    manifest = release.manifest
    readable = manifest[manifest["status"] != "rejected"]
    plan = plan_shards(list(readable.itertuples(index=False)), SHARD_SECONDS)
    names = {name for name, _ in plan}
    for stale in shard_dir.iterdir():  # shards of an earlier run that this plan does not rewrite
        if re.fullmatch(r"\.?\d{5}\.h5(\.partial)?", stale.name) and stale.name not in names:
            stale.unlink()
    fields = release.table.set_index("row")
    by_row: dict[int, list[dict]] = {}
    for r in release.reject_list:
        by_row.setdefault(r.row, []).append(r.__dict__.copy())
    digest = hashlib.sha256(json.dumps([IMPORT_PARAMS, release.table.to_dict("records")], sort_keys=True,
                                       default=str).encode()).hexdigest()[:32]
    summary = Summary(rows=len(manifest))
    done, total = 0, len(readable)
    if progress:
        progress(done, total)
    rows = []
    for name, group in plan:
        writer = shards.ShardWriter(shard_dir / name, {"plan_digest": f"{digest}-{name}", "params": IMPORT_PARAMS,
                                                       "pats_version": __version__})
        try:
            for task in group:
                row = manifest.loc[release._rows[task.interval_id]]
                src = fields.loc[int(row["row"])]
                record = {c: row[c] for c in ("row", "interval_id", "speaker", "video", "dataset", "split", "start",
                                              "end", "duration", "status", "missing", "n_frames", "audio_sr")}
                record = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in record.items()}
                record["fps_source"] = None
                record["sources"] = [{"role": "release", "path": row["shard"],
                                      "crc32": file_digest(release.path / row["shard"])}]
                record["table_row"] = {c: src[c] for c in RELEASE_COLUMNS if c not in ("interval_id", "speaker")}
                record["rejects"] = by_row.get(int(row["row"]), [])
                stored = writer.add(record, _group_arrays(release, task.interval_id, row))
                rows.append(dict(stored, shard=name))
                done += 1
                if progress:
                    progress(done, total)
            writer.close()
        except BaseException:
            writer.abort()
            raise
        summary.shards_written += 1
    release.close()
    rows += [r for r in manifest.to_dict("records") if r["status"] == "rejected"]
    for r in rows:
        r.pop("checksums", None)
    manifest = write_corpus_files(out, rows, release.reject_list, Vocabulary([]), {
        "source": "pats-release", "source_table": RELEASE_TABLE, "params": IMPORT_PARAMS,
        "shards": [name for name, _ in plan]})
    summary.count(manifest, release.reject_list, t0)
    return summary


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


def timestamp(seconds: float) -> str:
    """The two-token timestamp of the released tables, `<date> <HH:MM:SS.fffffffff>` (date a placeholder)."""
    ns = round(float(seconds) * 1e9)
    hours, rest = divmod(ns, 3600 * 10**9)
    minutes, rest = divmod(rest, 60 * 10**9)
    secs, frac = divmod(rest, 10**9)
    return f"{TIMESTAMP_DATE} {hours:02d}:{minutes:02d}:{secs:02d}.{frac:09d}"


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


def _original_fields(source: Corpus | Release, ids: set[str]) -> dict[str, dict]:
    """The released table fields of each interval, where the source kept them (a release, or an import)."""
    if isinstance(source, Release):
        table = source.table
        return {r["interval_id"]: r for r in table[table["interval_id"].isin(ids)].to_dict("records")}
    found: dict[str, dict] = {}
    m = source.manifest
    for name in sorted(set(m.loc[m["interval_id"].isin(ids), "shard"]) - {""}):
        try:
            _, records = shards.read_shard_index(source.path / shards.SHARDS_DIR / name)
        except (OSError, KeyError, ValueError):
            continue
        found.update({r["interval_id"]: r["table_row"] for r in records if isinstance(r.get("table_row"), dict)})
    return found


def _table_row(row: pd.Series, orig: dict | None) -> dict[str, str]:
    orig = orig or {}
    split = str(row["split"]) if str(row["split"]) in SPLITS else str(row["dataset"])
    start, end = float(row["start"]), float(row["end"])
    # keep the table's strings only in the two-token PATS form and where they still say the same times
    keep_times = all(len(str(orig.get(k, "")).split()) == 2 for k in ("start_time", "end_time"))
    try:
        keep_times = keep_times and abs(parse_time(orig["start_time"]) - start) < 1e-6 \
            and abs(parse_time(orig["end_time"]) - end) < 1e-6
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


def _release_arrays(source: Corpus | Release, interval_id: str, keys: list[str]) -> tuple[dict, pd.DataFrame | None]:
    arrays, words = {}, None
    for key in keys:
        if key == META:
            if isinstance(source, Release):
                words = source.meta(interval_id)
            else:
                w = source.words(interval_id)
                words = pd.DataFrame({"Word": [str(x) for x in w["word"]],
                                      "start_frame": w["start_frame"].astype(np.float64),
                                      "end_frame": w["end_frame"].astype(np.float64)})
        elif isinstance(source, Release):
            arrays[key] = np.asarray(source.native(interval_id, key)).astype(RELEASE_DTYPES[key], copy=False)
        elif key == "audio/silence":
            flags = source.read(interval_id, key)
            doubled = np.zeros(2 * len(flags), dtype=np.int64)
            doubled[::2] = flags
            arrays[key] = doubled
        else:
            arrays[key] = source.read(interval_id, key).astype(RELEASE_DTYPES[key])
    return arrays, words


def _write_interval(path: Path, arrays: dict[str, np.ndarray], words: pd.DataFrame | None) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    try:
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
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_missing(path: Path, ids: list[str]) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    with h5py.File(tmp, "w") as h5:
        h5.create_dataset(MISSING_KEY, data=np.array(ids, dtype=object), shape=(len(ids),),
                          dtype=h5py.string_dtype("utf-8"))
    os.replace(tmp, path)


def _check_names(m: pd.DataFrame, table: Path) -> None:
    """Refuse, before anything is written, a speaker or interval_id that is not one safe file name."""
    for row in m[["row", "speaker", "interval_id"]].itertuples(index=False):
        for what in ("speaker", "interval_id"):
            try:
                safe_component(str(getattr(row, what)), what)
            except UnsafeNameError as exc:
                raise ReleaseError(f"{table}: row {row.row}: {exc}; nothing was exported") from None


def write_release(source: Corpus | Release | str | os.PathLike, out: str | os.PathLike,
                  speakers: str | Iterable[str] | None = None,
                  progress: Callable[[int, int], None] | None = None) -> ExportSummary:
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
    dtypes are the release's: float64 (float32 values of a corpus widen exactly, so import then export
    gives back the released values rounded to float32), but `text/bert` float32 as released. A Release
    source is copied with its stored arrays (no float32 rounding). Rejected intervals are not written.
    """
    t0 = time.perf_counter()
    if not isinstance(source, (Corpus, Release)):
        folder = Path(source)
        source = Corpus(folder) if (folder / shards.CORPUS_JSON).is_file() else Release(folder)
    out = Path(out)
    m = source.manifest
    m = m[m["status"] != "rejected"]
    wanted = _speaker_filter(speakers)
    if wanted is not None:
        unknown = sorted(wanted - set(m["speaker"]))
        if unknown:
            raise ReleaseError(f"no interval of speaker {', '.join(map(repr, unknown))} to export")
        m = m[m["speaker"].isin(wanted)]
    bad = m[~m["split"].isin(SPLITS) & ~m["dataset"].isin(SPLITS)]
    if len(bad):
        raise ReleaseError(f"interval {bad['interval_id'].iloc[0]!r} has split {bad['split'].iloc[0]!r}: the "
                           f"released tables allow only {', '.join(SPLITS)} (run `pats split` first)")
    _check_names(m, source.path / (shards.MANIFEST if isinstance(source, Corpus) else RELEASE_TABLE))
    plan = [(row, _keys_of(row)) for _, row in m.iterrows()]
    written = sorted({k for _, keys in plan for k in keys}, key=lambda k: list(RELEASE_DTYPES).index(k)
                     if k in RELEASE_DTYPES else len(RELEASE_DTYPES))
    missing = [str(row["interval_id"]) for row, keys in plan if set(keys) != set(written)]
    originals = _original_fields(source, set(m["interval_id"]))
    try:
        (out / PROCESSED).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReleaseError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if progress:
        progress(0, len(plan))
    main, transforms = [], []
    for i, (row, keys) in enumerate(plan):
        iid, speaker = str(row["interval_id"]), str(row["speaker"])
        folder = out / PROCESSED / speaker
        folder.mkdir(exist_ok=True)
        arrays, words = _release_arrays(source, iid, keys)
        _write_interval(folder / f"{iid}.h5", arrays, words)
        (transforms if "|" in iid else main).append(_table_row(row, originals.get(iid)))
        if progress:
            progress(i + 1, len(plan))
    for rows, name in ((main, RELEASE_TABLE), (transforms, TRANSFORMS_TABLE)):
        shards.write_csv_atomic(pd.DataFrame(rows, columns=list(RELEASE_COLUMNS)), out / name)
    _write_missing(out / MISSING_FILE, missing)
    return ExportSummary(intervals=len(plan), missing=len(missing), keys=written,
                         seconds=time.perf_counter() - t0)


__all__ = [
    "Release", "ReleaseError", "UnsafePickleError", "ExportSummary", "import_release", "write_release",
    "read_meta", "write_meta", "read_missing", "unpickle_words", "pickle_words", "timestamp",
    "RELEASE_COLUMNS", "RELEASE_KEYS", "RELEASE_DTYPES", "IMPORT_PARAMS",
]
