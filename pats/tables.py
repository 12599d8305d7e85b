"""Markdown tables of bench results: one run's table, and the paper's Tables 1 and 2 for a suite.

Significance follows the paper's rule (bold at p < 0.1) with the recipe of docs/bench.md (Significance), from
section 9.5, extended to training seeds: a paired bootstrap over training seeds *and* test intervals
(:func:`seed_interval_bootstrap`, 2000 resamples, seed 0) of the pooled PCK. Each resample draws the seeds
with replacement and the test intervals with replacement, averages each interval's score over the drawn
seeds, and takes ``sum(pck_sum) / sum(frames)`` over the drawn intervals; with one seed (or identical
seeds) it is exactly the interval bootstrap of ``pats.metrics.paired_bootstrap``. In Table 1 a PCK is bold
when that model is the best in its row and better than every other model of the row at p < 0.1; a dagger
marks a model better than the mean-pose reference at p < 0.1. The paper's own numbers stand beside ours in
brackets where a row matches. A run's table (:func:`run_table`) headlines each model's margin over the
strongest trivial control, over its own shuffled-audio control and against the oracle.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from . import metrics as pm

if TYPE_CHECKING:
    import numpy.typing as npt

    from .suites import Entry

BOOTSTRAP_N = 2000
ALPHA = 0.1
#: The trivial controls of pats.bench, in table order: outputs that ignore the audio.
TRIVIAL = ("mean_pose", "pooled_mean_pose", "random_window")
#: The references of Table 1 (the trivial controls; the same in every run of a speaker set).
REFERENCES = TRIVIAL
#: Style-transfer controls: scored on transfer only.
TRANSFER_CONTROLS = ("target_mean_pose", "target_random_window")
#: Every control pats.bench scores beside a model: the trivial ones, the model driven by another interval's
#: audio, the audio-determined pose of a synthetic corpus, and the style-transfer controls.
CONTROLS = TRIVIAL + ("shuffled_audio", "oracle") + TRANSFER_CONTROLS
#: Pooled metrics shown in a run's second table, in order (those a run has).
METRIC_COLUMNS = (
    "pck",
    "f1",
    "f1_macro",
    "diversity",
    "diversity_within",
    "fid",
    "l1",
    "beat_consistency",
    "timing_f1",
)
TRANSFER_COLUMNS = ("transfer_acc", "is", "transfer_acc_motion", "is_motion")
#: The official code's metrics (pats.bench.EXPRESSIVE_METRICS), shown under the official protocol.
EXPRESSIVE_COLUMNS = ("spatialNorm", "spatial", "energy", "power", "w1_velocity", "w1_acceleration")


def fmt(ms: Sequence[float | None] | None) -> str:
    """``mean ± std`` with two decimals, or just the mean when std is undefined (one seed)."""
    if ms is None:
        return "—"
    m, s = ms
    if m is None or not np.isfinite(m):
        return "—"
    return f"{m:.2f}" if s is None or not np.isfinite(s) else f"{m:.2f} ± {s:.2f}"


def models_of(runs: dict) -> list[str]:
    """The trained models of a run's ``runs`` (every entry that is not a control)."""
    return [n for n in runs if n not in CONTROLS]


def strongest_trivial(runs: dict, speaker: str | None = None) -> str | None:
    """The trivial control (:data:`TRIVIAL`) with the highest pooled PCK (averaged over seeds)."""
    present = [r for r in TRIVIAL if r in runs and runs[r]]
    if not present:
        return None
    return max(present, key=lambda r: _pooled(interval_scores(runs[r], speaker)[1]))


def _bootstrap_dict(b: pm.Bootstrap, against: str) -> dict:
    return {"against": against, "diff": b.diff, "ci": [b.ci[0], b.ci[1]], "p": b.p_value}


def audio_test(shuffled_run: dict | None, speaker: str | None = None) -> dict | None:
    """The permutation test of audio use from a run's ``shuffled_audio`` entry (``pats.bench.audio_null``): the
    model's PCK on the matched audio (``own``, averaged over the seeds) minus the mean of its PCK over the K
    re-pairings of audio and intervals (each re-pairing averaged over the seeds that have it), and the exact
    one-sided ``p = (1 + #{null >= own}) / (1 + K)``; ``{"diff", "own", "null_mean", "null_ci" (2.5 and 97.5
    percentiles), "p", "permutations"}``. None where no seed has the test (fewer than two test intervals, or a
    run written before it)."""
    perms = [r["permutation"] for r in (shuffled_run or {}).values() if r.get("permutation")]
    if not perms:
        return None

    def pick(x: dict) -> Any:
        return x["pooled"] if speaker is None else x["per_speaker"].get(speaker)

    own = [pick(p["own"]) for p in perms]
    null = [pick(p["null"]) for p in perms]
    if any(v is None for v in own) or any(v is None for v in null):
        return None
    k = min(len(v) for v in null)
    own_m = float(np.mean(own))
    null_m = np.mean([np.asarray(v[:k], np.float64) for v in null], axis=0)
    p = (1 + int((null_m >= own_m).sum())) / (1 + k)
    return {
        "diff": own_m - float(null_m.mean()),
        "own": own_m,
        "null_mean": float(null_m.mean()),
        "null_ci": [float(np.percentile(null_m, 2.5)), float(np.percentile(null_m, 97.5))],
        "p": p,
        "permutations": k,
    }


def headline(runs: dict) -> dict:
    """Per model: the seed-and-interval bootstrap of its pooled PCK minus that of the strongest trivial control,
    of its shuffled-audio control and of the oracle (those present): ``{model: {"strongest_trivial": {"against",
    "diff", "ci", "p"}, "shuffled_audio": {...}, "oracle": {...}}}``; with the permutation test of audio use in
    the run (:func:`audio_test`), ``"audio_permutation"`` too, the test to read for "does it use the audio"."""
    out = {}
    best = strongest_trivial(runs)
    for name in models_of(runs):
        if not runs[name]:
            continue
        d = {}
        for key, ref in (("strongest_trivial", best), ("shuffled_audio", "shuffled_audio"), ("oracle", "oracle")):
            if ref is not None and runs.get(ref):
                d[key] = _bootstrap_dict(compare(runs[name], runs[ref]), ref)
        t = audio_test(runs.get("shuffled_audio"))
        if t is not None:
            d["audio_permutation"] = {"against": f"{t['permutations']} re-pairings of audio and intervals", **t}
        out[name] = d
    return out


def _line(name: str, ref: str, b: dict) -> str:
    return f"- {name} - {ref}: {b['diff']:+.3f} (95% CI {b['ci'][0]:+.3f} to {b['ci'][1]:+.3f}), p = {b['p']:.3f}"


def _audio_line(name: str, t: dict) -> str:
    return (
        f"- {name} uses the audio? PCK on the matched audio minus its mean over {t['permutations']} re-pairings "
        f"of audio and test intervals: {t['diff']:+.3f} (re-pairings' 95% range {t['null_ci'][0]:.3f} to "
        f"{t['null_ci'][1]:.3f}, matched {t['own']:.3f}), permutation p = {t['p']:.3f}"
    )


def _uses_audio(shuffled_run: dict | None, run: dict | None, speaker: str | None) -> tuple[float, float] | None:
    """(difference, p) of the test of audio use: the permutation test where the run has it, else the
    seed-and-interval bootstrap against the one shuffled-audio control (runs written before the test)."""
    t = audio_test(shuffled_run, speaker)
    if t is not None:
        return t["diff"], t["p"]
    if shuffled_run and run:
        b = compare(run, shuffled_run, speaker)
        return b.diff, b.p_value
    return None


def run_table(
    summary: dict,
    speakers: list[str],
    label: str,
    runs: dict | None = None,
    head: dict | None = None,
    protocol: str = "paper",
) -> str:
    """One bench run. With ``runs``, a headline first: per model, the seed-and-interval bootstrap of its pooled
    PCK against the strongest trivial control, its shuffled-audio control and the oracle. Then PCK and F1 per
    speaker and pooled, one row per model and control; the pooled motion and timing metrics (with
    ``protocol="official"`` also the official code's: spatialNorm, spatial, energy, power, W1); style transfer
    beside its controls (multi-speaker models); and each model against the mean-pose references. ``head``: the
    :func:`headline` of ``runs`` when already computed."""
    official = protocol == "official"
    cols = speakers + ["pooled"]
    lines = []
    if runs:
        head = headline(runs) if head is None else head
        best = strongest_trivial(runs)
        if head:
            lines += [
                f"Headline: pooled PCK of each model minus a control's (paired bootstrap over training seeds "
                f"and test intervals, {BOOTSTRAP_N} resamples); strongest trivial control: {best or '—'}.",
                "",
            ]
            for name, d in head.items():
                for key in ("strongest_trivial", "shuffled_audio", "oracle"):
                    if key in d:
                        lines.append(_line(name, d[key]["against"], d[key]))
                if "audio_permutation" in d:
                    lines.append(_audio_line(name, d["audio_permutation"]))
            lines.append("")
    style = {n: s for n, s in summary.items() if "pooled" in s}
    lines += [
        f"Style preservation, {len(speakers)} speakers ({label}); mean ± std over seeds; "
        "'pooled' = all test frames (the paper's Mean rows).",
        "",
        "| model | " + " | ".join(f"{c} PCK | {c} F1" for c in cols) + " |",
        "|---|" + "---|---|" * len(cols),
    ]
    for name, s in style.items():
        cells = []
        for c in cols:
            d = s["pooled"] if c == "pooled" else s["per_speaker"].get(c, {})
            cells += [fmt(d.get("pck")), fmt(d.get("f1"))]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    metric_cols = [m for m in METRIC_COLUMNS if any(m in s["pooled"] for s in style.values())]
    if style and metric_cols:
        lines += [
            "",
            "Pooled metrics (mean ± std over seeds): f1_macro per speaker, diversity_within about each "
            "speaker's own mean, fid in z-space; beat_consistency and timing_f1 are '—' where undefined "
            "(no motion beats) or without --truth.",
            "",
            "| model | " + " | ".join(metric_cols) + " |",
            "|---|" + "---|" * len(metric_cols),
        ]
        for name, s in style.items():
            lines.append(f"| {name} | " + " | ".join(fmt(s["pooled"].get(m)) for m in metric_cols) + " |")
    ex_cols = [m for m in EXPRESSIVE_COLUMNS if official and any(m in s["pooled"] for s in style.values())]
    if style and ex_cols:
        lines += [
            "",
            "The official code's metrics, pooled (mean ± std over seeds; lower is better; one official "
            "call per test interval): spatialNorm (the official selection key) and spatial about the "
            "normalisation mean pose, energy and power on velocities and accelerations, W1 of the mean "
            "joint speed and acceleration.",
            "",
            "| model | " + " | ".join(ex_cols) + " |",
            "|---|" + "---|" * len(ex_cols),
        ]
        for name, s in style.items():
            lines.append(f"| {name} | " + " | ".join(fmt(s["pooled"].get(m)) for m in ex_cols) + " |")
    transfer = {n: s["transfer"] for n, s in summary.items() if s.get("transfer")}
    if transfer:
        tcols = [m for m in TRANSFER_COLUMNS if any(m in t for t in transfer.values())]
        pairs = "each speaker to the next, (s + 1) mod N," if official else "all ordered speaker pairs"
        lines += [
            "",
            f"Style transfer, {pairs} pooled (chance transfer_acc: "
            f"{1 / max(len(speakers), 1):.2f}); _motion: the classifier of velocities, which a held pose "
            "cannot pass.",
            "",
            "| model | " + " | ".join(tcols) + " |",
            "|---|" + "---|" * len(tcols),
        ]
        for name, t in transfer.items():
            lines.append(f"| {name} | " + " | ".join(fmt(t.get(m)) for m in tcols) + " |")
    refs = [r for r in ("mean_pose", "pooled_mean_pose") if (runs or {}).get(r)]
    if refs:
        assert runs is not None  # refs are entries of runs
        lines += [
            "",
            "Pooled PCK of each model minus a reference's (paired bootstrap over training seeds and test "
            f"intervals, {BOOTSTRAP_N} resamples):",
        ]
        for name in (n for n in models_of(runs) if runs[n]):
            for ref in refs:
                lines.append(_line(name, ref, _bootstrap_dict(compare(runs[name], runs[ref]), ref)))
    return "\n".join(lines) + "\n"


def seed_scores(run: dict, speaker: str | None = None) -> tuple[list[str], list[str], np.ndarray]:
    """(seed labels, interval ids, (seeds, n, 2) array of [pck_sum, frames]) of one model's runs; only the
    intervals of ``speaker`` when given."""
    labels = list(run)
    seeds = [run[k]["intervals"] for k in labels]
    ids = seeds[0]["id"]
    if any(s["id"] != ids for s in seeds):
        raise ValueError("the seeds of a run were scored on different test intervals")
    keep = [i for i, spk in enumerate(seeds[0]["speaker"]) if speaker is None or spk == speaker]
    x = np.stack(
        [
            np.stack([np.asarray(s["pck_sum"], np.float64)[keep], np.asarray(s["frames"], np.float64)[keep]], axis=1)
            for s in seeds
        ]
    )
    return labels, [ids[i] for i in keep], x


def interval_scores(run: dict, speaker: str | None = None) -> tuple[list[str], np.ndarray]:
    """(interval ids, (n, 2) array of [pck_sum, frames]) of one model's runs, averaged over seeds; only the
    intervals of ``speaker`` when given."""
    _, ids, x = seed_scores(run, speaker)
    return ids, np.stack([x[:, :, 0].mean(0), x[0, :, 1]], axis=1)


def _pooled(x: np.ndarray) -> float:
    return float(x[:, 0].sum() / x[:, 1].sum())


def seed_interval_bootstrap(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    n: int = BOOTSTRAP_N,
    seed: int = 0,
    ci: float = 0.95,
    paired_seeds: bool = True,
    statistic: Callable[[np.ndarray], float] = _pooled,
) -> pm.Bootstrap:
    """Paired bootstrap over training seeds and test intervals of ``statistic(A) - statistic(B)``.

    a, b: (S_a, n, ...) and (S_b, n, ...) per-seed, per-interval scores (default: rows [pck_sum, frames] and
    the pooled PCK ``sum(pck_sum) / sum(frames)``), the intervals aligned on axis 1. Each of ``n`` resamples
    draws the intervals with replacement (``numpy.random.default_rng(seed)``, the very draws of
    ``pats.metrics.paired_bootstrap``), and the seeds with replacement (a second stream,
    ``default_rng([seed, 1])``): S_a of A's seeds, and with ``paired_seeds`` (A and B trained with the same
    seeds, e.g. a model and its shuffled-audio control) the same positions of B's, else S_b drawn on their own.
    Each side's per-interval scores are averaged over its drawn seeds, then ``D* = statistic(A*[idx]) -
    statistic(B*[idx])``. ``diff`` is the statistic of the all-seed averages; p (two-sided) and the percentile
    CI as in ``paired_bootstrap``. With one seed (or seeds with identical scores) every seed draw gives the same
    average, and the result equals the interval bootstrap ``paired_bootstrap(mean_a, mean_b, n, seed,
    statistic=statistic)`` exactly.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim < 2 or b.ndim < 2 or a.shape[1:] != b.shape[1:] or a.shape[1] == 0 or not len(a) or not len(b):
        raise ValueError(
            f"per-seed scores must be (seeds, intervals, ...) with matching intervals: {a.shape} vs {b.shape}"
        )
    if paired_seeds and len(a) != len(b):
        raise ValueError(f"paired_seeds: A has {len(a)} seeds and B {len(b)}")
    rng = np.random.default_rng(seed)
    srng = np.random.default_rng([seed, 1])
    m, sa, sb = a.shape[1], len(a), len(b)
    draws = np.empty(n)
    for i in range(n):
        idx = rng.integers(0, m, size=m)
        ka = srng.integers(0, sa, size=sa)
        kb = ka if paired_seeds else srng.integers(0, sb, size=sb)
        draws[i] = statistic(a[ka].mean(0)[idx]) - statistic(b[kb].mean(0)[idx])
    diff = float(statistic(a.mean(0)) - statistic(b.mean(0)))
    p = min(1.0, 2 * min((draws <= 0).mean(), (draws >= 0).mean()))
    lo, hi = np.quantile(draws, [(1 - ci) / 2, (1 + ci) / 2])
    return pm.Bootstrap(diff, float(p), (float(lo), float(hi)))


def compare(run_a: dict, run_b: dict, speaker: str | None = None) -> pm.Bootstrap:
    """Paired bootstrap over training seeds and test intervals (:func:`seed_interval_bootstrap`) of pooled PCK,
    A minus B, over the test intervals both were scored on; the seeds are paired when both runs have the same
    seed labels."""
    la, ids_a, a = seed_scores(run_a, speaker)
    lb, ids_b, b = seed_scores(run_b, speaker)
    if ids_a != ids_b:
        raise ValueError("the two runs were scored on different test intervals")
    return seed_interval_bootstrap(a, b, n=BOOTSTRAP_N, seed=0, paired_seeds=la == lb)


def _paper(value: float | None) -> str:
    return "" if value is None else f" [{value:.2f}]"


def _significantly_above(run_a: dict, run_b: dict | None, speaker: str | None) -> bool:
    """A's pooled PCK above B's at p < ALPHA (seed-and-interval bootstrap); False without B."""
    if not run_b:
        return False
    b = compare(run_a, run_b, speaker)
    return b.diff > 0 and b.p_value < ALPHA


def _row_marks(
    runs: dict, models: list[str], speaker: str | None, own_shuffled: dict | None = None
) -> dict[str, tuple[bool, bool, bool]]:
    """Per model of one row: (significantly the best of the row, significantly better than the row's strongest
    trivial control, significantly better than its own shuffled-audio control, from ``own_shuffled``)."""
    present = [m for m in models if runs.get(m)]
    score = {m: _pooled(interval_scores(runs[m], speaker)[1]) for m in present}
    trivial = strongest_trivial(runs, speaker)
    best = max(present, key=score.__getitem__) if present else None
    others = [m for m in present if m != best]
    best_sig = bool(others) and all(_significantly_above(runs[best], runs[o], speaker) for o in others)
    marks = {}
    for m in present:
        audio = _uses_audio((own_shuffled or {}).get(m), runs[m], speaker)
        marks[m] = (
            m == best and best_sig,
            _significantly_above(runs[m], runs.get(trivial), speaker),
            audio is not None and audio[0] > 0 and audio[1] < ALPHA,
        )
    return marks


def _cell(value: Sequence[float | None] | None, bold: bool = False, dagger: bool = False, audio: bool = False) -> str:
    text = fmt(value)
    return (f"**{text}**" if bold and text != "—" else text) + ("†" if dagger else "") + ("‡" if audio else "")


def _set_runs(got: dict, controls: Iterable[str] = CONTROLS) -> tuple[dict, dict, dict]:
    """The runs, summaries and per-model shuffled-audio runs of one speaker set, ``got[model]`` being a run's
    results.json; the controls that do not depend on the model (the trivial ones, the oracle, the transfer
    controls) are the same in every run of a set (same split, same seeds): they are taken from the first."""
    runs = {m: r["runs"][m] for m, r in got.items()}
    summaries = {m: r["summary"][m] for m, r in got.items()}
    shuffled = {m: r["runs"].get("shuffled_audio") for m, r in got.items()}
    if got:
        first = next(iter(got.values()))
        shared = [c for c in controls if c != "shuffled_audio"]
        runs.update({c: first["runs"][c] for c in shared if c in first["runs"]})
        summaries.update({c: first["summary"][c] for c in shared if c in first["summary"]})
    return runs, summaries, shuffled


#: Pooled metrics of Table 1's second part: what a static or mistimed output cannot pass.
MOTION_COLUMNS = ("f1_macro", "diversity_within", "fid", "beat_consistency", "timing_f1")


def table1(results: dict, entries: Iterable[Entry], models: list[str], references: Iterable[str] = REFERENCES) -> str:
    """The paper's Table 1: rows (speaker set, pooled or speaker), PCK and F1 per model and control, our mean ±
    std over seeds with the paper's number in brackets; then, pooled per speaker set, the metrics a static or
    mistimed output cannot pass and each model's shuffled-audio control. ``results[entry.key][model]`` is a
    run's results.json."""
    from .suites import PAPER_TABLE1

    lines, motion, audio = [], [], []
    any_oracle = any("oracle" in r["runs"] for got in results.values() for r in got.values())
    cols = list(models) + list(references) + (["oracle"] if any_oracle else [])
    lines = [
        "| #spk | speaker | " + " | ".join(f"{m} PCK | {m} F1" for m in cols) + " |",
        "|---|---|" + "---|---|" * len(cols),
    ]
    motion = ["| #spk | model | " + " | ".join(MOTION_COLUMNS) + " |", "|---|---|" + "---|" * len(MOTION_COLUMNS)]
    audio = ["| #spk | model | PCK | matched minus re-paired audio | p |", "|---|---|---|---|---|"]
    for entry in entries:
        runs, summaries, shuffled = _set_runs(results.get(entry.key, {}))
        for speaker in [None, *entry.speakers]:
            name = "pooled" if speaker is None else speaker
            marks = _row_marks(runs, list(models), speaker, shuffled)
            paper = PAPER_TABLE1.get(entry.key, {}).get(name, {})
            cells = []
            for m in cols:
                s = summaries.get(m)
                d = (None if s is None else s.get("pooled") if speaker is None else s["per_speaker"].get(speaker)) or {}
                pp = paper.get(m, (None, None))
                cells += [
                    _cell(d.get("pck"), *marks.get(m, (False, False, False))) + _paper(pp[0]),
                    _cell(d.get("f1")) + _paper(pp[1]),
                ]
            lines.append(f"| {len(entry.speakers)} | {name} | " + " | ".join(cells) + " |")
        for m in cols:
            d = (summaries.get(m) or {}).get("pooled")
            if d:
                motion.append(
                    f"| {len(entry.speakers)} | {m} | " + " | ".join(fmt(d.get(k)) for k in MOTION_COLUMNS) + " |"
                )
        for m in models:
            t = _uses_audio(shuffled.get(m), runs.get(m), None) if runs.get(m) else None
            if t is not None:
                audio.append(
                    f"| {len(entry.speakers)} | {m} | {fmt(summaries[m]['pooled'].get('pck'))} | "
                    f"{t[0]:+.3f} | {t[1]:.3f} |"
                )
    legend = (
        "PCK (alpha 0.1 and 0.2, mean) and mode F1 on the test split, mean ± std over seeds; the paper's "
        "numbers in [brackets]. **bold**: best in the row and better than every other model at "
        f"p < {ALPHA} (paired bootstrap over training seeds and test intervals); †: better than the row's "
        f"strongest trivial control (the best of {', '.join(TRIVIAL)}) at p < {ALPHA}; ‡: better on its "
        f"matched audio than on re-paired audio at p < {ALPHA} (permutation test). mean_pose: each speaker's mean training pose; "
        "pooled_mean_pose: the mean training pose of all the set's speakers; random_window: a random training "
        "window of the same speaker; oracle: the audio-determined pose of a generated corpus (pats bench "
        "--truth)."
    )
    text = "Table 1: style preservation\n\n" + "\n".join(lines) + "\n\n" + legend + "\n"
    if len(motion) > 2:
        text += (
            "\nMetrics a static or mistimed output cannot pass, pooled (mean ± std over seeds): f1_macro, "
            "per-speaker macro mode F1; diversity_within, px about each speaker's own mean (0 for a held pose); "
            "fid, z-space; beat_consistency, velocity peaks against audio onsets (— without motion beats); "
            "timing_f1, velocity peaks against the true strokes (— without --truth)\n\n" + "\n".join(motion) + "\n"
        )
    if len(audio) > 2:
        text += (
            "\nDoes the model use the audio? Pooled PCK on the matched audio minus its mean over random "
            "re-pairings of audio and test intervals (within each speaker), averaged over seeds; p: the "
            "permutation test (pats.bench.audio_null; the seed-and-interval bootstrap against one re-pairing "
            "for runs without it)\n\n" + "\n".join(audio) + "\n"
        )
    return text


def table2(results: dict, entries: Sequence[Entry], models: list[str]) -> str:
    """The paper's Table 2: the inception score of style transfer per model and speaker set beside the transfer
    controls (the target's mean pose held still, a random target window), the fraction of outputs the
    classifier assigns to the target style (chance is 1 / #speakers), and both again from the classifier that
    sees only velocities, which a held pose cannot pass."""
    from .suites import PAPER_TABLE2

    head = "| model | " + " | ".join(e.label for e in entries) + " |"
    sep = "|---|" + "---|" * len(entries)
    rows = [m for m in models] + list(TRANSFER_CONTROLS)
    blocks = {k: [head, sep] for k in ("is", "transfer_acc", "is_motion", "transfer_acc_motion")}
    for m in rows:
        cells: dict[str, list[str]] = {k: [] for k in blocks}
        for e in entries:
            got = results.get(e.key, {})
            src = got.get(m) if m in models else next(iter(got.values()), None)
            t = (src or {}).get("summary", {}).get(m, {}).get("transfer")
            for k in blocks:
                paper = _paper(PAPER_TABLE2.get(m, {}).get(e.key)) if k == "is" else ""
                cells[k].append((fmt(t.get(k)) if t and t.get(k) else "—") + paper)
        for k in blocks:
            blocks[k].append(f"| {m} | " + " | ".join(cells[k]) + " |")
    chance = "| chance | " + " | ".join(f"{1 / len(e.speakers):.2f}" for e in entries) + " |"
    blocks["transfer_acc"].append(chance)
    blocks["transfer_acc_motion"].append(chance)
    return (
        "Table 2: style transfer, inception score (mean ± std over seeds; the paper's in [brackets]); "
        "target_mean_pose and target_random_window are the controls\n\n"
        + "\n".join(blocks["is"])
        + "\n\nFraction of style-transfer outputs classified as the target style\n\n"
        + "\n".join(blocks["transfer_acc"])
        + "\n\nFrom motion alone (a classifier of velocities: a held pose scores at chance): inception score\n\n"
        + "\n".join(blocks["is_motion"])
        + "\n\n... and the fraction classified as the target\n\n"
        + "\n".join(blocks["transfer_acc_motion"])
        + "\n\nThe classifiers are trained on each speaker set's own training windows, "
        "so their inception scores are over that set (the paper's used all 25 PATS speakers).\n"
    )
