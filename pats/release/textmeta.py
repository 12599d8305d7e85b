"""The `text/meta` word table of the released PATS files, read and written with h5py alone.

PATS stores each interval's words as a pandas frame in PyTables' *fixed* format: plain HDF5 datasets,
except that the `Word` column is a pickled numpy object array. `read_meta` reads it without PyTables,
through a restricted unpickler that admits only a 1-D object array of `str` and runs no code from the
file; `write_meta` writes the same layout (byte-compatible with what pandas reads back).
"""

from __future__ import annotations

import io
import math
import pickle
import struct
from collections.abc import Iterable
from typing import NoReturn

import h5py
import numpy as np
import pandas as pd

from ..corpus import CorpusError

META = "text/meta"


class TextMetaError(CorpusError):
    """A `text/meta` group that cannot be read or written; the message names the file."""


class UnsafePickleError(TextMetaError):
    """A pickle in a release file that would call anything but numpy's object-array reconstruction."""


# --------------------------------------------------------------------------------------------------------
# The pickled Word column of text/meta: a restricted reader and a writer of the exact released form.
# --------------------------------------------------------------------------------------------------------


class _Refused(Exception):
    """Raised inside the unpickler; turned into UnsafePickleError naming the file."""


class _NDArray:
    """Stands for `numpy.ndarray` inside a pickle: it may only be passed to `_reconstruct`, never called."""

    def __new__(cls, *args: object, **kwargs: object) -> NoReturn:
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
        if not (isinstance(shape, tuple) and 1 <= len(shape) <= 2 and all(type(n) is int and n >= 0 for n in shape)):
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

    def find_class(self, module: str, name: str) -> object:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise _Refused(
                f"the pickle names {module}.{name}; only numpy's object-array reconstruction is allowed"
            ) from None

    def persistent_load(self, pid: object) -> NoReturn:
        raise _Refused("the pickle uses a persistent id")


def unpickle_words(data: bytes, where: str = "text/meta") -> np.ndarray:
    """The object array of str pickled in `data` (the Word column of a fixed-format frame), read safely.

    Nothing named in the pickle is imported or called: numpy's reconstruction callables are replaced by
    stand-ins that check the state and build the array from a list of str. Anything else (os.system,
    builtins.eval, a non-str element, a shape that does not match the data) raises UnsafePickleError
    naming `where`; a truncated or garbled pickle raises TextMetaError.
    """
    try:
        obj = _WordUnpickler(io.BytesIO(data)).load()
    except _Refused as exc:
        raise UnsafePickleError(f"{where}: refused to unpickle the Word column: {exc} (nothing was run)") from None
    except Exception as exc:  # noqa: BLE001 - any failure of a damaged pickle is a damaged file
        raise TextMetaError(f"{where}: the Word column cannot be unpickled ({type(exc).__name__}: {exc})") from None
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
        raise TextMetaError(f"{where}: text/meta has no {name}")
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
            raise TextMetaError(f"{where}: {node.name} is a variable-length array that is not one pickled object")
        stored = unpickle_words(np.asarray(node[0], dtype=np.uint8).tobytes(), where)
    else:
        shape = attrs.get("shape")
        if shape is not None and math.prod(np.atleast_1d(shape).tolist()) == 0:
            stored = np.empty(tuple(np.atleast_1d(shape).tolist()))
        else:
            stored = node[()]
    if stored.ndim != 2:
        raise TextMetaError(f"{where}: {node.name} has {stored.ndim} dimensions, not 2")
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
        raise TextMetaError(f"{where}: no {META} group")
    pandas_type = _text_attr(group.attrs.get("pandas_type"))
    if pandas_type != "frame":
        raise TextMetaError(f"{where}: {META} is not a pandas fixed-format frame (pandas_type {pandas_type!r})")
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
                raise TextMetaError(f"{where}: {META} has no block{i}_values")
            values = _read_block(node, where)
            if values.shape != (n_rows, len(items)):
                raise TextMetaError(f"{where}: {META} block{i} is {values.shape}, expected {(n_rows, len(items))}")
            for j, name in enumerate(items):
                data[str(name)] = values[:, j]
        need = ("Word", "start_frame", "end_frame")
        if [c for c in need if c not in data]:
            raise TextMetaError(f"{where}: {META} has columns {columns}, not {list(need)}")
        frame = pd.DataFrame({c: data[c] for c in columns if c in data})
        frame["start_frame"] = frame["start_frame"].astype(np.float64)
        frame["end_frame"] = frame["end_frame"].astype(np.float64)
    except TextMetaError:
        raise
    except (KeyError, ValueError, TypeError, OSError, UnicodeDecodeError) as exc:
        raise TextMetaError(f"{where}: {META} cannot be read ({exc})") from None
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


def pytables_group(group: h5py.Group) -> None:
    """The attributes PyTables gives a group it creates (the released `text` and `text/meta` groups have them)."""
    _pytables_node(group, "GROUP", "1.0")


def _array_node(group: h5py.Group, name: str, data: np.ndarray, tid: h5py.h5t.TypeID | None = None) -> h5py.Dataset:
    tid = tid or h5py.h5t.py_create(data.dtype)
    space = h5py.h5s.create_simple(data.shape)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_obj_track_times(False)  # HDF5's low-level default stamps the time: the same words, other bytes
    dsid = h5py.h5d.create(group.id, name.encode(), tid, space, dcpl=dcpl)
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


def write_meta(
    parent: h5py.Group,
    words: Iterable[str],
    start_frame: Iterable[float],
    end_frame: Iterable[float],
    name: str = "meta",
) -> h5py.Group:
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
    pytables_group(group)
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
    vl = group.create_dataset(
        "block0_values", shape=(1,), maxshape=(None,), chunks=(1,), dtype=h5py.vlen_dtype(np.uint8)
    )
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


def word_count(h5: h5py.File | h5py.Group, where: str = "") -> int:
    """The number of words in `text/meta`, read from its row index without unpickling anything."""
    if META not in h5:
        raise TextMetaError(f"{where}: no {META} group")
    return len(_read_index(h5[META], "axis1", "UTF-8", where))
