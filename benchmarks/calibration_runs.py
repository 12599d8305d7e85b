"""Is the harness calibrated? (issue 12, item 5)

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/calibration_runs.py --work /tmp/pats_cal

Two generated corpora that differ only in `--coupling`: 0 (the audio carries no information about the
motion) and 1 (every stroke is caused by the audio). On each, every model is trained with `pats bench` at
the cpu preset for every seed (two runs at a time, one torch thread each; resumable), beside its controls
and the oracle (`--truth`). Then, per corpus, each *cell* (model x seed x speaker, and pooled) compares the
model on its matched audio with itself on random re-pairings of audio and test intervals (the
permutation test, `pats.tables.audio_test`; and, for comparison, the interval bootstrap against the one
scored shuffled-audio control), and with the speaker's mean pose by the paired bootstrap over test
intervals (`pats.tables.compare` on that one seed). On coupling 0 the share of cells where the model
"uses the audio" at p < 0.05 is the harness' false-positive rate (chance: 0.05 of the cells for the
one-sided permutation test); on coupling 1 the share that uses the audio and beats the mean pose, both at
p < 0.01, is its power. Writes
`benchmarks/results/calibration_runs.json` and prints the markdown of benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from scipy.stats import binom

ROOT = Path(__file__).resolve().parents[1]
PATS = str(ROOT / ".venv/bin/pats")


def sh(*args: str, log: Path | None = None) -> None:
    """Run a command, its output into ``log``; raise with the log's tail when it fails."""
    with open(log or os.devnull, "w") as f:
        r = subprocess.run(list(args), stdout=f, stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if r.returncode:
        tail = log.read_text()[-2000:] if log else ""
        raise SystemExit(f"failed ({r.returncode}): {' '.join(args)}\n{tail}")


def corpus(work: Path, coupling: float, speakers: str, minutes: float, seed: int) -> tuple[Path, Path]:
    """Synthesise, ingest and split one corpus (skipped when it exists)."""
    raw, out = work / f"c{coupling:g}" / "raw", work / f"c{coupling:g}" / "corpus"
    if not (out / "manifest.csv").is_file():
        sh(
            PATS,
            "synth",
            str(raw),
            "--styles",
            speakers,
            "--minutes",
            str(minutes),
            "--seed",
            str(seed),
            "--coupling",
            str(coupling),
            "--force",
        )
        sh(PATS, "ingest", str(raw), str(out), "--jobs", "2")
        sh(PATS, "split", str(out), "--by", "predefined")
    return raw, out


def cells(results: dict, model: str, speakers: list[str]) -> list[dict]:
    """Per seed and per speaker (and pooled): whether the model uses the audio, by the permutation test
    (``permutation``) and by the interval bootstrap against the one scored shuffled-audio control
    (``shuffled_audio``), and the model against the mean pose and the oracle (bootstrap)."""
    from pats import tables

    runs = results["runs"]
    out = []
    for seed_key in runs[model]:
        one = {name: {seed_key: r[seed_key]} for name, r in runs.items() if r and seed_key in r}
        for spk in [None, *speakers]:
            row = {"model": model, "seed": seed_key, "speaker": spk or "pooled"}
            for ref in ("shuffled_audio", "mean_pose", "oracle"):
                if ref in one:
                    b = tables.compare(one[model], one[ref], spk)
                    row[ref] = {"diff": b.diff, "p": b.p_value, "ci": list(b.ci)}
            t = tables.audio_test(one.get("shuffled_audio"), spk)
            if t is not None:
                row["permutation"] = {"diff": t["diff"], "p": t["p"], "permutations": t["permutations"]}
            out.append(row)
    return out


def _count(rows: list[dict], key: str, alpha: float) -> int:
    return sum(key in r and r[key]["diff"] > 0 and r[key]["p"] < alpha for r in rows)


def summary_rows(results: dict, model: str) -> dict:
    """The run's pooled PCK (mean, std over seeds), its oracle's and strongest trivial control's, and the
    seed-and-interval bootstrap of the model against them and its shuffled-audio control (the headline)."""
    s = results["summary"]
    row = {"model": model, "pck": s[model]["pooled"]["pck"], "headline": results["headline"][model]}
    for ref in ("shuffled_audio", "mean_pose", "pooled_mean_pose", "random_window", "oracle"):
        if ref in s:
            row[ref] = s[ref]["pooled"]["pck"]
    for k in ("f1_macro", "diversity_within", "beat_consistency", "timing_f1"):
        row[k] = {
            name: s[name]["pooled"].get(k) for name in (model, "shuffled_audio", "mean_pose", "oracle") if name in s
        }
    if s[model].get("transfer"):
        row["transfer"] = {
            name: s[name].get("transfer") for name in (model, "target_mean_pose", "target_random_window") if name in s
        }
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/pats_cal")
    ap.add_argument("--speakers", default="corden,lec_cosmic")
    ap.add_argument("--minutes", type=float, default=24.0)
    ap.add_argument("--models", default="mixstage,stage,s2g")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=1200)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/calibration_runs.json"))
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    corpora = {c: corpus(work, c, args.speakers, args.minutes, 0) for c in (0.0, 1.0)}
    t_corpus = time.perf_counter() - t0
    jobs = []
    for c, (raw, out) in corpora.items():
        for m in args.models.split(","):
            run = work / f"c{c:g}" / "runs" / m
            jobs.append(
                (
                    c,
                    m,
                    run,
                    [
                        PATS,
                        "bench",
                        "--model",
                        m,
                        "--corpus",
                        str(out),
                        "--speakers",
                        args.speakers,
                        "--preset",
                        "cpu",
                        "--seeds",
                        args.seeds,
                        "--steps",
                        str(args.steps),
                        "--lr",
                        "1e-3",
                        "--select",
                        "pck",
                        "--eval-every",
                        str(max(1, args.steps // 6)),
                        "--truth",
                        str(raw / "truth" / "truth.h5"),
                        "--out",
                        str(run),
                    ],
                )
            )
    with ThreadPoolExecutor(args.jobs) as ex:
        list(
            ex.map(
                lambda j: (j[2].mkdir(parents=True, exist_ok=True), sh(*j[3], log=j[2].parent / f"{j[1]}.log")), jobs
            )
        )
    wall = time.perf_counter() - t0
    speakers = args.speakers.split(",")
    report: dict = {"args": vars(args), "corpus_seconds": t_corpus, "wall_seconds": wall, "corpora": {}}
    for c in corpora:
        rows, summaries = [], []
        for c_, m, run, _cmd in jobs:
            if c_ == c:
                res = json.loads((run / "results.json").read_text())
                rows += cells(res, m, speakers)
                summaries.append(summary_rows(res, m))
        n = len(rows)
        both = [
            r
            for r in rows
            if "permutation" in r
            and r["permutation"]["diff"] > 0
            and r["permutation"]["p"] < 0.01
            and r["mean_pose"]["diff"] > 0
            and r["mean_pose"]["p"] < 0.01
        ]
        perm05 = _count(rows, "permutation", 0.05)
        boot05 = _count(rows, "shuffled_audio", 0.05)
        boot_two_sided = sum(r["shuffled_audio"]["p"] < 0.05 for r in rows)
        report["corpora"][f"{c:g}"] = {
            "summaries": summaries,
            "cells": rows,
            "n_cells": n,
            # the permutation p is one-sided (model better on its matched audio): chance is 0.05 of the cells
            "permutation_p05": perm05,
            "permutation_p05_chance": 0.05 * n,
            "permutation_p05_p_by_chance": float(binom.sf(perm05 - 1, n, 0.05)) if n else None,
            "permutation_p01": _count(rows, "permutation", 0.01),
            # the bootstrap p is two-sided: a cell better at p < 0.05 happens by chance in 0.025 of them
            "bootstrap_better_p05": boot05,
            "bootstrap_better_p05_chance": 0.025 * n,
            "bootstrap_better_p05_p_by_chance": float(binom.sf(boot05 - 1, n, 0.025)) if n else None,
            "bootstrap_two_sided_p05": boot_two_sided,
            "uses_audio_and_beats_mean_pose_p01": len(both),
            "commands": [" ".join(j[3]) for j in jobs if j[0] == c],
        }
    Path(args.out).write_text(json.dumps(report, indent=1))
    for c, r in report["corpora"].items():
        print(f"\n### coupling {c}: {r['n_cells']} cells (model x seed x speaker or pooled)\n")
        print(
            f"- uses the audio, permutation test, p < 0.05: {r['permutation_p05']} cells (chance "
            f"{r['permutation_p05_chance']:.2f}; P(>= that many by chance) = {r['permutation_p05_p_by_chance']:.3f}); "
            f"p < 0.01: {r['permutation_p01']}"
        )
        print(
            f"- better than the one shuffled-audio control, interval bootstrap, p < 0.05: {r['bootstrap_better_p05']} "
            f"(chance {r['bootstrap_better_p05_chance']:.2f}; P = {r['bootstrap_better_p05_p_by_chance']:.3f}); "
            f"different in either direction: {r['bootstrap_two_sided_p05']}"
        )
        print(
            f"- uses the audio (permutation p < 0.01) and beats the mean pose (p < 0.01): "
            f"{r['uses_audio_and_beats_mean_pose_p01']}\n"
        )
        print(
            "| model | PCK (3 seeds) | − strongest trivial (p) | matched − re-paired audio (permutation p) | − oracle (p) | oracle |"
        )
        print("|---|---|---|---|---|---|")
        for x in r["summaries"]:
            h = x["headline"]

            def hb(key, h=h):
                return f"{h[key]['diff']:+.3f} ({h[key]['p']:.3f})" if key in h else "—"

            pck = x["pck"]
            print(
                f"| {x['model']} | {pck[0]:.3f} ± {pck[1]:.3f} | {hb('strongest_trivial')} "
                f"({h.get('strongest_trivial', {}).get('against', '')}) | {hb('audio_permutation')} | {hb('oracle')} | "
                f"{x.get('oracle', [float('nan')])[0]:.3f} |"
            )
        print()
        print(
            "| model | seed | speaker | matched − re-paired | permutation p | − one shuffled control | bootstrap p "
            "| − mean pose | p | − oracle | p |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        nan = {"diff": float("nan"), "p": float("nan")}
        for x in r["cells"]:
            o, q = x.get("oracle", nan), x.get("permutation", nan)
            print(
                f"| {x['model']} | {x['seed']} | {x['speaker']} | {q['diff']:+.3f} | {q['p']:.3f} | "
                f"{x['shuffled_audio']['diff']:+.3f} | {x['shuffled_audio']['p']:.3f} | {x['mean_pose']['diff']:+.3f} | "
                f"{x['mean_pose']['p']:.3f} | {o['diff']:+.3f} | {o['p']:.3f} |"
            )
    print(f"\nwall {wall / 60:.1f} min", file=sys.stderr)


if __name__ == "__main__":
    main()
