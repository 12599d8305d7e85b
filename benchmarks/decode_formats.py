"""Where ingest's audio decoding goes, by format: the source of RESULTS' per-format decode figures.

Usage: python benchmarks/decode_formats.py --raw RAW [--repeats 5]

On the audio segments of a raw corpus (those ingest decodes, as ingest_bench finds them), per file format:
`read_segment` over every segment; for 16-bit PCM also the same segments read as read_segment read them
before 444c671 (libsndfile's float32 conversion); for mp3 the open and seek alone (the position read_segment
seeks to, pre-roll included); and each whole file read once as float32 by libsndfile, and as int16 scaled by 2**-15
(what read_segment now does for 16-bit PCM). The segment timings are medians over `repeats` rounds, the two
ways of reading a 16-bit PCM segment timed one after the other segment by segment, in alternating order, each
result dropped at once (as ingest drops it); the whole-file and seek timings are the best of `repeats`. Writes benchmarks/results/decode_formats.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import soundfile as sf

from pats import audio

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from ingest_bench import _frame_files  # noqa: E402  (the same segments as the ingest benchmark)


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _segments(segs: list[tuple[str, float, float]], pcm16: bool, repeats: int) -> dict[str, float]:
    """Median seconds per round of read_segment over the segments (and of the float32 way, for 16-bit PCM)."""
    ways = {"read_segment": lambda s: audio.read_segment(*s)}
    if pcm16:
        ways["read_segment_as_float32"] = lambda s: _float32_segments([s])
    rounds: dict[str, list[float]] = {name: [] for name in ways}
    for r in range(repeats):
        spent = dict.fromkeys(ways, 0.0)
        for seg in segs:
            for name in list(ways) if r % 2 else list(ways)[::-1]:
                t0 = time.perf_counter()
                ways[name](seg)
                spent[name] += time.perf_counter() - t0
        for name, t in spent.items():
            rounds[name].append(t)
    return {name: statistics.median(ts) for name, ts in rounds.items()}


def _seeks(segments: list[tuple[str, float, float]]) -> None:
    for path, offset, _ in segments:
        with sf.SoundFile(path) as f:
            s0 = round(offset * f.samplerate)
            f.seek(s0 - min(s0, round(audio.MP3_PREROLL * f.samplerate)))


def _float32_segments(segments: list[tuple[str, float, float]]) -> None:
    """read_segment before 16-bit PCM was read as int16 (no pre-roll: not for mp3)."""
    for path, offset, duration in segments:
        with sf.SoundFile(path) as f:
            f.seek(round(offset * f.samplerate))
            data = f.read(round(duration * f.samplerate), dtype="float32", always_2d=True)
        data[:, 0].copy() if data.shape[1] == 1 else data.mean(axis=1, dtype=np.float32)


def _whole(files: list[str], dtype: str) -> None:
    for path in files:
        with sf.SoundFile(path) as f:
            data = f.read(dtype=dtype, always_2d=True)
        if dtype == "int16":
            np.multiply(data, np.float32(2.0**-15), dtype=np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--raw", type=Path, required=True)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "decode_formats.json")
    args = ap.parse_args()
    _, segments = _frame_files(args.raw)
    by_format: dict[str, list[tuple[str, float, float]]] = defaultdict(list)
    for seg in segments:
        by_format[sf.info(seg[0]).format].append(seg)
    results = {}
    for fmt, segs in sorted(by_format.items()):
        files = sorted({p for p, _, _ in segs})
        row = {
            "segments": len(segs),
            "audio_seconds": sum(d for _, _, d in segs),
            "subtypes": sorted({sf.info(p).subtype for p in files}),
            **_segments(segs, [sf.info(p).subtype for p in files] == ["PCM_16"] * len(files), args.repeats),
            "whole_files_float32": _best(lambda files=files: _whole(files, "float32"), args.repeats),
            "whole_files_int16_scaled": _best(lambda files=files: _whole(files, "int16"), args.repeats),
        }
        if fmt == "MP3":
            row["open_and_seek"] = _best(lambda segs=segs: _seeks(segs), args.repeats)
        results[fmt] = row
        print(fmt, {k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"raw": str(args.raw), "repeats": args.repeats, "formats": results}, indent=2) + "\n"
    )


if __name__ == "__main__":
    main()
