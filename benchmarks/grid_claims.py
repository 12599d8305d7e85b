"""The paper's findings tested on a finished `pats bench --suite table1` / `--suite table2` run, and the dev curves.

    python benchmarks/grid_claims.py RUNS [--out benchmarks/results/grid_claims.md]

RUNS is the ``--out`` folder of both suites (``RUNS/<set>/<model>/results.json``). Writes Markdown:

* dev curves: per set and model, the dev PCK of every evaluation, averaged over seeds, and how it was judged to
  have levelled off (the mean over the last quarter of the evaluations against the quarter before it);
* claim by claim, with p-values: multi-speaker training beats single-speaker training (Mix-StAGE on 8 speakers
  against one CMix-GAN per speaker, and against Mix-StAGE on 2 speakers, on the same speakers' test
  intervals); Mix-StAGE beats S2G, StAGE, MUNIT and CMix-GAN on PCK (paired bootstrap over seeds and test
  intervals, pats.tables.compare) and on F1 (Welch's t-test over the training seeds, the only unit F1 has);
  style transfer is recognised from motion (transfer accuracy of the velocity classifier against chance and
  against a held target pose, sign-flip test over the ordered speaker pairs).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
from scipy import stats

from pats import tables
from pats.suites import ATTRIBUTE_PAIRS, SPEAKER_SETS

BASELINES = ("s2g", "stage", "munit", "cmixgan")


def _results(runs: Path, key: str, model: str) -> dict | None:
    p = runs / key / model / "results.json"
    return json.loads(p.read_text()) if p.is_file() else None


def _histories(runs: Path, key: str, model: str) -> dict[str, list[list[tuple[int, float]]]]:
    """Per trained model name (``mixstage``, ``s2g_corden``, ...): one dev curve per seed."""
    out: dict[str, list[list[tuple[int, float]]]] = {}
    for state in sorted((runs / key / model).glob("seed*/*/state.json")):
        h = json.loads(state.read_text())["history"]
        out.setdefault(state.parent.name, []).append([(int(e["step"]), float(e["dev"])) for e in h])
    return out


def levelled(curve: np.ndarray) -> tuple[float, float]:
    """(mean of the last quarter of a dev curve, its gain over the quarter before)."""
    q = max(1, len(curve) // 4)
    last, before = curve[-q:].mean(), curve[-2 * q : -q].mean()
    return float(last), float(last - before)


def dev_curves(runs: Path, entries, models) -> str:
    """A table of each set's and model's mean dev curve and its levelling-off figures."""
    rows = []
    steps_header: list[int] | None = None
    for entry in entries:
        for model in models:
            for name, seeds in _histories(runs, entry.key, model).items():
                if not seeds or any(len(s) != len(seeds[0]) for s in seeds):
                    continue
                steps = [s for s, _ in seeds[0]]
                steps_header = steps_header or steps
                mean = np.mean([[d for _, d in s] for s in seeds], axis=0)
                best = int(np.median([s[int(np.argmax([d for _, d in s]))][0] for s in seeds]))
                last, gain = levelled(mean)
                shown = " ".join(f"{v:.3f}" for v in mean[1::2])
                rows.append(f"| {entry.key} | {name} | {len(seeds)} | {shown} | {best} | {last:.3f} | {gain:+.3f} |")
    if steps_header is None:
        return "No dev curves found.\n"
    head = " ".join(str(s) for s in steps_header[1::2])
    return (
        f"| set | model | seeds | dev PCK at steps {head} | median best step | last quarter | gain over the quarter before |\n"
        "|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n"
    )


def _line(what: str, b) -> str:
    return f"{what}: {b.diff:+.3f} (95% CI {b.ci[0]:+.3f} to {b.ci[1]:+.3f}), p = {b.p_value:.3f}"


def _f1_seeds(res: dict, model: str, speaker: str | None = None) -> list[float]:
    out = []
    for seed in res["runs"][model].values():
        d = seed["pooled"] if speaker is None else seed["per_speaker"][speaker]
        out.append(float(d["f1"]))
    return out


def _welch(a: list[float], b: list[float]) -> str:
    t = stats.ttest_ind(a, b, equal_var=False)
    return f"F1 {np.mean(a):.3f} vs {np.mean(b):.3f} ({np.mean(a) - np.mean(b):+.3f}), Welch p = {t.pvalue:.3f}"


def claim_multi_speaker(runs: Path) -> list[str]:
    """Mix-StAGE on more speakers against single-speaker training, on the shared speakers' test intervals."""
    out = []
    mix8, mix2 = _results(runs, "spk8", "mixstage"), _results(runs, "spk2", "mixstage")
    for speaker in SPEAKER_SETS[0].speakers:
        for other_key, other_model, label in (
            ("spk8", "cmixgan", "one CMix-GAN per speaker (8-speaker set)"),
            ("spk2", "cmixgan", "one CMix-GAN per speaker (2-speaker set)"),
        ):
            other = _results(runs, other_key, other_model)
            if mix8 and other:
                b = tables.compare(mix8["runs"]["mixstage"], other["runs"][other_model], speaker)
                out.append("- " + _line(f"{speaker}: Mix-StAGE on 8 speakers minus {label}, PCK", b))
        if mix8 and mix2:
            b = tables.compare(mix8["runs"]["mixstage"], mix2["runs"]["mixstage"], speaker)
            out.append("- " + _line(f"{speaker}: Mix-StAGE on 8 speakers minus Mix-StAGE on 2, PCK", b))
    return out


def claim_beats_baselines(runs: Path) -> list[str]:
    """Mix-StAGE against each baseline, per speaker set, pooled PCK and F1."""
    out = []
    for entry in SPEAKER_SETS:
        mix = _results(runs, entry.key, "mixstage")
        if not mix:
            continue
        for base in BASELINES:
            other = _results(runs, entry.key, base)
            if not other:
                continue
            b = tables.compare(mix["runs"]["mixstage"], other["runs"][base])
            f1 = _welch(_f1_seeds(mix, "mixstage"), _f1_seeds(other, base))
            out.append(f"- {entry.label}: " + _line(f"Mix-StAGE minus {base}, pooled PCK", b) + f"; {f1}")
    return out


def sign_flip_p(x: np.ndarray, n: int = 20000, seed: int = 0) -> float:
    """Two-sided sign-flip test of mean(x) = 0 over the items of x: exact up to 16 items, else ``n`` random
    flips (``numpy.random.default_rng(seed)``) with the observed one counted."""
    x = np.asarray(x, float)
    obs = abs(x.mean()) - 1e-12
    if len(x) <= 16:
        signs = np.array(list(itertools.product((1, -1), repeat=len(x))))
        return float((np.abs((signs * x).mean(1)) >= obs).mean())
    signs = np.random.default_rng(seed).choice((1, -1), size=(n, len(x)))
    return float(((np.abs((signs * x).mean(1)) >= obs).sum() + 1) / (n + 1))


def claim_transfer(runs: Path, entries, models) -> list[str]:
    """Transfer recognised from motion: the velocity classifier's accuracy per ordered pair, against chance and
    against the held target pose (target_mean_pose), averaged over seeds; sign-flip test over the pairs."""
    out = []
    for entry in entries:
        for model in models:
            res = _results(runs, entry.key, model)
            if not res or "target_mean_pose" not in res["runs"]:
                continue
            chance = 1.0 / len(entry.speakers)

            def per_pair(name: str, res: dict = res) -> dict[str, float]:
                seeds = list(res["runs"][name].values())
                pairs = seeds[0]["transfer"]["pairs"]
                return {
                    p: float(np.mean([s["transfer"]["pairs"][p]["transfer_acc_motion"] for s in seeds])) for p in pairs
                }

            acc, held = per_pair(model), per_pair("target_mean_pose")
            x = np.array([acc[p] for p in acc])
            d = np.array([acc[p] - held[p] for p in acc])
            out.append(
                f"- {entry.label}, {model}: motion transfer accuracy {x.mean():.2f} over {len(x)} ordered pairs "
                f"(chance {chance:.2f}, p = {sign_flip_p(x - chance):.3f}); minus the held target pose "
                f"{d.mean():+.2f}, p = {sign_flip_p(d):.3f}"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    t1_models = ("s2g", "cmixgan", "munit", "stage", "mixstage")
    text = "## Dev curves (table 1 sets)\n\n" + dev_curves(a.runs, SPEAKER_SETS, t1_models)
    text += "\n## Dev curves (table 2 attribute pairs)\n\n" + dev_curves(
        a.runs, ATTRIBUTE_PAIRS, ("munit", "stage", "mixstage")
    )
    text += "\n## Multi-speaker training against single-speaker training\n\n" + "\n".join(claim_multi_speaker(a.runs))
    text += "\n\n## Mix-StAGE against the baselines\n\n" + "\n".join(claim_beats_baselines(a.runs))
    text += "\n\n## Style transfer recognised from motion\n\n" + "\n".join(
        claim_transfer(a.runs, SPEAKER_SETS + ATTRIBUTE_PAIRS, ("munit", "stage", "mixstage"))
    )
    text += "\n"
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
