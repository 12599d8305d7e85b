"""Export to Parquet, for pandas, pyarrow and Hugging Face `datasets`: one file per split (`train.parquet`,
`dev.parquet`, `test.parquet`), one row per usable interval, holding its manifest row and every array as a
list (a 2-D array as a list of fixed-size lists). Needs pyarrow (`pip install 'pats[parquet]'`).

```python
import pandas as pd, numpy as np
df = pd.read_parquet("out/train.parquet")
pose = np.stack(df["pose/normalize"][0])          # (T, 104) float32, what Corpus.read gives
import datasets
ds = datasets.load_dataset("parquet", data_files={"train": "out/train.parquet", "test": "out/test.parquet"})
```
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__, atomic, shards
from .corpus import _TEXT_COLUMNS as _TEXT
from .corpus import Corpus, split_digest
from .shards import SPLITS

if TYPE_CHECKING:
    import pandas as pd

    from .release import Release

#: The file of each split inside the output folder.
PARQUET_FILES: dict[str, str] = {s: f"{s}.parquet" for s in SPLITS}
#: What the files' `pats` key-value metadata names the layout, and its version.
FORMAT, FORMAT_VERSION = "pats-parquet", 1
INSTALL_HINT = "pip install 'pats[parquet]'"
_FLOAT = ("start", "end", "duration", "fps_source")
_BATCH_BYTES = 64 << 20  # array bytes held before a row group is written: bounds memory, ~64 MB row groups


class ParquetError(ValueError):
    """An export to Parquet that cannot be made: pyarrow missing, a bad key, speaker or split."""


def require_pyarrow() -> tuple[ModuleType, ModuleType]:
    """The pyarrow and pyarrow.parquet modules, or ParquetError with the install line."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise ParquetError(f"the parquet layout needs pyarrow, which is not installed: {INSTALL_HINT}") from None
    return pyarrow, pyarrow.parquet


@dataclass
class ParquetSummary:
    """What `write_parquet` wrote."""

    intervals: dict[str, int] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    keys: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def lines(self) -> list[str]:
        """The closing summary, for people."""
        per = ", ".join(f"{s} {n}" for s, n in self.intervals.items())
        return [
            f"intervals written: {sum(self.intervals.values())} ({per})",
            f"files: {', '.join(map(str, self.files))}",
            f"keys: {', '.join(self.keys)}",
            f"time: {self.seconds:.1f} s",
        ]


def _holds(m: pd.DataFrame, key: str) -> np.ndarray:
    """Per manifest row: whether the interval has `key` (its modality not missing; an optional group not empty)."""
    group = shards.KEYS[key][0]
    modality = shards.MODALITY[group]
    missing = np.array([modality in str(v).split(";") for v in m["missing"]], dtype=bool)
    if group in shards.OPTIONAL_GROUPS:
        return ~missing & (m[f"{group}_length"].to_numpy(np.int64) > 0)
    return ~missing


def export_keys(m: pd.DataFrame, keys: Iterable[str] | None = None) -> list[str]:
    """The keys an export writes: those asked for (checked: known, held by some interval of `m`), or every
    key but an optional one (`text/bert`, `text/w2v`) that no interval holds."""
    if keys is None:
        return [k for k in shards.KEYS if shards.KEYS[k][0] not in shards.OPTIONAL_GROUPS or _holds(m, k).any()]
    keys = list(dict.fromkeys(keys))
    unknown = [k for k in keys if k not in shards.KEYS]
    if unknown or not keys:
        raise ParquetError(
            f"unknown key(s) {', '.join(map(repr, unknown)) or '(none given)'}; keys are {', '.join(shards.KEYS)}"
        )
    absent = [k for k in keys if not _holds(m, k).any()]
    if absent:
        raise ParquetError(
            f"no interval to export holds {', '.join(absent)} (ingest computes no text/bert or "
            "text/w2v; a corpus imported from the PATS release has them)"
        )
    return keys


def _arrow_type(pa: ModuleType, source: Corpus | Release, key: str) -> Any:
    """list<dtype> for a 1-D key, list<fixed_size_list<dtype, F>> for a 2-D one."""
    shape = shards.KEYS[key][1]
    item = pa.string() if key == "text/words/word" else pa.from_numpy_dtype(np.dtype(source.dtype(key)))
    return pa.list_(pa.list_(item, shape[0]) if shape else item)


def _manifest_type(pa: ModuleType, column: str) -> Any:
    return pa.string() if column in _TEXT else pa.float64() if column in _FLOAT else pa.int64()


def _schema(pa: ModuleType, source: Corpus | Release, columns: list[str], keys: list[str], meta: dict) -> Any:
    fields = [pa.field(c, _manifest_type(pa, c)) for c in columns]
    fields += [pa.field(k, _arrow_type(pa, source, k)) for k in keys]
    return pa.schema(fields, metadata={"pats": json.dumps(meta, sort_keys=True)})


def _array_column(pa: ModuleType, typ: Any, arrays: list[np.ndarray | None]) -> Any:
    """One list column from per-row arrays (None: a null cell), without a Python object per value."""
    item = typ.value_type
    lengths = np.array([0 if a is None else len(a) for a in arrays], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    present = [a for a in arrays if a is not None]
    if pa.types.is_fixed_size_list(item):
        width = item.list_size
        flat = (
            np.concatenate([np.ascontiguousarray(a).reshape(-1) for a in present])
            if present
            else np.zeros(0, item.value_type.to_pandas_dtype())
        )
        values = pa.FixedSizeListArray.from_arrays(pa.array(flat, type=item.value_type), width)
    elif pa.types.is_string(item):
        values = pa.array([str(x) for a in present for x in a.tolist()], type=item)
    else:
        flat = np.concatenate(present) if present else np.zeros(0, item.to_pandas_dtype())
        values = pa.array(flat, type=item)
    mask = pa.array([a is None for a in arrays], type=pa.bool_())
    return pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()), values, mask=mask)


def _manifest_column(pa: ModuleType, typ: Any, values: pd.Series) -> Any:
    import pandas as pd

    if pa.types.is_string(typ):
        return pa.array([None if pd.isna(v) else str(v) for v in values.tolist()], type=typ)
    if pa.types.is_floating(typ):
        return pa.array(values.to_numpy(np.float64, na_value=np.nan), type=typ, from_pandas=True)
    return pa.array(values.to_numpy(np.int64), type=typ)


def write_parquet(
    source: Corpus | Release | str | os.PathLike,
    out: str | os.PathLike,
    speakers: str | Iterable[str] | None = None,
    keys: Iterable[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ParquetSummary:
    """Write the usable intervals of `source` (a Corpus, a Release, or the folder of either) as
    `out/<split>.parquet`, one row per interval: its manifest columns, then one list column per key (null
    where the interval lacks the key). A split without intervals gets no file (`datasets` refuses an empty
    split), and one left from an earlier export is removed. Everything is checked before anything is
    written; the files appear under their names only when all are complete."""
    from .release import export_rows

    t0 = time.perf_counter()
    source, m = export_rows(source, speakers, ParquetError)
    out = Path(out)
    if not len(m):
        raise ParquetError(f"{source.path}: no usable interval to export")
    bad = m[~m["split"].isin(SPLITS)]
    if len(bad):
        raise ParquetError(
            f"interval {bad['interval_id'].iloc[0]!r} has split {bad['split'].iloc[0]!r} "
            f"({len(bad)} such): the parquet files are {', '.join(SPLITS)}; give every interval one "
            "with `pats split`"
        )
    keys = export_keys(m, keys)
    pa, pq = require_pyarrow()  # after the checks above, which need no pyarrow
    holds = {k: _holds(m, k) for k in keys}
    columns = [c for c in shards.MANIFEST_COLUMNS if c in m.columns]
    info = getattr(source, "info", {}) or {}
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "pats_version": __version__,
        "rows": "interval",
        "source_format": info.get("format"),
        "schema_version": info.get("schema_version"),
        "split_digest": split_digest(source.manifest),
        "vocab_digest": info.get("vocab_digest"),
        "keys": {
            k: {
                "shape": [None, *shards.KEYS[k][1]],
                "dtype": "str" if k == "text/words/word" else np.dtype(source.dtype(k)).name,
            }
            for k in keys
        },
    }
    schema = _schema(pa, source, columns, keys, meta)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParquetError(f"{out}: cannot create the output folder ({exc.strerror})") from None

    written = {s: int((m["split"] == s).sum()) for s in SPLITS if (m["split"] == s).any()}
    partial = {s: atomic.partial_path(out / PARQUET_FILES[s]) for s in written}
    total, done = len(m), 0
    if progress:
        progress(0, total)
    try:
        for split in written:
            part = m[m["split"] == split]
            rows = np.flatnonzero((m["split"] == split).to_numpy())
            with pq.ParquetWriter(partial[split], schema, compression="snappy") as writer:
                start = 0
                while start < len(part):
                    batch: dict[str, list] = {k: [] for k in keys}
                    size, stop = 0, start
                    while stop < len(part) and (stop == start or size < _BATCH_BYTES):
                        iid = str(part["interval_id"].iloc[stop])
                        for k in keys:
                            a = source.read(iid, k) if holds[k][rows[stop]] else None
                            batch[k].append(a)
                            size += 0 if a is None else a.nbytes
                        stop += 1
                        done += 1
                        if progress:
                            progress(done, total)
                    rows_df = part.iloc[start:stop]
                    arrays = [_manifest_column(pa, schema.field(c).type, rows_df[c]) for c in columns]
                    arrays += [_array_column(pa, schema.field(k).type, batch[k]) for k in keys]
                    writer.write_table(pa.Table.from_arrays(arrays, schema=schema), row_group_size=stop - start)
                    start = stop
        for split, tmp in partial.items():
            os.replace(tmp, out / PARQUET_FILES[split])
    except BaseException:
        for tmp in partial.values():
            tmp.unlink(missing_ok=True)
        raise
    for split in SPLITS:
        if split not in written:
            (out / PARQUET_FILES[split]).unlink(missing_ok=True)  # an earlier export's, now stale
    return ParquetSummary(
        intervals=written, files=[out / PARQUET_FILES[s] for s in written], keys=keys, seconds=time.perf_counter() - t0
    )


def read_parquet_meta(path: str | os.PathLike) -> dict:
    """The `pats` metadata of an exported Parquet file: format, version, each key's shape and dtype."""
    _, pq = require_pyarrow()
    raw = pq.read_schema(path).metadata or {}
    return json.loads(raw.get(b"pats", b"{}"))


__all__ = [
    "write_parquet",
    "export_keys",
    "read_parquet_meta",
    "require_pyarrow",
    "ParquetError",
    "ParquetSummary",
    "PARQUET_FILES",
    "FORMAT",
    "FORMAT_VERSION",
    "INSTALL_HINT",
]
