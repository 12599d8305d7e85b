"""A released PATS folder into a corpus of shards: `import_release`."""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from .. import __version__, shards
from ..corpus import Corpus
from ..vocab import Vocabulary
from .layout import ARRAY_KEYS, IMPORT_PARAMS, IMPORT_PARAMS_FLOAT32, RELEASE_COLUMNS, RELEASE_TABLE, ReleaseError
from .read import Release

if TYPE_CHECKING:  # pats.ingest imports the audio stack (librosa); it is imported only when importing a release
    from ..ingest import Summary

# --------------------------------------------------------------------------------------------------------
# Import: a release into a corpus of shards.
# --------------------------------------------------------------------------------------------------------


def _group_arrays(
    source: Corpus | Release, interval_id: str, row: pd.Series, dtypes: dict[str, np.dtype]
) -> dict[str, np.ndarray]:
    arrays = {}
    for group in shards.GROUPS:
        if int(row[f"{group}_length"]) > 0:
            for key in shards.GROUP_KEYS[group]:
                x = source.read(interval_id, key)
                arrays[key] = x.astype(dtypes[key], copy=False) if key in dtypes else x
    if "text/words/word" in arrays:
        arrays["text/words/word"] = arrays["text/words/word"].astype(object)
    return arrays


def _as_released(release: Release, interval_id: str) -> dict:
    """What an export needs to give back an interval's released arrays exactly: their dtypes, the length of
    its silence array, and the whole silence array where it is not `[flag, 0]` pairs of 0-255 flags."""
    stored = release.stored(interval_id)
    out: dict = {"dtypes": {k: dtype.str for k, (_, dtype) in stored.items()}}
    if "audio/silence" in stored and int(release.row(interval_id)["silence_length"]):
        entries = np.asarray(release.native(interval_id, "audio/silence"))
        out["silence_entries"] = int(len(entries))
        flags = entries[::2]
        if entries[1::2].any() or (flags < 0).any() or (flags > 255).any():
            out["silence"] = entries.tolist()
    return out


def import_release(
    pats_dir: str | os.PathLike,
    out: str | os.PathLike,
    speakers: str | Iterable[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    float32: bool = False,
) -> Summary:
    """A PATS release (or some of its speakers; None or "all" = every speaker of its tables) into a corpus.

    Writes `out` in the corpus layout of DATASET.md: `shards/NNNNN.h5` (one speaker per shard, in (video,
    start) order, about an hour each), `manifest.csv` with one row per row of the interval tables of
    those speakers (rows the release cannot serve are rejected, with their reasons in `rejects.csv`),
    `vocab.txt` with only `<pad>` and `<unk>` (`text/tokens` of an import are the released BERT
    word-piece ids; no word list comes with them), and `corpus.json` with `"source": "pats-release"`.
    Every released key is kept: `pose/*`, `audio/*`, `text/tokens`, `text/bert`, `text/w2v`, and
    `text/meta` as `text/words/*` (start/end = frames / 15). Lossless: the arrays keep their released
    dtypes (float64; `text/bert` float32; `text/tokens` int64; a key stored in several dtypes takes the
    widest), declared in corpus.json and the shards' `dtypes`; `audio/silence` int64 `[flag, 0]` becomes
    uint8, one flag per frame (entries 0, 2, 4...). `float32=True` rounds every float array to float32 (half
    the size). Each shard record keeps the released table's fields (start_time, end_time, delta_time,
    video_fn, video_link) under `table_row` (as ingest keeps them) and the interval's released dtypes and
    silence length under `release`, so that `write_release` gives back the released arrays bit for bit.
    """
    from ..extract import file_digest
    from ..ingest import SHARD_SECONDS, Summary, plan_shards, write_corpus_files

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
    params = IMPORT_PARAMS_FLOAT32 if float32 else IMPORT_PARAMS
    dtypes: dict[str, np.dtype] = {}
    for key, (_, _, schema, _) in shards.KEYS.items():
        if key in ARRAY_KEYS and key != "audio/silence":
            want = np.dtype(np.float32) if float32 and np.dtype(schema).kind == "f" else release.dtype(key)
            dtypes[key] = np.dtype(schema) if np.dtype(want).itemsize <= np.dtype(schema).itemsize else want
    declared = {k: d.name for k, d in dtypes.items() if d != np.dtype(shards.KEYS[k][2])}
    plan = plan_shards(list(readable.itertuples(index=False)), SHARD_SECONDS)
    names = {name for name, _ in plan}
    for stale in shard_dir.iterdir():  # shards of an earlier run that this plan does not rewrite
        if re.fullmatch(r"\.?\d{5}\.h5(\.partial)?", stale.name) and stale.name not in names:
            stale.unlink()
    fields = release.table.set_index("row")
    by_row: dict[int, list[dict]] = {}
    for r in release.reject_list:
        by_row.setdefault(r.row, []).append(r.__dict__.copy())
    digest = hashlib.sha256(
        json.dumps([params, declared, release.table.to_dict("records")], sort_keys=True, default=str).encode()
    ).hexdigest()[:32]
    summary = Summary(rows=len(manifest))
    done, total = 0, len(readable)
    if progress:
        progress(done, total)
    rows = []
    for name, group in plan:
        writer = shards.ShardWriter(
            shard_dir / name,
            {"plan_digest": f"{digest}-{name}", "params": params, "pats_version": __version__},
            dtypes=declared,
        )
        try:
            for task in group:
                row = manifest.loc[release._rows[task.interval_id]]
                src = fields.loc[int(row["row"])]
                record = {
                    c: row[c]
                    for c in (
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
                        "n_frames",
                        "audio_sr",
                    )
                }
                record = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in record.items()}
                record["fps_source"] = None
                record["sources"] = [
                    {"role": "release", "path": row["shard"], "crc32": file_digest(release.path / row["shard"])}
                ]
                record["table_row"] = {c: src[c] for c in RELEASE_COLUMNS if c not in ("interval_id", "speaker")}
                record["rejects"] = by_row.get(int(row["row"]), [])
                record["release"] = _as_released(release, task.interval_id)
                stored = writer.add(record, _group_arrays(release, task.interval_id, row, dtypes))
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
    for rec in rows:
        rec.pop("checksums", None)
    manifest = write_corpus_files(
        out,
        rows,
        release.reject_list,
        Vocabulary([]),
        {
            "source": "pats-release",
            "source_table": RELEASE_TABLE,
            "params": params,
            "dtypes": declared,
            "shards": [name for name, _ in plan],
        },
    )
    summary.count(manifest, release.reject_list, t0)
    return summary
