"""The paper's grids (pats.suites) and the tables with significance marks (pats.tables), on known answers."""

from __future__ import annotations

import numpy as np
import pytest

from pats import suites, tables

FOUR = ["corden", "lec_cosmic", "ytch_prof", "oliver"]


def test_plan_runs_what_the_corpus_has_and_names_what_it_lacks():
    entries, skipped = suites.plan("table1", FOUR)
    assert [e.key for e in entries] == ["spk2", "spk4"]
    assert skipped == [
        "table1 '8 speakers' skipped: the corpus has no ellen, noah, lec_evol, maher "
        "(it needs corden, lec_cosmic, ytch_prof, oliver, ellen, noah, lec_evol, maher)"
    ]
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
        out[f"seed{s}"] = {
            "intervals": {
                "id": [f"i{k:02d}" for k in range(len(pck))],
                "speaker": list(speakers),
                "pck_sum": (pck * 64).tolist(),
                "frames": [64] * len(pck),
            }
        }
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
    summary = {
        m: {
            "pooled": {"pck": (tables._pooled(tables.interval_scores(r)[1]), None), "f1": (0.5, None)},
            "per_speaker": {s: {"pck": (0.4, None), "f1": (0.5, None)} for s in speakers},
        }
        for m, r in runs.items()
    }
    return {"runs": runs, "summary": summary}


def test_table1_bolds_the_significantly_best_and_daggers_beating_the_mean_pose():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    spk = ["corden"] * 10 + ["lec_cosmic"] * 10
    rng = np.random.default_rng(1)
    base = np.linspace(0.3, 0.6, 20)
    runs = {
        "mean_pose": _run(base, spk),
        "random_window": _run(base - 0.1, spk),
        "mixstage": _run(base + 0.15, spk),
        "stage": _run(base + 0.02 * rng.standard_normal(20), spk),
    }
    results = {"spk2": {m: _results(runs, entry.speakers) for m in ("mixstage", "stage")}}
    text = tables.table1(results, [entry], ["stage", "mixstage"])
    pooled = next(line for line in text.splitlines() if line.startswith("| 2 | pooled |"))
    cells = [c.strip() for c in pooled.split("|")[3:-1]]
    # stage PCK, stage F1, mixstage PCK, mixstage F1, then the references; paper numbers in brackets
    assert cells[0] == "0.45 [0.36]"  # stage: no better than the mean pose, not the best
    assert cells[2] == "**0.60**† [0.34]"  # mixstage: best by a margin and above the mean pose
    assert cells[3] == "0.50 [0.22]"
    assert cells[4] == "0.45"  # mean_pose has no paper number


def test_table1_daggers_against_the_strongest_trivial_control_and_marks_using_the_audio():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    spk = ["corden"] * 10 + ["lec_cosmic"] * 10
    base = np.linspace(0.3, 0.6, 20)
    shared = {"mean_pose": _run(base, spk), "random_window": _run(base + 0.2, spk)}
    # both models beat the mean pose clearly, neither beats the random window (the strongest control);
    # mixstage beats its own shuffled-audio control, stage does not
    own = {
        "mixstage": (_run(base + 0.15, spk), _run(base, spk)),
        "stage": (_run(base + 0.1, spk), _run(base + 0.1, spk)),
    }
    results = {"spk2": {}}
    for m, (model, shuffled) in own.items():
        runs = {**shared, m: model, "shuffled_audio": shuffled}
        results["spk2"][m] = _results(runs, entry.speakers)
    text = tables.table1(results, [entry], ["stage", "mixstage"])
    pooled = next(line for line in text.splitlines() if line.startswith("| 2 | pooled |"))
    cells = [c.strip() for c in pooled.split("|")[3:-1]]
    assert cells[0] == "0.55 [0.36]"  # stage: above the mean pose, but not the random window: no dagger
    assert cells[2] == "**0.60**‡ [0.34]"  # mixstage: best, uses the audio, below the strongest control
    assert "strongest trivial control" in text
    assert "| 2 | mixstage | 0.60 | +0.150 |" in text  # the audio block (bootstrap: no permutation test here)
    assert "| 2 | stage | 0.55 | +0.000 | 1.000 |" in text


def test_table2_shows_the_transfer_controls_and_the_motion_classifier():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    t_model = {
        "is": (1.8, None),
        "transfer_acc": (0.9, None),
        "is_motion": (1.5, None),
        "transfer_acc_motion": (0.8, None),
    }
    t_held = {
        "is": (2.0, None),
        "transfer_acc": (1.0, None),
        "is_motion": (1.0, None),
        "transfer_acc_motion": (0.5, None),
    }
    summary = {"mixstage": {"transfer": t_model}, "target_mean_pose": {"transfer": t_held}}
    results = {"spk2": {"mixstage": {"summary": summary}}}
    text = tables.table2(results, [entry], ["mixstage"])
    acc, motion = text.split("From motion alone")
    assert "| target_mean_pose | 1.00 |" in acc  # a held pose fools the pose classifier ...
    assert "| target_mean_pose | 0.50 |" in motion  # ... not the one of velocities: chance
    assert "| mixstage | 0.80 |" in motion and "| target_random_window | — |" in motion


def test_table2_shows_is_paper_numbers_and_chance():
    entry = suites.Entry("2 speakers", "spk2", ("corden", "lec_cosmic"))
    transfer = {"is": (1.8, 0.1), "is_std": (0.05, 0.0), "transfer_acc": (0.9, None)}
    results = {"spk2": {"mixstage": {"summary": {"mixstage": {"transfer": transfer}}}}}
    text = tables.table2(results, [entry], ["mixstage", "munit"])
    assert "| mixstage | 1.80 ± 0.10 [2.61] |" in text
    assert "| munit | — [1.11] |" in text
    assert "| mixstage | 0.90 |" in text and "| chance | 0.50 |" in text


def _interval_bootstrap(a, b):
    from pats import metrics as pm

    return pm.paired_bootstrap(
        tables.interval_scores(a)[1],
        tables.interval_scores(b)[1],
        n=tables.BOOTSTRAP_N,
        seed=0,
        statistic=tables._pooled,
    )


def test_seed_and_interval_bootstrap_with_one_seed_is_the_interval_bootstrap():
    spk = ["a"] * 12 + ["b"] * 13  # an odd count of intervals too
    rng = np.random.default_rng(4)
    base = rng.uniform(0.3, 0.6, 25)
    model, ref = _run(base + 0.03 * rng.standard_normal(25), spk), _run(base, spk)
    got = tables.compare(model, ref)
    assert got == _interval_bootstrap(model, ref)  # diff, p and CI, exactly
    assert tables.compare(model, ref, speaker="b") != got


def test_seed_and_interval_bootstrap_with_identical_seeds_is_the_interval_bootstrap():
    spk = ["a"] * 10 + ["b"] * 10
    base = np.linspace(0.3, 0.6, 20)
    one, two = _run(base + 0.02, spk, seeds=1), _run(base + 0.02, spk, seeds=2)  # jitter 0: seed1 = seed0
    assert two["seed0"] == two["seed1"]
    ref = _run(base, spk, seeds=1)
    assert tables.compare(two, ref) == _interval_bootstrap(one, ref) == tables.compare(one, ref)
    ref2 = _run(base, spk, seeds=2)  # paired seeds (same labels) give the same answer
    assert tables.compare(two, ref2) == tables.compare(one, ref)


def test_seed_resampling_widens_the_interval_when_seeds_disagree():
    spk = ["a"] * 20
    base = np.linspace(0.3, 0.6, 20)
    ref = _run(base, spk, seeds=2)
    steady = _run(base + 0.05, spk, seeds=2)
    shaky = {"seed0": _run(base, spk)["seed0"], "seed1": _run(base + 0.10, spk)["seed0"]}  # same mean, +0.05
    a, b = tables.compare(steady, ref), tables.compare(shaky, ref)
    assert a.diff == pytest.approx(b.diff) == pytest.approx(0.05)
    assert (b.ci[1] - b.ci[0]) > 2 * (a.ci[1] - a.ci[0])  # the seed-to-seed spread counts
    # the raw function: seeds drawn independently when A and B were not trained with the same seeds
    _, _, x = tables.seed_scores(shaky)
    _, _, y = tables.seed_scores(_run(base, spk))
    c = tables.seed_interval_bootstrap(x, y, paired_seeds=False)
    assert c.diff == pytest.approx(0.05) and c.ci[0] < 0.05 < c.ci[1]
    with pytest.raises(ValueError, match="paired_seeds"):
        tables.seed_interval_bootstrap(x, y)


def test_run_table_headlines_the_margin_over_the_strongest_trivial_control():
    spk = ["corden"] * 10 + ["lec_cosmic"] * 10
    base = np.linspace(0.3, 0.6, 20)
    runs = {
        "mixstage": _run(base + 0.10, spk),
        "mean_pose": _run(base, spk),
        "pooled_mean_pose": _run(base - 0.2, spk),
        "random_window": _run(base + 0.05, spk),
        "shuffled_audio": _run(base + 0.02, spk),
        "oracle": _run(base + 0.3, spk),
    }
    summary = _results(runs, ["corden", "lec_cosmic"])["summary"]
    summary["target_mean_pose"] = {"transfer": {"transfer_acc": (1.0, None), "transfer_acc_motion": (0.5, None)}}
    head = tables.headline(runs)
    assert list(head) == ["mixstage"]
    d = head["mixstage"]
    assert d["strongest_trivial"]["against"] == "random_window"  # the best of the three, not the mean pose
    assert d["strongest_trivial"]["diff"] == pytest.approx(0.05) and d["strongest_trivial"]["p"] < 0.01
    assert d["shuffled_audio"]["diff"] == pytest.approx(0.08)
    assert d["oracle"]["diff"] == pytest.approx(-0.2) and d["oracle"]["ci"][1] < 0
    text = tables.run_table(summary, ["corden", "lec_cosmic"], "test", runs)
    lines = text.splitlines()
    assert lines[0].startswith("Headline:") and "strongest trivial control: random_window" in lines[0]
    assert lines[2].startswith("- mixstage - random_window: +0.050")
    assert lines[3].startswith("- mixstage - shuffled_audio: +0.080")
    assert lines[4].startswith("- mixstage - oracle: -0.200")
    assert "| target_mean_pose | 1.00 | 0.50 |" in text  # transfer controls beside the model
    assert "| oracle | 0.75 | 0.50 |" in text  # pooled metrics table: pck, f1


def _perm(own, null, spk_own=None, spk_null=None):
    return {
        "permutation": {
            "permutations": len(null),
            "own": {"pooled": own, "per_speaker": {"a": spk_own or own}},
            "null": {"pooled": list(null), "per_speaker": {"a": list(null if spk_null is None else spk_null)}},
        }
    }


def test_audio_test_is_the_exact_permutation_p_over_seeds():
    null = np.linspace(0.30, 0.40, 19)
    above = tables.audio_test({"seed0": _perm(0.5, null)})
    assert above["p"] == pytest.approx(1 / 20) and above["diff"] == pytest.approx(0.5 - null.mean())
    middle = tables.audio_test({"seed0": _perm(0.35, null)})
    assert middle["p"] == pytest.approx(11 / 20)  # 10 re-pairings at or above 0.35 (0.35 itself too), plus 1
    # two seeds: own and every re-pairing averaged over the seeds before ranking
    two = tables.audio_test({"seed0": _perm(0.5, null), "seed1": _perm(0.2, null)})
    assert two["own"] == pytest.approx(0.35) and two["p"] == pytest.approx(11 / 20)
    assert tables.audio_test({"seed0": _perm(0.5, null, 0.1, null)}, speaker="a")["p"] == 1.0
    assert tables.audio_test({"seed0": {}}) is None and tables.audio_test(None) is None
