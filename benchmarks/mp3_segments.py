"""Would decoding an mp3 once and slicing it, or one open handle per file, give read_segment's samples?

Usage: python benchmarks/mp3_segments.py MP3 [MP3 ...] [--segments 15] [--seed 0]

For random segments of each file, compares pats.audio.read_segment (a fresh open, a seek with preroll)
bit for bit with (1) the whole file decoded once and sliced, (2) one handle per file kept open and seeked
segment after segment in time order. Prints how many segments differ under each.
"""

from __future__ import annotations

import argparse

import numpy as np
import soundfile as sf

from pats import audio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--segments", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    total = whole_differs = handle_differs = 0
    for path in args.files:
        whole, sr = sf.read(path, dtype="float32", always_2d=True)
        whole = whole.mean(axis=1, dtype=np.float32) if whole.shape[1] > 1 else whole[:, 0]
        duration = len(whole) / sr
        starts = np.sort(rng.uniform(0, duration - 3, args.segments))
        with sf.SoundFile(path) as handle:
            for start in starts:
                length = float(rng.uniform(0.5, min(12.0, duration - start)))
                y, _ = audio.read_segment(path, float(start), length)
                s0 = round(start * sr)
                whole_differs += whole[s0 : s0 + len(y)].tobytes() != y.tobytes()
                pre = min(s0, round(audio.MP3_PREROLL * sr))
                handle.seek(s0 - pre)
                kept = handle.read(pre + len(y), dtype="float32", always_2d=True)[pre:]
                kept = kept.mean(axis=1, dtype=np.float32) if kept.shape[1] > 1 else kept[:, 0]
                handle_differs += kept[: len(y)].tobytes() != y.tobytes()
                total += 1
    print(f"{total} segments: {whole_differs} differ decoded whole, {handle_differs} differ through one open handle")


if __name__ == "__main__":
    main()
