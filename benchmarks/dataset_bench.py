"""PATSDataset speed and memory, against reading the same arrays from memory in the same run.

Usage: python benchmarks/dataset_bench.py [--work DIR] [--minutes 120] [--items 4000]

1. Throughput. A generated corpus of `--minutes` of intervals (default 120 = 2 hours, 4 speakers;
   `pats synth` takes about 1.5 minutes for it and ingest about half a minute more; `--work DIR` keeps
   and reuses it). Random 64-frame windows (pose/normalize + audio/log_mel_400, "time" alignment), in
   batches of 64 through a DataLoader with 0, 1 and 2 workers, files in the page cache; against the ceiling
   of slicing the same windows out of arrays already in memory (numpy slices, stacked into the same
   batch tensors) and against the Dataset with in_memory=True. For the breakdown, the same two reads per
   window through the source's `read` alone, and as bare h5py slices with handles and offsets prepared.
2. Start-up and memory. A corpus of 25 generated speakers (`--startup-minutes` in all); in a fresh
   process each: the time to build PATSDataset(all speakers, every split) and the growth of the
   resident set (VmRSS of /proc/self/status), lazily (the default) and with in_memory=True, which reads
   every needed array of every interval into memory as the original PATS loader does.
Prints one line and writes benchmarks/results/dataset.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
MODS = ("pose/normalize", "audio/log_mel_400")
BATCH = 64


def vm_rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _make(raw: Path, out: Path, speakers: int, minutes: float) -> dict:
    from pats.ingest import ingest
    from pats.synth import synthesize
    t = {}
    if not (out / "corpus.json").is_file():
        t0 = time.perf_counter()
        synthesize(raw, speakers=speakers, minutes=minutes, seed=0)
        t["synth_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ingest(raw, out, jobs=2)
        t["ingest_s"] = time.perf_counter() - t0
    return t


def _warm(out: Path) -> None:
    for p in sorted((out / "shards").glob("*.h5")):
        with open(p, "rb") as f:
            while f.read(16 << 20):
                pass


def _loader_rate(ds, indices, workers: int) -> tuple[float, float]:
    """(windows/s after the first batch, seconds to the first batch) over `indices` in batches of 64."""
    import torch
    from torch.utils.data import DataLoader
    loader = DataLoader(ds, batch_size=BATCH, sampler=indices, num_workers=workers)
    t0 = time.perf_counter()
    it = iter(loader)
    next(it)
    t1 = time.perf_counter()
    n = 0
    for batch in it:
        n += len(batch["style"])
    t2 = time.perf_counter()
    del it
    return n / (t2 - t1), t1 - t0


def _memory_rate(ds, indices) -> float:
    """Windows/s of the ceiling: the same windows sliced from arrays in memory and stacked into tensors."""
    import torch
    from pats.audio import frame_times_400
    sel = ds._sel
    arrays = {}
    for u in np.unique(ds._win_unit[indices]):
        arrays[u] = tuple(np.asarray(sel.source.read(sel.src_id[u], k)) for k in MODS)
    units = ds._win_unit[indices]
    starts = ds._win_k[indices].astype(np.int64) * ds._pose_step
    centres = frame_times_400(200_000)
    a0 = np.searchsorted(centres, starts / 15 - 1e-9)
    n_mel = int(round(64 / 15 * 100))
    t0 = time.perf_counter()
    n = 0
    for b in range(0, len(indices), BATCH):
        poses, mels = [], []
        for u, s, a in zip(units[b:b + BATCH], starts[b:b + BATCH], a0[b:b + BATCH]):
            pose, mel = arrays[u]
            poses.append(pose[s:s + 64])
            m = mel[a:a + n_mel]
            if len(m) < n_mel:
                m = np.concatenate([m, np.repeat(m[-1:], n_mel - len(m), axis=0)])
            mels.append(m)
        batch = {"pose": torch.from_numpy(np.stack(poses)), "mel": torch.from_numpy(np.stack(mels))}
        n += len(batch["pose"])
    return n / (time.perf_counter() - t0)


def _read_rates(ds, indices) -> tuple[float, float]:
    """Windows/s of (1) the source's own `read` for the same two row ranges per window, no Dataset around
    it; (2) h5py slicing of the shard datasets with handles opened once and offsets looked up beforehand,
    the floor of reading from HDF5 at all."""
    import h5py
    from pats import shards
    sel = ds._sel
    units = ds._win_unit[indices]
    starts = ds._win_k[indices].astype(np.int64) * ds._pose_step
    a0 = np.array([sel.first_at(u, MODS[1], s / 15) for u, s in zip(units, starts)])
    n_mel = int(round(64 / 15 * 100))
    t0 = time.perf_counter()
    for u, s, a in zip(units, starts, a0):
        sel.source.read(sel.src_id[u], MODS[0], s, s + 64)
        sel.source.read(sel.src_id[u], MODS[1], a, a + n_mel)
    via_read = len(units) / (time.perf_counter() - t0)
    m = sel.source.manifest.set_index("interval_id")
    files = {}
    handles = {}
    info = {}
    for u in np.unique(units):
        row = m.loc[sel.src_id[u]]
        if row["shard"] not in files:
            files[row["shard"]] = h5py.File(sel.source.path / shards.SHARDS_DIR / row["shard"], "r")
            handles[row["shard"]] = tuple(files[row["shard"]][k] for k in MODS)
        info[u] = (handles[row["shard"]], int(row["pose_offset"]), int(row["log_mel_400_offset"]))
    t0 = time.perf_counter()
    for u, s, a in zip(units, starts, a0):
        (hp, hm), po, mo = info[u]
        hp[po + s:po + s + 64]
        hm[mo + a:mo + a + n_mel]
    raw = len(units) / (time.perf_counter() - t0)
    for f in files.values():
        f.close()
    return via_read, raw


def throughput(out: Path, items: int) -> dict:
    from pats.dataset import PATSDataset
    ds = PATSDataset(out, "all", split=None, modalities=MODS)
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(ds), items).tolist()
    res = {"windows": len(ds), "speakers": ds.speakers, "items": items}
    _warm(out)
    _loader_rate(ds, idx[: BATCH * 8], 0)  # warm-up
    res["memory_slicing_per_s"] = _memory_rate(ds, np.asarray(idx))
    res["source_read_per_s"], res["h5py_slicing_per_s"] = _read_rates(ds, np.asarray(idx))
    for w in (0, 1, 2):
        rate, first = _loader_rate(ds, idx, w)
        res[f"workers{w}_per_s"] = rate
        res[f"workers{w}_first_batch_s"] = first
        res[f"workers{w}_ratio"] = rate / res["memory_slicing_per_s"]
    mem = PATSDataset(out, "all", split=None, modalities=MODS, in_memory=True)
    res["in_memory_workers0_per_s"], _ = _loader_rate(mem, idx, 0)
    res["in_memory_ratio"] = res["in_memory_workers0_per_s"] / res["memory_slicing_per_s"]
    return res


def child_startup(out: str, mode: str) -> None:
    import pats.dataset  # noqa: F401  (imports, torch included, before the first measurement)
    from pats.dataset import PATSDataset
    rss0 = vm_rss_mb()
    t0 = time.perf_counter()
    ds = PATSDataset(out, "all", split=None, modalities=MODS, in_memory=(mode == "memory"))
    t1 = time.perf_counter()
    ds[len(ds) // 2]
    t2 = time.perf_counter()
    rss1 = vm_rss_mb()
    print(json.dumps({"mode": mode, "startup_s": t1 - t0, "first_item_s": t2 - t1, "rss_before_mb": rss0,
                      "rss_after_mb": rss1, "rss_growth_mb": rss1 - rss0, "windows": len(ds),
                      "speakers": len(ds.speakers), "intervals": int(len(ds._sel))}))


def startup(out: Path) -> dict:
    res = {}
    _warm(out)
    for mode in ("lazy", "memory"):
        line = subprocess.run([sys.executable, __file__, "--child", str(out), mode], check=True,
                              capture_output=True, text=True).stdout.strip().splitlines()[-1]
        res[mode] = json.loads(line)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, help="folder for the generated corpora (kept and reused)")
    ap.add_argument("--minutes", type=float, default=120.0)
    ap.add_argument("--speakers", type=int, default=4)
    ap.add_argument("--startup-minutes", type=float, default=25.0, help="interval minutes of the 25-speaker corpus")
    ap.add_argument("--items", type=int, default=4000)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child_startup(*args.child)
        return
    tmp = None
    if args.work is None:
        tmp = tempfile.TemporaryDirectory(prefix="pats_dataset_bench_")
        args.work = Path(tmp.name)
    work = args.work
    t_big = _make(work / "raw_big", work / "corpus_big", args.speakers, args.minutes)
    t_25 = _make(work / "raw_25", work / "corpus_25", 25, args.startup_minutes)
    res = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
           "corpus": {"minutes": args.minutes, "speakers": args.speakers, **t_big},
           "startup_corpus": {"minutes": args.startup_minutes, "speakers": 25, **t_25}}
    res["throughput"] = throughput(work / "corpus_big", args.items)
    res["startup"] = startup(work / "corpus_25")
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "dataset.json").write_text(json.dumps(res, indent=2) + "\n")
    th, su = res["throughput"], res["startup"]
    print(f"dataset: {th['windows']} windows; random 64-frame windows/s: 0 workers {th['workers0_per_s']:.0f} "
          f"({th['workers0_ratio']:.2f} of in-memory slicing {th['memory_slicing_per_s']:.0f}/s), 1 worker "
          f"{th['workers1_per_s']:.0f} ({th['workers1_ratio']:.2f}), 2 workers {th['workers2_per_s']:.0f} ({th['workers2_ratio']:.2f}), in_memory {th['in_memory_workers0_per_s']:.0f} "
          f"({th['in_memory_ratio']:.2f}); source.read alone {th['source_read_per_s']:.0f}/s, h5py slicing "
          f"{th['h5py_slicing_per_s']:.0f}/s; 25 speakers start-up lazy {su['lazy']['startup_s']:.2f} s "
          f"+{su['lazy']['rss_growth_mb']:.0f} MB vs all in memory {su['memory']['startup_s']:.2f} s "
          f"+{su['memory']['rss_growth_mb']:.0f} MB")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
