"""The benchmark harness core (pats.bench): result files, provenance, references, determinism, resume, s2g."""
from __future__ import annotations

import csv
import hashlib
import json

import numpy as np
import pytest
import torch

from pats.bench import REFERENCES, STYLE_METRICS, run_bench
from pats.ingest import ingest
from pats.synth import synthesize

from conftest import assert_valid

SPEAKERS = ["corden", "lec_cosmic"]
TINY = dict(speakers=SPEAKERS, preset="cpu", batch_size=8, eval_every=5, classifier_steps=20,
            model_settings={"scale": 0.0625}, classifier_settings={"scale": 0.0625})


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    synthesize(root / "raw", speakers=2, minutes=2, seed=0)
    ingest(root / "raw", root / "corpus", jobs=1)
    assert_valid(root / "corpus")
    return root / "corpus"


@pytest.fixture(scope="module")
def ref20(corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref20")
    return out, run_bench(corpus, model="mixstage", seeds=(0,), steps=20, out=out, **TINY)


def _metrics(res):
    """The runs without what legitimately differs between outs and calls (paths, timings)."""
    runs = json.loads(json.dumps(res["runs"]))
    for r in runs.values():
        for s in r.values():
            sel = s.get("selection")
            if sel is not None:
                for d in (sel.values() if "best_step" not in sel else [sel]):
                    d.pop("train_seconds_this_call", None)
                    d.pop("checkpoint", None)
    return runs, res["summary"]


def test_result_files_and_keys(ref20):
    out, res = ref20
    on_disk = json.loads((out / "results.json").read_text())
    assert set(on_disk) == {"schema", "config", "provenance", "runs", "summary"}
    assert set(on_disk["runs"]) == {"mixstage", *REFERENCES}
    for name in on_disk["runs"]:
        seed0 = on_disk["runs"][name]["seed0"]
        assert set(seed0["per_speaker"]) == set(SPEAKERS)
        for d in list(seed0["per_speaker"].values()) + [seed0["pooled"]]:
            assert set(d) == set(STYLE_METRICS)
            assert 0 <= d["pck_0.1"] <= d["pck_0.2"] <= 1
            assert d["pck"] == pytest.approx((d["pck_0.1"] + d["pck_0.2"]) / 2)
        assert set(on_disk["summary"][name]["pooled"]) >= set(STYLE_METRICS)
    ms = on_disk["runs"]["mixstage"]["seed0"]
    assert set(ms["transfer"]["pairs"]) == {"corden->lec_cosmic", "lec_cosmic->corden"}
    assert 1.0 <= ms["transfer"]["pooled"]["is"] <= len(SPEAKERS) + 1e-9
    assert ms["selection"]["best_step"] in (5, 10, 15, 20)
    assert (out / "seed0" / "mixstage" / "best.pt").is_file()
    assert (out / "seed0" / "mixstage" / "last_opt.pt").is_file()
    # the reference that copies real data scores better than chance on PCK
    assert on_disk["runs"]["random_window"]["seed0"]["pooled"]["pck"] > 0

    rows = list(csv.DictReader(open(out / "results.csv")))
    assert set(rows[0]) == {"model", "seed", "speaker", "metric", "value"}
    keys = {(r["model"], r["speaker"], r["metric"]) for r in rows}
    for name in ("mixstage", *REFERENCES):
        for spk in SPEAKERS + ["pooled"]:
            for m in STYLE_METRICS:
                assert (name, spk, m) in keys
    assert ("mixstage", "corden->lec_cosmic", "is") in keys

    table = (out / "table.md").read_text()
    for name in ("mixstage", *REFERENCES):
        assert f"| {name} |" in table
    assert "corden PCK" in table and "pooled F1" in table


def test_provenance(ref20, corpus):
    out, res = ref20
    prov = res["provenance"]
    assert prov["manifest_sha256"] == hashlib.sha256((corpus / "manifest.csv").read_bytes()).hexdigest()
    for k in ("split_digest", "pats_version", "seeds", "classifier", "timings"):
        assert prov[k] not in (None, "", {})
    clf = prov["classifier"]
    assert clf["sha256"] == hashlib.sha256(open(clf["path"], "rb").read()).hexdigest()
    assert res["config"]["steps"] == 20 and res["config"]["model"] == "mixstage"
    assert res["config"]["speakers"] == SPEAKERS
    # the optimiser state file is a plain dict of tensors
    torch.load(out / "seed0" / "mixstage" / "last_opt.pt", weights_only=True)


def test_same_seed_same_results(ref20, corpus, tmp_path):
    _, res = ref20
    again = run_bench(corpus, model="mixstage", seeds=(0,), steps=20, out=tmp_path, **TINY)
    assert _metrics(again) == _metrics(res)


def _same_weights(a, b):
    wa = torch.load(a / "seed0" / "mixstage" / "last.pt", weights_only=True)
    wb = torch.load(b / "seed0" / "mixstage" / "last.pt", weights_only=True)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_resume_equals_uninterrupted(ref20, corpus, tmp_path):
    ref_out, res = ref20
    # 1) a finished 10-step run extended to 20 steps
    a = tmp_path / "a"
    run_bench(corpus, model="mixstage", seeds=(0,), steps=10, out=a, **TINY)
    extended = run_bench(corpus, model="mixstage", seeds=(0,), steps=20, out=a, **TINY)
    assert _metrics(extended) == _metrics(res)  # includes the dev history at steps 15 and 20
    _same_weights(a, ref_out)  # the final weights too (needs the restored Adam state to hold)

    # 2) a 20-step run killed after its step-10 checkpoint, then re-run
    b = tmp_path / "b"

    class Stop(Exception):
        pass

    def kill(ev):
        if ev.get("event") == "eval" and ev["step"] == 10:
            raise Stop

    with pytest.raises(Stop):
        run_bench(corpus, model="mixstage", seeds=(0,), steps=20, out=b, progress=kill, **TINY)
    assert json.loads((b / "seed0" / "mixstage" / "state.json").read_text())["step"] == 10
    resumed = run_bench(corpus, model="mixstage", seeds=(0,), steps=20, out=b, **TINY)
    assert _metrics(resumed) == _metrics(res)
    _same_weights(b, ref_out)


def test_s2g_one_model_per_speaker(corpus, tmp_path):
    res = run_bench(corpus, model="s2g", seeds=(0,), steps=4, out=tmp_path, **{**TINY, "eval_every": 2})
    for spk in SPEAKERS:
        run = tmp_path / "seed0" / f"s2g_{spk}"
        assert (run / "best.pt").is_file() and (run / "state.json").is_file()
        cfg = json.loads((run / "best.json").read_text())["config"]
        assert cfg["n_speakers"] == 1
    seed0 = res["runs"]["s2g"]["seed0"]
    assert set(seed0["selection"]) == set(SPEAKERS)
    assert set(seed0["per_speaker"]) == set(SPEAKERS)
    assert "transfer" not in seed0 and res["provenance"]["classifier"] is None
    assert set(res["runs"]) == {"s2g", *REFERENCES}


def test_render_run_writes_videos_and_plots(ref20, corpus, tmp_path):
    import cv2

    from pats.bench import render_run
    out, _ = ref20
    written = render_run(out, tmp_path / "render", corpus=corpus, windows=2)
    names = sorted(p.name for p in written)
    assert [n for n in names if n.endswith(".mp4")] and {"transfer_grid.png", "tsne.png", "dev_curves.png"} <= set(names)
    video = next(p for p in written if p.suffix == ".mp4")
    cap = cv2.VideoCapture(str(video))
    ok, frame = cap.read()
    assert ok and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 64
    assert (frame.reshape(-1, 3) < 200).any(axis=1).mean() > 0.005  # bones drawn on the white canvas
    for png in ("transfer_grid.png", "tsne.png", "dev_curves.png"):
        img = cv2.imread(str(tmp_path / "render" / png))
        assert img is not None and img.std() > 5


def test_suite_runs_the_sets_the_corpus_has_shares_the_classifier_and_writes_the_paper_layout(corpus, tmp_path):
    from pats.bench import run_suite
    events = []
    tiny = {k: v for k, v in TINY.items() if k != "speakers"}
    res = run_suite(corpus, "table2", models=["stage"], out=tmp_path, steps=4, seeds=(0,), progress=events.append,
                    **{**tiny, "eval_every": 2})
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


def test_pooled_transfer_mixes_the_targets_in_every_is_split():
    from pats.bench import pooled_transfer
    sure = np.eye(2)
    # 40 outputs of pair a->b all classified b, then 40 of b->a all classified a: a perfect transfer
    res = pooled_transfer([(np.repeat(sure[[1]], 40, 0), 1), (np.repeat(sure[[0]], 40, 0), 0)])
    assert res["transfer_acc"] == 1.0
    assert res["is"] > 1.8  # ~2 = the number of styles; splits cut in order would each hold one class: IS 1
    wrong = pooled_transfer([(np.repeat(sure[[0]], 40, 0), 1), (np.repeat(sure[[0]], 40, 0), 0)])
    assert wrong["transfer_acc"] == 0.5 and wrong["is"] == pytest.approx(1.0)
