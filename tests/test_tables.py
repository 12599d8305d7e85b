"""The paper's grids (pats.suites) and the tables with significance marks (pats.tables), on known answers."""
from __future__ import annotations

import numpy as np
import pytest

from pats import suites, tables

FOUR = ["corden", "lec_cosmic", "ytch_prof", "oliver"]


def test_plan_runs_what_the_corpus_has_and_names_what_it_lacks():
    entries, skipped = suites.plan("table1", FOUR)
    assert [e.key for e in entries] == ["spk2", "spk4"]
    assert skipped == ["table1 '8 speakers' skipped: the corpus has no ellen, noah, lec_evol, maher "
                       "(it needs corden, lec_cosmic, ytch_prof, oliver, ellen, noah, lec_evol, maher)"]
    entries, skipped = suites.plan("table2", FOUR)
    # the primary-arm pair is derived from lec_cosmic (pats.transforms), so it runs on these four
    assert [e.key for e in entries] == ["spk2", "spk4", "primary_arm"]
    assert len(skipped) == 4 and any("no seth" in m for m in skipped)
    with pytest.raises(ValueError, match="unknown suite 'table3'"):
        suites.plan("table3", FOUR)


def test_paper_numbers_are_the_reference_tables():
    assert suites.PAPER_TABLE1["spk4"]["pooled"]["mixstage"] == (0.39, 0.35)
    assert suites.PAPER_TABLE1["spk2"]["lec_cosmic"]["mixstage"] == (None, 0.49)  # illegible in the source
    assert suites.PAPER_TABLE2["stage"]["orientation"] == 6.81
    for key in suites.PAPER_TABLE1:  # single-speaker models repeat across the speaker sets
        assert suites.PAPER_TABLE1[key]["corden"]["s2g"] == (0.30, 0.05)


def _run(pck_per_interval, speakers, seeds=1, jitter=0.0):
    """A run's results as run_bench stores them: per seed, per-interval PCK sums over 64 frames each."""
    rng = np.random.default_rng(0)
    out = {}
    for s in range(seeds):
        pck = np.clip(np.asarray(pck_per_interval) + jitter * rng.standard_normal(len(pck_per_interval)), 0, 1)
        out[f"seed{s}"] = {"intervals": {"id": [f"i{k:02d}" for k in range(len(pck))], "speaker": list(speakers),
                                         "pck_sum": (pck * 64).tolist(), "frames": [64] * len(pck)}}
    return out


def test_compare_is_the_pooled_difference_with_a_bootstrap_p():
    spk = ["a"] * 10 + ["b"] * 10
    base = np.linspace(0.3, 0.6, 20)
    better, same = _run(base + 0.1, spk), _run(base, spk)
    b = tables.compare(better, same)
    assert b.diff == pytest.approx(0.1) and b.p_value < 0.01
    assert tables.compare(same, same).p_value == 1.0
    only_b = tables.compare(better, same, speaker="b")
    assert only_b.diff == pytest.approx(0.1)
    ids, x = tables.interval_scores(better, "a")
    assert ids == [f"i{k:02d}" for k in range(10)] and x[:, 1].tolist() == [64] * 10


def _results(runs: dict, speakers):
    summary = {m: {"pooled": {"pck": (tables._pooled(tables.interval_scores(r)[1]), None), "f1": (0.5, None)},
                   "per_speaker": {s: {"pck": (0.4, None), "f1": (0.5, None)} for s in speakers}}
               for m, r in runs.items()}
    return {"runs": runs, "summary": summary}


def test_table1_bolds_the_significantly_best_and_daggers_beating_the_mean_pose():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    spk = ["corden"] * 10 + ["lec_cosmic"] * 10
    rng = np.random.default_rng(1)
    base = np.linspace(0.3, 0.6, 20)
    runs = {"mean_pose": _run(base, spk), "random_window": _run(base - 0.1, spk),
            "mixstage": _run(base + 0.15, spk), "stage": _run(base + 0.02 * rng.standard_normal(20), spk)}
    results = {"spk2": {m: _results(runs, entry.speakers) for m in ("mixstage", "stage")}}
    text = tables.table1(results, [entry], ["stage", "mixstage"])
    pooled = next(line for line in text.splitlines() if line.startswith("| 2 | pooled |"))
    cells = [c.strip() for c in pooled.split("|")[3:-1]]
    # stage PCK, stage F1, mixstage PCK, mixstage F1, then the references; paper numbers in brackets
    assert cells[0] == "0.45 [0.36]"  # stage: no better than the mean pose, not the best
    assert cells[2] == "**0.60**† [0.34]"  # mixstage: best by a margin and above the mean pose
    assert cells[3] == "0.50 [0.22]"
    assert cells[4] == "0.45"  # mean_pose has no paper number


def test_table2_shows_is_paper_numbers_and_chance():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    transfer = {"is": (1.8, 0.1), "is_std": (0.05, 0.0), "transfer_acc": (0.9, None)}
    results = {"spk2": {"mixstage": {"summary": {"mixstage": {"transfer": transfer}}}}}
    text = tables.table2(results, [entry], ["mixstage", "munit"])
    assert "| mixstage | 1.80 ± 0.10 [2.61] |" in text
    assert "| munit | — [1.11] |" in text
    assert "| mixstage | 0.90 |" in text and "| chance | 0.50 |" in text
