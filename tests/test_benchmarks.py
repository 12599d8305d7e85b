"""The benchmarks measure their ceilings on exactly the inputs that ingest reads (not their speed: that is
theirs to report)."""

import importlib.util
import os
from collections import Counter
from pathlib import Path

from pats import openpose
from pats.shards import read_shard_index


def _load(name: str):
    """The benchmark script benchmarks/<name>.py as a module."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _bench():
    return _load("ingest_bench")


def test_the_json_ceiling_parses_the_frame_files_ingest_read(faulty_raw, faulty_corpus):  # noqa: F811
    out, _ = faulty_corpus
    frames, segments = _bench()._frame_files(faulty_raw)
    read: Counter = Counter()
    audio = set()
    for shard in sorted((out / "shards").glob("*.h5")):
        for record in read_shard_index(shard)[1]:
            for source in record["sources"]:
                if source["role"] == "keypoints":
                    index = openpose.index_frames(faulty_raw / source["path"])
                    lo, hi = source["frames"]
                    read.update(index.path(i) for i in index.between(lo, hi))
                elif source["role"] == "audio":
                    audio.add((str(faulty_raw / source["path"]), source["offset"]))
    assert read and Counter(p for paths in frames for p in paths) == read
    assert all(os.path.isfile(p) for paths in frames for p in paths)
    assert audio <= {(p, o) for p, o, _ in segments}  # plus the segments ingest found undecodable


def test_grid_claims_levelling_and_sign_flip_known_answers():
    import numpy as np

    g = _load("grid_claims")
    last, gain = g.levelled(np.array([0.1, 0.2, 0.3, 0.4]))
    assert last == 0.4 and abs(gain - 0.1) < 1e-12
    last, gain = g.levelled(np.array([0.2, 0.3, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5]))
    assert last == 0.5 and gain == 0.0  # the last two evaluations against the two before them
    assert g.sign_flip_p(np.ones(3)) == 0.25  # 2 of the 8 sign patterns reach |mean| = 1
    assert g.sign_flip_p(np.zeros(2)) == 1.0
    assert g.sign_flip_p(np.ones(20)) < 1e-3  # random flips beyond 16 items
    assert g.sign_flip_p(np.r_[np.ones(10), -np.ones(10)]) == 1.0
