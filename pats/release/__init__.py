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
`row()`, `read()`, `read_batch()`, `dtype()`, `words()`, `close()`, picklable), in the corpus layout:
arrays in their released dtypes (float64, `text/bert` float32, `text/tokens` int64), `audio/silence` as
one uint8 flag per frame (every other entry of the released array), and the `text/meta` words as the
`text/words/*` arrays (start/end = frames / 15: the release has no word times). It learns each file's
arrays once and keeps that in an index, so opening a folder again reads no interval file, and it reads
rows straight from the files' bytes. PyTables is not needed: `read_meta` reads the fixed-format frame
with h5py, and its pickled `Word` column with a restricted unpickler that runs no code from the file
(`unpickle_words`).

`import_release` turns a release into a corpus of shards (DATASET.md section 3), losslessly unless asked
for float32; `write_release` writes a corpus (or a release) back in the released layout, `text/meta`
included, without PyTables.
"""

from __future__ import annotations

from .export import ExportSummary, export_rows, timestamp, write_release
from .importing import import_release
from .layout import (  # noqa: F401
    ARRAY_KEYS,
    IMPORT_PARAMS,
    IMPORT_PARAMS_FLOAT32,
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
    default_index_dir,
    read_missing,
)
from .read import Release
from .textmeta import (  # noqa: F401  (re-exported)
    META,
    TextMetaError,
    UnsafePickleError,
    pickle_words,
    pytables_group,
    read_meta,
    unpickle_words,
    write_meta,
)

__all__ = [
    "Release",
    "ReleaseError",
    "UnsafePickleError",
    "ExportSummary",
    "import_release",
    "write_release",
    "read_meta",
    "write_meta",
    "read_missing",
    "unpickle_words",
    "pickle_words",
    "timestamp",
    "RELEASE_COLUMNS",
    "RELEASE_KEYS",
    "RELEASE_DTYPES",
    "IMPORT_PARAMS",
    "IMPORT_PARAMS_FLOAT32",
    "ARRAY_KEYS",
    "default_index_dir",
    "export_rows",
]
