"""The benchmark harness core (pats.bench): result files, provenance, controls, determinism, resume, s2g."""

from __future__ import annotations

import csv
import hashlib
import json
import re
import shutil

import numpy as np
import pytest
import torch

from helpers import BENCH_SPEAKERS as SPEAKERS
from helpers import same_weights
from pats.bench import METRICS, STYLE_METRICS, TIMING_METRICS, TRANSFER_CONTROLS, TRIVIAL, run_bench

TINY = dict(
    speakers=SPEAKERS,
    preset="cpu",
    batch_size=8,
    eval_every=5,
    classifier_steps=20,
    model_settings={"scale": 0.0625},
    classifier_settings={"scale": 0.0625},
    permutations=9,
)


@pytest.fixture(scope="module")
def truth(bench_corpus):
    """The fixture corpus' ground truth (coupling 1: every stroke is caused by the audio)."""
    path = bench_corpus.parent / "raw" / "truth" / "truth.h5"
    assert path.is_file()
    return path


@pytest.fixture(scope="module")
def ref20(bench_corpus, truth, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref20")
    return out, run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=out, truth=truth, **TINY)


@pytest.fixture(scope="module")
def data(bench_corpus):
    from pats.bench import _Data

    return _Data(bench_corpus, SPEAKERS, TINY["batch_size"])


def _metrics(res):
    """The runs without what legitimately differs between outs and calls (paths, timings)."""
    runs = json.loads(json.dumps(res["runs"]))
    for r in runs.values():
        for s in r.values():
            sel = s.get("selection")
            if sel is not None:
                for d in sel.values() if "best_step" not in sel else [sel]:
                    d.pop("train_seconds_this_call", None)
                    d.pop("checkpoint", None)
    return runs, res["summary"]


def test_result_files_and_keys(ref20):
    out, res = ref20
    on_disk = json.loads((out / "results.json").read_text())
    assert set(on_disk) == {"schema", "config", "provenance", "controls", "runs", "summary", "headline"}
    assert on_disk["schema"] == "pats.bench/2"
    scored = {"mixstage", *TRIVIAL, "shuffled_audio", "oracle"}
    assert set(on_disk["runs"]) == scored | set(TRANSFER_CONTROLS)
    assert set(on_disk["controls"]) == set(on_disk["runs"]) - {"mixstage"}
    assert on_disk["provenance"]["controls_skipped"] == {}
    for name in scored:
        seed0 = on_disk["runs"][name]["seed0"]
        assert set(seed0["per_speaker"]) == set(SPEAKERS)
        assert set(seed0["intervals"]) == {"id", "speaker", "pck_sum", "frames"}
        for d in list(seed0["per_speaker"].values()) + [seed0["pooled"]]:
            assert set(d) == set(METRICS) | set(TIMING_METRICS)
            assert 0 <= d["pck_0.1"] <= d["pck_0.2"] <= 1
            assert d["pck"] == pytest.approx((d["pck_0.1"] + d["pck_0.2"]) / 2)
            assert 0 <= d["f1_macro"] <= 1 and 0 <= d["timing_f1"] <= 1 and d["fid"] >= 0
        assert set(on_disk["summary"][name]["pooled"]) >= set(STYLE_METRICS)
    for name in TRANSFER_CONTROLS:
        pooled = on_disk["runs"][name]["seed0"]["transfer"]["pooled"]
        assert {"is", "transfer_acc", "is_motion", "transfer_acc_motion"} <= set(pooled)
        assert set(on_disk["summary"][name]) == {"transfer"}
    # a held pose: no spread about its speaker's mean, no strokes, no beats (beat consistency undefined)
    held = on_disk["runs"]["mean_pose"]["seed0"]["pooled"]
    assert held["diversity_within"] == 0 and held["timing_f1"] == 0 and held["beat_consistency"] is None
    assert set(on_disk["headline"]["mixstage"]) == {
        "strongest_trivial",
        "shuffled_audio",
        "oracle",
        "audio_permutation",
    }
    assert on_disk["headline"]["mixstage"]["strongest_trivial"]["against"] in TRIVIAL
    ms = on_disk["runs"]["mixstage"]["seed0"]
    assert set(ms["transfer"]["pairs"]) == {"corden->lec_cosmic", "lec_cosmic->corden"}
    assert 1.0 <= ms["transfer"]["pooled"]["is"] <= len(SPEAKERS) + 1e-9
    assert 1.0 <= ms["transfer"]["pooled"]["is_motion"] <= len(SPEAKERS) + 1e-9
    assert 0 <= ms["transfer"]["pooled"]["transfer_acc_motion"] <= 1
    assert ms["selection"]["best_step"] in (5, 10, 15, 20)
    assert (out / "seed0" / "mixstage" / "best.pt").is_file()
    assert (out / "seed0" / "mixstage" / "last_opt.pt").is_file()
    # the reference that copies real data scores better than chance on PCK
    assert on_disk["runs"]["random_window"]["seed0"]["pooled"]["pck"] > 0

    rows = list(csv.DictReader(open(out / "results.csv")))
    assert set(rows[0]) == {"model", "seed", "speaker", "metric", "value"}
    keys = {(r["model"], r["speaker"], r["metric"]) for r in rows}
    for name in scored:
        for spk in SPEAKERS + ["pooled"]:
            for m in METRICS:
                assert (name, spk, m) in keys
    assert ("mixstage", "corden->lec_cosmic", "is") in keys
    assert ("target_mean_pose", "transfer_pooled", "transfer_acc_motion") in keys

    table = (out / "table.md").read_text()
    for name in on_disk["runs"]:
        assert f"| {name} |" in table
    assert "corden PCK" in table and "pooled F1" in table
    assert table.startswith("Headline:") and "- mixstage - shuffled_audio:" in table
    assert "- mixstage - oracle:" in table


def test_provenance(ref20, bench_corpus):
    out, res = ref20
    prov = res["provenance"]
    assert prov["manifest_sha256"] == hashlib.sha256((bench_corpus / "manifest.csv").read_bytes()).hexdigest()
    for k in ("split_digest", "pats_version", "seeds", "classifier", "motion_classifier", "timings", "truth"):
        assert prov[k] not in (None, "", {})
    for key in ("classifier", "motion_classifier"):
        clf = prov[key]
        assert clf["sha256"] == hashlib.sha256(open(clf["path"], "rb").read()).hexdigest()
    assert prov["motion_classifier"]["features"] == "velocity"
    assert prov["motion_classifier"]["path"].endswith("classifier_velocity.pt")
    assert prov["truth"]["sha256"] == hashlib.sha256(open(prov["truth"]["path"], "rb").read()).hexdigest()
    assert res["config"]["steps"] == 20 and res["config"]["model"] == "mixstage"
    assert res["config"]["speakers"] == SPEAKERS
    # the optimiser state file is a plain dict of tensors
    torch.load(out / "seed0" / "mixstage" / "last_opt.pt", weights_only=True)


def test_same_seed_same_results(ref20, bench_corpus, truth, tmp_path):
    ref_out, res = ref20
    again = run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=tmp_path, truth=truth, **TINY)
    assert _metrics(again) == _metrics(res)
    same_weights(tmp_path, ref_out)  # bit-identical weights: same machine, same thread count


def test_a_finished_run_is_kept_not_scored_again_unless_asked(ref20, bench_corpus, truth, tmp_path):
    ref_out, res = ref20
    out = tmp_path / "copy"
    shutil.copytree(ref_out, out)
    doctored = json.loads((out / "results.json").read_text())
    doctored["provenance"]["marker"] = "kept"  # a results.json that scoring again would not write
    (out / "results.json").write_text(json.dumps(doctored))
    events: list = []
    kept = run_bench(
        bench_corpus, model="mixstage", seeds=(0,), steps=20, out=out, truth=truth, progress=events.append, **TINY
    )
    assert kept["provenance"]["marker"] == "kept"
    assert [e["event"] for e in events] == ["reused"] and str(out) in events[0]["message"]
    again = run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=out, truth=truth, rescore=True, **TINY)
    assert "marker" not in again["provenance"] and _metrics(again) == _metrics(res)
    doctored = json.loads((out / "results.json").read_text())
    doctored["provenance"]["marker"] = "kept"
    (out / "results.json").write_text(json.dumps(doctored))
    other = run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=out, **TINY)  # no truth: scored
    assert "marker" not in other["provenance"] and "oracle" not in other["runs"]


def test_resume_equals_uninterrupted(ref20, bench_corpus, truth, tmp_path):
    ref_out, res = ref20
    # 1) a finished 10-step run extended to 20 steps
    a = tmp_path / "a"
    run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=10, out=a, truth=truth, **TINY)
    extended = run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=a, truth=truth, **TINY)
    assert _metrics(extended) == _metrics(res)  # includes the dev history at steps 15 and 20
    same_weights(a, ref_out)  # the final weights too (needs the restored Adam state to hold)

    # 2) a 20-step run killed after its step-10 checkpoint, then re-run
    b = tmp_path / "b"

    class Stop(Exception):
        pass

    def kill(ev):
        if ev.get("event") == "eval" and ev["step"] == 10:
            raise Stop

    with pytest.raises(Stop):
        run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=b, progress=kill, truth=truth, **TINY)
    assert json.loads((b / "seed0" / "mixstage" / "state.json").read_text())["step"] == 10
    resumed = run_bench(bench_corpus, model="mixstage", seeds=(0,), steps=20, out=b, truth=truth, **TINY)
    assert _metrics(resumed) == _metrics(res)
    same_weights(b, ref_out)


def test_s2g_one_model_per_speaker(bench_corpus, tmp_path):
    res = run_bench(bench_corpus, model="s2g", seeds=(0,), steps=4, out=tmp_path, **{**TINY, "eval_every": 2})
    for spk in SPEAKERS:
        run = tmp_path / "seed0" / f"s2g_{spk}"
        assert (run / "best.pt").is_file() and (run / "state.json").is_file()
        cfg = json.loads((run / "best.json").read_text())["config"]
        assert cfg["n_speakers"] == 1
    seed0 = res["runs"]["s2g"]["seed0"]
    assert set(seed0["selection"]) == set(SPEAKERS)
    assert set(seed0["per_speaker"]) == set(SPEAKERS)
    assert "transfer" not in seed0 and res["provenance"]["classifier"] is None
    # no truth: no oracle and no timing metrics; the per-speaker models drive the shuffled-audio control
    assert set(res["runs"]) == {"s2g", *TRIVIAL, "shuffled_audio"}
    assert set(seed0["pooled"]) == set(METRICS)
    assert "oracle" in res["provenance"]["controls_skipped"]
    assert set(res["headline"]["s2g"]) == {"strongest_trivial", "shuffled_audio", "audio_permutation"}


def test_render_run_writes_videos_and_plots(ref20, bench_corpus, tmp_path):
    import cv2

    from pats.bench import render_run

    out, _ = ref20
    written = render_run(out, tmp_path / "render", corpus=bench_corpus, windows=2)
    names = sorted(p.name for p in written)
    assert [n for n in names if n.endswith(".mp4")] and {"transfer_grid.png", "tsne.png", "dev_curves.png"} <= set(
        names
    )
    video = next(p for p in written if p.suffix == ".mp4")
    cap = cv2.VideoCapture(str(video))
    ok, frame = cap.read()
    assert ok and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 64
    assert (frame.reshape(-1, 3) < 200).any(axis=1).mean() > 0.005  # bones drawn on the white canvas
    for png in ("transfer_grid.png", "tsne.png", "dev_curves.png"):
        img = cv2.imread(str(tmp_path / "render" / png))
        assert img is not None and img.std() > 5
    # the report: every picture and video linked by a relative path that exists, the run's tables as tables
    report = tmp_path / "render" / "report.html"
    assert report == written[-1]
    page = report.read_text(encoding="utf-8")
    linked = re.findall(r'(?:src|poster)="([^"]+)"', page)
    posters = [p.with_suffix(".poster.png").name for p in written if p.suffix == ".mp4"]
    assert sorted(linked) == sorted([p.name for p in written[:-1]] + posters)
    assert all((report.parent / name).is_file() for name in linked)
    assert page.count("<video") == sum(p.suffix == ".mp4" for p in written)
    table_rows = [ln for ln in (out / "table.md").read_text().splitlines() if ln.startswith("|")]
    separators = sum(set(ln.replace("|", "").strip()) <= set("-:") for ln in table_rows)
    assert page.count("<tr><td>") == len(table_rows) - 2 * separators  # each table: a header, a separator
    assert "pooled_mean_pose" in page and "<th>model</th>" in page


def test_suite_runs_the_sets_the_corpus_has_shares_the_classifier_and_writes_the_paper_layout(bench_corpus, tmp_path):
    from pats.bench import run_suite

    events = []
    tiny = {k: v for k, v in TINY.items() if k != "speakers"}
    res = run_suite(
        bench_corpus,
        "table2",
        models=["stage"],
        out=tmp_path,
        steps=4,
        seeds=(0,),
        progress=events.append,
        **{**tiny, "eval_every": 2},
    )
    # a 2-speaker corpus runs the 2-speaker set and the derived primary-arm pair; everything else is named
    assert [e["key"] for e in res["entries"]] == ["spk2", "primary_arm"]
    skipped = [e["message"] for e in events if e["event"] == "skipped"]
    assert len(skipped) == 5 and skipped == res["skipped"]
    assert any("'4 speakers' skipped: the corpus has no ytch_prof, oliver" in m for m in skipped)
    arm = res["results"]["primary_arm"]["stage"]
    assert arm["config"]["speakers"] == ["lec_cosmic|leftarm", "lec_cosmic|rightarm"]
    assert arm["provenance"]["classifier"]["path"].startswith(str(tmp_path / "primary_arm" / "classifier"))
    steps = [e for e in events if e["event"] == "step" and e["run"] == "stage"]
    assert [e["step"] for e in steps[:4]] == [1, 2, 3, 4] and steps[0]["steps"] == 4
    text = (tmp_path / "table2.md").read_text()
    assert text == res["table"] and "| stage |" in text and "[2.17]" in text and "[3.14]" in text
    assert "Not run:" in text and json.loads((tmp_path / "suite.json").read_text())["skipped"] == skipped
    # the whole grid's progress: its plan counts exactly the steps trained, classifiers included
    grid = [e for e in events if e["event"] == "grid"]
    assert grid[-1]["total"] == sum(e["event"] == "step" for e in events) == grid[-1]["done"]
    assert (grid[-1]["runs_done"], grid[-1]["runs"]) == (2, 2) and grid[-1]["eta_s"] == 0
    assert [g["done"] for g in grid] == sorted(g["done"] for g in grid)  # never backwards


def test_grid_progress_counts_finished_runs_whole_and_times_only_the_steps_trained_now():
    from pats.bench import GridProgress, suite_steps
    from pats.suites import Entry

    entries = [Entry("2", "spk2", ("a", "b")), Entry("2b", "pair", ("c", "d"))]
    plan = suite_steps(entries, ["s2g", "mixstage"], seeds=(0, 1), steps=10, classifier_steps=5)
    # s2g trains one model a speaker and seed; the set's classifiers count in its first multi-speaker run
    assert plan == {("spk2", "s2g"): 40, ("spk2", "mixstage"): 30, ("pair", "s2g"): 40, ("pair", "mixstage"): 30}
    now, got = [0.0], []
    grid = GridProgress(got.append, "table1", plan, clock=lambda: now[0])
    grid.begin()
    grid.end("spk2", "s2g")  # found finished (resumed): counts whole, no rate yet
    assert got[-1] == {
        "event": "grid",
        "suite": "table1",
        "runs_done": 1,
        "runs": 4,
        "done": 40,
        "total": 140,
        "eta_s": None,
    }
    grid.begin()
    for t, step in enumerate([1, 2, 3, 4], start=1):  # 4 steps of seed 0, one a second
        now[0] = float(t)
        grid({"event": "step", "run": "mixstage", "step": step, "steps": 10})
    assert got[-1]["done"] == 44 and got[-1]["eta_s"] == pytest.approx((140 - 44) * 3 / 4)
    grid({"event": "step", "run": "mixstage", "step": 1, "steps": 10})  # seed 1 starts again at 1
    assert got[-1]["done"] == 45
    grid({"event": "step", "run": "classifier", "step": 3, "steps": 5})  # resumed: 3 done, 1 trained now
    assert got[-1]["done"] == 48 and grid.trained == 6
    grid.end("spk2", "mixstage")
    assert got[-1]["done"] == 70 and got[-1]["runs_done"] == 2


def test_pooled_transfer_mixes_the_targets_in_every_is_split():
    from pats.bench import pooled_transfer

    sure = np.eye(2)
    # 40 outputs of pair a->b all classified b, then 40 of b->a all classified a: a perfect transfer
    res = pooled_transfer([(np.repeat(sure[[1]], 40, 0), 1), (np.repeat(sure[[0]], 40, 0), 0)])
    assert res["transfer_acc"] == 1.0
    assert res["is"] > 1.8  # ~2 = the number of styles; splits cut in order would each hold one class: IS 1
    wrong = pooled_transfer([(np.repeat(sure[[0]], 40, 0), 1), (np.repeat(sure[[0]], 40, 0), 0)])
    assert wrong["transfer_acc"] == 0.5 and wrong["is"] == pytest.approx(1.0)


# ------------------------------------------------------------------------------------------ controls


def test_derangement_moves_every_key_and_stays_within_groups_that_allow_it():
    from pats.bench import derangement

    keys = [f"i{k}" for k in range(9)]
    groups = {k: ("a" if n < 4 else "b" if n < 7 else "c" if n == 7 else "d") for n, k in enumerate(keys)}
    for seed in range(20):
        perm = derangement(keys, groups, np.random.default_rng(seed))
        assert sorted(perm) == keys and sorted(perm.values()) == keys  # a permutation
        assert all(perm[k] != k for k in keys)  # with no fixed point
        for k in keys[:7]:  # groups a and b have several intervals: donors from the same group
            assert groups[perm[k]] == groups[k]
        assert {groups[perm["i7"]], groups[perm["i8"]]} == {"c", "d"}  # the two lone intervals swap
    again = derangement(keys, groups, np.random.default_rng(3))
    assert again == derangement(keys, groups, np.random.default_rng(3))
    # one lone key goes into another group's cycle; still a derangement
    perm = derangement(["x", "y", "z"], {"x": 0, "y": 0, "z": 1}, np.random.default_rng(0))
    assert sorted(perm.values()) == ["x", "y", "z"] and all(perm[k] != k for k in perm)
    assert derangement(["only"], {"only": 0}, np.random.default_rng(0)) is None


def test_shuffled_audio_takes_another_intervals_audio_and_changes_the_output(ref20, data):
    from pats.bench import AUDIO, POSE, _generate, shuffled_audio_donors
    from pats.models import checkpoint

    out, res = ref20
    donor, donors = shuffled_audio_donors(data, 0)
    table = data.splits["test"].window_table()
    own, got = table["interval_id"].to_numpy(), table["interval_id"].to_numpy()[donor]
    assert len(donor) == len(table) and (own != got).all()  # no window keeps its own interval's audio
    assert all(donors[i] == g for i, g in zip(own, got))
    assert res["runs"]["shuffled_audio"]["seed0"]["donors"] == donors
    test = data.windows("test")
    assert not torch.equal(test[AUDIO][torch.from_numpy(donor)], test[AUDIO])
    model = checkpoint.load(out / "seed0" / "mixstage" / "best")
    matched = _generate(model, test[AUDIO], test["style"])
    shuffled = _generate(model, test[AUDIO][torch.from_numpy(donor)], test["style"])
    assert matched.shape == shuffled.shape == test[POSE].shape and not np.allclose(matched, shuffled)
    # scored like the model: the same intervals, so the paired bootstrap pairs them
    assert (
        res["runs"]["shuffled_audio"]["seed0"]["intervals"]["id"] == res["runs"]["mixstage"]["seed0"]["intervals"]["id"]
    )


def test_oracle_windows_are_cut_and_normalised_like_the_dataset(bench_corpus, data):
    from pats.bench import POSE, windows_from_intervals
    from pats.corpus import Corpus

    c = Corpus(bench_corpus)
    ids = data.splits["test"].window_table()["interval_id"].unique()
    own = {i: np.asarray(c.read(i, "pose/normalize")) for i in ids}
    # the corpus' own poses through the oracle's cutting and normalisation are the test windows, bit for bit
    assert np.array_equal(windows_from_intervals(data, own), data.windows("test")[POSE].numpy())


def test_oracle_beats_the_mean_pose_on_a_coupled_corpus(ref20, data, truth):
    import h5py

    from pats.bench import read_truth

    _, res = ref20
    with h5py.File(truth, "r") as f:
        assert f.attrs["coupling"] == 1.0
    runs = res["runs"]
    oracle, held = runs["oracle"]["seed0"]["pooled"], runs["mean_pose"]["seed0"]["pooled"]
    assert oracle["pck"] > held["pck"] + 0.05
    assert oracle["timing_f1"] > 0.3 and oracle["timing_recall"] > 0.8  # its strokes are the true ones
    assert oracle["diversity_within"] > 0 and oracle["beat_consistency"] > 0
    gt = read_truth(truth, data)
    assert len(gt["strokes"]) == len(data.splits["test"])
    assert all(((s >= 0) & (s < 64)).all() for s in gt["strokes"]) and sum(map(len, gt["strokes"])) > 10
    assert gt["oracle"].shape == data.windows("test")["pose/normalize"].shape


def test_truth_without_oracle_is_refused_naming_the_file(data, truth, tmp_path):
    import shutil

    import h5py

    from pats.bench import read_truth

    old = tmp_path / "old_truth.h5"
    shutil.copy(truth, old)
    with h5py.File(old, "a") as f:
        for v in f["videos"].values():
            del v["oracle"]
    with pytest.raises(ValueError, match=r"old_truth\.h5.*no 'oracle'"):
        read_truth(old, data)
    with pytest.raises(ValueError, match="not a file"):
        read_truth(tmp_path / "missing.h5", data)


def test_a_held_pose_is_at_chance_for_the_motion_classifier(ref20, data):
    from pats import metrics as pm
    from pats.models import checkpoint

    out, res = ref20
    clf = checkpoint.load(out / "classifier" / "classifier_velocity")
    held = np.repeat(data.windows("test")["pose/normalize"].numpy()[:, :1], 64, axis=1)  # each window's 1st frame
    feats = pm.motion_features(held, "velocity")
    assert not feats.any()  # a held pose has no velocity ...
    p = pm.classifier_probs(clf, torch.from_numpy(feats.astype(np.float32)))
    assert np.allclose(p, p[0])  # ... so every window gets the same class
    t = res["runs"]["target_mean_pose"]["seed0"]["transfer"]
    assert t["pooled"]["transfer_acc_motion"] == pytest.approx(1 / len(SPEAKERS))  # over all targets: chance
    assert t["pooled"]["is_motion"] == pytest.approx(1.0)
    assert sorted(d["transfer_acc_motion"] for d in t["pairs"].values()) == [0.0, 1.0]


def test_the_permutation_test_of_audio_use_reuses_the_scored_control(ref20):
    _, res = ref20
    perm = res["runs"]["shuffled_audio"]["seed0"]["permutation"]
    assert perm["permutations"] == 9 and len(perm["null"]["pooled"]) == 9
    # the matched pairing is the model itself, the first re-pairing the scored shuffled-audio control
    assert perm["own"]["pooled"] == pytest.approx(res["runs"]["mixstage"]["seed0"]["pooled"]["pck"], abs=1e-12)
    assert perm["null"]["pooled"][0] == pytest.approx(
        res["runs"]["shuffled_audio"]["seed0"]["pooled"]["pck"], abs=1e-12
    )
    assert set(perm["null"]["per_speaker"]) == set(SPEAKERS)
    t = res["headline"]["mixstage"]["audio_permutation"]
    assert t["permutations"] == 9 and 1 / 10 <= t["p"] <= 1.0


# ------------------------------------------------------------------------------------- the official protocol

#: A virtual third speaker, so that the official transfer pairs, (s + 1) mod 3, are not every ordered pair.
OFFICIAL_SPEAKERS = ["corden", "lec_cosmic", "corden|mirror"]


@pytest.fixture(scope="module")
def official(bench_corpus, truth, tmp_path_factory):
    out = tmp_path_factory.mktemp("official")
    settings = {**TINY, "speakers": OFFICIAL_SPEAKERS, "eval_every": 2, "permutations": 3}
    return out, run_bench(
        bench_corpus, model="mixstage", seeds=(0,), steps=6, out=out, truth=truth, protocol="official", **settings
    )


def _strided(bench_corpus, split, hop):
    """The split's windows as the original loader cuts them, normalised with the run's statistics."""
    from pats.dataset import PATSDataset
    from pats.stats import compute_stats

    stats = compute_stats(bench_corpus, OFFICIAL_SPEAKERS, ("pose/normalize", "audio/log_mel_400"), split="train")
    ds = PATSDataset(
        bench_corpus, OFFICIAL_SPEAKERS, split=split, hop=hop, audio="strided", drop_joints="mixstage", stats=stats
    )
    return ds, np.asarray(stats["pose/normalize"][0], np.float64).reshape(-1)


def _pixels(ds, z):
    """z-space (..., 96) -> (..., 104) pose/normalize pixels, 0 in the masked joints' columns."""
    from pats import metrics as pm
    from pats import skeleton as sk

    out = np.zeros(z.shape[:-1] + (sk.N_FEATURES,))
    out[..., sk.feature_columns(pm.KEPT_JOINTS)] = ds.denormalize("pose/normalize", np.asarray(z, np.float32))
    return out


def test_official_protocol_selects_on_the_lowest_official_dev_spatialNorm(official, bench_corpus):
    from pats import metrics as pm
    from pats.models import checkpoint

    out, res = official
    cfg = res["config"]
    assert (cfg["protocol"], cfg["select"], cfg["audio"], cfg["dev_hop"]) == ("official", "spatialNorm", "strided", 5)
    sel = res["runs"]["mixstage"]["seed0"]["selection"]
    assert sel["select"] == "spatialNorm" and [h["step"] for h in sel["history"]] == [2, 4, 6]
    lowest = min(sel["history"], key=lambda h: h["dev"])
    assert sel["best_step"] == lowest["step"] and sel["best_dev"] == lowest["dev"]
    # the recorded value is the official dev pass: hop-5 strided dev windows, one call per shuffled batch
    dev, mean = _strided(bench_corpus, "dev", 5)
    items = [dev[i] for i in range(len(dev))]
    model = checkpoint.load(out / "seed0" / "mixstage" / "best")
    pred = model.generate(
        torch.stack([it["audio/log_mel_400"] for it in items]), torch.stack([it["style"] for it in items])
    ).numpy()
    gt = torch.stack([it["pose/normalize"] for it in items]).numpy()
    order = np.random.default_rng(0).permutation(len(items))
    calls = [min(TINY["batch_size"], len(order) - i) for i in range(0, len(order), TINY["batch_size"])]
    by_hand = pm.spatial_norm(_pixels(dev, pred)[order], _pixels(dev, gt)[order], mean, compat="mixstage", sizes=calls)
    assert by_hand == pytest.approx(sel["best_dev"], rel=1e-6)
    assert by_hand != pytest.approx(pm.spatial_norm(_pixels(dev, pred), _pixels(dev, gt), mean), rel=1e-9)


def test_official_transfer_goes_to_the_next_speaker(official):
    from pats.bench import transfer_pairs

    _, res = official
    assert transfer_pairs(3, "official") == [(0, 1), (1, 2), (2, 0)]
    assert len(transfer_pairs(3)) == 6 and transfer_pairs(2, "official") == [(0, 1), (1, 0)]
    next_one = {"corden->lec_cosmic", "lec_cosmic->corden|mirror", "corden|mirror->corden"}
    for name in ("mixstage", *TRANSFER_CONTROLS):
        pairs = res["runs"][name]["seed0"]["transfer"]["pairs"]
        assert set(pairs) == next_one
        assert all(d["is_std"] == 0.0 and d["is_motion_std"] == 0.0 for d in pairs.values())  # one IS split
    assert res["config"]["transfer_pairs"] == "(s + 1) mod N"


def test_official_scores_are_the_metrics_of_the_interval_joined_generations(official, bench_corpus):
    from pats import metrics as pm
    from pats.bench import EXPRESSIVE_METRICS
    from pats.models import checkpoint
    from pats.models.priors import compute_priors

    out, res = official
    test, mean = _strided(bench_corpus, "test", None)
    table = test.window_table()
    model = checkpoint.load(out / "seed0" / "mixstage" / "best")
    joined, windowed, gts, sizes, speakers = [], [], [], [], []
    for _, rows in table.groupby("interval_id", sort=False):  # an interval's windows: its whole windows, in order
        items = [test[int(i)] for i in rows.index]
        audio = torch.stack([it["audio/log_mel_400"] for it in items])
        y = model.generate(audio.reshape(1, -1, audio.shape[-1]), items[0]["style"].view(1))[0].numpy()
        joined.append(_pixels(test, y))
        windowed.append(_pixels(test, model.generate(audio, items[0]["style"]).numpy().reshape(len(y), -1)))
        gts.append(_pixels(test, torch.cat([it["pose/normalize"] for it in items]).numpy()))
        sizes.append(len(y))
        speakers.append(rows["speaker"].iloc[0])
    assert max(sizes) > 64 and not np.allclose(np.concatenate(joined), np.concatenate(windowed))
    assert sizes == [64 * n for n in table.groupby("interval_id", sort=False).size()]
    priors = compute_priors(bench_corpus, OFFICIAL_SPEAKERS, M=8)
    seed0 = res["runs"]["mixstage"]["seed0"]
    for spk, got in [("pooled", seed0["pooled"])] + list(seed0["per_speaker"].items()):
        k = [i for i, s in enumerate(speakers) if spk in ("pooled", s)]
        p, g = np.concatenate([joined[i] for i in k]), np.concatenate([gts[i] for i in k])
        calls = [sizes[i] for i in k]
        want = pm.pck(p, g, compat="mixstage", sizes=calls)
        want.update(pm.expressiveness(p, g, mean, compat="mixstage", sizes=calls))
        want["w1_velocity"] = pm.w1_velocity(p.reshape(-1, 64, 104), g.reshape(-1, 64, 104), compat="mixstage")
        want["w1_acceleration"] = pm.w1_acceleration(p.reshape(-1, 64, 104), g.reshape(-1, 64, 104), compat="mixstage")
        want["f1"] = pm.mode_f1(
            pm.mode_labels(p, priors, compat="mixstage", sizes=calls),
            pm.mode_labels(g, priors, compat="mixstage", sizes=calls),
            n_classes=8,
        )
        want["diversity"] = pm.diversity(p, mean)
        for key in ("pck_0.1", "pck_0.2", "pck", "f1", "diversity", *EXPRESSIVE_METRICS):
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (spk, key)
    # the running pck of three calls is not the mean of the pooled pck_0.1 and pck_0.2
    assert seed0["pooled"]["pck"] != pytest.approx(
        (seed0["pooled"]["pck_0.1"] + seed0["pooled"]["pck_0.2"]) / 2, rel=1e-9
    )
    assert set(seed0["pooled"]) >= set(EXPRESSIVE_METRICS)
    for name in ("mean_pose", "random_window", "shuffled_audio"):
        assert set(res["runs"][name]["seed0"]["pooled"]) >= set(EXPRESSIVE_METRICS)
    assert "spatialNorm" in (out / "table.md").read_text() and "(s + 1) mod N" in (out / "table.md").read_text()


def test_a_run_folder_is_not_resumed_under_another_protocol(ref20, official, bench_corpus, truth):
    from click.testing import CliRunner

    from pats_cli.main import main

    paper_out, paper = ref20
    official_out, _ = official
    assert paper["config"]["protocol"] == "paper"
    before = (paper_out / "results.json").read_bytes()
    with pytest.raises(ValueError, match=r"made under protocol 'paper'; it is not resumed under protocol 'official'"):
        run_bench(
            bench_corpus,
            model="mixstage",
            seeds=(0,),
            steps=20,
            out=paper_out,
            truth=truth,
            protocol="official",
            **TINY,
        )
    with pytest.raises(ValueError, match=r"made under protocol 'official'"):
        run_bench(
            bench_corpus,
            model="mixstage",
            seeds=(0,),
            steps=6,
            out=official_out,
            protocol="paper",
            **{**TINY, "speakers": OFFICIAL_SPEAKERS},
        )
    result = CliRunner().invoke(
        main,
        [
            "bench",
            "--corpus",
            str(bench_corpus),
            "--speakers",
            ",".join(SPEAKERS),
            "--steps",
            "20",
            "--out",
            str(paper_out),
            "--protocol",
            "official",
        ],
    )
    assert result.exit_code == 1 and "made under protocol 'paper'" in result.output
    assert "Traceback" not in result.output
    assert (paper_out / "results.json").read_bytes() == before
    with pytest.raises(ValueError, match="selects on dev spatialNorm"):
        run_bench(
            bench_corpus,
            model="mixstage",
            seeds=(0,),
            steps=6,
            out=official_out,
            protocol="official",
            select="pck",
            **{**TINY, "speakers": OFFICIAL_SPEAKERS},
        )
