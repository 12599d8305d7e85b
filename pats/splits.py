"""Train/dev/test splits of a corpus: predefined, seeded ratios grouped by video, or from a file."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from . import shards
from .corpus import Corpus, split_digest
from .registry import SPLIT_METHODS
from .shards import SPLITS

METHODS = SPLIT_METHODS


class SplitError(ValueError):
    """A split that cannot be made: bad ratios, a bad list, or a speaker left without data in a split."""


def _speaker_rng(seed: int, speaker: str) -> np.random.Generator:
    # A per-speaker stream from a hash of its name: the same on every machine and Python version
    # (Python's own str hash is salted per process), and independent of which other speakers exist.
    digest = hashlib.sha256(f"{seed}\x00{speaker}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def by_ratio(manifest: pd.DataFrame, ratios: Sequence[float], seed: int = 0) -> pd.Series:
    """Per speaker, whole videos in a seeded random order fill train, then dev, then test by duration."""
    train, dev = _check_ratios(ratios)
    split = pd.Series("", index=manifest.index, dtype=object)
    for speaker, rows in manifest.groupby("speaker", sort=True):
        videos = rows.groupby("video", sort=True)["duration"].sum()
        order = _speaker_rng(seed, speaker).permutation(len(videos))
        durations = videos.to_numpy()[order]
        # A video goes to the split its midpoint falls in, on the cumulative-duration axis.
        mid = (np.cumsum(durations) - durations / 2) / durations.sum()
        labels = np.where(mid < train, "train", np.where(mid < train + dev, "dev", "test"))
        if len(labels) >= 3:  # a speaker with three videos or more gets at least one in each split
            labels[-1] = labels[-1] if (labels == "test").any() else "test"
            if dev > 0 and not (labels == "dev").any():
                labels[np.flatnonzero(labels == "train")[-1]] = "dev"
        video_split = dict(zip(videos.index[order], labels))
        split[rows.index] = rows["video"].map(video_split).to_numpy()
    return split


def _check_ratios(ratios: Sequence[float]) -> tuple[float, float]:
    if len(ratios) != 2:
        raise SplitError(f"--ratios takes two numbers, train and dev (test gets the rest); got {list(ratios)}")
    train, dev = (float(r) for r in ratios)
    if not (0 < train < 1 and 0 <= dev < 1 and train + dev <= 1):
        raise SplitError(f"ratios {train}, {dev} out of range: need 0 < train < 1, 0 <= dev, train + dev <= 1")
    return train, dev


def from_file(manifest: pd.DataFrame, path: str | os.PathLike) -> pd.Series:
    """Read a CSV with columns interval_id and split; intervals it does not list get no split."""
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, ValueError) as exc:
        raise SplitError(f"{path}: cannot be read as CSV ({exc})") from None
    if not {"interval_id", "split"} <= set(table.columns):
        raise SplitError(f"{path}: needs the columns interval_id and split, has {', '.join(table.columns)}")
    bad = table.loc[~table["split"].isin(SPLITS), "split"].unique()
    if len(bad):
        raise SplitError(f"{path}: unknown split name(s) {', '.join(map(repr, bad[:5]))}; use train, dev or test")
    dup = table.loc[table["interval_id"].duplicated(), "interval_id"].unique()
    if len(dup):
        raise SplitError(f"{path}: interval(s) listed twice, e.g. {dup[0]!r}")
    unknown = set(table["interval_id"]) - set(manifest["interval_id"])
    if unknown:
        raise SplitError(f"{path}: {len(unknown)} interval(s) not in the corpus, e.g. {sorted(unknown)[0]!r}")
    mapping = dict(zip(table["interval_id"], table["split"]))
    return manifest["interval_id"].map(mapping).fillna("").astype(object)


def predefined(manifest: pd.DataFrame) -> pd.Series:
    """The interval table's `dataset` column."""
    bad = manifest.loc[~manifest["dataset"].isin(SPLITS), "dataset"].unique()
    if len(bad):
        raise SplitError(
            f"the interval table's dataset column holds {', '.join(map(repr, bad[:5]))}, "
            "not only train/dev/test: use --by ratio or --by file"
        )
    return manifest["dataset"].astype(object)


def missing_splits(manifest: pd.DataFrame, speakers: Sequence[str]) -> list[str]:
    """`speaker: split` for each speaker and split without an ingested interval."""
    ok = manifest[manifest["status"] != "rejected"]
    have = set(zip(ok["speaker"], ok["split"]))
    return [f"{s}: {p}" for s in speakers for p in SPLITS if (s, p) not in have]


def split(
    corpus: str | os.PathLike,
    by: str = "predefined",
    ratios: Sequence[float] = (0.7, 0.1),
    seed: int = 0,
    file: str | os.PathLike | None = None,
    speakers: Sequence[str] | None = None,
) -> Corpus:
    """Assign train/dev/test to every ingested interval and write it into the corpus manifest."""
    _check_ratios(ratios)
    c = Corpus(corpus)
    m = c.manifest
    ok = m["status"] != "rejected"
    if speakers:
        absent = sorted(set(speakers) - set(m.loc[ok, "speaker"]))
        if absent:
            raise SplitError(f"speaker(s) {', '.join(absent)} have no ingested interval in {c.path}")
    if by == "predefined":
        new = predefined(m[ok])
    elif by == "ratio":
        new = by_ratio(m[ok], ratios, seed)
    elif by == "file":
        if file is None:
            raise SplitError("--by file needs --file LIST.csv (columns interval_id, split)")
        new = from_file(m[ok], file)
    else:
        raise SplitError(f"unknown split method {by!r}; use one of {', '.join(METHODS)}")
    m = m.copy()
    m.loc[ok, "split"] = new
    if speakers:
        gaps = missing_splits(m, speakers)
        if gaps:
            raise SplitError("a requested speaker would have no data in a split: " + "; ".join(gaps))
    shards.write_csv_atomic(m, c.path / shards.MANIFEST)
    info = dict(c.info)
    info["split"] = {
        "by": by,
        "ratios": list(map(float, ratios)) if by == "ratio" else None,
        "seed": seed if by == "ratio" else None,
        "file": str(file) if by == "file" else None,
        "digest": split_digest(m),
    }
    shards.write_text_atomic(json.dumps(info, indent=2, sort_keys=True) + "\n", Path(c.path) / shards.CORPUS_JSON)
    return Corpus(c.path)
