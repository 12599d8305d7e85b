"""The benchmarks measure their ceilings on exactly the inputs that ingest reads (not their speed: that is
theirs to report)."""

import importlib.util
import os
from collections import Counter
from pathlib import Path

from pats import openpose
from pats.shards import read_shard_index

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "ingest_bench.py"


def _bench():
    spec = importlib.util.spec_from_file_location("ingest_bench", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    assert read and Counter(frames) == read
    assert all(os.path.isfile(p) for p in frames)
    assert audio <= {(p, o) for p, o, _ in segments}  # plus the segments ingest found undecodable
