"""Markdown tables of bench results: one run's table, and the paper's Tables 1 and 2 for a suite.

Significance follows the paper's rule (bold at p < 0.1) with the recipe of reference mixstage-models.md
section 9.5: a paired bootstrap over test intervals (``pats.metrics.paired_bootstrap``, 2000 resamples,
seed 0) of the pooled PCK, ``sum(pck_sum) / sum(frames)`` of the resampled intervals, with each interval's
score averaged over the training seeds. In Table 1 a PCK is bold when that model is the best in its row
and better than every other model of the row at p < 0.1; a dagger marks a model better than the mean-pose
reference at p < 0.1. The paper's own numbers stand beside ours in brackets where a row matches.
"""
from __future__ import annotations

import numpy as np

from . import metrics as pm

BOOTSTRAP_N = 2000
ALPHA = 0.1
#: The trivial references of pats.bench, in table order.
REFERENCES = ("mean_pose", "pooled_mean_pose", "random_window")


def fmt(ms) -> str:
    """``mean ± std`` with two decimals, or just the mean when std is undefined (one seed)."""
    if ms is None:
        return "—"
    m, s = ms
    if m is None or not np.isfinite(m):
        return "—"
    return f"{m:.2f}" if s is None or not np.isfinite(s) else f"{m:.2f} ± {s:.2f}"


def run_table(summary: dict, speakers: list[str], label: str, runs: dict | None = None) -> str:
    """One bench run: PCK and F1 per speaker and pooled, one row per model and reference; with ``runs``, the
    paired bootstrap of each model's pooled PCK against the mean-pose reference below it."""
    cols = speakers + ["pooled"]
    head = "| model | " + " | ".join(f"{c} PCK | {c} F1" for c in cols) + " |"
    lines = [f"Style preservation, {len(speakers)} speakers ({label}); mean ± std over seeds; "
             "'pooled' = all test frames (the paper's Mean rows).", "", head,
             "|---|" + "---|---|" * len(cols)]
    for name, s in summary.items():
        cells = []
        for c in cols:
            d = s["pooled"] if c == "pooled" else s["per_speaker"].get(c, {})
            cells += [fmt(d.get("pck")), fmt(d.get("f1"))]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    refs = [r for r in ("mean_pose", "pooled_mean_pose") if r in (runs or {})]
    if refs:
        lines += ["", "Pooled PCK of each model minus a reference's (paired bootstrap over test intervals, "
                  f"{BOOTSTRAP_N} resamples):"]
        for name in (n for n in runs if n not in REFERENCES):
            for ref in refs:
                b = compare(runs[name], runs[ref])
                lines.append(f"- {name} - {ref}: {b.diff:+.3f} (95% CI {b.ci[0]:+.3f} to {b.ci[1]:+.3f}), "
                             f"p = {b.p_value:.3f}")
    return "\n".join(lines) + "\n"


def interval_scores(run: dict, speaker: str | None = None) -> tuple[list[str], np.ndarray]:
    """(interval ids, (n, 2) array of [pck_sum, frames]) of one model's runs, averaged over seeds; only the
    intervals of ``speaker`` when given."""
    seeds = [r["intervals"] for r in run.values()]
    ids = seeds[0]["id"]
    if any(s["id"] != ids for s in seeds):
        raise ValueError("the seeds of a run were scored on different test intervals")
    keep = [i for i, spk in enumerate(seeds[0]["speaker"]) if speaker is None or spk == speaker]
    sums = np.mean([np.asarray(s["pck_sum"], np.float64)[keep] for s in seeds], axis=0)
    frames = np.asarray(seeds[0]["frames"], np.float64)[keep]
    return [ids[i] for i in keep], np.stack([sums, frames], axis=1)


def _pooled(x: np.ndarray) -> float:
    return float(x[:, 0].sum() / x[:, 1].sum())


def compare(run_a: dict, run_b: dict, speaker: str | None = None) -> pm.Bootstrap:
    """Paired bootstrap of pooled PCK, A minus B, over the test intervals both were scored on."""
    ids_a, a = interval_scores(run_a, speaker)
    ids_b, b = interval_scores(run_b, speaker)
    if ids_a != ids_b:
        raise ValueError("the two runs were scored on different test intervals")
    return pm.paired_bootstrap(a, b, n=BOOTSTRAP_N, seed=0, statistic=_pooled)


def _paper(value) -> str:
    return "" if value is None else f" [{value:.2f}]"


def _row_marks(runs: dict, models: list[str], speaker: str | None) -> dict[str, tuple[bool, bool]]:
    """Per model of one row: (significantly the best of the row, significantly better than the mean pose)."""
    present = [m for m in models if m in runs]
    score = {m: _pooled(interval_scores(runs[m], speaker)[1]) for m in present + ["mean_pose"] if m in runs}
    beats = {m: "mean_pose" in runs and score[m] > score["mean_pose"]
             and compare(runs[m], runs["mean_pose"], speaker).p_value < ALPHA for m in present}
    best = max(present, key=score.get) if present else None
    others = [m for m in present if m != best]
    best_sig = bool(others) and all(compare(runs[best], runs[o], speaker).p_value < ALPHA for o in others)
    return {m: (m == best and best_sig, beats[m]) for m in present}


def _cell(value, bold: bool = False, dagger: bool = False) -> str:
    text = fmt(value)
    return (f"**{text}**" if bold and text != "—" else text) + ("†" if dagger else "")


def table1(results: dict, entries, models: list[str], references=REFERENCES) -> str:
    """The paper's Table 1: rows (speaker set, pooled or speaker), PCK and F1 per model, our mean ± std over
    seeds with the paper's number in brackets; ``results[entry.key][model]`` is a run's results.json."""
    from .suites import PAPER_TABLE1
    cols = list(models) + list(references)
    lines = ["| #spk | speaker | " + " | ".join(f"{m} PCK | {m} F1" for m in cols) + " |",
             "|---|---|" + "---|---|" * len(cols)]
    for entry in entries:
        got = results.get(entry.key, {})
        runs = {m: r["runs"][m] for m, r in got.items()}
        summaries = {m: r["summary"][m] for m, r in got.items()}
        if got:  # the references are the same in every run of a set (same split, same seeds): take one
            first = next(iter(got.values()))
            runs.update({ref: first["runs"][ref] for ref in references if ref in first["runs"]})
            summaries.update({ref: first["summary"][ref] for ref in references if ref in first["summary"]})
        for speaker in [None, *entry.speakers]:
            name = "pooled" if speaker is None else speaker
            marks = _row_marks(runs, list(models), speaker)
            paper = PAPER_TABLE1.get(entry.key, {}).get(name, {})
            cells = []
            for m in cols:
                s = summaries.get(m)
                d = (None if s is None else s["pooled"] if speaker is None else s["per_speaker"].get(speaker)) or {}
                pp = paper.get(m, (None, None))
                cells += [_cell(d.get("pck"), *marks.get(m, (False, False))) + _paper(pp[0]),
                          _cell(d.get("f1")) + _paper(pp[1])]
            lines.append(f"| {len(entry.speakers)} | {name} | " + " | ".join(cells) + " |")
    legend = ("PCK (alpha 0.1 and 0.2, mean) and mode F1 on the test split, mean ± std over seeds; the paper's "
              "numbers in [brackets]. **bold**: best in the row and better than every other model at "
              f"p < {ALPHA} (paired bootstrap over test intervals); †: better than the mean-pose reference at "
              f"p < {ALPHA}. mean_pose: each speaker's mean training pose; pooled_mean_pose: the mean training "
              "pose of all the set's speakers; random_window: a random training window of the same speaker.")
    return "Table 1: style preservation\n\n" + "\n".join(lines) + "\n\n" + legend + "\n"


def table2(results: dict, entries, models: list[str]) -> str:
    """The paper's Table 2: the inception score of style transfer per model and speaker set, with the
    fraction of outputs the classifier assigns to the target style (chance is 1 / #speakers)."""
    from .suites import PAPER_TABLE2
    head = "| model | " + " | ".join(e.label for e in entries) + " |"
    sep = "|---|" + "---|" * len(entries)
    is_rows, acc_rows = [head, sep], [head.replace("| model |", "| model (chance) |"), sep]
    for m in models:
        is_cells, acc_cells = [], []
        for e in entries:
            t = results.get(e.key, {}).get(m, {}).get("summary", {}).get(m, {}).get("transfer")
            is_cells.append((fmt(t["is"]) if t else "—") + _paper(PAPER_TABLE2.get(m, {}).get(e.key)))
            acc_cells.append(fmt(t["transfer_acc"]) if t else "—")
        is_rows.append(f"| {m} | " + " | ".join(is_cells) + " |")
        acc_rows.append(f"| {m} | " + " | ".join(acc_cells) + " |")
    acc_rows.append("| chance | " + " | ".join(f"{1 / len(e.speakers):.2f}" for e in entries) + " |")
    return ("Table 2: style transfer, inception score (mean ± std over seeds; the paper's in [brackets])\n\n"
            + "\n".join(is_rows) + "\n\nFraction of style-transfer outputs classified as the target style\n\n"
            + "\n".join(acc_rows) + "\n\nThe classifier is trained on each speaker set's own training windows, "
            "so its inception score is over that set (the paper's used all 25 PATS speakers).\n")
