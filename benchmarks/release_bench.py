"""PATSDataset reading a released PATS folder directly, beside in_memory=True on the same folder, in one run.

Usage: python benchmarks/release_bench.py [--files 10000] [--work DIR] [--items 6400] [--real PATH]

The folder: `--files` interval files (default 10,000), all of them the one real released interval of
../shared/data/pats (noah, cmu0000033570: 109 frames, float64), copied once into the folder and hard-linked
(symlinked where hard links fail) under distinct ids, spread over 4 speaker folders; its
`cmu_intervals_df.csv` puts every file in train but one in dev and one in test. It is built in `--work`
(default: a temporary folder under /tmp, removed at the end), never in the repository.

1. Start-up, in fresh processes: opening the folder for the first time (`Release` learns every file's
   arrays and writes its index), then again (`PATSDataset` of every speaker, train, pose/normalize +
   audio/log_mel_400: the tables, one stat per file and the index; no interval file is opened), with the
   growth of the resident set. The first open checks no `text/meta` (no text key is asked for); a third
   open with `text/tokens` checks them all (and keeps the verdicts in the index too).
2. Throughput: random (shuffled) 64-frame windows at hop 5 of those two keys, batches of 32 through
   `dataset.loader()` with no workers, the lazy dataset on the folder against `in_memory=True` on the same
   folder (every array read into memory first, as the original PATS loader does), the same windows in the
   same order, in one process, `--repeats` passes each, batch by batch in turn (the machine's load moves from
   second to second): the medians and their ratio (the ratios pass by pass too). Both keep the released
   float64. Note that the 10,000 links share one file, so the lazy reader's page cache holds 3 MB, while
   in_memory holds 10,000 copies (4.6 GB) in memory.
Prints one line and writes benchmarks/results/release.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REAL = ROOT.parent / "shared" / "data" / "pats" / "processed" / "noah" / "cmu0000033570.h5"
MODS = ("pose/normalize", "audio/log_mel_400")
SPEAKERS = ("noah", "oliver", "seth", "shelly")
BATCH = 32

sys.path.insert(0, str(HERE))
from dataset_bench import vm_rss_mb  # noqa: E402  (one reader of /proc for both benchmarks)


def make_release(folder: Path, files: int, real: Path) -> dict:
    """A release folder of `files` links to one real interval file; returns how it was made."""
    from pats.release import RELEASE_COLUMNS, timestamp

    if (folder / "cmu_intervals_df.csv").is_file() and len(list((folder / "processed").rglob("*.h5"))) == files:
        return {"made": False}
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    master = folder / "master.h5"
    shutil.copyfile(real, master)
    link = "hard"
    rows = []
    for i in range(files):
        speaker = SPEAKERS[i % len(SPEAKERS)]
        iid = f"cmu{i:010d}"
        d = folder / "processed" / speaker
        d.mkdir(parents=True, exist_ok=True)
        try:
            os.link(master, d / f"{iid}.h5")
        except OSError:
            link = "symbolic"
            os.symlink(master, d / f"{iid}.h5")
        start = 10.0 * (i // len(SPEAKERS))
        split = "dev" if i == files - 2 else "test" if i == files - 1 else "train"
        rows.append(
            {
                "dataset": split,
                "delta_time": repr(109 / 15),
                "end_time": timestamp(start + 109 / 15),
                "interval_id": iid,
                "speaker": speaker,
                "start_time": timestamp(start),
                "video_fn": f"{speaker}_video_{i // 400}.mp4",
                "video_link": "",
            }
        )
    import pandas as pd

    pd.DataFrame(rows, columns=list(RELEASE_COLUMNS)).to_csv(folder / "cmu_intervals_df.csv", index=False)
    pd.DataFrame(columns=list(RELEASE_COLUMNS)).to_csv(folder / "cmu_intervals_df_transforms.csv", index=False)
    return {"made": True, "links": link}


def child(folder: str, mode: str) -> None:
    t = time.perf_counter()
    import pandas  # noqa: F401  (imports, torch and pandas included, before the first measurement)

    import pats.dataset  # noqa: F401
    import pats.release  # noqa: F401
    from pats.dataset import PATSDataset

    imports_s = time.perf_counter() - t
    rss0 = vm_rss_mb()
    mods = MODS + (("text/tokens",) if mode == "text" else ())
    t0 = time.perf_counter()
    ds = PATSDataset(folder, list(SPEAKERS), split="train", modalities=mods, hop=5)
    t1 = time.perf_counter()
    ds.batch(list(range(0, len(ds), max(1, len(ds) // BATCH)))[:BATCH])
    t2 = time.perf_counter()
    print(
        json.dumps(
            {
                "mode": mode,
                "imports_s": imports_s,
                "startup_s": t1 - t0,
                "first_batch_s": t2 - t1,
                "rss_growth_mb": vm_rss_mb() - rss0,
                "windows": len(ds),
                "intervals": len(ds._sel),
            }
        )
    )


def startup(folder: Path) -> dict:
    res = {}
    for mode in ("first", "again", "text", "text_again"):
        line = (
            subprocess.run(
                [sys.executable, __file__, "--child", str(folder), mode], check=True, capture_output=True, text=True
            )
            .stdout.strip()
            .splitlines()[-1]
        )
        res[mode] = json.loads(line)
    return res


def _rate(ds, order: np.ndarray) -> float:
    """Windows/s of one pass of the dataset's loader over `order` (batches of 32, no workers)."""
    loader = ds.loader(batch_size=BATCH, sampler=order.tolist())
    t0 = time.perf_counter()
    n = 0
    for batch in loader:
        n += len(batch["style"])
    return n / (time.perf_counter() - t0)


def throughput(folder: Path, items: int, repeats: int) -> dict:
    from pats.dataset import PATSDataset

    lazy = PATSDataset(folder, list(SPEAKERS), split="train", modalities=MODS, hop=5)
    order = np.random.default_rng(0).permutation(len(lazy))[:items]
    t0 = time.perf_counter()
    mem = PATSDataset(folder, list(SPEAKERS), split="train", modalities=MODS, hop=5, in_memory=True)
    load_s = time.perf_counter() - t0
    same = all(np.array_equal(lazy.batch(order[:BATCH])[k].numpy(), mem.batch(order[:BATCH])[k].numpy()) for k in MODS)
    res = {
        "windows": len(lazy),
        "items": int(len(order)),
        "dtype": str(lazy.dtypes[MODS[0]]),
        "same_items": same,
        "in_memory_load_s": load_s,
    }
    _rate(lazy, order[: BATCH * 20])  # warm-up: the page cache, the descriptor cache
    _rate(mem, order[: BATCH * 20])
    rates = {"lazy": [], "in_memory": []}
    for _ in range(repeats):  # batch by batch in turn, so that both see the same load of the machine
        its = {
            "lazy": iter(lazy.loader(batch_size=BATCH, sampler=order.tolist())),
            "in_memory": iter(mem.loader(batch_size=BATCH, sampler=order.tolist())),
        }
        spent = {"lazy": 0.0, "in_memory": 0.0}
        for b in range(-(-len(order) // BATCH)):
            for name in ("lazy", "in_memory") if b % 2 == 0 else ("in_memory", "lazy"):
                t0 = time.perf_counter()
                next(its[name])
                spent[name] += time.perf_counter() - t0
        for name in rates:
            rates[name].append(len(order) / spent[name])
    res["per_s"] = rates
    res["lazy_per_s"] = float(np.median(rates["lazy"]))
    res["in_memory_per_s"] = float(np.median(rates["in_memory"]))
    res["ratio"] = res["lazy_per_s"] / res["in_memory_per_s"]
    res["ratios_each_pass"] = [a / b for a, b in zip(rates["lazy"], rates["in_memory"])]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--files", type=int, default=10_000)
    ap.add_argument("--work", type=Path, help="folder for the release (kept and reused); default: a temporary one")
    ap.add_argument("--items", type=int, default=6400, help="windows per pass")
    ap.add_argument("--repeats", type=int, default=5, help="passes of each reader, interleaved; the medians count")
    ap.add_argument("--real", type=Path, default=REAL, help="the real released interval file")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    if not args.real.is_file():
        sys.exit(f"no real PATS interval at {args.real} (../shared/data)")
    tmp = None
    if args.work is None:
        tmp = tempfile.TemporaryDirectory(prefix="pats_release_bench_", dir="/tmp")
        args.work = Path(tmp.name)
    folder = args.work / "release"
    cache = args.work / "cache"
    shutil.rmtree(cache, ignore_errors=True)
    os.environ["PATS_CACHE_DIR"] = str(cache)  # a fresh index: the first open below builds it
    res = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "folder": {"files": args.files, **make_release(folder, args.files, args.real)},
    }
    res["startup"] = startup(folder)
    res["throughput"] = throughput(folder, args.items, args.repeats)
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "release.json").write_text(json.dumps(res, indent=2) + "\n")
    su, th = res["startup"], res["throughput"]
    print(
        f"release folder of {args.files} files: start-up first {su['first']['startup_s']:.2f} s (builds the index), "
        f"again {su['again']['startup_s']:.2f} s (+{su['again']['rss_growth_mb']:.0f} MB), with text/tokens "
        f"{su['text']['startup_s']:.2f} s then {su['text_again']['startup_s']:.2f} s; {th['windows']} windows, "
        f"shuffled, batches of {BATCH}, medians: lazy {th['lazy_per_s']:.0f}/s, "
        f"in_memory {th['in_memory_per_s']:.0f}/s "
        f"(loaded in {th['in_memory_load_s']:.1f} s): ratio {th['ratio']:.2f} "
        f"(passes: {', '.join(f'{r:.2f}' for r in th['ratios_each_pass'])})"
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
