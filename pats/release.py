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
import io
import json
import math
import os
import pickle
import re
import struct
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
from .raw import parse_time, unsafe, video_key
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
META = "text/meta"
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


class UnsafePickleError(ReleaseError):
    """A pickle in a release file that would call anything but numpy's object-array reconstruction."""


class _BadFrames(ReleaseError):
    """A readable `text/meta` whose frames do not fit the interval."""


# --------------------------------------------------------------------------------------------------------
# The pickled Word column of text/meta: a restricted reader and a writer of the exact released form.
# --------------------------------------------------------------------------------------------------------

class _Refused(Exception):
    """Raised inside the unpickler; turned into UnsafePickleError naming the file."""


class _NDArray:
    """Stands for `numpy.ndarray` inside a pickle: it may only be passed to `_reconstruct`, never called."""

    def __new__(cls, *args, **kwargs):
        raise _Refused("the pickle calls numpy.ndarray directly")


class _ObjectDType:
    """Stands for `numpy.dtype('O')`; accepts (and ignores) the dtype state numpy pickles with it."""

    def __setstate__(self, state: object) -> None:
        if not isinstance(state, tuple):
            raise _Refused("malformed dtype state")


class _ObjectArray:
    """Stands for the array `_reconstruct` makes; BUILD gives it numpy's state, checked before any array exists.

    numpy's own `ndarray.__setstate__` trusts the state: a list shorter than the shape crashes the
    process. So the state is validated here and the array is built from the list of str afterwards.
    """

    array: np.ndarray | None = None

    def __setstate__(self, state: object) -> None:
        if not (isinstance(state, tuple) and len(state) == 5):
            raise _Refused("malformed ndarray state")
        _version, shape, dtype, fortran, data = state
        if not (isinstance(shape, tuple) and 1 <= len(shape) <= 2
                and all(type(n) is int and n >= 0 for n in shape)):
            raise _Refused(f"array shape {shape!r} is not that of a word column")
        if not isinstance(dtype, _ObjectDType) or not isinstance(fortran, bool):
            raise _Refused("the array is not an object array")
        if not isinstance(data, list) or len(data) != math.prod(shape):
            raise _Refused(f"array data does not match its shape {shape}")
        bad = next((x for x in data if not isinstance(x, str)), None)
        if bad is not None:
            raise _Refused(f"the word column holds a {type(bad).__name__}, not only str")
        flat = np.empty(len(data), dtype=object)
        flat[:] = data
        self.array = flat.reshape(shape)  # numpy pickles object arrays as a C-order list


def _reconstruct(subtype: object, shape: object, code: object) -> _ObjectArray:
    if subtype is not _NDArray or shape != (0,) or code != b"b":
        raise _Refused("unexpected arguments to numpy's _reconstruct")
    return _ObjectArray()


def _dtype(code: object, align: object = False, copy: object = True) -> _ObjectDType:
    if code not in ("O", "O8", "O4"):
        raise _Refused(f"dtype {code!r} is not the object dtype of a word column")
    return _ObjectDType()


#: The only globals a word-column pickle may name (numpy 1.x writes numpy.core, numpy 2 numpy._core).
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy", "ndarray"): _NDArray,
    ("numpy", "dtype"): _dtype,
}


class _WordUnpickler(pickle.Unpickler):
    """Admits only numpy's reconstruction of a 1-D or 2-D object array, replaced by stand-ins that run nothing."""

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise _Refused(f"the pickle names {module}.{name}; only numpy's object-array reconstruction "
                           "is allowed") from None

    def persistent_load(self, pid):
        raise _Refused("the pickle uses a persistent id")


def unpickle_words(data: bytes, where: str = "text/meta") -> np.ndarray:
    """The object array of str pickled in `data` (the Word column of a fixed-format frame), read safely.

    Nothing named in the pickle is imported or called: numpy's reconstruction callables are replaced by
    stand-ins that check the state and build the array from a list of str. Anything else (os.system,
    builtins.eval, a non-str element, a shape that does not match the data) raises UnsafePickleError
    naming `where`; a truncated or garbled pickle raises ReleaseError.
    """
    try:
        obj = _WordUnpickler(io.BytesIO(data)).load()
    except _Refused as exc:
        raise UnsafePickleError(f"{where}: refused to unpickle the Word column: {exc} (nothing was run)") from None
    except Exception as exc:  # noqa: BLE001 - any failure of a damaged pickle is a damaged file
        raise ReleaseError(f"{where}: the Word column cannot be unpickled ({type(exc).__name__}: {exc})") from None
    if not isinstance(obj, _ObjectArray) or obj.array is None:
        raise UnsafePickleError(f"{where}: the Word column's pickle does not hold an array (refused)")
    return obj.array


def _op_text(out: bytearray, text: str) -> None:
    data = text.encode("utf-8")
    if len(data) < 256:
        out += pickle.SHORT_BINUNICODE + bytes([len(data)]) + data
    else:
        out += pickle.BINUNICODE + struct.pack("<I", len(data)) + data


def _op_int(out: bytearray, value: int) -> None:
    out += pickle.BININT1 + bytes([value]) if 0 <= value < 256 else pickle.BININT + struct.pack("<i", value)


def pickle_words(words: Iterable[str]) -> bytes:
    """The pickle of a (W, 1) object array of str, as pandas/PyTables stored the released Word column.

    The opcodes are those of the real release files (protocol 4, numpy 1.x names: `numpy.core.multiarray`
    `_reconstruct`, which numpy 2 still reads), emitted directly so that the output does not depend on the
    numpy installed here: numpy 2's own pickles name `numpy._core`, which numpy < 2 (the original loader's
    environment) cannot import. Only plain str data goes in; this is written only by export.
    """
    words = list(words)
    if not all(isinstance(w, str) for w in words):
        raise TypeError("the Word column must hold only str")
    out = bytearray(pickle.PROTO + b"\x04")
    for module, name in (("numpy.core.multiarray", "_reconstruct"), ("numpy", "ndarray")):
        _op_text(out, module)
        _op_text(out, name)
        out += pickle.STACK_GLOBAL
    _op_int(out, 0)
    out += pickle.TUPLE1 + pickle.SHORT_BINBYTES + b"\x01b" + pickle.TUPLE3 + pickle.REDUCE
    out += pickle.MARK
    _op_int(out, 1)  # state version
    _op_int(out, len(words))
    _op_int(out, 1)
    out += pickle.TUPLE2  # shape (W, 1)
    _op_text(out, "numpy")
    _op_text(out, "dtype")
    out += pickle.STACK_GLOBAL
    _op_text(out, "O8")
    _op_int(out, 0)
    _op_int(out, 1)
    out += pickle.TUPLE3 + pickle.REDUCE + pickle.MARK
    _op_int(out, 3)
    _op_text(out, "|")
    out += pickle.NONE * 3
    for value in (-1, -1, 63):
        _op_int(out, value)
    out += pickle.TUPLE + pickle.BUILD + pickle.NEWFALSE + pickle.EMPTY_LIST
    if words:
        out += pickle.MARK
        for w in words:
            _op_text(out, w)
        out += pickle.APPENDS
    out += pickle.TUPLE + pickle.BUILD + pickle.STOP
    return bytes(out)


# --------------------------------------------------------------------------------------------------------
# text/meta: pandas' fixed-format frame, read and written with h5py.
# --------------------------------------------------------------------------------------------------------

def _text_attr(value: object) -> str | None:
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("utf-8", "replace")
    if isinstance(value, (str, np.str_)):
        return str(value)
    return None


def _read_index(group: h5py.Group, name: str, encoding: str, where: str) -> list:
    node = group.get(name)
    if not isinstance(node, h5py.Dataset):
        raise ReleaseError(f"{where}: text/meta has no {name}")
    kind = _text_attr(node.attrs.get("kind"))
    shape = node.attrs.get("shape")
    if shape is not None and math.prod(np.atleast_1d(shape).tolist()) == 0:  # pandas' sentinel for an empty index
        return []
    values = node[()]
    if kind == "string":
        return [bytes(v).decode(encoding) for v in np.atleast_1d(values)]
    return np.atleast_1d(values).tolist()


def _read_block(node: h5py.Dataset, where: str) -> np.ndarray:
    """A block's values as (rows, items), undoing pandas' `transposed` flag."""
    attrs = node.attrs
    if _text_attr(attrs.get("CLASS")) == "VLARRAY":
        if _text_attr(attrs.get("PSEUDOATOM")) != "object" or len(node) != 1:
            raise ReleaseError(f"{where}: {node.name} is a variable-length array that is not one pickled object")
        stored = unpickle_words(np.asarray(node[0], dtype=np.uint8).tobytes(), where)
    else:
        shape = attrs.get("shape")
        if shape is not None and math.prod(np.atleast_1d(shape).tolist()) == 0:
            stored = np.empty(tuple(np.atleast_1d(shape).tolist()))
        else:
            stored = node[()]
    if stored.ndim != 2:
        raise ReleaseError(f"{where}: {node.name} has {stored.ndim} dimensions, not 2")
    # pandas stores block.values.T (rows, items) and marks it transposed; a frame is DataFrame(stored) then.
    return stored if bool(attrs.get("transposed", False)) else stored.T


def read_meta(h5: h5py.File | h5py.Group, where: str = "") -> pd.DataFrame:
    """The `text/meta` frame of a released interval file, with columns Word (str), start_frame, end_frame.

    Reads pandas' fixed format (group attrs `pandas_type='frame'`, datasets `axis0`, `axis1`,
    `block<i>_items`, `block<i>_values`) with h5py; PyTables is not needed. An object block is a pickled
    numpy array, read by `unpickle_words` (no code from the file runs). `h5` is the interval file or the
    `text/meta` group itself.
    """
    where = where or str(getattr(h5.file, "filename", ""))
    group = h5 if _text_attr(h5.attrs.get("pandas_type")) is not None else h5.get(META)
    if not isinstance(group, h5py.Group):
        raise ReleaseError(f"{where}: no {META} group")
    pandas_type = _text_attr(group.attrs.get("pandas_type"))
    if pandas_type != "frame":
        raise ReleaseError(f"{where}: {META} is not a pandas fixed-format frame (pandas_type {pandas_type!r})")
    encoding = _text_attr(group.attrs.get("encoding")) or "UTF-8"
    try:
        nblocks = int(group.attrs["nblocks"])
        columns = _read_index(group, "axis0", encoding, where)
        n_rows = len(_read_index(group, "axis1", encoding, where))
        data: dict[str, np.ndarray] = {}
        for i in range(nblocks):
            items = _read_index(group, f"block{i}_items", encoding, where)
            node = group.get(f"block{i}_values")
            if not isinstance(node, h5py.Dataset):
                raise ReleaseError(f"{where}: {META} has no block{i}_values")
            values = _read_block(node, where)
            if values.shape != (n_rows, len(items)):
                raise ReleaseError(f"{where}: {META} block{i} is {values.shape}, expected {(n_rows, len(items))}")
            for j, name in enumerate(items):
                data[str(name)] = values[:, j]
        need = ("Word", "start_frame", "end_frame")
        if [c for c in need if c not in data]:
            raise ReleaseError(f"{where}: {META} has columns {columns}, not {list(need)}")
        frame = pd.DataFrame({c: data[c] for c in columns if c in data})
        frame["start_frame"] = frame["start_frame"].astype(np.float64)
        frame["end_frame"] = frame["end_frame"].astype(np.float64)
    except ReleaseError:
        raise
    except (KeyError, ValueError, TypeError, OSError, UnicodeDecodeError) as exc:
        raise ReleaseError(f"{where}: {META} cannot be read ({exc})") from None
    return frame


_H5T = h5py.h5t


def _string_type(size: int, utf8: bool) -> h5py.h5t.TypeStringID:
    """A fixed-length, NUL-terminated string type, as PyTables writes (h5py's default pads with NULs)."""
    tid = _H5T.C_S1.copy()
    tid.set_size(max(1, size))
    tid.set_strpad(_H5T.STR_NULLTERM)
    tid.set_cset(_H5T.CSET_UTF8 if utf8 else _H5T.CSET_ASCII)
    return tid


def _set_attr_text(obj: h5py.HLObject, name: str, value: str, utf8: bool = True) -> None:
    data = value.encode("utf-8")
    tid = _string_type(len(data), utf8)
    attr = h5py.h5a.create(obj.id, name.encode(), tid, h5py.h5s.create(h5py.h5s.SCALAR))
    attr.write(np.array(data, dtype=f"S{max(1, len(data))}"), mtype=tid)


def _set_attr_empty_title(obj: h5py.HLObject) -> None:
    h5py.h5a.create(obj.id, b"TITLE", _string_type(1, True), h5py.h5s.create(h5py.h5s.NULL))


def _set_attr_bool(obj: h5py.HLObject, name: str, value: bool) -> None:
    # PyTables stores a numpy bool as an 8-bit HDF5 bitfield.
    attr = h5py.h5a.create(obj.id, name.encode(), _H5T.STD_B8LE, h5py.h5s.create(h5py.h5s.SCALAR))
    attr.write(np.array(int(value), dtype=np.uint8), mtype=_H5T.STD_B8LE)


def _pytables_node(obj: h5py.HLObject, cls: str, version: str) -> None:
    _set_attr_text(obj, "CLASS", cls)
    _set_attr_empty_title(obj)
    _set_attr_text(obj, "VERSION", version)


def _pytables_group(group: h5py.Group) -> None:
    """The attributes PyTables gives a group it creates (the released `text` and `text/meta` groups have them)."""
    _pytables_node(group, "GROUP", "1.0")


def _array_node(group: h5py.Group, name: str, data: np.ndarray, tid=None) -> h5py.Dataset:
    tid = tid or h5py.h5t.py_create(data.dtype)
    space = h5py.h5s.create_simple(data.shape)
    dsid = h5py.h5d.create(group.id, name.encode(), tid, space)
    dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(data), mtype=tid)
    node = h5py.Dataset(dsid)
    _pytables_node(node, "ARRAY", "2.4")
    _set_attr_text(node, "FLAVOR", "numpy")
    _set_attr_bool(node, "transposed", True)
    return node


def _index_node(group: h5py.Group, name: str, values: list) -> None:
    if values and all(isinstance(v, str) for v in values):
        encoded = [v.encode("utf-8") for v in values]
        size = max(1, max(len(e) for e in encoded))
        node = _array_node(group, name, np.array(encoded, dtype=f"S{size}"), _string_type(size, False))
        kind = "string"
    else:
        node = _array_node(group, name, np.asarray(values, dtype=np.int64))
        kind = "integer"
    _set_attr_text(node, "kind", kind)
    _set_attr_text(node, "name", "N.", utf8=False)  # pickle protocol 0 of None: PyTables unpickles ASCII attrs


def write_meta(parent: h5py.Group, words: Iterable[str], start_frame: Iterable[float],
               end_frame: Iterable[float], name: str = "meta") -> h5py.Group:
    """Write a word table as `parent/name` in the layout `pandas.read_hdf(path, "text/meta")` reads.

    This is pandas' fixed format as PyTables writes it, reproduced with h5py node for node: group attrs
    CLASS/TITLE/VERSION, `pandas_type='frame'`, `pandas_version='0.15.2'`, `encoding='UTF-8'`,
    `errors='strict'`, `ndim=2`, `nblocks=2`, `<node>_variety='regular'`; `axis0` (column names, S11),
    `axis1` (RangeIndex, int64), `block0_items` ['Word'] with `block0_values` a one-row VLArray of uint8
    holding the **pickled** (W, 1) object array of the words (`pickle_words`), and `block1_items`
    ['start_frame', 'end_frame'] with `block1_values` (W, 2) float64. Writing that pickle is what the
    released format is: only export writes one, with plain str data. `W` must be at least 1 (an interval
    without words has no `text/meta` in the release: it is listed missing).
    """
    words = [str(w) for w in words]
    frames = np.column_stack([np.asarray(list(start_frame), np.float64), np.asarray(list(end_frame), np.float64)])
    if not words or frames.shape != (len(words), 2):
        raise ValueError("write_meta needs at least one word and one start and end frame per word")
    group = parent.create_group(name)
    _pytables_group(group)
    for attr in ("axis0", "axis1", "block0_items", "block1_items"):
        _set_attr_text(group, f"{attr}_variety", "regular")
    _set_attr_text(group, "encoding", "UTF-8")
    _set_attr_text(group, "errors", "strict")
    group.attrs["nblocks"] = np.int64(2)
    group.attrs["ndim"] = np.int64(2)
    _set_attr_text(group, "pandas_type", "frame")
    _set_attr_text(group, "pandas_version", "0.15.2")
    _index_node(group, "axis0", ["Word", "start_frame", "end_frame"])
    _index_node(group, "axis1", list(range(len(words))))
    _index_node(group, "block0_items", ["Word"])
    # A PyTables VLArray: extendible, chunked 1-D vlen uint8 with one row, the pickle. PyTables chunks it
    # (65536,), which stores a 1 MiB chunk per file; one row per chunk reads the same and stores 16 bytes.
    vl = group.create_dataset("block0_values", shape=(1,), maxshape=(None,), chunks=(1,),
                              dtype=h5py.vlen_dtype(np.uint8))
    vl[0] = np.frombuffer(pickle_words(words), dtype=np.uint8)
    _pytables_node(vl, "VLARRAY", "1.4")
    _set_attr_text(vl, "PSEUDOATOM", "object")
    _set_attr_bool(vl, "transposed", True)
    _index_node(group, "block1_items", ["start_frame", "end_frame"])
    _array_node(group, "block1_values", frames)
    return group


# --------------------------------------------------------------------------------------------------------
# Reading a release.
# --------------------------------------------------------------------------------------------------------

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
                reject("unsafe_name", f"{bad[0]} {rec[bad[0]]!r} {bad[1]}", "row rejected")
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
                    text["words"] = len(_read_index(h5[META], "axis1", "UTF-8", f"{self.path / rel}"))
            except ReleaseError as exc:  # a refused pickle included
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
                _pytables_group(text)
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
