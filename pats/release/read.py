"""Reading a released PATS folder directly: `Release`, and the index of what its interval files hold."""

from __future__ import annotations

import hashlib
import math
import os
import re
import stat
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np
import pandas as pd

from .. import atomic, shards
from ..alignment import FPS
from ..corpus import IntervalSource
from ..names import unsafe
from ..raw import parse_time
from ..rejects import Reject
from ..rejects import table as rejects_table
from ..vocab import Vocabulary
from .layout import (
    _INDEX_VERSION,
    _OPEN_FDS,
    _OPEN_FILES,
    _WORD_TABLES,
    ARRAY_KEYS,
    IMPORT_PARAMS,
    MISSING_FILE,
    OPTIONAL_KEYS,
    PROCESSED,
    RELEASE_DTYPES,
    RELEASE_KEYS,
    RELEASE_TABLE,
    TRANSFORMS_TABLE,
    ReleaseError,
    _BadFrames,
    _read_table,
    _speaker_filter,
    default_index_dir,
    read_missing,
)
from .textmeta import META, TextMetaError, read_meta

if TYPE_CHECKING:
    from numpy.typing import DTypeLike

# --------------------------------------------------------------------------------------------------------
# What an interval file holds: its "facts", read once and kept in the folder's index.
# --------------------------------------------------------------------------------------------------------


def _word_count(fid: h5py.h5f.FileID) -> tuple[bool, int | None, str | None]:
    """(text/meta is a group, its number of words, why they cannot be counted), from the row index `axis1`
    alone (what `textmeta.word_count` reads), without the high-level h5py objects (they cost ~1 ms a file)."""
    try:
        group = h5py.h5o.open(fid, META.encode())
    except KeyError:
        return False, None, None
    if not isinstance(group, h5py.h5g.GroupID):
        return False, None, None
    try:
        axis = h5py.h5o.open(group, b"axis1")
    except KeyError:
        axis = None
    if not isinstance(axis, h5py.h5d.DatasetID):
        return True, None, f"{META} has no axis1"
    if h5py.h5a.exists(axis, b"shape"):  # pandas' sentinel for an empty index: attribute shape (0,)
        attr = h5py.h5a.open(axis, b"shape")
        value = np.zeros(attr.shape, attr.dtype)
        attr.read(value)
        if math.prod(np.atleast_1d(value).tolist()) == 0:
            return True, 0, None
    return True, (int(axis.shape[0]) if axis.shape else 1), None


def _scan_file(path: Path, facts: dict | None, check_words: bool, where: str) -> dict:
    """The facts of one interval file: every released array's shape, dtype and byte offset (None where it is
    not one contiguous block of a plain numeric dtype), whether it has text/meta and its word count; with
    `check_words`, the outcome of reading and checking its words too (`check`: [] fine, [code, reason]).
    `facts`: what an earlier scan of the unchanged file found."""
    if facts is not None and ("error" in facts or facts["check"] is not None or not check_words):
        return facts
    facts = None if facts is None else dict(facts)  # the words are checked now: a new entry for the index
    try:
        fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY)
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        return {"error": f"cannot be read as HDF5 ({exc})"}
    try:
        if facts is None:
            facts = {"arrays": {}, "meta": False, "words": None, "words_error": None, "check": None}
            for key in ARRAY_KEYS:
                try:
                    obj = h5py.h5o.open(fid, key.encode())
                except KeyError:
                    continue
                if isinstance(obj, h5py.h5d.DatasetID):
                    dtype = obj.dtype
                    plain = dtype.kind in "fiub" and dtype.isnative
                    facts["arrays"][key] = [list(obj.shape), dtype.str, obj.get_offset() if plain else None]
            facts["meta"], facts["words"], facts["words_error"] = _word_count(fid)
            if facts["words_error"]:
                facts["words_error"] = ["release_unreadable", facts["words_error"]]
        if check_words and facts["meta"] and not facts["words_error"]:
            shape = facts["arrays"].get("pose/data", [[0]])[0]
            h5 = h5py.File(fid)
            try:
                _word_table(h5, int(shape[0]) if shape else 0, where)
                facts["check"] = []
            except (ReleaseError, TextMetaError) as exc:  # a refused pickle included
                code = "release_bad_array" if isinstance(exc, _BadFrames) else "release_unreadable"
                facts["check"] = [code, str(exc).replace(f"{where}: ", "")]
        elif check_words:
            facts["check"] = []
    except (OSError, KeyError, ValueError, RuntimeError) as exc:  # a damaged file, whatever h5py makes of it
        return {"error": f"cannot be read as HDF5 ({exc})"}
    finally:
        if fid.valid:
            fid.close()
    return facts


@dataclass
class _Scan:
    lengths: dict[str, int]
    missing: list[str]
    rejects: list[Reject] = field(default_factory=list)


def _judge(facts: dict, row: int, iid: str, rel: str, check_words: bool) -> _Scan:
    """Lengths, missing modalities and rejections of an interval from the facts of its file."""
    scan = _Scan({g: 0 for g in shards.GROUPS}, [])

    def reject(modality: str, code: str, reason: str, action: str = "modality missing") -> None:
        scan.rejects.append(Reject(row, iid, modality, rel, code, reason, action))

    if "error" in facts:
        reject("interval", "release_unreadable", facts["error"], "interval rejected")
        return scan
    arrays = {k: (tuple(shape), dtype) for k, (shape, dtype, _) in facts["arrays"].items()}
    lost = [k for k in RELEASE_KEYS["pose"] if k not in arrays]
    if lost:
        reject("pose", "release_key_missing", f"no {', '.join(lost)}", "interval rejected")
        return scan
    shape = arrays["pose/data"][0]
    n = shape[0] if shape else 0
    wrong = [k for k in RELEASE_KEYS["pose"] if arrays[k][0] != (n, 104)]
    if wrong or n == 0:
        reject(
            "pose",
            "release_bad_array",
            f"{', '.join(wrong) or 'pose/data'}: shape "
            f"{arrays[(wrong or ['pose/data'])[0]][0]}, expected (T, 104) with T > 0",
            "interval rejected",
        )
        return scan
    lengths = {"pose": n}

    problems = []
    for key, cols in (("audio/log_mel_400", 64), ("audio/log_mel_512", 128), ("audio/silence", None)):
        if key not in arrays:
            problems.append(("release_key_missing", f"no {key}"))
            continue
        shape = arrays[key][0]
        if shape[1:] != ((cols,) if cols else ()) or len(shape) != (2 if cols else 1):
            problems.append(("release_bad_array", f"{key}: shape {shape}"))
        else:
            lengths[shards.KEYS[key][0]] = (shape[0] + 1) // 2 if key == "audio/silence" else shape[0]
    if problems:
        reject("audio", problems[0][0], "; ".join(p for _, p in problems))
        scan.missing.append("audio")
        lengths = {g: v for g, v in lengths.items() if shards.MODALITY[g] != "audio"}

    problems = []
    text = {}
    if "text/tokens" not in arrays:
        problems.append(("release_key_missing", "no text/tokens"))
    elif arrays["text/tokens"][0] != (n,):
        problems.append(("release_bad_array", f"text/tokens: shape {arrays['text/tokens'][0]}, expected ({n},)"))
    else:
        text["tokens"] = n
    for key, cols in (("text/bert", 768), ("text/w2v", 300)):
        if key in arrays and arrays[key][0] != (n, cols):
            problems.append(("release_bad_array", f"{key}: shape {arrays[key][0]}, expected ({n}, {cols})"))
        elif key in arrays:
            text[shards.KEYS[key][0]] = n
    if not facts["meta"]:
        problems.append(("release_key_missing", f"no {META}"))
    elif facts["words_error"]:
        problems.append(tuple(facts["words_error"]))
    elif check_words and facts["check"]:
        problems.append(tuple(facts["check"]))
    else:
        text["words"] = int(facts["words"])
    if problems:
        reject("text", problems[0][0], "; ".join(p for _, p in problems))
        scan.missing.append("text")
    else:
        lengths.update(text)
    scan.lengths.update(lengths)
    return scan


_NK = len(ARRAY_KEYS)
_KEY_COLUMN = {k: i for i, k in enumerate(ARRAY_KEYS)}
_DIMS = 4  # dimensions of a shape kept in the index (the released arrays have 1 or 2)


class _Index:
    """The facts of a release folder's interval files (`_scan_file`), one row per file, as numpy columns:
    kept as .npz (no pickles) between runs, and reused for a file while its size and mtime are unchanged."""

    _EMPTY: dict[str, tuple[DTypeLike, tuple[int, ...]]]
    _EMPTY = {
        "rel": ("U1", ()),
        "stamp": (np.int64, (2,)),
        "error": ("U1", ()),
        "ndim": (np.int8, (_NK,)),
        "shape": (np.int64, (_NK, _DIMS)),
        "dtype": ("U1", (_NK,)),
        "offset": (np.int64, (_NK,)),
        "meta": (bool, ()),
        "words": (np.int64, ()),
        "words_error": ("U1", ()),
        "check": ("U1", ()),
    }

    def __init__(self, cols: dict[str, np.ndarray] | None = None):
        self.cols = cols or {k: np.zeros((0,) + shape, dtype) for k, (dtype, shape) in self._EMPTY.items()}
        self.pos = {rel: i for i, rel in enumerate(self.cols["rel"].tolist())}
        self.changed = False

    @classmethod
    def load(cls, path: Path | None) -> _Index:
        if path is None or not path.is_file():
            return cls()
        try:
            with np.load(path, allow_pickle=False) as z:
                if int(z["version"]) != _INDEX_VERSION:
                    return cls()
                cols = {k: z[k] for k in cls._EMPTY}
            n = len(cols["rel"])
            if any(len(v) != n or v.shape[1:] != cls._EMPTY[k][1] for k, v in cols.items()):
                return cls()
        except (OSError, KeyError, ValueError, TypeError):
            return cls()  # a damaged, foreign or older index is rebuilt
        return cls(cols)

    def save(self, path: Path | None) -> None:
        if path is None or not self.changed:
            return
        keep = np.array(sorted(self.pos.values()), np.int64)  # rows a newer scan replaced are dropped
        cols = {k: v[keep] for k, v in self.cols.items()}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic.replacing(path, unique=True, suffix=".npz") as tmp:
                # mypy: **cols might hold savez's allow_pickle; it holds the columns only
                np.savez(tmp, version=np.int64(_INDEX_VERSION), **cols)  # type: ignore[arg-type]
        except OSError:
            pass  # the index only saves time: a folder it cannot be written to costs a rescan next time

    def find(self, rels: list[str], stamps: np.ndarray) -> np.ndarray:
        """The row of each file, -1 where it is not in the index or has changed since."""
        pos = np.fromiter((self.pos.get(r, -1) for r in rels), np.int64, len(rels))
        known = pos >= 0
        if known.any():
            same = (self.cols["stamp"][pos[known]] == stamps[known]).all(axis=1)
            pos[np.flatnonzero(known)[~same]] = -1
        return pos

    def facts(self, i: int) -> dict:
        """Row i as the facts dict of `_scan_file`."""
        c = self.cols
        if c["error"][i]:
            return {"error": str(c["error"][i])}
        arrays = {}
        for k, key in enumerate(ARRAY_KEYS):
            nd = int(c["ndim"][i, k])
            if nd >= 0:
                off = int(c["offset"][i, k])
                arrays[key] = [c["shape"][i, k, :nd].tolist(), str(c["dtype"][i, k]), None if off < 0 else off]
        check = str(c["check"][i])
        words = None if c["words"][i] < 0 else int(c["words"][i])
        return {
            "arrays": arrays,
            "meta": bool(c["meta"][i]),
            "words": words,
            "words_error": str(c["words_error"][i]).split("\t", 1) if c["words_error"][i] else None,
            "check": None if check == "?" else (check.split("\t", 1) if check else []),
        }

    def put(self, items: list[tuple[str, tuple[int, int], dict]]) -> np.ndarray:
        """Add the facts of (rel, stamp, facts) files as new rows (they replace older rows of the same files)."""
        n = len(items)
        new = {
            k: np.zeros((n,) + shape, object if dtype == "U1" else dtype)  # strings: of any length
            for k, (dtype, shape) in self._EMPTY.items()
        }
        new["ndim"][:] = -1
        new["shape"][:] = -1
        new["offset"][:] = -1
        new["words"][:] = -1
        for j, (rel, stamp, facts) in enumerate(items):
            new["rel"][j], new["stamp"][j] = rel, stamp
            new["error"][j] = facts.get("error", "")
            new["dtype"][j] = [""] * _NK
            new["words_error"][j], new["check"][j] = "", "?"
            if "error" in facts:
                new["check"][j] = ""  # an unreadable file has no words to check
                continue
            for key, (shape, dtype, offset) in facts["arrays"].items():
                k = _KEY_COLUMN[key]
                new["ndim"][j, k] = len(shape)
                new["shape"][j, k, : min(len(shape), _DIMS)] = shape[:_DIMS]
                new["dtype"][j, k] = dtype
                new["offset"][j, k] = -1 if offset is None else offset
            new["meta"][j] = facts["meta"]
            new["words"][j] = -1 if facts["words"] is None else facts["words"]
            new["words_error"][j] = "\t".join(facts["words_error"]) if facts["words_error"] else ""
            new["check"][j] = "?" if facts["check"] is None else "\t".join(facts["check"])
        first = len(self.cols["rel"])
        for col in self.cols:
            self.cols[col] = np.concatenate(
                [self.cols[col], new[col].astype(str) if new[col].dtype == object else new[col]]
            )
        rows = np.arange(first, first + n, dtype=np.int64)
        for (rel, _, _), i in zip(items, rows.tolist()):
            self.pos[rel] = i
        self.changed = self.changed or n > 0
        return rows

    def clean(self, rows: np.ndarray, check_words: bool) -> np.ndarray:
        """Which of these files hold every released key in its expected shape, text/meta readable: they need
        no rejection, and their lengths come straight from the shapes."""
        c = self.cols
        nd, sh = c["ndim"][rows], c["shape"][rows]
        k = _KEY_COLUMN
        n = sh[:, k["pose/data"], 0]
        ok = (c["error"][rows] == "") & (n > 0)
        for key in RELEASE_KEYS["pose"]:
            ok &= (nd[:, k[key]] == 2) & (sh[:, k[key], 0] == n) & (sh[:, k[key], 1] == 104)
        for key, cols in (("audio/log_mel_400", 64), ("audio/log_mel_512", 128)):
            ok &= (nd[:, k[key]] == 2) & (sh[:, k[key], 1] == cols)
        ok &= (nd[:, k["audio/silence"]] == 1) & (nd[:, k["text/tokens"]] == 1) & (sh[:, k["text/tokens"], 0] == n)
        for key, cols in (("text/bert", 768), ("text/w2v", 300)):
            ok &= (nd[:, k[key]] == -1) | ((nd[:, k[key]] == 2) & (sh[:, k[key], 0] == n) & (sh[:, k[key], 1] == cols))
        ok &= c["meta"][rows] & (c["words"][rows] >= 0) & (c["words_error"][rows] == "")
        if check_words:
            ok &= c["check"][rows] == ""
        return ok

    def lengths(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The `<group>_length` of clean files (`clean`)."""
        sh, nd, k = self.cols["shape"][rows], self.cols["ndim"][rows], _KEY_COLUMN
        n = sh[:, k["pose/data"], 0]
        out = {g: np.zeros(len(rows), np.int64) for g in shards.GROUPS}
        out.update(
            pose=n,
            log_mel_400=sh[:, k["audio/log_mel_400"], 0],
            log_mel_512=sh[:, k["audio/log_mel_512"], 0],
            silence=(sh[:, k["audio/silence"], 0] + 1) // 2,
            tokens=n,
            words=self.cols["words"][rows].copy(),
        )
        for key in OPTIONAL_KEYS:
            out[shards.KEYS[key][0]] = np.where(nd[:, k[key]] == 2, n, 0)
        return out


_PATS_TIME = re.compile(r"^\S+ (\d+):(\d+):(\d+(?:\.\d*)?)$")


def _seconds(text: str) -> float:
    """`parse_time` of a table field, with the PATS timestamp form (`2019-09-26 00:00:30.866666555`) read
    directly (the same arithmetic, without parse_time's failed float() first)."""
    m = _PATS_TIME.match(text)
    if m is None:
        return parse_time(text)
    h, mi, s = m.groups()
    return int(h) * 3600 + int(mi) * 60 + float(s)


_SAFE_NAME = re.compile(r"[A-Za-z0-9_|\-][A-Za-z0-9_|\-.]{0,199}")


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

    The first time a folder is opened every interval file is opened once (about 1 ms each) to learn its
    arrays' shapes, dtypes and byte offsets and count its words, and with `check_words` (the default) to
    read and check its `text/meta`, pickle included (a few ms more); `check_words=False` only counts the
    words, and a bad `text/meta` then raises ReleaseError when read. What was learnt is kept in an index
    (`index`: True, in `default_index_dir()`; a folder; or False, none), reused for each file while its
    size and modification time are unchanged: later opens read no interval file, only the tables and one
    stat per file. Arrays are read straight from the files' bytes (`os.preadv`), through a per-process
    cache of raw file descriptors. `strict=False`: speakers not in the tables are left out instead of an
    error (the Dataset passes the bases of virtual speakers this way).
    """

    _per_process = ("_files", "_words", "_fds")
    _noun = "readable"
    _error = ReleaseError

    def __init__(
        self,
        path: str | os.PathLike,
        speakers: str | Iterable[str] | None = None,
        check_words: bool = True,
        *,
        strict: bool = True,
        index: bool | str | os.PathLike = True,
    ):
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
        #: Every speaker of the interval tables (before `speakers` selects some).
        self.table_speakers: list[str] = sorted(set(table["speaker"]))
        wanted = _speaker_filter(speakers)
        if wanted is not None:
            unknown = sorted(wanted - set(self.table_speakers))
            if unknown and strict:
                raise ReleaseError(
                    f"{self.path}: no speaker {', '.join(map(repr, unknown))} in the interval tables "
                    f"(speakers: {', '.join(self.table_speakers)})"
                )
            table = table[table["speaker"].isin(wanted)].reset_index(drop=True)
        #: The rows of the interval tables read, as str, with their `row` number.
        self.table: pd.DataFrame = table
        missing_path = self.path / MISSING_FILE
        self.missing_ids: set[str] = set(read_missing(missing_path)) if missing_path.is_file() else set()
        self.info: dict = {"format": "pats-release", "source": "pats-release", "params": IMPORT_PARAMS}
        self._index_path = self._index_file(index)
        self.manifest, self._rejects = self._scan_all()
        self._index_rows()
        self._files: OrderedDict[str, h5py.File] = OrderedDict()
        self._words: OrderedDict[str, dict[str, np.ndarray]] = OrderedDict()
        self._fds: dict[int, int] = {}

    def _index_file(self, index: bool | str | os.PathLike) -> Path | None:
        if index is False or index is None:
            return None
        folder = default_index_dir() if index is True else Path(index)
        key = hashlib.sha256(str(self.path.resolve()).encode("utf-8", "surrogatepass")).hexdigest()[:16]
        return folder / f"release-{key}.npz"

    # -- scanning ---------------------------------------------------------------------------------------
    def _scan_all(self) -> tuple[pd.DataFrame, list[Reject]]:
        t = self.table
        n = len(t)
        rows, iids, speakers = t["row"].to_numpy(np.int64), t["interval_id"].tolist(), t["speaker"].tolist()
        base = os.path.join(str(self.path), "")  # plain strings: a pathlib join per file costs more than its stat
        rejects: list[Reject] = []
        start, end = np.full(n, np.nan), np.full(n, np.nan)
        seen: dict[str, int] = {}
        speaker_ok: dict[str, str | None] = {}
        cand, rels, stamps = [], [], []
        columns = (iids, speakers, t["start_time"].tolist(), t["end_time"].tolist(), t["delta_time"].tolist())
        for i, (row, iid, speaker, t0, t1, delta) in enumerate(zip(rows.tolist(), *columns)):

            def reject(code: str, reason: str, action: str = "interval rejected", file: str = "") -> None:
                rejects.append(Reject(row, iid, "interval", file, code, reason, action))  # noqa: B023  (this row's)

            if speaker not in speaker_ok:
                speaker_ok[speaker] = unsafe(speaker)
            why = None if _SAFE_NAME.fullmatch(iid) and not iid.startswith("..") else unsafe(iid)
            bad = ("interval_id", iid, why) if why else ("speaker", speaker, speaker_ok[speaker])
            if bad[2]:
                reject("unsafe_name", f"{bad[0]} {bad[1]!r:.100} {bad[2]}", "row rejected")
                continue
            if iid in seen:
                reject("duplicate_id", f"interval_id {iid!r} is already used by row {seen[iid]}", "row rejected")
                continue
            seen[iid] = row
            try:
                start[i], end[i] = _seconds(t0), _seconds(t1)
            except ValueError:
                try:
                    start[i], end[i] = 0.0, float(delta)
                except ValueError:
                    reject("bad_row", "neither start_time/end_time nor delta_time can be read", "row rejected")
                    continue
            source = iid.partition("|")[0]
            if iid in self.missing_ids or source in self.missing_ids:
                why = "listed" if iid in self.missing_ids else f"its source interval {source!r} is listed"
                reject("release_listed_missing", f"{why} in {MISSING_FILE}", file=MISSING_FILE)
                continue
            rel = f"{PROCESSED}/{speaker}/{iid}.h5"
            try:
                st = os.stat(base + rel)
            except OSError:
                st = None
            if st is None or not stat.S_ISREG(st.st_mode):
                reject("release_file_missing", f"no file {rel}", file=rel)
                continue
            cand.append(i)
            rels.append(rel)
            stamps.append((st.st_size, st.st_mtime_ns))
        stamps_a = np.array(stamps, np.int64).reshape(-1, 2)
        index = _Index.load(self._index_path)
        pos = index.find(rels, stamps_a)
        todo = [j for j, p in enumerate(pos.tolist()) if p < 0 or (self.check_words and index.cols["check"][p] == "?")]
        if todo:
            scanned = []
            for j in todo:
                path = self.path / rels[j]
                old = index.facts(int(pos[j])) if pos[j] >= 0 else None
                scanned.append((rels[j], tuple(stamps_a[j]), _scan_file(path, old, self.check_words, str(path))))
            pos[todo] = index.put(scanned)
            index.save(self._index_path)
        cand_a = np.array(cand, np.int64)
        lengths = {g: np.zeros(n, np.int64) for g in shards.GROUPS}
        missing = np.full(n, "pose;audio;text", dtype=object)
        clean = index.clean(pos, self.check_words) if len(pos) else np.zeros(0, bool)
        good = index.lengths(pos[clean])
        for g in shards.GROUPS:
            lengths[g][cand_a[clean]] = good[g]
        missing[cand_a[clean]] = ""
        for j in np.flatnonzero(~clean).tolist():  # files with a problem: the rejections, one by one
            i = int(cand_a[j])
            scan = _judge(index.facts(int(pos[j])), int(rows[i]), iids[i], rels[j], self.check_words)
            rejects += scan.rejects
            if scan.lengths["pose"]:
                for g, v in scan.lengths.items():
                    lengths[g][i] = v
                missing[i] = ";".join(scan.missing)
        usable = np.flatnonzero(lengths["pose"][cand_a] > 0) if len(cand_a) else np.zeros(0, np.int64)
        status = np.full(n, "rejected", dtype=object)
        shard = np.full(n, "", dtype=object)
        at = cand_a[usable]
        status[at] = np.where(missing[at] == "", "ok", "partial")
        shard[at] = np.asarray(rels, dtype=object)[usable] if len(usable) else shard[at]
        frame = {
            "row": rows,
            "interval_id": t["interval_id"].to_numpy(object),
            "speaker": t["speaker"].to_numpy(object),
            "video": t["video_fn"].str.split(".").str[0].str.replace(" ", "_", regex=False).to_numpy(object),
            "dataset": t["dataset"].to_numpy(object),
            "split": t["dataset"].to_numpy(object),
            "start": start,
            "end": end,
            "duration": end - start,
            "status": status,
            "missing": missing,
            "shard": shard,
            "n_frames": lengths["pose"],
            "audio_sr": np.zeros(n, np.int64),
        }
        frame.update({f"{g}_length": lengths[g] for g in shards.GROUPS})
        manifest = shards.manifest_frame(frame)
        self._columns(index, pos[usable], at, rels, usable, iids, lengths, missing)
        rejects.sort(key=lambda r: r.row)
        return manifest, rejects

    def _columns(
        self,
        index: _Index,
        pos: np.ndarray,
        at: np.ndarray,
        rels: list[str],
        usable: np.ndarray,
        iids: list[str],
        lengths: dict[str, np.ndarray],
        missing: np.ndarray,
    ) -> None:
        """What reading needs of every usable interval, as arrays: file, byte offset, dtype and entries of
        each released array, the group lengths and missing modalities."""
        c = index.cols
        self._rel: list[str] = [rels[j] for j in usable.tolist()]
        base = os.path.join(str(self.path), "")
        self._paths: list[str] = [base + r for r in self._rel]
        self._stamp = c["stamp"][pos]
        self._pos: dict[str, int] = {iids[i]: p for p, i in enumerate(at.tolist())}
        names = c["dtype"][pos]
        unique, inverse = np.unique(names, return_inverse=True)
        real = [u for u in unique.tolist() if u]
        #: The distinct released dtypes; `_dt` holds an index into it per interval and key (-1: no such array).
        self._dtype_list: list[np.dtype] = [np.dtype(u) for u in real]
        self._dtype_code = {d: k for k, d in enumerate(self._dtype_list)}
        remap = np.array([real.index(u) if u else -1 for u in unique.tolist()], np.int16)
        self._dt = remap[inverse.reshape(names.shape)] if names.size else np.zeros(names.shape, np.int16)
        self._off = np.where(c["ndim"][pos] >= 0, c["offset"][pos], -1)
        self._entries = c["shape"][pos][:, :, 0]
        self._len = (
            np.stack([lengths[g][at] for g in shards.GROUPS], axis=1)
            if len(at)
            else np.zeros((0, len(shards.GROUPS)), np.int64)
        )
        self._miss = [set(m.split(";")) - {""} for m in missing[at].tolist()]
        self._dtypes: dict[str, np.dtype] = {}
        for key, k in _KEY_COLUMN.items():
            g = shards.GROUPS.index(shards.KEYS[key][0])
            used = self._dt[self._len[:, g] > 0, k]
            used = sorted(set(used[used >= 0].tolist()))
            if used:
                self._dtypes[key] = np.result_type(*[self._dtype_list[u] for u in used])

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

    def dtype(self, key: str) -> np.dtype:
        """The dtype `read` gives for `key`: the released one (the widest over the files, float64 for most
        float arrays), but `audio/silence` uint8 and the `text/words/*` arrays those of a corpus."""
        if key not in shards.KEYS:
            raise ReleaseError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        if key == "audio/silence" or key.startswith("text/words/"):
            dtype = shards.KEYS[key][2]
            return np.dtype(object) if dtype is shards._STR else np.dtype(dtype)
        return self._dtypes.get(key, np.dtype(RELEASE_DTYPES[key]))

    def stored(self, interval_id: str) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """The released arrays of an interval as its file holds them: key -> (shape, dtype)."""
        p = self._position(interval_id)
        return {
            key: ((int(self._entries[p, k]),) + tuple(shards.KEYS[key][1]), self._dtype_list[self._dt[p, k]])
            for key, k in _KEY_COLUMN.items()
            if self._dt[p, k] >= 0
        }

    def _position(self, interval_id: str) -> int:
        try:
            return self._pos[interval_id]
        except KeyError:
            raise ReleaseError(f"{self.path}: no readable interval {interval_id!r}") from None

    def _same_process(self) -> None:
        if os.getpid() != self._pid:  # a forked worker: its copies of the parent's descriptors are its own to close
            for fd in self._fds.values():
                try:
                    os.close(fd)
                except OSError:
                    pass
        super()._same_process()

    def close(self) -> None:
        """Close the open files."""
        self._same_process()
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()
        super().close()

    def _fd(self, p: int) -> int:
        fd = self._fds.get(p)
        if fd is None:
            path = self._paths[p]
            try:
                fd = os.open(path, os.O_RDONLY)
            except OSError as exc:
                raise ReleaseError(f"{path}: cannot be opened ({exc.strerror}); open the release again") from None
            st = os.fstat(fd)
            if st.st_size != self._stamp[p, 0] or st.st_mtime_ns != self._stamp[p, 1]:
                os.close(fd)
                raise ReleaseError(f"{path}: changed since the release was opened; open the release again")
            self._fds[p] = fd
            if len(self._fds) > _OPEN_FDS:
                os.close(self._fds.pop(next(iter(self._fds))))
        return fd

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
            p = self._position(interval_id)
            n_frames = int(self._len[p, shards.GROUPS.index("pose")])
            table = _word_table(self._file(self._rel[p]), n_frames, str(self.path / self._rel[p]))
            self._words[interval_id] = table
            while len(self._words) > _WORD_TABLES:
                self._words.popitem(last=False)
        return table

    def _check_request(self, interval_id: str, key: str) -> tuple[int, int]:
        if key not in shards.KEYS:
            raise ReleaseError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        p = self._position(interval_id)
        group = shards.KEYS[key][0]
        length = int(self._len[p, shards.GROUPS.index(group)])
        if length == 0 and shards.MODALITY[group] in self._miss[p]:
            raise ReleaseError(f"interval {interval_id!r} has no {shards.MODALITY[group]} (see rejects)")
        if length == 0 and group in shards.OPTIONAL_GROUPS:
            raise ReleaseError(f"{self.path}: interval {interval_id!r} has no {key} in the release")
        return p, length

    def _pread(self, p: int, key: str, first: int, count: int) -> np.ndarray | None:
        """Entries [first, first + count) of a contiguous released array, straight from the file; None for an
        array stored otherwise (chunked, compressed, not a plain numeric dtype)."""
        k = _KEY_COLUMN[key]
        offset = int(self._off[p, k])
        if offset < 0:
            return None
        out = np.empty((count,) + tuple(shards.KEYS[key][1]), self._dtype_list[self._dt[p, k]])
        size = out.nbytes
        if (
            size
            and os.preadv(
                self._fd(p),
                [memoryview(out.reshape(-1).view(np.uint8))],  # type: ignore[arg-type]
                offset + first * (size // count),
            )
            != size
        ):  # (numpy: __buffer__ on 3.12+ only)
            raise ReleaseError(f"{self._paths[p]}: shorter than its {key} (truncated?); open the release again")
        return out

    def read(self, interval_id: str, key: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows [start, stop) of `key` of one interval, in the corpus layout (see the module docstring).

        Arrays come in their released dtype (float64; `text/bert` float32; `text/tokens` int64), but
        `audio/silence` as uint8, row i being entry 2i of the released `[flag, 0]` array, and `text/words/*`
        from `text/meta`.
        """
        p, length = self._check_request(interval_id, key)
        stop = length if stop is None else min(stop, length)
        start = min(max(start, 0), stop)
        if key.startswith("text/words/"):
            return self._word_frame(interval_id)[key.rsplit("/", 1)[1]][start:stop]
        self._same_process()
        if key == "audio/silence":
            entries = self._pread(p, key, 2 * start, max(2 * (stop - start) - 1, 0))
            if entries is None:
                entries = self._file(self._rel[p])[key][2 * start : 2 * stop]
            return entries[::2].astype(np.uint8)
        x = self._pread(p, key, start, stop - start)
        return self._file(self._rel[p])[key][start:stop] if x is None else x

    def read_batch(
        self, interval_ids: list[str], key: str, starts: np.ndarray, out: np.ndarray, slots: Sequence[int] | None = None
    ) -> None:
        """Rows [starts[i], starts[i] + out.shape[1]) of `key` of interval_ids[i] into out[slots[i]] (out
        C-contiguous; slots: default 0, 1, ...), cast to out's dtype: one read a window from the interval's
        file. Every row asked for must exist."""
        n = out.shape[1]
        slots = list(range(len(interval_ids))) if slots is None else list(slots)
        starts = np.asarray(starts, np.int64)
        if key not in _KEY_COLUMN or key == "audio/silence" or not len(slots):
            for slot, iid, s in zip(slots, interval_ids, starts.tolist()):
                out[slot] = self.read(iid, key, s, s + n)
            return
        self._same_process()
        p = np.fromiter((self._pos.get(i, -1) for i in interval_ids), np.int64, len(interval_ids))
        if (p < 0).any():
            self._position(interval_ids[int(np.flatnonzero(p < 0)[0])])  # raises, naming the interval
        k, g = _KEY_COLUMN[key], shards.GROUPS.index(shards.KEYS[key][0])
        size = out[0].nbytes
        fast = (
            (p >= 0)
            & (self._off[p, k] >= 0)
            & (self._dt[p, k] == self._dtype_code.get(out.dtype, -2))
            & (starts >= 0)
            & (starts + n <= self._len[p, g])
        )
        byte = self._off[p, k] + starts * (size // max(n, 1))
        flat = memoryview(out.reshape(-1).view(np.uint8))  # type: ignore[arg-type]  # numpy: __buffer__ on 3.12+ only
        for slot, pi, b, ok, iid, s in zip(
            slots, p.tolist(), byte.tolist(), fast.tolist(), interval_ids, starts.tolist()
        ):
            if not ok:
                out[slot] = self.read(iid, key, s, s + n)  # the checks and messages of read(), or another dtype
            elif os.preadv(self._fd(pi), [flat[slot * size : (slot + 1) * size]], b) != size:
                raise ReleaseError(f"{self._paths[pi]}: shorter than its {key} (truncated?)")

    def native(self, interval_id: str, key: str) -> np.ndarray:
        """A released array exactly as stored (dtype and layout of the release: float64, `[flag, 0]` silence...)."""
        p, _ = self._check_request(interval_id, key)
        if key.startswith("text/words/"):
            raise ReleaseError(f"{key} is not a released key (see meta())")
        return self._file(self._rel[p])[key][()]

    def meta(self, interval_id: str) -> pd.DataFrame:
        """The released `text/meta` frame (Word, start_frame, end_frame as float64), read safely."""
        p, _ = self._check_request(interval_id, "text/words/word")
        return read_meta(self._file(self._rel[p]), str(self.path / self._rel[p]))


def _word_table(h5: h5py.File, n_frames: int, where: str) -> dict[str, np.ndarray]:
    """`text/meta` as the corpus word arrays, checked: integral frames in [0, T], each word's start <= end."""
    meta = read_meta(h5, where)
    s, e = meta["start_frame"].to_numpy(), meta["end_frame"].to_numpy()
    if not (
        np.isfinite(s).all()
        and np.isfinite(e).all()
        and (s == np.round(s)).all()
        and (e == np.round(e)).all()
        and (s >= 0).all()
        and (e <= n_frames).all()
        and (s <= e).all()
    ):
        raise _BadFrames(f"{where}: {META} frames are not whole frames with 0 <= start <= end <= {n_frames}")
    words = np.array([str(w) for w in meta["Word"]], dtype=str) if len(meta) else np.zeros(0, dtype=str)
    return {
        "word": words,
        "start": s / FPS,
        "end": e / FPS,
        "start_frame": s.astype(np.int32),
        "end_frame": e.astype(np.int32),
    }
