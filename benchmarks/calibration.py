"""Real PATS statistics beside those of a generated corpus (issue 12): the table of docs/synth.md, "Calibration".

    .venv/bin/python benchmarks/calibration.py --speakers 4 --minutes 10 --seed 0

Synthesises and ingests a corpus (default: the `pats synth` defaults) into a temporary folder, measures it
and the real files of ../shared/data (the noah interval, muvar/oliver.h5) with `pats.synth.calibration`,
prints the markdown table and writes benchmarks/results/calibration.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import h5py
import numpy as np

from pats.corpus import Corpus
from pats.ingest import ingest
from pats.synth import calibration as cal
from pats.synth import synthesize
from pats.synth.corpus import DEFAULT_COUPLING

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speakers", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--coupling", type=float, default=DEFAULT_COUPLING)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/calibration.json"))
    args = ap.parse_args()
    with h5py.File(SHARED / "pats/processed/noah/cmu0000033570.h5", "r") as f:
        real_pose, real_mel = f["pose/normalize"][()], f["audio/log_mel_400"][()]
    with tempfile.TemporaryDirectory() as tmp:
        raw, out = Path(tmp) / "raw", Path(tmp) / "corpus"
        synthesize(raw, speakers=args.speakers, minutes=args.minutes, seed=args.seed, coupling=args.coupling)
        oliver_raw, oliver_out = Path(tmp) / "oliver_raw", Path(tmp) / "oliver"
        synthesize(
            oliver_raw, styles=["oliver"], minutes=max(6.0, args.minutes * 0.6), seed=args.seed, coupling=args.coupling
        )
        ingest(raw, out, jobs=2)
        ingest(oliver_raw, oliver_out, jobs=2)
        per = cal.corpus_intervals(out)
        gen = cal.motion_statistics([p for v in per.values() for p in v])
        gen_oliver = cal.motion_statistics(cal.corpus_intervals(oliver_out)["oliver"])
        c = Corpus(out)
        m = c.manifest[c.manifest["status"] == "ok"]
        pairs = [(c.read(i, "pose/normalize"), c.read(i, "audio/log_mel_400")) for i in m["interval_id"]]
        per_speaker_pck = {s: float(np.median(cal.window_mean_pck(v))) for s, v in per.items()}
    real = cal.motion_statistics([real_pose])
    real["window_mean_pck_hop1"] = [
        float(x) for x in np.percentile(cal.window_mean_pck([real_pose], hop=1), [0, 50, 100])
    ]
    corr = {
        "real": [cal.loudness_speed_correlation([(real_pose, real_mel)], lag) for lag in range(4)],
        "generated": [cal.loudness_speed_correlation(pairs, lag) for lag in range(4)],
    }
    oliver_real = cal.muvar_std(SHARED / "pats/muvar/oliver.h5")
    rows = cal.calibration_rows(real, gen, oliver_real, gen_oliver["joint_std"])
    rows.insert(
        1,
        (
            "… per 64-frame window at hop 1 (real) / median per speaker (generated)",
            " / ".join(f"{x:.2f}" for x in real["window_mean_pck_hop1"]),
            ", ".join(f"{s} {v:.2f}" for s, v in per_speaker_pck.items()),
        ),
    )
    rows.append(
        (
            "loudness vs summed wrist speed, Pearson r at lag 0 / 1 / 2 / 3 frames",
            " / ".join(f"{x:.2f}" for x in corr["real"]),
            " / ".join(f"{x:.2f}" for x in corr["generated"]),
        )
    )
    print("| statistic | real PATS | generated |\n|---|---|---|")
    for name, a, b in rows:
        print(f"| {name} | {a} | {b} |")
    Path(args.out).write_text(
        json.dumps(
            {
                "args": vars(args),
                "real": real,
                "generated": gen,
                "generated_oliver": gen_oliver,
                "oliver_real_std": oliver_real,
                "per_speaker_window_mean_pck": per_speaker_pck,
                "loudness_speed_correlation": corr,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
