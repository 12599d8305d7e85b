"""Reading an ingested corpus: the manifest, the rejects, and any array of any interval."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

if TYPE_CHECKING:
    import pandas as pd

from . import shards
from .vocab import Vocabulary


class CorpusError(ValueError):
    """A corpus folder that cannot be read, or a request for something it does not hold."""


_TEXT_COLUMNS = ("interval_id", "speaker", "video", "dataset", "split", "status", "missing", "shard")


def read_manifest(path: str | os.PathLike) -> pd.DataFrame:
    """A manifest CSV with its documented dtypes: ids and names as strings (never NaN), numbers as numbers."""
    import pandas as pd  # imported on first use: `import pats` and `from pats import PATSDataset` stay light

    numeric = [c for c in shards.MANIFEST_COLUMNS if c not in _TEXT_COLUMNS]
    df = pd.read_csv(
        path, dtype={c: str for c in _TEXT_COLUMNS}, keep_default_na=False, na_values={c: [""] for c in numeric}
    )
    for col in shards.MANIFEST_COLUMNS:  # a group added since the corpus was made: empty everywhere
        if col not in df.columns and col.endswith(("_offset", "_length")):
            df[col] = 0
    return df


class _ChunkReader:
    """Rows of an uncompressed chunked dataset, read with os.preadv at the chunks' file offsets.

    h5py costs tens of microseconds a slice in Python and HDF5 bookkeeping; a 64-frame window is one or
    two chunks, so reading their bytes straight into a numpy array is several times faster.
    """

    def __init__(self, ds: h5py.Dataset, fd: int):
        self.fd, self.rows, self.dtype = fd, ds.chunks[0], ds.dtype
        self.row_shape = ds.shape[1:]
        self.row_bytes = ds.dtype.itemsize * int(np.prod(self.row_shape, dtype=np.int64))
        self.offsets = np.full(-(-ds.shape[0] // self.rows), -1, dtype=np.int64)
        for i in range(ds.id.get_num_chunks()):
            info = ds.id.get_chunk_info(i)
            self.offsets[info.chunk_offset[0] // self.rows] = info.byte_offset
        if (self.offsets < 0).any():
            raise ValueError("unallocated chunks")
        # Runs of chunks that follow each other in the file (a writer appends each flush's chunks together):
        # rows inside one run are one byte range, so a window is one read however many chunks it touches.
        breaks = np.flatnonzero(np.diff(self.offsets) != self.rows * self.row_bytes) + 1
        first = np.concatenate([[0], breaks]).astype(np.int64)
        self.run_row = first * self.rows
        self.run_byte = self.offsets[first] if len(self.offsets) else np.zeros(0, np.int64)

    @staticmethod
    def usable(ds: h5py.Dataset) -> bool:
        """Whether the raw chunk bytes are the values: chunked, no filters, a plain numeric dtype."""
        return ds.chunks is not None and not ds._filters and ds.dtype.kind in "fiub" and ds.chunks[1:] == ds.shape[1:]

    def read(self, a: int, b: int) -> np.ndarray:
        """Rows [a, b) as a new array: the exact bytes of each chunk the rows touch (chunks hold whole rows)."""
        out = np.empty((max(b - a, 0),) + self.row_shape, self.dtype)
        view = memoryview(out.reshape(-1).view(np.uint8))  # type: ignore[arg-type]  # numpy: __buffer__ on 3.12+ only
        pos, r = 0, a
        while r < b:
            c = r // self.rows
            end = min(b, (c + 1) * self.rows)
            n = (end - r) * self.row_bytes
            os.preadv(self.fd, [view[pos : pos + n]], int(self.offsets[c]) + (r - c * self.rows) * self.row_bytes)
            pos, r = pos + n, end
        return out

    def read_many(self, first: np.ndarray, n: int, out: np.ndarray, slots: Sequence[int]) -> None:
        """Rows [first[i], first[i] + n) into out[slots[i]] for every i (out: C-contiguous, of this dtype)."""
        size = n * self.row_bytes
        flat = memoryview(out.reshape(-1).view(np.uint8))  # type: ignore[arg-type]  # numpy: __buffer__ on 3.12+ only
        first = np.asarray(first, np.int64)
        run = np.searchsorted(self.run_row, first, "right") - 1
        one = run == np.searchsorted(self.run_row, first + (n - 1), "right") - 1
        byte = self.run_byte[run] + (first - self.run_row[run]) * self.row_bytes
        fd, preadv = self.fd, os.preadv
        if one.all():
            for slot, b in zip(slots, byte.tolist()):
                if preadv(fd, [flat[slot * size : (slot + 1) * size]], b) != size:
                    raise OSError(f"short read at byte {b} (a truncated file?)")
            return
        for slot, b, whole, r in zip(slots, byte.tolist(), one.tolist(), first.tolist()):
            if not whole:
                out[slot] = self.read(r, r + n)
            elif preadv(fd, [flat[slot * size : (slot + 1) * size]], b) != size:
                raise OSError(f"short read at byte {b} (a truncated file?)")

    def close(self) -> None:
        """Close the file."""
        os.close(self.fd)


def split_digest(manifest: pd.DataFrame) -> str:
    """A hash of the (interval_id, split) pairs of the ingested intervals, for provenance."""
    ok = manifest[manifest["status"] != "rejected"].sort_values("interval_id")
    text = "\n".join(f"{i}\t{s}" for i, s in zip(ok["interval_id"], ok["split"]))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class IntervalSource:
    """The reading interface a corpus and a released PATS folder share: manifest, rows, words, summary."""

    #: Attributes holding per-process state (open files, caches), emptied when pickled for a worker.
    _per_process: tuple[str, ...] = ("_files", "_readers")
    _noun = "ingested"
    _error: type[Exception] = CorpusError
    path: Path
    manifest: pd.DataFrame
    _files: dict[str, h5py.File]

    def _index_rows(self) -> None:
        ok = self.manifest[self.manifest["status"] != "rejected"]
        self._rows = {iid: i for i, iid in zip(ok.index, ok["interval_id"])}
        self._pid = os.getpid()

    def _same_process(self) -> None:
        """Drop handles and caches inherited from another process (a forked DataLoader worker must not share them)."""
        if os.getpid() != self._pid:
            for name in self._per_process:
                setattr(self, name, type(getattr(self, name))())
            self._pid = os.getpid()

    def intervals(self) -> list[str]:
        """Ids of every usable interval (complete or with a modality missing)."""
        return list(self._rows)

    def row(self, interval_id: str) -> pd.Series:
        """The manifest row of a usable interval."""
        try:
            return self.manifest.loc[self._rows[interval_id]]
        except KeyError:
            raise self._error(f"{self.path}: no {self._noun} interval {interval_id!r}") from None

    def read(self, interval_id: str, key: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows [start, stop) of array `key` of one interval, as numpy."""
        raise NotImplementedError

    def dtype(self, key: str) -> np.dtype:
        """The dtype `read` gives for `key`."""
        raise NotImplementedError

    def read_batch(
        self, interval_ids: list[str], key: str, starts: np.ndarray, out: np.ndarray, slots: Sequence[int] | None = None
    ) -> None:
        """Rows [starts[i], starts[i] + out.shape[1]) of `key` of interval_ids[i] into out[slots[i]] (slots:
        default 0, 1, ...), cast to out's dtype. Every row asked for must exist. Read window by window here;
        the readers override it with faster forms."""
        n = out.shape[1]
        slots = range(len(interval_ids)) if slots is None else slots
        for slot, iid, s in zip(slots, interval_ids, np.asarray(starts).tolist()):
            out[slot] = self.read(iid, key, s, s + n)

    def words(self, interval_id: str) -> pd.DataFrame:
        """The word table of an interval: word, start, end (s from the interval start), start_frame, end_frame."""
        import pandas as pd

        cols = ("word", "start", "end", "start_frame", "end_frame")
        return pd.DataFrame({c: self.read(interval_id, f"text/words/{c}") for c in cols})

    def summary(self) -> pd.DataFrame:
        """Intervals, hours and pose frames per speaker and split, with a modality missing counted apart."""
        ok = self.manifest[self.manifest["status"] != "rejected"]
        table = ok.groupby(["speaker", "split"]).agg(
            intervals=("interval_id", "size"),
            hours=("duration", lambda d: d.sum() / 3600),
            frames=("n_frames", "sum"),
            partial=("status", lambda s: int((s == "partial").sum())),
        )
        return table.reset_index()

    def close(self) -> None:
        """Close the open files."""
        for reader in getattr(self, "_readers", {}).values():
            if reader is not None:
                reader.close()
        for f in self._files.values():
            f.close()
        self._files.clear()
        if hasattr(self, "_readers"):
            self._readers.clear()

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for name in self._per_process:
            state[name] = type(state[name])()
        return state


class Corpus(IntervalSource):
    """An ingested corpus folder: `manifest` (a DataFrame, one row per input row) and `read(interval_id, key)`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        meta = self.path / shards.CORPUS_JSON
        if not meta.is_file():
            raise CorpusError(f"{self.path}: not a pats corpus (no {shards.CORPUS_JSON}; run `pats ingest` first)")
        self.info: dict = json.loads(meta.read_text(encoding="utf-8"))
        self.manifest = read_manifest(self.path / shards.MANIFEST)
        self._index_rows()
        self._files: dict[str, h5py.File] = {}
        self._readers: dict[tuple[str, str], _ChunkReader | None] = {}
        ok = self.manifest.loc[list(self._rows.values())]
        # Where each interval's groups lie, as plain tuples: a pandas row lookup per read costs ~50 us.
        columns = [ok["shard"].to_numpy(), ok["missing"].to_numpy()] + [
            ok[f"{g}_{k}"].to_numpy(np.int64) for g in shards.GROUPS for k in ("offset", "length")
        ]
        self._spans = {iid: tuple(col[i] for col in columns) for i, iid in enumerate(ok["interval_id"])}
        self._in_shard: dict[str, list[str]] = {}
        for iid, span in self._spans.items():
            self._in_shard.setdefault(span[0], []).append(iid)
        # The same as arrays, for batches: interval position, its shard's number, each group's offset and length.
        self._pos = {iid: i for i, iid in enumerate(ok["interval_id"])}
        self._shard_names = sorted(self._in_shard)
        number = {name: i for i, name in enumerate(self._shard_names)}
        self._shard_of = np.array([number[name] for name in ok["shard"]], np.int64)
        self._offset = (
            np.stack([columns[2 + 2 * g] for g in range(len(shards.GROUPS))], axis=1)
            if len(ok)
            else np.zeros((0, len(shards.GROUPS)), np.int64)
        )
        self._length = (
            np.stack([columns[3 + 2 * g] for g in range(len(shards.GROUPS))], axis=1)
            if len(ok)
            else np.zeros((0, len(shards.GROUPS)), np.int64)
        )
        self._dtypes: dict[str, np.dtype] | None = None

    @property
    def rejects(self) -> pd.DataFrame:
        """Every rejection: row, interval_id, modality, file, code, reason, action."""
        import pandas as pd

        return pd.read_csv(self.path / shards.REJECTS, dtype=str, keep_default_na=False)

    @property
    def vocab(self) -> Vocabulary:
        """The word vocabulary behind `text/tokens`."""
        return Vocabulary.load(self.path / shards.VOCAB)

    @property
    def params(self) -> dict:
        """The feature parameters and settings the corpus was made with."""
        return self.info["params"]

    def dtype(self, key: str) -> np.dtype:
        """The dtype of `key` in this corpus: the schema's, or the wider one corpus.json declares (an import
        of the PATS release keeps float64)."""
        if key not in shards.KEYS:
            raise CorpusError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        if self._dtypes is None:
            try:
                self._dtypes = shards.key_dtypes(self.info.get("dtypes"))
            except ValueError as exc:
                raise CorpusError(f"{self.path / shards.CORPUS_JSON}: {exc}") from None
        return self._dtypes.get(key, np.dtype(object))

    def _file(self, name: str) -> h5py.File:
        self._same_process()
        if name not in self._files:
            self._files[name] = self._open(name)
        return self._files[name]

    def _open(self, name: str) -> h5py.File:
        """A shard, checked to hold this manifest's intervals where it says: an ingest may have rewritten it."""
        where = f"{self.path}: {shards.SHARDS_DIR}/{name}"
        again = "if an ingest is writing to this folder, open the corpus again when it has finished"
        try:
            h5 = h5py.File(self.path / shards.SHARDS_DIR / name, "r")
            records = shards.read_shard_index(h5)[1]
        except (OSError, KeyError, ValueError) as exc:
            raise CorpusError(f"{where} cannot be read ({exc}); {again}") from None
        stored = {
            r["interval_id"]: tuple(r[f"{g}_{k}"] for g in shards.GROUPS for k in ("offset", "length"))
            for r in records
            if r.get("status") != "rejected"
        }
        if any(stored.get(iid) != self._spans[iid][2:] for iid in self._in_shard.get(name, [])):
            h5.close()
            raise CorpusError(
                f"{where} no longer holds the intervals of the manifest read when the corpus was opened; {again}"
            )
        return h5

    def _reader(self, shard: str, key: str) -> _ChunkReader | None:
        if (shard, key) not in self._readers:
            ds = self._file(shard)[key]
            reader = None
            if _ChunkReader.usable(ds):
                try:
                    reader = _ChunkReader(ds, os.dup(ds.file.id.get_vfd_handle()))  # the very file checked by _open
                except (ValueError, OSError):
                    reader = None
            self._readers[(shard, key)] = reader
        return self._readers[(shard, key)]

    def read(self, interval_id: str, key: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows [start, stop) of array `key` (e.g. "pose/normalize") of one interval, as numpy."""
        if key not in shards.KEYS:
            raise CorpusError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        try:
            span = self._spans[interval_id]
        except KeyError:
            raise CorpusError(f"{self.path}: no ingested interval {interval_id!r}") from None
        group = shards.KEYS[key][0]
        g = 2 + 2 * shards.GROUPS.index(group)
        offset, length = int(span[g]), int(span[g + 1])
        if length == 0 and shards.MODALITY[group] in str(span[1]).split(";"):
            raise CorpusError(f"interval {interval_id!r} has no {shards.MODALITY[group]} (see rejects.csv)")
        if length == 0 and group in shards.OPTIONAL_GROUPS:
            raise CorpusError(
                f"{self.path}: interval {interval_id!r} has no {key} (ingest does not compute it; "
                "a corpus imported from the PATS release has it)"
            )
        stop = length if stop is None else min(stop, length)
        start = min(max(start, 0), stop)
        self._same_process()
        reader = self._reader(span[0], key)
        if reader is not None:
            return reader.read(offset + start, offset + stop)
        ds = self._file(span[0])[key]
        window = slice(offset + start, offset + stop)
        if h5py.check_string_dtype(ds.dtype):
            return np.array(ds.asstr()[window], dtype=str)
        return ds[window]

    def read_batch(
        self, interval_ids: list[str], key: str, starts: np.ndarray, out: np.ndarray, slots: Sequence[int] | None = None
    ) -> None:
        """Rows [starts[i], starts[i] + out.shape[1]) of `key` of interval_ids[i] into out[slots[i]] (out
        C-contiguous; slots: default 0, 1, ...), cast to out's dtype: one read a window from the shard file.
        Every row asked for must exist."""
        if key not in shards.KEYS:
            raise CorpusError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
        n = out.shape[1]
        g = shards.GROUPS.index(shards.KEYS[key][0])
        try:
            p = np.fromiter(map(self._pos.__getitem__, interval_ids), np.int64, len(interval_ids))
        except KeyError as exc:
            raise CorpusError(f"{self.path}: no ingested interval {exc.args[0]!r}") from None
        starts = np.asarray(starts, np.int64)
        length = self._length[p, g]
        bad = (starts < 0) | (starts + n > length)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise CorpusError(
                f"{self.path}: rows {starts[j]}-{starts[j] + n} of {key} of {interval_ids[j]!r} "
                f"asked for, it has {length[j]}"
            )
        self._same_process()
        first = self._offset[p, g] + starts
        to_slot = np.arange(len(p)) if slots is None else np.asarray(slots, np.int64)
        shard = self._shard_of[p]
        numbers = np.unique(shard).tolist()
        for number in numbers:
            which = None if len(numbers) == 1 else np.flatnonzero(shard == number)
            name = self._shard_names[number]
            reader = self._reader(name, key)
            rows = first if which is None else first[which]
            to = to_slot if which is None else to_slot[which]
            if reader is None:
                ds = self._file(name)[key]
                for slot, r in zip(to.tolist(), rows.tolist()):
                    out[slot] = ds[r : r + n]
            elif reader.dtype == out.dtype:
                reader.read_many(rows, n, out, to.tolist())
            else:
                tmp = np.empty((len(rows),) + out.shape[1:], reader.dtype)
                reader.read_many(rows, n, tmp, list(range(len(rows))))
                out[to] = tmp
