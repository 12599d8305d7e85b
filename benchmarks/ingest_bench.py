"""Ingest throughput against ceilings measured in the same run on the same files.

Usage: python benchmarks/ingest_bench.py [--raw RAW] [--minutes 30] [--speakers 4] [--repeats 3] [--dask]

Ceilings: (1) parsing the same OpenPose JSON alone (read + simdjson + arrays, nothing else), the files read as
ingest reads them (`openpose.read_bytes`, one os.read of the file's size, and `openpose.read_ahead` where they
are not cached) and, as the ceiling was before ingest did so, with Python's open().read() one file after the
other ("json_open"); (1b) the scan ceiling ("json_scan"): the same files read the same way, each interval's
keypoint lists found in one compiled pass over its files' bytes (`openpose_scan`, which ingest now uses), the
ceiling that moved with it; (1) stays as the old ceiling beside it;
(2) computing the same log-mels alone on audio decoded beforehand. Not ceilings of the issue's, but work ingest
cannot skip, timed alone beside them: decoding the audio segments ("decode"), and writing the shards' bytes to
disk, each file written and fsynced ("write", the bytes of the warm-up run's shards). End to end: `pats ingest` with
--jobs 1 and --jobs 2 into a fresh folder each time, files in the page cache (one warm-up pass); with
--dask also `--executor` on a local dask cluster of 2 single-thread worker processes, against the 2-process
ceilings (the cluster is started and its workers import pats outside the timed part). With --cold, the page
cache is dropped (`sync; echo 3 > /proc/sys/vm/drop_caches`, which needs root) before every timed run, the
ceilings' included, so that every file is read from the disk.
Every repeat is a round of all the ceilings and one ingest, for 1 job and then 2: the figures are medians over
rounds, and the "paired" ones medians of each round's own ratio (a slow spell of the machine hits both sides).
Prints one line and writes benchmarks/results/ingest.json (ingest_cold.json with --cold).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import simdjson

from pats import alignment, audio, openpose, openpose_scan
from pats.ingest import ingest
from pats.raw import RawCorpus

HERE = Path(__file__).resolve().parent


def _frame_files(raw: Path) -> tuple[list[list[str]], list[tuple[str, float, float]]]:
    """Each interval's frame files, and its audio segment."""
    tasks, _ = RawCorpus(raw).plan()
    intervals, segments = [], []
    for t in tasks:
        index = openpose.index_frames(raw / t.keypoints)
        intervals.append(index.paths(index.between(*alignment.source_frame_range(t.start, t.end, t.fps))))
        if t.audio is not None:
            segments.append((str(raw / t.audio.path), t.audio.offset, t.duration))
    return intervals, segments


def _open_read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def _parse_only(intervals: list[list[str]], read=openpose.read_bytes, ahead: bool = True) -> int:
    """The simdjson ceiling: read each file (as ingest reads it, with the kernel reading ahead where the files
    are not cached) and turn its keypoint lists into arrays with simdjson, nothing more."""
    parser = simdjson.Parser()
    n = 0
    for paths in intervals:
        with openpose.read_ahead(paths) if ahead else contextlib.nullcontext():
            for p in paths:
                n += _parse_one(parser, read(p))
    return n


def _scan_only(intervals: list[list[str]]) -> int:
    """The scan ceiling: read each interval's files as ingest reads them and find their keypoint lists in one
    compiled pass (openpose_scan, ingest's fast path), nothing more."""
    n = 0
    for paths in intervals:
        with openpose.read_ahead(paths):
            n += openpose_scan.scan([openpose.read_bytes(p) for p in paths]).rows.size
    return n


def _parse_one(parser: simdjson.Parser, data: bytes) -> int:
    n = 0
    try:
        doc = parser.parse(data)
    except ValueError:
        return 0  # a deliberately truncated file of a --faults corpus
    for person in doc["people"]:
        for key in ("pose_keypoints_2d", "hand_left_keypoints_2d", "hand_right_keypoints_2d"):
            n += np.frombuffer(person[key].as_buffer(of_type="d")).size
        del person
    del doc
    return n


def _parse_only_open(intervals: list[list[str]]) -> int:
    """The simdjson ceiling as it was before ingest read a file in one read of its size and read ahead on a cold
    disk: Python's buffered open().read(), one file after the other."""
    return _parse_only(intervals, _open_read, ahead=False)


def _mels_only(decoded: list[tuple[np.ndarray, int]]) -> int:
    """The audio ceiling: the two log-mel features of already decoded segments."""
    return sum(audio.log_mel_400(y, sr).shape[0] + audio.log_mel_512(y, sr).shape[0] for y, sr in decoded)


_SHARED: dict = {}


def _run_part(i: int) -> int:
    return _SHARED["fn"](_SHARED["parts"][i])


def _decode_only(segments: list[tuple[str, float, float]]) -> int:
    """Not a ceiling of the issue's, but work ingest must do too: decoding the audio segments."""
    return sum(len(audio.read_segment(p, o, d)[0]) for p, o, d in segments)


_SCRATCH: dict[str, Path] = {}


def _write_only(images: list[bytes]) -> int:
    """Not a ceiling of the issue's, but work ingest must do too: the finished shards' bytes written to disk
    and fsynced, as ShardWriter.commit writes them (no HDF5)."""
    for i, image in enumerate(images):
        with open(_SCRATCH["dir"] / f"{os.getpid()}-{time.monotonic_ns()}-{i}", "wb") as f:
            f.write(image)
            f.flush()
            os.fsync(f.fileno())
    return sum(map(len, images))


_COLD = {"on": False}
DROP_CACHES = "/proc/sys/vm/drop_caches"


def drop_caches() -> None:
    """Write the dirty pages out and drop the page cache, when --cold asks for it (root only)."""
    if not _COLD["on"]:
        return
    os.sync()
    try:
        with open(DROP_CACHES, "w") as f:
            f.write("3\n")
    except OSError as exc:
        raise SystemExit(f"--cold: cannot drop the page cache ({DROP_CACHES}: {exc.strerror}); run as root") from None


def _timed(fn, parts: list, jobs: int) -> float:
    """Seconds for `jobs` processes to run fn over their parts; forked children inherit the parts unpickled."""
    drop_caches()
    if jobs == 1:
        t0 = time.perf_counter()
        fn(parts[0])
        return time.perf_counter() - t0
    _SHARED.update(fn=fn, parts=parts)
    with mp.get_context("fork").Pool(jobs) as pool:
        pool.map(abs, range(jobs))  # start the workers outside the timed part
        t0 = time.perf_counter()
        pool.map(_run_part, range(jobs), chunksize=1)
        return time.perf_counter() - t0


def _split(items: list, jobs: int) -> list[list]:
    return [items[i::jobs] for i in range(jobs)]


def _ingest_once(raw: Path, out: Path, keep: bool = False, **kwargs) -> tuple[float, object]:
    """Seconds of one ingest run into a fresh folder (removed afterwards unless `keep`), and its summary."""
    drop_caches()
    t0 = time.perf_counter()
    summary = ingest(raw, out, **kwargs)
    seconds = time.perf_counter() - t0
    if not keep:
        shutil.rmtree(out)
    return seconds, summary


def _end_to_end(raw: Path, work: Path, repeats: int, **kwargs) -> tuple[float, object]:
    """Median seconds of `repeats` ingest runs, each into a fresh folder, and the last run's summary."""
    runs = [_ingest_once(raw, work / f"out{r}", **kwargs) for r in range(repeats)]
    return statistics.median(t for t, _ in runs), runs[-1][1]


def _figures(t_e2e: float, ceilings: dict, frames: int, audio_seconds: float, summary) -> dict:
    """Rates of one end-to-end time and its ratios to the ceilings measured with as many processes."""
    t_json, t_mel, t_dec, t_scan = ceilings["json"], ceilings["mel"], ceilings["decode"], ceilings["json_scan"]
    t_write = ceilings["write"]
    return {
        "seconds_end_to_end": t_e2e,
        "seconds_json_ceiling": t_json,
        "seconds_mel_ceiling": t_mel,
        "frames_per_s": frames / t_e2e,
        "frames_per_s_ceiling": frames / t_json,
        "frames_ratio": t_json / t_e2e,
        "audio_s_per_s": audio_seconds / t_e2e,
        "audio_s_per_s_ceiling": audio_seconds / t_mel,
        "audio_ratio": t_mel / t_e2e,
        "combined_ratio": (t_json + t_mel) / t_e2e,
        "seconds_json_open_ceiling": ceilings["json_open"],
        "combined_ratio_open_ceiling": (ceilings["json_open"] + t_mel) / t_e2e,
        "seconds_json_scan_ceiling": t_scan,
        "combined_ratio_scan_ceiling": (t_scan + t_mel) / t_e2e,
        "seconds_decode": t_dec,
        "with_decode_ratio": (t_json + t_mel + t_dec) / t_e2e,
        "seconds_write": t_write,
        "with_decode_and_write_ratio": (t_json + t_mel + t_dec + t_write) / t_e2e,
        "intervals": summary.ok + summary.partial,
    }


def _dask_end_to_end(raw: Path, work: Path, repeats: int) -> tuple[float, object]:
    """_end_to_end on a local dask cluster of 2 single-thread worker processes, started beforehand."""
    import importlib

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            client.run(importlib.import_module, "pats.ingest")
        return _end_to_end(raw, work, repeats, executor=cluster.scheduler_address)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--raw", type=Path, help="raw corpus to ingest [default: generate one with pats synth]")
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--speakers", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3, help="runs per measurement; the median is reported")
    ap.add_argument("--out", type=Path, default=None, help="[default: results/ingest.json, or ingest_cold.json]")
    ap.add_argument("--dask", action="store_true", help="also time a 2-worker local dask cluster (needs pats[dask])")
    ap.add_argument("--cold", action="store_true", help="drop the page cache before every timed run (root)")
    args = ap.parse_args()
    _COLD["on"] = args.cold
    if args.out is None:
        args.out = HERE / "results" / ("ingest_cold.json" if args.cold else "ingest.json")
    drop_caches()  # fail early where the cache cannot be dropped
    work = Path(tempfile.mkdtemp(prefix="pats-bench-"))
    try:
        raw = args.raw
        if raw is None:
            from pats.synth import synthesize

            raw = work / "raw"
            synthesize(raw, speakers=args.speakers, minutes=args.minutes, seed=0)
        frames, segments = _frame_files(raw)
        n_frames = sum(map(len, frames))
        decoded, audio_seconds, good = [], 0.0, []
        for p, o, d in segments:
            try:
                decoded.append(audio.read_segment(p, o, d))
                audio_seconds += d
                good.append((p, o, d))
            except audio.AudioError:
                pass  # a deliberately broken file of a --faults corpus: ingest rejects it too
        _ingest_once(raw, work / "warm-up", keep=True, jobs=1)
        images = [p.read_bytes() for p in sorted((work / "warm-up" / "shards").glob("*.h5"))]
        shutil.rmtree(work / "warm-up")
        _SCRATCH["dir"] = work / "write"
        parts = (
            ("json", _parse_only, frames),
            ("json_open", _parse_only_open, frames),
            ("json_scan", _scan_only, frames),
            ("mel", _mels_only, decoded),
            ("decode", _decode_only, good),
            ("write", _write_only, images),
        )

        def scratch() -> None:
            shutil.rmtree(_SCRATCH["dir"], ignore_errors=True)
            _SCRATCH["dir"].mkdir()

        scratch()
        for _, fn, items in parts:  # warm the page cache, and load what each part imports or compiles
            fn(items)
        # Rounds interleave the ceilings and ingest, one of each per job count, so that a slow spell of the
        # machine slows both; the paired figures are medians over rounds of each round's own ratio.
        rounds: dict[int, list[tuple[dict, float]]] = {1: [], 2: []}
        for r in range(args.repeats):
            for jobs in (1, 2):
                scratch()
                c = {name: _timed(fn, _split(items, jobs), jobs) for name, fn, items in parts}
                seconds, summary = _ingest_once(raw, work / f"out{r}", jobs=jobs)
                rounds[jobs].append((c, seconds))
        results, ceilings = {}, {}
        for jobs in (1, 2):
            ceilings[jobs] = {name: statistics.median(c[name] for c, _ in rounds[jobs]) for name, _, _ in parts}
            t_e2e = statistics.median(t for _, t in rounds[jobs])
            figures = _figures(t_e2e, ceilings[jobs], n_frames, audio_seconds, summary)
            for key, json_part in (
                ("combined_ratio_paired", "json"),
                ("combined_ratio_scan_ceiling_paired", "json_scan"),
            ):
                figures[key] = statistics.median((c[json_part] + c["mel"]) / t for c, t in rounds[jobs])
            figures["with_decode_and_write_ratio_paired"] = statistics.median(
                (c["json"] + c["mel"] + c["decode"] + c["write"]) / t for c, t in rounds[jobs]
            )
            results[f"jobs{jobs}"] = figures
        results["scaling_2_jobs"] = results["jobs1"]["seconds_end_to_end"] / results["jobs2"]["seconds_end_to_end"]
        results["scaling_2_jobs_paired"] = statistics.median(
            one / two for (_, one), (_, two) in zip(rounds[1], rounds[2])
        )
        # What the machine gave a second process meanwhile: near 2 on a quiet one, less where its other
        # tenants take the second core. Ingest's scaling is to be read against it.
        results["ceiling_scaling_2_processes_paired"] = statistics.median(
            (c1["json"] + c1["mel"]) / (c2["json"] + c2["mel"]) for (c1, _), (c2, _) in zip(rounds[1], rounds[2])
        )
        if args.dask:
            t_e2e, summary = _dask_end_to_end(raw, work, args.repeats)
            results["dask2"] = _figures(t_e2e, ceilings[2], n_frames, audio_seconds, summary)
            results["scaling_dask_2_workers"] = results["jobs1"]["seconds_end_to_end"] / t_e2e
        results["corpus"] = {
            "source_frames": n_frames,
            "audio_seconds": audio_seconds,
            "raw": str(args.raw or "synth"),
            "minutes": args.minutes,
            "speakers": args.speakers,
        }
        results["machine"] = {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "repeats": args.repeats,
            "page_cache": "dropped before every timed run" if args.cold else "warm",
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        j1, j2 = results["jobs1"], results["jobs2"]
        print(
            f"ingest: {j1['frames_per_s']:.0f} frames/s ({j1['frames_ratio']:.2f} of JSON-only), "
            f"{j1['audio_s_per_s']:.0f} s audio/s ({j1['audio_ratio']:.2f} of log-mel-only), "
            f"{j1['combined_ratio']:.2f} of JSON+log-mel ({j1['with_decode_ratio']:.2f} counting decoding, "
            f"{j1['with_decode_and_write_ratio']:.2f} decoding and writing; "
            f"{j1['combined_ratio_scan_ceiling']:.2f} with the scan ceiling; paired by round "
            f"{j1['combined_ratio_paired']:.2f} and {j1['combined_ratio_scan_ceiling_paired']:.2f}) with 1 job; "
            f"2 jobs {j2['combined_ratio']:.2f} of the 2-process ceiling, {results['scaling_2_jobs']:.2f}x scaling "
            f"({results['scaling_2_jobs_paired']:.2f}x paired; the ceilings scaled "
            f"{results['ceiling_scaling_2_processes_paired']:.2f}x)"
        )
        if args.dask:
            print(
                f"dask, 2 workers: {results['dask2']['combined_ratio']:.2f} of the 2-process ceiling, "
                f"{results['scaling_dask_2_workers']:.2f}x the 1-job rate"
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
