"""HDF5 shards: many intervals per file, written atomically, and the corpus manifest derived from them."""

from __future__ import annotations

import json
import os
import zlib
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from . import atomic

if TYPE_CHECKING:
    import pandas as pd
    from numpy.typing import DTypeLike

SCHEMA_VERSION = 1
#: The values of the manifest's `split` column (and of the interval table's `dataset`), the original loader's.
SPLITS: tuple[str, ...] = ("train", "dev", "test")
SHARDS_DIR = "shards"
MANIFEST, REJECTS, CORPUS_JSON, VOCAB = "manifest.csv", "rejects.csv", "corpus.json", "vocab.txt"
_INDEX = "index.json"
_STR = h5py.string_dtype("utf-8")
_FLUSH_BYTES = 64 << 20  # a writer holds at most this much before appending it to the file

#: Every array key of a shard: (group sharing offsets, shape of one row, dtype, rows per chunk).
#: Arrays of one group have the same length for every interval and one offset column in the manifest.
KEYS: dict[str, tuple[str, tuple[int, ...], DTypeLike, int]] = {
    "pose/data": ("pose", (104,), np.float32, 128),
    "pose/normalize": ("pose", (104,), np.float32, 128),
    "pose/confidence": ("pose", (104,), np.float32, 128),
    "audio/log_mel_400": ("log_mel_400", (64,), np.float32, 512),
    "audio/log_mel_512": ("log_mel_512", (128,), np.float32, 256),
    "audio/silence": ("silence", (), np.uint8, 4096),
    "text/tokens": ("tokens", (), np.int32, 4096),
    "text/bert": ("bert", (768,), np.float32, 64),
    "text/w2v": ("w2v", (300,), np.float32, 128),
    "text/words/word": ("words", (), _STR, 1024),
    "text/words/start": ("words", (), np.float64, 1024),
    "text/words/end": ("words", (), np.float64, 1024),
    "text/words/start_frame": ("words", (), np.int32, 1024),
    "text/words/end_frame": ("words", (), np.int32, 1024),
}
GROUPS: tuple[str, ...] = tuple(dict.fromkeys(g for g, *_ in KEYS.values()))
GROUP_KEYS: dict[str, list[str]] = {g: [k for k, v in KEYS.items() if v[0] == g] for g in GROUPS}
#: The modality each group belongs to; a missing modality leaves all its groups empty.
MODALITY: dict[str, str] = {
    "pose": "pose",
    "log_mel_400": "audio",
    "log_mel_512": "audio",
    "silence": "audio",
    "tokens": "text",
    "bert": "text",
    "w2v": "text",
    "words": "text",
}
#: Wider dtypes a shard may hold a key in, declared in its `dtypes` attribute (and in corpus.json): a
#: lossless import of the PATS release keeps its float64 arrays and int64 tokens.
WIDE_DTYPES: dict[str, tuple[type, ...]] = {
    **{k: (np.float64,) for k, v in KEYS.items() if v[2] is np.float32},
    "text/tokens": (np.int64,),
}
#: Groups that a corpus may lack entirely (ingest computes no BERT or word2vec features; an import of the
#: PATS release has them): length 0 for every interval, and reading them is an error, not an empty array.
OPTIONAL_GROUPS: tuple[str, ...] = ("bert", "w2v")
#: Manifest columns, in order. `<group>_offset` / `<group>_length` locate each group's rows in the shard.
MANIFEST_COLUMNS: tuple[str, ...] = (
    "row",
    "interval_id",
    "speaker",
    "video",
    "dataset",
    "split",
    "start",
    "end",
    "duration",
    "status",
    "missing",
    "shard",
    "n_frames",
    "fps_source",
    "audio_sr",
) + tuple(f"{g}_{k}" for g in GROUPS for k in ("offset", "length"))


def checksum(array: np.ndarray) -> str:
    """CRC-32 (hex) of an array's bytes (strings as UTF-8, NUL-separated): detects damage, cheaply."""
    data: bytes | memoryview
    if array.dtype.kind in "OUS":
        data = "\x00".join(str(x) for x in array.tolist()).encode()
    else:
        data = np.ascontiguousarray(array).data
    return f"{zlib.crc32(data):08x}"


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def key_dtypes(declared: dict | str | None = None) -> dict[str, np.dtype]:
    """The dtype of every numeric key under a `dtypes` declaration ({key: name}, or its JSON); the schema's
    dtype for a key not declared. ValueError names a key or dtype the schema does not allow."""
    if isinstance(declared, (str, bytes)):
        try:
            declared = json.loads(declared)
        except ValueError:
            raise ValueError(f"dtypes {declared!r:.80} is not JSON") from None
    declared = dict(declared or {})
    out = {k: np.dtype(v[2]) for k, v in KEYS.items() if v[2] is not _STR}
    for key, name in declared.items():
        try:
            dtype = np.dtype(name)
        except TypeError:
            raise ValueError(f"dtypes: {name!r} is not a dtype (key {key!r})") from None
        allowed = [np.dtype(KEYS[key][2])] + [np.dtype(d) for d in WIDE_DTYPES.get(key, ())] if key in out else []
        if dtype not in allowed:
            raise ValueError(f"dtypes: {key!r} cannot be {dtype} (allowed: {', '.join(map(str, allowed)) or 'none'})")
        out[key] = dtype
    return out


class ShardWriter:
    """Appends intervals to a new shard; the file appears under its final name only when complete."""

    def __init__(self, path: str | os.PathLike, attrs: dict, dtypes: dict[str, DTypeLike] | None = None):
        """`dtypes`: keys held in a wider dtype than the schema's ({key: dtype}, from WIDE_DTYPES)."""
        self.path = Path(path)
        declared = {k: np.dtype(v).name for k, v in (dtypes or {}).items()}
        self._dtypes = key_dtypes(declared)
        self.tmp = atomic.partial_path(self.path)
        self.tmp.unlink(missing_ok=True)
        # Built in memory and written out by plain file writes in close(): on a full disk or a failing device
        # HDF5 cannot close a file it writes itself (its close keeps failing and the process hangs at exit),
        # while a failed os.write is an ordinary OSError. A shard is about an hour of one speaker: ~100-200 MB.
        self._h5 = h5py.File(self.tmp.name, "w", driver="core", backing_store=False, libver=("v110", "v110"))
        for name, value in attrs.items():
            self._h5.attrs[name] = value if not isinstance(value, dict) else json.dumps(value, sort_keys=True)
        self._h5.attrs["schema_version"] = SCHEMA_VERSION
        if declared:
            self._h5.attrs["dtypes"] = json.dumps(declared, sort_keys=True)
        self._sizes = {g: 0 for g in GROUPS}
        for key, (_, shape, dtype, chunk) in KEYS.items():
            self._h5.create_dataset(
                key,
                shape=(0,) + shape,
                maxshape=(None,) + shape,
                dtype=self._dtypes.get(key, dtype),
                chunks=(chunk,) + shape,
                track_times=False,
            )
        self._records: list[dict] = []
        self._pending: dict[str, list[np.ndarray]] = {key: [] for key in KEYS}
        self._pending_bytes = 0

    def add(self, record: dict, arrays: dict[str, np.ndarray]) -> dict:
        """Append one interval's arrays (any subset of KEYS; absent groups get length 0); returns the record stored.

        `record["checksums"]`, if given, must hold `checksum()` of every array (a worker computes them).
        """
        record = dict(record)
        given = record.get("checksums")
        sums = {}
        for group in GROUPS:
            keys = GROUP_KEYS[group]
            present = [k for k in keys if k in arrays]
            if present and len(present) != len(keys):
                raise ValueError(f"group {group!r} needs all of {keys}, got {present}")
            n = len(arrays[present[0]]) if present else 0
            for key in present:
                a = np.asarray(arrays[key])
                if key in self._dtypes and a.dtype != self._dtypes[key]:
                    a = a.astype(self._dtypes[key])  # so the checksum is that of the bytes stored
                if len(a) != n:
                    raise ValueError(f"{key}: {len(a)} rows, expected {n} like the rest of group {group!r}")
                sums[key] = given[key] if given is not None else checksum(a)
                self._pending[key].append(a)
                self._pending_bytes += a.nbytes
            record[f"{group}_offset"], record[f"{group}_length"] = self._sizes[group], n
            self._sizes[group] += n
        record["checksums"] = sums
        self._records.append(record)
        if self._pending_bytes > _FLUSH_BYTES:
            self._flush()
        return record

    def _flush(self) -> None:
        # Appending many intervals at once: one resize and one write per dataset, not per interval.
        for key, parts in self._pending.items():
            if parts:
                ds = self._h5[key]
                a = np.concatenate(parts) if len(parts) > 1 else parts[0]
                ds.resize(len(ds) + len(a), axis=0)
                ds[len(ds) - len(a) :] = a
                parts.clear()
        self._pending_bytes = 0

    def close(self) -> None:
        """Write the index, flush to disk and move the file to its final name."""
        self.commit(self.finish())

    def finish(self) -> bytes:
        """Write the index and return the finished file's bytes, for `commit` (which needs no HDF5, so it can
        run in a thread while the caller goes on)."""
        self._flush()
        self._h5.create_dataset(_INDEX, data=json.dumps(self._records, sort_keys=True), dtype=_STR, track_times=False)
        self._h5.flush()
        image = self._h5.id.get_file_image()
        self._h5.close()
        return image

    def commit(self, image: bytes) -> None:
        """Write `image` (from `finish`) to disk, flush it and move the file to its final name."""
        try:
            with open(self.tmp, "wb") as f:
                f.write(image)
                f.flush()
                os.fsync(f.fileno())
        except BaseException:
            self.tmp.unlink(missing_ok=True)
            raise
        os.replace(self.tmp, self.path)
        _fsync_dir(self.path.parent)

    def abort(self) -> None:
        """Discard the partial shard."""
        try:
            if self._h5.id.valid:
                self._h5.close()
        finally:
            self.tmp.unlink(missing_ok=True)


def read_shard_index(path: str | os.PathLike | h5py.File) -> tuple[dict, list[dict]]:
    """The attributes and the interval records of a complete shard (a path, or a file open for reading)."""
    with nullcontext(path) if isinstance(path, h5py.File) else h5py.File(path, "r") as h5:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in h5.attrs.items()}
        records = json.loads(h5[_INDEX][()].decode() if isinstance(h5[_INDEX][()], bytes) else h5[_INDEX][()])
    return attrs, records


def manifest_frame(records: list[dict] | dict[str, object]) -> pd.DataFrame:
    """The manifest: one row per input-table row, in row order, with the documented columns (from records,
    or from columns)."""
    import pandas as pd  # imported here: `from pats import PATSDataset` does not need pandas

    df = pd.DataFrame(records)
    for col in MANIFEST_COLUMNS:
        if col not in df.columns:
            df[col] = pd.NA
    df = df[list(MANIFEST_COLUMNS)].sort_values("row", kind="stable").reset_index(drop=True)
    counts = ["n_frames", "audio_sr"] + [f"{g}_{k}" for g in GROUPS for k in ("offset", "length")]
    for col in counts:
        df[col] = df[col].fillna(0).astype(np.int64)
    return df


def write_csv_atomic(df: pd.DataFrame, path: str | os.PathLike) -> None:
    """Write a CSV next to its final name and rename it into place."""
    write_text_atomic(df.to_csv(index=False, lineterminator="\n"), path)


def write_text_atomic(text: str, path: str | os.PathLike) -> None:
    """Write a text file next to its final name and rename it into place."""
    atomic.write_text(text, path)
