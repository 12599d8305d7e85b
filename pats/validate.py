"""`pats validate`: every shard against the schema and its checksums, every manifest row against its arrays."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from . import shards
from .corpus import read_manifest

_STATUSES = {"ok", "partial", "rejected"}
_MODALITIES = ("pose", "audio", "text")
#: Manifest fields a shard record holds too (`split` is rewritten by `pats split`, `shard` is the file name).
_RECORD_FIELDS = tuple(c for c in shards.MANIFEST_COLUMNS if c not in ("split", "shard"))


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a corpus: the file (relative to the corpus folder), where in it, and what."""

    file: str
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}: {self.where}: {self.message}" if self.where else f"{self.file}: {self.message}"


@dataclass
class Report:
    """What `validate` checked and the problems it found (none for a sound corpus)."""

    shards: int = 0
    intervals: int = 0
    problems: list[Problem] = field(default_factory=list)


#: Where the checks report a problem (`Report.problems.append`).
_Add = Callable[[Problem], None]


def validate(corpus_path: str | os.PathLike, progress: Callable[[int, int], None] | None = None) -> Report:
    """Check every shard (schema, index, checksums) and every manifest row (shard, span, lengths, status);
    `progress(done, total)` after each shard checked."""
    root = Path(corpus_path)
    report = Report()
    add = report.problems.append
    for path in sorted(root.rglob("*.partial")):
        add(Problem(_rel(path, root), "", "a stray partial file (an interrupted write); re-run ingest"))
    shard_dir = root / shards.SHARDS_DIR
    files = sorted(p.name for p in shard_dir.glob("*.h5")) if shard_dir.is_dir() else []
    indexes = {}
    for i, name in enumerate(files):
        records = _check_shard(shard_dir / name, f"{shards.SHARDS_DIR}/{name}", add)
        if records is not None:
            indexes[name] = records
        if progress is not None:
            progress(i + 1, len(files))
    report.shards = len(files)
    manifest = _read_manifest(root, add)
    if manifest is not None:
        report.intervals = len(manifest)
        _check_manifest(manifest, files, indexes, add)
    return report


def _rel(path: Path, root: Path) -> str:
    return str(path.relative_to(root))


def _read_manifest(root: Path, add: _Add) -> pd.DataFrame | None:
    path = root / shards.MANIFEST
    if not (root / shards.CORPUS_JSON).is_file():
        add(Problem(shards.CORPUS_JSON, "", "missing: not a finished pats corpus"))
    if not path.is_file():
        add(Problem(shards.MANIFEST, "", "missing: not a finished pats corpus"))
        return None
    try:
        manifest = read_manifest(path)
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        add(Problem(shards.MANIFEST, "", f"unreadable ({exc})"))
        return None
    absent = [c for c in shards.MANIFEST_COLUMNS if c not in manifest.columns]
    if absent:
        add(Problem(shards.MANIFEST, "", f"columns missing: {', '.join(absent)}"))
        return None
    return manifest


# ------------------------------------------------------------------------------------------------- shards


def _check_shard(path: Path, rel: str, add: _Add) -> list[dict] | None:
    """Problems of one shard file; its records when its index is readable, else None."""
    try:
        with h5py.File(path, "r") as h5:
            return _check_open_shard(h5, rel, add)
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
        add(Problem(rel, "", f"unreadable HDF5 file, truncated or damaged ({exc})"))
        return None


def _check_open_shard(h5: h5py.File, rel: str, add: _Add) -> list[dict] | None:
    if h5.attrs.get("schema_version") != shards.SCHEMA_VERSION:
        add(
            Problem(
                rel, "attrs", f"schema_version {h5.attrs.get('schema_version')!r}, expected {shards.SCHEMA_VERSION}"
            )
        )
    for name in ("plan_digest", "pats_version", "params"):
        if name not in h5.attrs:
            add(Problem(rel, "attrs", f"attribute {name} missing"))
    try:
        json.loads(h5.attrs.get("params", "{}"))
    except (TypeError, ValueError):
        add(Problem(rel, "attrs", "params is not JSON"))
    found: list[str] = []
    h5.visititems(lambda name, obj: found.append(name) if isinstance(obj, h5py.Dataset) else None)
    for name in sorted(set(found) - set(shards.KEYS) - {shards._INDEX}):
        add(Problem(rel, name, "a dataset the schema does not have"))
    try:
        dtypes = shards.key_dtypes(h5.attrs.get("dtypes"))
    except ValueError as exc:
        add(Problem(rel, "attrs", str(exc)))
        dtypes = shards.key_dtypes()
    schema_ok = all(_check_dataset(h5, key, rel, add, dtypes) for key in shards.KEYS)
    try:
        _, records = shards.read_shard_index(h5)
    except (OSError, KeyError, ValueError) as exc:
        add(Problem(rel, shards._INDEX, f"missing or not JSON ({exc})"))
        return None
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        add(Problem(rel, shards._INDEX, "not a list of interval records"))
        return None
    if schema_ok:
        _check_spans(h5, records, rel, add)
        for record in records:
            _check_checksums(h5, record, rel, add)
    return records


def _check_dataset(h5: h5py.File, key: str, rel: str, add: _Add, dtypes: dict[str, np.dtype]) -> bool:
    """Whether dataset `key` exists with the schema's row shape and dtype (or the wider one the shard declares)."""
    _, shape, dtype, _ = shards.KEYS[key]
    dtype = dtypes.get(key, dtype)
    if not isinstance(h5.get(key), h5py.Dataset):
        add(Problem(rel, key, "dataset missing"))
        return False
    ds = h5[key]
    string = dtype is shards._STR
    if (h5py.check_string_dtype(ds.dtype) is None) if string else ds.dtype != np.dtype(dtype):
        add(Problem(rel, key, f"dtype {ds.dtype}, expected {'UTF-8 string' if string else np.dtype(dtype)}"))
        return False
    if ds.shape[1:] != shape or not ds.shape:
        add(Problem(rel, key, f"shape {ds.shape}, expected (n,{''.join(f' {s},' for s in shape)[:-1]})"))
        return False
    return True


def _check_spans(h5: h5py.File, records: list[dict], rel: str, add: _Add) -> None:
    """The records' offsets and lengths tile each group's datasets, which are of one length per group."""
    for group, keys in shards.GROUP_KEYS.items():
        lengths = {len(h5[k]) for k in keys}
        if len(lengths) > 1:
            add(Problem(rel, group, f"datasets of the group differ in length: {sorted(lengths)}"))
        end = 0
        for record in records:
            offset, length = record.get(f"{group}_offset"), record.get(f"{group}_length")
            if offset != end or not isinstance(length, int) or length < 0:
                add(
                    Problem(
                        rel,
                        f"{shards._INDEX} {record.get('interval_id')!r}",
                        f"{group} rows at {offset}+{length}, expected to start at {end}",
                    )
                )
                break
            end += length
        else:
            if end != min(lengths):
                add(Problem(rel, group, f"{min(lengths)} rows stored, the index accounts for {end}"))


def _check_checksums(h5: h5py.File, record: dict, rel: str, add: _Add) -> None:
    sums = record.get("checksums") or {}
    for key, (group, *_) in shards.KEYS.items():
        offset, length = record[f"{group}_offset"], record[f"{group}_length"]
        if key not in sums:
            if length:
                add(Problem(rel, f"{key} {record.get('interval_id')!r}", "no checksum in the index"))
            continue
        ds = h5[key]
        window = slice(offset, offset + length)
        rows = ds.asstr()[window] if h5py.check_string_dtype(ds.dtype) else ds[window]
        if shards.checksum(rows) != sums[key]:
            add(
                Problem(
                    rel,
                    f"{key} {record.get('interval_id')!r}",
                    f"checksum mismatch (stored {sums[key]}, data {shards.checksum(rows)}): the bytes changed",
                )
            )


# ----------------------------------------------------------------------------------------------- manifest


def _check_manifest(manifest: pd.DataFrame, files: list[str], indexes: dict[str, list[dict]], add: _Add) -> None:
    where = shards.MANIFEST
    if not manifest["row"].is_unique:
        add(Problem(where, "row", "duplicate row numbers"))
    used = manifest[manifest["status"] != "rejected"]["interval_id"]
    for iid in sorted(set(used[used.duplicated()])):
        add(Problem(where, f"interval {iid!r}", "interval_id used by more than one ingested row"))
    by_id = {name: {(r.get("row"), r.get("interval_id")): r for r in recs} for name, recs in indexes.items()}
    named = manifest.loc[manifest["shard"] != "", "shard"]
    for name in sorted(set(named) - set(files)):
        rows = manifest.loc[manifest["shard"] == name, "row"].tolist()
        add(
            Problem(
                f"{shards.SHARDS_DIR}/{name}",
                "",
                f"missing, named by {len(rows)} manifest row(s) "
                f"(rows {', '.join(map(str, rows[:5]))}{' ...' if len(rows) > 5 else ''})",
            )
        )
    for name in sorted(set(files) - set(named)):
        add(Problem(f"{shards.SHARDS_DIR}/{name}", "", "not named by any manifest row"))
    for row in manifest.to_dict("records"):
        _check_row(row, by_id, add)
    listed = {(row["row"], row["interval_id"]) for row in manifest.to_dict("records")}
    for name, recs in by_id.items():
        for key in sorted(set(recs) - listed, key=str):
            add(Problem(f"{shards.SHARDS_DIR}/{name}", f"{shards._INDEX} {key[1]!r}", "interval not in the manifest"))


def _check_row(row: dict, by_id: dict[str, dict], add: _Add) -> None:
    """One manifest row: status and missing agree with the lengths, and equal its record in its shard."""
    where = f"row {row['row']} ({row['interval_id']!r})"
    problem = lambda message: add(Problem(shards.MANIFEST, where, message))  # noqa: E731
    missing = [m for m in row["missing"].split(";") if m]
    lengths = {g: row[f"{g}_length"] for g in shards.GROUPS}
    if row["status"] not in _STATUSES or not set(missing) <= set(_MODALITIES):
        problem(f"status {row['status']!r}, missing {row['missing']!r}: not a documented value")
        return
    if (row["status"] == "ok") == bool(missing) or (row["status"] == "rejected") != (len(missing) == 3):
        problem(f"status {row['status']!r} contradicts missing {row['missing']!r}")
    for group, n in lengths.items():
        if n and (row["status"] == "rejected" or shards.MODALITY[group] in missing):
            problem(f"{group}_length {n}, but the {shards.MODALITY[group]} modality is missing")
    if row["status"] != "rejected" and lengths["pose"] != row["n_frames"]:
        problem(f"pose_length {lengths['pose']} differs from n_frames {row['n_frames']}")
    if not row["shard"]:
        if row["status"] != "rejected":
            problem("an ingested interval with no shard")
        return
    if row["shard"] not in by_id:
        return  # a missing or unreadable shard, reported once for the file
    record = by_id[row["shard"]].get((row["row"], row["interval_id"]))
    if record is None:
        problem(f"not in {shards.SHARDS_DIR}/{row['shard']}")
        return
    for col in _RECORD_FIELDS:
        if not _same(row[col], record.get(col)):
            problem(f"{col} is {row[col]!r} here but {record.get(col)!r} in {shards.SHARDS_DIR}/{row['shard']}")


def _same(a: object, b: object) -> bool:
    """Equal as a CSV round trip leaves them: numbers by value, nulls alike, the rest as text."""
    null = lambda x: x is None or (isinstance(x, float) and math.isnan(x)) or x is pd.NA  # noqa: E731
    if null(a) or null(b):
        return null(a) and null(b) or (null(b) and a == "") or (null(a) and b == "")
    if isinstance(a, (int, float, np.number)) and isinstance(b, (int, float)):
        return float(a) == float(b)
    return str(a) == str(b)
