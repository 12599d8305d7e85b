"""Where ingest's time goes: seconds per stage with one job, and with two the workers' busy share and CPU.

Usage: python benchmarks/ingest_stages.py --raw RAW [--out FILE]

One job: ingest in this process with timers around its stages (the wrappers add well under 1 % here). Two
jobs: each worker records its intervals' wall and CPU time; the coordinator's own CPU comes from getrusage.
Everything is loaded first (extract.prepare), as in ingest_bench's timed runs. Prints a table and writes
benchmarks/results/ingest_stages.json.
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from pats import audio, extract, openpose, pose, shards, transcripts
from pats import ingest as ingest_module

HERE = Path(__file__).resolve().parent
STAGES = [
    (extract, ["_pose", "_audio", "_text", "_frames_collide", "file_digest"]),
    (openpose, ["read_frames", "track_speaker"]),
    (pose, ["fill_missing", "resample", "to_pats", "normalize"]),
    (audio, ["read_segment", "features"]),
    (transcripts, ["_parse_textgrid"]),
    (shards.ShardWriter, ["add", "finish", "commit"]),
    (shards, ["checksum"]),
    (ingest_module, ["_words_of", "write_corpus_files"]),
]


def _timed(seconds: collections.Counter, label: str, fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds[label] += time.perf_counter() - t0

    return wrapper


def one_job(raw: Path, work: Path) -> dict:
    """Seconds of each stage, summed over one ingest with one job, and the run's wall time."""
    seconds: collections.Counter = collections.Counter()
    saved = [(owner, name, getattr(owner, name)) for owner, names in STAGES for name in names]
    for owner, name, fn in saved:
        setattr(owner, name, _timed(seconds, f"{owner.__name__.split('.')[-1]}.{name}", fn))
    try:
        t0 = time.perf_counter()
        ingest_module.ingest(raw, work / "one", jobs=1)
        wall = time.perf_counter() - t0
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    shutil.rmtree(work / "one")
    return {"wall": wall, "stages": dict(seconds.most_common())}


def two_jobs(raw: Path, work: Path) -> dict:
    """The workers' busy share of the work's span, their CPU, and the coordinator's CPU, for one 2-job ingest."""
    log = work / "intervals.log"
    log.write_text("")
    inner = ingest_module._work

    @functools.wraps(inner)  # pickled by name (pats.ingest._work), which the forked workers find patched too
    def logged(task):
        t0, c0 = time.time(), time.process_time()
        result = inner(task)
        with open(log, "a") as f:
            f.write(f"{os.getpid()} {t0} {time.time()} {time.process_time() - c0}\n")
        return result

    ingest_module._work = logged  # the workers fork after this, so they run it
    try:
        before = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.time()
        ingest_module.ingest(raw, work / "two", jobs=2)
        wall = time.time() - t0
        after = resource.getrusage(resource.RUSAGE_SELF)
    finally:
        ingest_module._work = inner
    shutil.rmtree(work / "two")
    rows = [line.split() for line in log.read_text().splitlines()]
    start, end = min(float(r[1]) for r in rows), max(float(r[2]) for r in rows)
    workers = {}
    for pid in sorted({r[0] for r in rows}):
        mine = [r for r in rows if r[0] == pid]
        workers[pid] = {
            "intervals": len(mine),
            "busy_share": sum(float(r[2]) - float(r[1]) for r in mine) / (end - start),
            "cpu": sum(float(r[3]) for r in mine),
        }
    coordinator = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "wall": wall,
        "before_first_interval": start - t0,
        "after_last_interval": t0 + wall - end,
        "coordinator_cpu": coordinator,
        "workers": list(workers.values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--raw", type=Path, required=True, help="raw corpus (pats synth)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "ingest_stages.json")
    args = ap.parse_args()
    extract.prepare()
    work = Path(tempfile.mkdtemp(prefix="pats-stages-"))
    try:
        ingest_module.ingest(args.raw, work / "warm-up", jobs=1)  # page cache, imports, pyarrow
        shutil.rmtree(work / "warm-up")
        result = {"one_job": one_job(args.raw, work), "two_jobs": two_jobs(args.raw, work)}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    one, two = result["one_job"], result["two_jobs"]
    print(f"one job: {one['wall']:.2f} s")
    for label, s in one["stages"].items():
        print(f"  {label:28s} {s:6.3f} s")
    print(
        f"two jobs: {two['wall']:.2f} s; {two['before_first_interval']:.2f} s before the first interval, "
        f"{two['after_last_interval']:.2f} s after the last; coordinator CPU {two['coordinator_cpu']:.2f} s"
    )
    for w in two["workers"]:
        print(f"  worker: {w['intervals']} intervals, busy {w['busy_share']:.0%} of the span, CPU {w['cpu']:.2f} s")


if __name__ == "__main__":
    main()
