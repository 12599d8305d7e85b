"""What a local worker's result costs to send and receive: in-band pickle against the out-of-band transfer.

Usage: python benchmarks/result_transfer.py [--results 200] [--mb 0.75] [--repeats 6]

A forked worker sends `results` dicts of three float arrays (`mb` MB each result, about the 30-minute bench
corpus's 150 MB in all) through a duplex multiprocessing pipe, as ingest's local pool has it: (1) in band, a
protocol-5 pickle sent with Connection.send_bytes and read with Connection.recv, as before aad7781;
(2) `pats.executors._reply` / `_read_reply`, the arrays out of band. CPU seconds of the receiver and of the
sender (process time), rounds alternating the two ways; medians over `repeats` rounds. Writes
benchmarks/results/result_transfer.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import pickle
import statistics
import time
from pathlib import Path

import numpy as np

from pats import executors

HERE = Path(__file__).resolve().parent


def _results(n: int, mb: float) -> list[dict]:
    k = int(mb * 1e6 / 8 / 3)
    return [{"a": np.full(k, float(i)), "b": np.ones(k), "c": np.zeros(2 * k, np.float32)} for i in range(n)]


def _sender(conn, way: str, n: int, mb: float) -> None:
    results = _results(n, mb)
    conn.recv()
    c0 = time.process_time()
    for r in results:
        if way == "in_band":
            conn.send_bytes(pickle.dumps((0, True, r), protocol=pickle.HIGHEST_PROTOCOL))
        else:
            executors._reply(conn, 0, True, r)
    conn.send(time.process_time() - c0)


def _once(way: str, n: int, mb: float) -> tuple[float, float]:
    ctx = mp.get_context("fork")
    ours, theirs = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=_sender, args=(theirs, way, n, mb))
    proc.start()
    theirs.close()
    time.sleep(0.3)  # let the worker build its results first
    c0 = time.process_time()
    ours.send(None)
    for _ in range(n):
        _, _, value = ours.recv() if way == "in_band" else executors._read_reply(ours)
        del value
    receiver = time.process_time() - c0
    sender = ours.recv()
    proc.join()
    return receiver, sender


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=int, default=200)
    ap.add_argument("--mb", type=float, default=0.75)
    ap.add_argument("--repeats", type=int, default=6)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "result_transfer.json")
    args = ap.parse_args()
    ways = ("in_band", "out_of_band")
    runs: dict[str, list[tuple[float, float]]] = {w: [] for w in ways}
    for r in range(args.repeats):
        for way in ways if r % 2 == 0 else ways[::-1]:
            runs[way].append(_once(way, args.results, args.mb))
    out = {
        way: {
            "receiver_cpu_s": statistics.median(rc for rc, _ in rs),
            "sender_cpu_s": statistics.median(sc for _, sc in rs),
            "receiver_range": [min(rc for rc, _ in rs), max(rc for rc, _ in rs)],
            "sender_range": [min(sc for _, sc in rs), max(sc for _, sc in rs)],
        }
        for way, rs in runs.items()
    }
    out["megabytes"] = args.results * args.mb
    out["repeats"] = args.repeats
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    for way in ways:
        print(f"{way}: receiver {out[way]['receiver_cpu_s']:.3f} s, sender {out[way]['sender_cpu_s']:.3f} s CPU")


if __name__ == "__main__":
    main()
