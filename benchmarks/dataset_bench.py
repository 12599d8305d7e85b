"""PATSDataset speed and memory, against reading the same arrays from memory in the same run.

Usage: python benchmarks/dataset_bench.py [--work DIR] [--minutes 120] [--items 4000] [--rounds 7]

1. Throughput. A generated corpus of `--minutes` of intervals (default 120 = 2 hours, 4 speakers;
   `pats synth` takes about 1.5 minutes for it and ingest about half a minute more; `--work DIR` keeps
   and reuses it). Random 64-frame windows (pose/normalize + audio/log_mel_400, "time" alignment), in
   batches of 64 through `dataset.loader()` (whole batches read by `__getitems__`, passed on by `collate`;
   persistent workers, started before timing) with 0, 1 and 2 workers, files in the page cache; against
   the ceiling of slicing the same windows out of arrays already in memory (numpy slices, stacked into the
   same batch tensors); beside them `in_memory=True` and, for reference, a plain DataLoader (torch's default
   collate) with no workers. In each of `--rounds` rounds every reader makes one pass of `--items` windows:
   with no workers batch by batch in turn (the machine's load moves from second to second, so each reader
   sees the same), the loaders with workers pass by pass in turn (they read ahead); the figures are each
   reader's median and the ratios of the medians (round by round in the json). For the breakdown,
   the same two reads per window through the source's `read` alone, and as bare h5py slices with handles
   and offsets prepared.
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


def _pass(loader) -> float:
    """Windows/s of one whole pass of a DataLoader."""
    n = 0
    t0 = time.perf_counter()
    for batch in loader:
        n += len(batch["style"])
    return n / (time.perf_counter() - t0)


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) a process has used so far (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _loader_rate(ds, indices, workers: int, plain: bool = False) -> tuple[float, float]:
    """(windows/s of a whole pass, seconds to the first batch of the first pass) over `indices` in batches
    of 64: `ds.loader()` (persistent workers: the pass timed is the second), or with `plain` a DataLoader
    with torch's default collate."""
    from torch.utils.data import DataLoader

    if plain:
        loader = DataLoader(ds, batch_size=BATCH, sampler=indices, num_workers=workers)
    else:
        loader = ds.loader(batch_size=BATCH, sampler=indices, num_workers=workers)
    t0 = time.perf_counter()
    it = iter(loader)
    next(it)
    first = time.perf_counter() - t0
    for _ in it:  # the first pass: worker start-up
        pass
    rate = _pass(loader)
    del it, loader
    return rate, first


class _Ceiling:
    """The ceiling: the same windows sliced from arrays already in memory and stacked into the same batch
    tensors, batch by batch."""

    def __init__(self, ds, indices):
        from pats.audio import frame_times_400

        sel = ds._sel
        self.arrays = {}
        for u in np.unique(ds._win_unit[indices]):
            self.arrays[u] = tuple(np.asarray(sel.source.read(sel.src_id[u], k)) for k in MODS)
        self.units = ds._win_unit[indices]
        self.starts = ds._win_k[indices].astype(np.int64) * ds._pose_step
        self.a0 = np.searchsorted(frame_times_400(200_000), self.starts / 15 - 1e-9)
        self.n_mel = int(round(64 / 15 * 100))

    def batch(self, b: int) -> dict:
        """Batch b (windows [b * 64, (b + 1) * 64) of the indices)."""
        import torch

        poses, mels = [], []
        sl = slice(b * BATCH, (b + 1) * BATCH)
        for u, s, a in zip(self.units[sl], self.starts[sl], self.a0[sl]):
            pose, mel = self.arrays[u]
            poses.append(pose[s : s + 64])
            m = mel[a : a + self.n_mel]
            if len(m) < self.n_mel:
                m = np.concatenate([m, np.repeat(m[-1:], self.n_mel - len(m), axis=0)])
            mels.append(m)
        return {
            "pose": torch.from_numpy(np.stack(poses)),
            "mel": torch.from_numpy(np.stack(mels)),
            "style": torch.zeros(len(poses)),
        }


def _memory_rate(ds, indices) -> float:
    """Windows/s of the ceiling over `indices`."""
    ceiling = _Ceiling(ds, indices)
    t0 = time.perf_counter()
    n = sum(len(ceiling.batch(b)["style"]) for b in range(-(-len(indices) // BATCH)))
    return n / (time.perf_counter() - t0)


def _interleaved(ds, mem, indices: list[int], rounds: int) -> dict[str, list[float]]:
    """Windows/s of the readers with no workers, each round one pass of each, batch by batch in turn (the
    machine's load moves from second to second; this way every reader sees the same)."""
    from torch.utils.data import DataLoader

    ceiling = _Ceiling(ds, np.asarray(indices))
    batches = -(-len(indices) // BATCH)
    rates: dict[str, list[float]] = {k: [] for k in ("ceiling", "workers0", "in_memory", "plain_dataloader")}
    for _ in range(rounds):
        its = {
            "workers0": iter(ds.loader(batch_size=BATCH, sampler=indices)),
            "in_memory": iter(mem.loader(batch_size=BATCH, sampler=indices)),
            "plain_dataloader": iter(DataLoader(ds, batch_size=BATCH, sampler=indices)),
        }
        spent = dict.fromkeys(rates, 0.0)
        names = list(rates)
        for b in range(batches):
            for k in names[b % len(names) :] + names[: b % len(names)]:
                t0 = time.perf_counter()
                ceiling.batch(b) if k == "ceiling" else next(its[k])
                spent[k] += time.perf_counter() - t0
        for k in rates:
            rates[k].append(len(indices) / spent[k])
    return rates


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
        hp[po + s : po + s + 64]
        hm[mo + a : mo + a + n_mel]
    raw = len(units) / (time.perf_counter() - t0)
    for f in files.values():
        f.close()
    return via_read, raw


def throughput(out: Path, items: int, rounds: int) -> dict:
    """The ceiling, the lazy and in-memory readers and a plain DataLoader batch by batch in turn
    (`_interleaved`); the loaders with 0, 1 and 2 workers pass by pass in turn (workers read ahead, so
    they cannot be interleaved by batch). Each reader's median over the rounds, and ratios of the medians."""
    import statistics

    from pats.dataset import PATSDataset

    ds = PATSDataset(out, "all", split=None, modalities=MODS)
    mem = PATSDataset(out, "all", split=None, modalities=MODS, in_memory=True)
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(ds), items).tolist()
    res = {
        "windows": len(ds),
        "speakers": ds.speakers,
        "items": items,
        "rounds": rounds,
        "dtype": str(ds.dtypes[MODS[0]]),
    }
    _warm(out)
    _interleaved(ds, mem, idx[: BATCH * 8], 1)  # warm-up
    rates = _interleaved(ds, mem, idx, rounds)
    res["workers1_first_batch_s"] = _loader_rate(ds, idx, 1)[1]
    res["workers2_first_batch_s"] = _loader_rate(ds, idx, 2)[1]
    loaders = {w: ds.loader(batch_size=BATCH, sampler=idx, num_workers=w) for w in (0, 1, 2)}
    pids = {}
    for w, loader in loaders.items():  # the workers started, the page cache warm
        _pass(loader)
        pids[w] = [os.getpid()] + [p.pid for p in getattr(loader._iterator, "_workers", [])]
    by_workers: dict[int, list[float]] = {w: [] for w in loaders}
    cpu = {w: 0.0 for w in loaders}
    for r in range(rounds):
        for w in [(0, 1, 2), (1, 2, 0), (2, 0, 1)][r % 3]:
            before = [_cpu_s(p) for p in pids[w]]
            by_workers[w].append(_pass(loaders[w]))
            cpu[w] += sum(_cpu_s(p) - b for p, b in zip(pids[w], before))
    del loaders
    batches = rounds * -(-len(idx) // BATCH)
    res["cpu_ms_per_batch"] = {f"workers{w}": cpu[w] / batches * 1e3 for w in cpu}  # main process and workers
    res["per_s"] = {**rates, **{f"pass_workers{w}": v for w, v in by_workers.items()}}
    med = {k: statistics.median(v) for k, v in rates.items()}
    res["memory_slicing_per_s"] = med["ceiling"]
    for k in ("workers0", "in_memory", "plain_dataloader"):
        res[f"{k}_per_s"] = med[k]
        res[f"{k}_ratio"] = med[k] / med["ceiling"]
        res[f"{k}_ratio_by_round"] = [a / b for a, b in zip(rates[k], rates["ceiling"])]
    res["in_memory_workers0_per_s"] = med["in_memory"]
    for w in (0, 1, 2):
        res[f"pass_workers{w}_per_s"] = statistics.median(by_workers[w])
    for w in (1, 2):
        res[f"workers{w}_per_s"] = res[f"pass_workers{w}_per_s"]
        res[f"workers{w}_vs_workers0"] = res[f"pass_workers{w}_per_s"] / res["pass_workers0_per_s"]
        res[f"workers{w}_vs_workers0_by_round"] = [a / b for a, b in zip(by_workers[w], by_workers[0])]
    res["source_read_per_s"], res["h5py_slicing_per_s"] = _read_rates(ds, np.asarray(idx))
    return res


def child_startup(out: str, mode: str) -> None:
    import pandas  # noqa: F401  (imports, torch and pandas included, before the first measurement)

    import pats.dataset  # noqa: F401
    from pats.dataset import PATSDataset

    rss0 = vm_rss_mb()
    t0 = time.perf_counter()
    ds = PATSDataset(out, "all", split=None, modalities=MODS, in_memory=(mode == "memory"))
    t1 = time.perf_counter()
    ds[len(ds) // 2]
    t2 = time.perf_counter()
    rss1 = vm_rss_mb()
    print(
        json.dumps(
            {
                "mode": mode,
                "startup_s": t1 - t0,
                "first_item_s": t2 - t1,
                "rss_before_mb": rss0,
                "rss_after_mb": rss1,
                "rss_growth_mb": rss1 - rss0,
                "windows": len(ds),
                "speakers": len(ds.speakers),
                "intervals": int(len(ds._sel)),
            }
        )
    )


def startup(out: Path) -> dict:
    res = {}
    _warm(out)
    for mode in ("lazy", "memory"):
        line = (
            subprocess.run(
                [sys.executable, __file__, "--child", str(out), mode], check=True, capture_output=True, text=True
            )
            .stdout.strip()
            .splitlines()[-1]
        )
        res[mode] = json.loads(line)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", type=Path, help="folder for the generated corpora (kept and reused)")
    ap.add_argument("--minutes", type=float, default=120.0)
    ap.add_argument("--speakers", type=int, default=4)
    ap.add_argument("--startup-minutes", type=float, default=25.0, help="interval minutes of the 25-speaker corpus")
    ap.add_argument("--items", type=int, default=4000)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of every reader's pass")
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
    res = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "corpus": {"minutes": args.minutes, "speakers": args.speakers, **t_big},
        "startup_corpus": {"minutes": args.startup_minutes, "speakers": 25, **t_25},
    }
    res["throughput"] = throughput(work / "corpus_big", args.items, args.rounds)
    res["startup"] = startup(work / "corpus_25")
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "dataset.json").write_text(json.dumps(res, indent=2) + "\n")
    th, su = res["throughput"], res["startup"]
    print(
        f"dataset: {th['windows']} windows; random 64-frame windows/s, medians of {th['rounds']} rounds, batch by "
        f"batch in turn: ceiling (in-memory slicing) {th['memory_slicing_per_s']:.0f}; lazy, no workers "
        f"{th['workers0_per_s']:.0f} ({th['workers0_ratio']:.2f}; rounds "
        f"{', '.join(f'{r:.2f}' for r in th['workers0_ratio_by_round'])}); in_memory {th['in_memory_per_s']:.0f} "
        f"({th['in_memory_ratio']:.2f}; rounds {', '.join(f'{r:.2f}' for r in th['in_memory_ratio_by_round'])}); "
        f"plain DataLoader {th['plain_dataloader_per_s']:.0f} ({th['plain_dataloader_ratio']:.2f}); pass by pass: "
        f"no workers {th['pass_workers0_per_s']:.0f}, 1 worker {th['workers1_per_s']:.0f} "
        f"({th['workers1_vs_workers0']:.2f}x), 2 workers {th['workers2_per_s']:.0f} "
        f"({th['workers2_vs_workers0']:.2f}x), "
        f"CPU ms a batch (all processes) {', '.join(f'{v:.1f}' for v in th['cpu_ms_per_batch'].values())}; "
        f"source.read alone {th['source_read_per_s']:.0f}/s, h5py slicing {th['h5py_slicing_per_s']:.0f}/s; "
        f"25 speakers start-up lazy {su['lazy']['startup_s']:.2f} s +{su['lazy']['rss_growth_mb']:.0f} MB vs all in "
        f"memory {su['memory']['startup_s']:.2f} s +{su['memory']['rss_growth_mb']:.0f} MB"
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
