"""Benchmark harness core (issue 6): train, select, evaluate and tabulate gesture models on a pats corpus.

    from pats.bench import run_bench
    res = run_bench("corpus", model="mixstage", speakers=["corden", "lec_cosmic"], preset="cpu",
                    seeds=(0, 1), steps=2000, out="runs/ms2")

For each seed k, into ``out/seed<k>/<run>/`` (``<run>`` = the model name, or ``<model>_<speaker>`` for the
single-speaker models ``s2g`` and ``cmixgan``, which get one model per speaker):

* **Training**: ``PATSDataset(train, drop_joints="mixstage", audio="resample", stats=compute_stats(...))``
  (z-normalised ``pose/normalize`` and ``audio/log_mel_400``, 64-frame windows, hop 5), batches from
  ``BalancedBatchSampler(seed=k)``; ``model.end_epoch()`` after every sampler epoch (len(train) //
  batch_size batches). Models with M > 1 get ``batch["cluster"]``: the k-means labels (``priors.compute_priors``,
  M = model's M) of the un-normalised batch. The global torch RNG is re-seeded from (seed, step) before
  every step, so a step does not depend on what ran before it in the process.
* **Selection**: every ``eval_every`` steps (and after the last) the model is scored on dev windows
  (non-overlapping, ``select="l1"``: z-space L1, lower is better; or ``"pck"``, higher is better) and the
  best weights are kept in ``best.pt/json`` (pats.models.checkpoint).
* **Resume**: at every evaluation ``last.pt/json`` (weights, buffers, the model RNG), ``last_opt.pt`` (the
  optimiser and LR-scheduler state dicts, a plain dict read with ``torch.load(weights_only=True)``) and
  ``state.json`` (step, best score/step, history, ``losses``: every step's logged losses) are written.
  Re-running with the same ``out`` continues from the last checkpoint; since the data order is a function of
  (seed, step) and every piece of state is restored, an interrupted run ends identical to an uninterrupted
  one (tested). A larger ``steps`` extends a finished run.
* **Distributed** (``torchrun``, :mod:`pats.distributed`): every rank takes batch_size / world windows of
  each global batch, gradients are averaged over the ranks; rank 0 alone evaluates and writes.
* **Evaluation** on the test split, non-overlapping 64-frame windows: style preservation (own style) per
  speaker and pooled over all test windows (as the paper's "Mean" rows): ``pck_0.1``, ``pck_0.2``, ``pck``
  (clean definitions, shoulder-normalised pixels after un-normalising, root-relative, 48 kept joints),
  ``l1`` and ``velocity_l1`` (z-space, as the official code), ``diversity`` (pixels, from the training mean
  pose) and ``f1`` (support-weighted mode F1 against the cached 8-cluster k-means modes of the whole
  speaker set, for every model — also the single-speaker ones, so the F1 columns are comparable; the
  paper's single-speaker runs used per-speaker clusters). Multi-speaker models also get style transfer for
  every ordered pair (src audio, tgt style): the inception score (10 splits, mean and std) of a speaker
  classifier's p(y|x) on the outputs, per pair and pooled, plus ``transfer_acc`` (the fraction classified
  as the target).
* **Classifier**: ``build("classifier", preset, n_speakers=len(speakers))`` trained ``classifier_steps``
  on the same train windows (the run's speaker set and statistics: a "subset" IS, not the paper's
  25-speaker one), once per ``out`` (``out/classifier/``), its path and the sha256 of its ``.pt`` recorded.
* **References**, scored like a model: ``mean_pose`` (each speaker's mean training pose, every frame),
  ``pooled_mean_pose`` (the mean training pose over all the set's speakers) and ``random_window`` (for
  each test window a random training window of the same speaker, rng = seed).

Outputs: ``out/results.json`` (``schema``, ``config``, ``provenance``, ``runs``, ``summary``),
``out/results.csv`` (columns model, seed, speaker, metric, value; speaker ``pooled`` for the pooled rows,
``<src>-><tgt>`` for transfer) and ``out/table.md`` (Table 1 layout: PCK and F1 per speaker and pooled,
mean ± std over seeds).
"""
from __future__ import annotations

import csv
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import torch

from . import __version__
from . import metrics as pm
from . import distributed
from . import tables
from .names import safe_component
from . import skeleton as sk

POSE = "pose/normalize"
AUDIO = "audio/log_mel_400"
SINGLE_SPEAKER = ("s2g", "cmixgan")
REFERENCES = tables.REFERENCES
STYLE_METRICS = ("pck_0.1", "pck_0.2", "pck", "l1", "velocity_l1", "diversity", "f1")
SCHEMA = "pats.bench/1"
_KEEP = sk.feature_columns(pm.KEPT_JOINTS)  # the 96 columns kept by drop_joints="mixstage", in order


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _to104(x96: np.ndarray) -> np.ndarray:
    out = np.zeros(x96.shape[:-1] + (sk.N_FEATURES,), dtype=np.float64)
    out[..., _KEEP] = x96
    return out


def _stack(ds, idx) -> dict:
    items = [ds[int(i)] for i in idx]
    return {k: torch.stack([it[k] for it in items]) for k in (POSE, AUDIO, "style")}


class _Data:
    """The datasets, statistics and k-means priors of one speaker set."""

    def __init__(self, corpus, speakers, batch_size):
        from .dataset import PATSDataset
        from .models import priors as pr
        from .stats import compute_stats
        self.speakers = list(speakers)
        self.stats = compute_stats(corpus, self.speakers, (POSE, AUDIO), split="train")
        kw = dict(modalities=(POSE, AUDIO), drop_joints="mixstage", audio="resample", stats=self.stats,
                  in_memory=True)
        self.train = PATSDataset(corpus, self.speakers, split="train", hop=5, **kw)
        self.splits = {s: PATSDataset(corpus, self.speakers, split=s, hop=None, **kw) for s in ("dev", "test")}
        self.batch_size = batch_size
        self._priors = {}
        self._corpus = corpus
        self._pr = pr
        self._cache = {}

    def priors(self, M):
        if M not in self._priors:
            self._priors[M] = self._pr.compute_priors(self._corpus, self.speakers, M=M)
        return self._priors[M]

    def windows(self, split):
        """All windows of a split (dev/test/train) as stacked tensors, cached."""
        if split not in self._cache:
            ds = self.train if split == "train" else self.splits[split]
            self._cache[split] = _stack(ds, range(len(ds)))
        return self._cache[split]

    def pixels(self, z):
        return np.asarray(self.train.denormalize(POSE, np.asarray(z, np.float32)), np.float64)


def _labels(data, z):
    return data.priors(8).labels(data.pixels(z))


def score(data, pred_z, gt_z, mean_px104) -> dict:
    """Style-preservation metrics of z-space (N, T, 96) predictions against the GT."""
    pred_z, gt_z = np.asarray(pred_z, np.float64), np.asarray(gt_z, np.float64)
    p_px, g_px = _to104(data.pixels(pred_z)), _to104(data.pixels(gt_z))
    out = pm.pck(p_px, g_px)
    out["l1"] = pm.l1(pred_z, gt_z, joints=None)
    out["velocity_l1"] = pm.velocity_l1(pred_z, gt_z, joints=None)
    out["diversity"] = pm.diversity(p_px, mean_px104)
    out["f1"] = pm.mode_f1(_labels(data, pred_z), _labels(data, gt_z), n_classes=8)
    return {k: float(out[k]) for k in STYLE_METRICS}


def _intervals(data, pred, gt) -> dict:
    """Per test interval: its speaker, the sum of per-frame PCK over its windows' frames and the frame count
    (what the paired bootstrap resamples; ``sum(pck_sum) / sum(frames)`` is the pooled PCK)."""
    table = data.splits["test"].window_table()
    frame_pck = pm.pck_frames(_to104(data.pixels(pred)), _to104(data.pixels(gt))).sum(-1)
    ids, first, inv = np.unique(table["interval_id"].to_numpy(str), return_index=True, return_inverse=True)
    return {"id": ids.tolist(), "speaker": table["speaker"].to_numpy()[first].tolist(),
            "pck_sum": np.bincount(inv, weights=frame_pck).tolist(),
            "frames": (np.bincount(inv) * gt.shape[1]).tolist()}


def _score_all(data, pred, test) -> dict:
    """Per speaker and pooled, from predictions aligned with the test windows."""
    mean_px = _to104(data.pixels(data.windows("train")[POSE].numpy().mean((0, 1))))
    gt = test[POSE].numpy()
    style = test["style"].numpy()
    per = {}
    for i, spk in enumerate(data.speakers):
        m = style == i
        if m.any():
            per[spk] = score(data, pred[m], gt[m], mean_px)
    return {"per_speaker": per, "pooled": score(data, pred, gt, mean_px), "intervals": _intervals(data, pred, gt)}


# ------------------------------------------------------------------------------------------ training

def _seed_step(seed, step):
    torch.manual_seed((int(seed) * 1_000_003 + int(step)) % (2 ** 63))


def _generate(model, audio, style, bs=64):
    outs = [model.generate(audio[i:i + bs], style[i:i + bs] if torch.is_tensor(style) else style).cpu()
            for i in range(0, len(audio), bs)]
    return torch.cat(outs).numpy()


def _dev_score(model, data, ds_speakers, style_of, select):
    dev = data.windows("dev")
    keep = np.isin(dev["style"].numpy(), [data.speakers.index(s) for s in ds_speakers])
    if not keep.any():
        return None
    audio, gt = dev[AUDIO][keep], dev[POSE][keep].numpy()
    pred = _generate(model, audio, style_of(dev["style"][keep]))
    if select == "pck":
        return -pm.pck(_to104(data.pixels(pred)), _to104(data.pixels(gt)))["pck"]
    return pm.l1(pred, gt, joints=None)


def _save_state(run_dir, model, state):
    from .models import checkpoint
    checkpoint.save(model, run_dir / "last", extra={"step": state["step"]})
    opt = {"optimizers": [o.state_dict() for o in _optimizers(model)],
           "schedulers": [s.state_dict() for s in getattr(model, "schedulers", ())]}
    tmp = run_dir / "last_opt.pt.tmp"
    torch.save(opt, tmp)
    tmp.replace(run_dir / "last_opt.pt")
    tmp = run_dir / "state.json.tmp"
    tmp.write_text(json.dumps(state, indent=1))
    tmp.replace(run_dir / "state.json")


def _optimizers(model):
    return [o for o in (getattr(model, "opt_g", None), getattr(model, "opt_d", None), getattr(model, "opt", None))
            if o is not None]


def _load_state(run_dir, device):
    from .models import checkpoint
    if not (run_dir / "state.json").is_file():
        return None, None
    state = json.loads((run_dir / "state.json").read_text())
    model = checkpoint.load(run_dir / "last", device=device)  # its optimisers are fresh; restored below
    opt = torch.load(run_dir / "last_opt.pt", map_location="cpu", weights_only=True)
    for o, sd in zip(_optimizers(model), opt["optimizers"]):
        o.load_state_dict(sd)
    for s, sd in zip(getattr(model, "schedulers", ()), opt["schedulers"]):
        s.load_state_dict(sd)
    return model, state


def train_run(build_model, data, run_speakers, run_dir, seed, steps, eval_every, device, select="l1",
              progress=None, label="model"):
    """Train (or resume) one model on ``run_speakers`` (a subset of data.speakers); returns (best model, info)."""
    from .dataset import PATSDataset
    from .models import checkpoint
    from .samplers import BalancedBatchSampler
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    single = list(run_speakers) != data.speakers
    if single:
        train = PATSDataset(data.train.source, list(run_speakers), split="train", hop=5,
                            modalities=(POSE, AUDIO), drop_joints="mixstage", audio="resample",
                            stats=data.stats, in_memory=True)
    else:
        train = data.train
    bs = data.batch_size
    sampler = BalancedBatchSampler(train, bs, seed=seed, num_replicas=distributed.world_size(),
                                   rank=distributed.rank())
    per_epoch = len(sampler)
    model, state = _load_state(run_dir, device)
    if model is None:
        model = build_model()
        state = {"step": 0, "best": None, "best_step": None, "history": []}
    M = int(model.config.get("M", 1) or 1)
    with distributed.main_first():  # rank 0 fits and caches the k-means priors
        pri = data.priors(M) if M > 1 and model.name in ("mixstage", "cmixgan") else None
    train_step = distributed.replicate(model, bs)
    # style for dev/test: the run's own index of the speaker (0 for single-speaker runs)
    idx = {data.speakers.index(s): j for j, s in enumerate(run_speakers)}

    def style_of(st):
        return torch.tensor([idx[int(s)] for s in st], dtype=torch.long)

    step = int(state["step"])
    t0 = time.perf_counter()
    batches = None
    while step < steps:
        epoch, pos = divmod(step, per_epoch)
        if batches is None:
            sampler.set_epoch(epoch)
            batches = iter(sampler)
            for _ in range(pos):
                next(batches)
        b = _stack(train, next(batches))
        if pri is not None:
            b["cluster"] = torch.from_numpy(pri.labels(data.pixels(b[POSE].numpy())))
        _seed_step(seed, step)
        logs = train_step(b)
        step += 1
        state.setdefault("losses", []).append({"step": step, **logs})
        if progress:
            progress({"event": "step", "run": label, "step": step, "steps": steps})
        if step % per_epoch == 0:
            model.end_epoch()
            batches = None
        if (step % eval_every == 0 or step == steps) and distributed.is_main():
            dev = _dev_score(model, data, run_speakers, style_of, select)
            state["history"].append({"step": step, "dev": dev})
            if dev is not None and (state["best"] is None or dev < state["best"]):
                state["best"], state["best_step"] = dev, step
                checkpoint.save(model, run_dir / "best", extra={"step": step, "dev": dev})
            state["step"] = step
            _save_state(run_dir, model, state)
            if progress:
                progress({"event": "eval", "run": label, "step": step, "dev": dev,
                          "loss_rec": logs.get("loss_rec")})
    elapsed = time.perf_counter() - t0
    distributed.barrier()  # rank 0 has written best and last
    best_path = run_dir / ("best" if (run_dir / "best.json").is_file() else "last")
    best = checkpoint.load(best_path, device=device)
    info = {"best_step": state["best_step"], "best_dev": state["best"], "select": select,
            "history": state["history"], "checkpoint": str(best_path) + ".pt", "steps": step,
            "train_seconds_this_call": elapsed}
    return best, info, style_of


# -------------------------------------------------------------------------------------- classifier

def train_classifier(data, cdir, preset, steps, seed=0, device="cpu", **settings):
    """Train (once per folder ``cdir``) the speaker classifier for the inception score; returns (model, info)."""
    from .models import build, checkpoint
    from .samplers import BalancedBatchSampler
    cdir = Path(cdir)
    path = cdir / "classifier"
    meta = cdir / "info.json"
    if meta.is_file() and path.with_suffix(".pt").is_file():
        info = json.loads(meta.read_text())
        if info.get("steps") == steps and info.get("speakers") == data.speakers:
            return checkpoint.load(path, device=device), info
    t0 = time.perf_counter()
    model = build("classifier", preset=preset, n_speakers=len(data.speakers), seed=seed, device=device,
                  **settings)
    sampler = BalancedBatchSampler(data.train, data.batch_size, seed=seed)
    step = 0
    while step < steps:
        sampler.set_epoch(step // max(1, len(sampler)))
        for idx in sampler:
            _seed_step(seed, step)
            model.train_step(_stack(data.train, idx))
            step += 1
            if step >= steps:
                break
        else:
            model.end_epoch()
    checkpoint.save(model, path)
    test = data.windows("test")
    p = pm.classifier_probs(model, test[POSE])
    acc = float((p.argmax(1) == test["style"].numpy()).mean()) if len(p) else float("nan")
    info = {"path": str(path.with_suffix(".pt")), "sha256": sha256_file(path.with_suffix(".pt")),
            "steps": steps, "speakers": data.speakers, "seed": seed, "test_acc": acc,
            "seconds": time.perf_counter() - t0}
    cdir.mkdir(parents=True, exist_ok=True)
    meta.write_text(json.dumps(info, indent=1))
    return model, info


def _transfer(model, clf, data, style_of_global):
    test = data.windows("test")
    st = test["style"].numpy()
    res, probs_all = {}, []
    for i, src in enumerate(data.speakers):
        m = st == i
        if not m.any():
            continue
        for j, tgt in enumerate(data.speakers):
            if i == j:
                continue
            pred = _generate(model, test[AUDIO][m], style_of_global(torch.full((int(m.sum()),), j)))
            p = pm.classifier_probs(clf, torch.from_numpy(pred).float())
            is_m, is_s = pm.inception_score(p)
            res[f"{src}->{tgt}"] = {"is": is_m, "is_std": is_s, "transfer_acc": float((p.argmax(1) == j).mean())}
            probs_all.append((p, j))
    return {"pairs": res, "pooled": pooled_transfer(probs_all)}


def pooled_transfer(probs_by_target: list[tuple[np.ndarray, int]]) -> dict:
    """IS (10 splits, mean and std) and the fraction classified as the target, over the style-transfer outputs
    of every pair: ``probs_by_target`` holds each pair's classifier probabilities (n, C) and its target."""
    if not probs_by_target:
        return {}
    P = np.concatenate([p for p, _ in probs_by_target])
    target = np.concatenate([np.full(len(p), j) for p, j in probs_by_target])
    # the rows come pair by pair: shuffled (fixed seed), each of the 10 IS splits mixes every target style
    order = np.random.default_rng(0).permutation(len(P))
    is_m, is_s = pm.inception_score(P[order])
    return {"is": is_m, "is_std": is_s, "transfer_acc": float((P.argmax(1) == target).mean())}


# ------------------------------------------------------------------------------------------ the bench

def _references(data, seed):
    test = data.windows("test")
    train = data.windows("train")
    n, T = test[POSE].shape[:2]
    tr_pose, tr_style, te_style = train[POSE].numpy(), train["style"].numpy(), test["style"].numpy()
    # each speaker's own mean pose: a model is told the speaker, so a pooled mean would be a straw man
    means = {int(s): tr_pose[tr_style == s].mean((0, 1)) for s in np.unique(te_style)}
    out = {"mean_pose": np.stack([np.broadcast_to(means[int(s)], (T, tr_pose.shape[-1])) for s in te_style]),
           "pooled_mean_pose": np.broadcast_to(tr_pose.mean((0, 1)), (n, T, tr_pose.shape[-1])).copy()}
    rng = np.random.default_rng(seed)
    pick = np.empty(n, dtype=np.int64)
    for k, s in enumerate(te_style):
        pick[k] = rng.choice(np.flatnonzero(tr_style == s))
    out["random_window"] = tr_pose[pick]
    return out


def _summarise(per_seed: dict) -> dict:
    """{seed: {"per_speaker": {spk: {m: v}}, "pooled": {...}}} -> same layout with (mean, std)."""
    seeds = list(per_seed.values())
    spk = [k for k in seeds[0]["per_speaker"] if all(k in s["per_speaker"] for s in seeds)]
    out = {"per_speaker": {k: pm.mean_std([s["per_speaker"][k] for s in seeds]) for k in spk},
           "pooled": pm.mean_std([s["pooled"] for s in seeds])}
    if all(s.get("transfer", {}).get("pooled") for s in seeds):
        out["transfer"] = pm.mean_std([s["transfer"]["pooled"] for s in seeds])
    return out


def _nan_to_none(x):
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def run_bench(corpus, model="mixstage", speakers=None, preset="cpu", seeds=(0,), steps=1000, device="cpu",
              out="bench", batch_size=16, eval_every=None, progress=None, select="l1", classifier_steps=300,
              model_settings=None, classifier_settings=None, classifier_dir=None) -> dict:
    """Train ``model`` for ``steps`` iterations per seed (one model per speaker for s2g/cmixgan), select on
    dev, evaluate on test against the two trivial references, and write results.json / results.csv /
    table.md into ``out``. Re-running with the same ``out`` resumes. ``classifier_dir`` (default
    ``out/classifier``) lets runs on one speaker set share their inception-score classifier. Returns the
    results dict; under torchrun (:mod:`pats.distributed`) rank 0 evaluates and writes, the other ranks only
    train and return ``{}``."""
    from .corpus import Corpus, split_digest
    from .models import build
    from . import shards
    t_start = time.perf_counter()
    corpus = corpus if isinstance(corpus, Corpus) else Corpus(corpus)
    if not speakers:
        raise ValueError("speakers: give the speaker set (a list of names)")
    speakers = [safe_component(str(s), "speaker") for s in speakers]  # they name run folders
    safe_component(model, "model")
    if select not in ("l1", "pck"):
        raise ValueError(f"select: 'l1' or 'pck', not {select!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    eval_every = int(eval_every or max(1, steps // 10))
    model_settings = dict(model_settings or {})
    classifier_settings = dict(classifier_settings or {})
    dev = None if device == "cpu" else device
    main = distributed.is_main()  # under torchrun the other ranks only train
    progress = progress if main else None
    config = {"corpus": str(corpus.path), "model": model, "speakers": speakers, "preset": preset,
              "seeds": [int(s) for s in seeds], "steps": int(steps), "device": str(device),
              "batch_size": int(batch_size), "eval_every": eval_every, "select": select,
              "classifier_steps": int(classifier_steps), "model_settings": model_settings,
              "classifier_settings": classifier_settings, "audio": "resample", "window": 64,
              "train_hop": 5, "eval_hop": None, "drop_joints": "mixstage", "f1_clusters": 8}
    timings = {}
    t = time.perf_counter()
    data = _Data(corpus, speakers, batch_size)
    timings["data_seconds"] = time.perf_counter() - t
    multi = model not in SINGLE_SPEAKER and len(speakers) > 1
    clf, clf_info = None, None
    if multi and main:
        t = time.perf_counter()
        clf, clf_info = train_classifier(data, classifier_dir or out / "classifier", preset, classifier_steps,
                                         seed=0, device=dev,
                                         **classifier_settings)
        timings["classifier_seconds"] = time.perf_counter() - t
    test = data.windows("test")
    runs = {model: {}, **{r: {} for r in REFERENCES}}
    for seed in seeds:
        seed = int(seed)
        t = time.perf_counter()
        sdir = out / f"seed{seed}"
        if model in SINGLE_SPEAKER:
            pred = np.zeros(test[POSE].shape, np.float64)
            sel = {}
            for spk in speakers:
                m = test["style"].numpy() == speakers.index(spk)

                def mk(spk=spk):
                    return build(model, preset=preset, n_speakers=1, seed=seed, device=dev, **model_settings)
                best, info, style_of = train_run(mk, data, [spk], sdir / f"{model}_{spk}", seed, steps,
                                                 eval_every, dev, select, progress, f"{model}_{spk}")
                if m.any():
                    pred[m] = _generate(best, test[AUDIO][m], style_of(test["style"][m]))
                sel[spk] = info
            if not main:
                continue
            res = _score_all(data, pred, test)
            res["selection"] = sel
        else:
            def mk():
                return build(model, preset=preset, n_speakers=len(speakers), seed=seed, device=dev,
                             **model_settings)
            best, info, style_of = train_run(mk, data, speakers, sdir / model, seed, steps, eval_every, dev,
                                             select, progress, model)
            if not main:
                continue
            pred = _generate(best, test[AUDIO], style_of(test["style"]))
            res = _score_all(data, pred, test)
            res["selection"] = info
            if multi:
                res["transfer"] = _transfer(best, clf, data, style_of)
        runs[model][f"seed{seed}"] = res
        timings[f"seed{seed}_seconds"] = time.perf_counter() - t
        for name, ref in _references(data, seed).items():
            runs[name][f"seed{seed}"] = _score_all(data, ref, test)
        if progress:
            progress({"event": "seed_done", "seed": seed, "pooled": res["pooled"]})
    if not main:
        return {}
    summary = {name: _summarise(r) for name, r in runs.items()}
    timings["total_seconds"] = time.perf_counter() - t_start
    manifest = corpus.path / shards.MANIFEST
    info_split = (corpus.info.get("split") or {}).get("digest")
    provenance = {
        "corpus": str(corpus.path), "manifest_sha256": sha256_file(manifest),
        "split_digest": info_split or split_digest(corpus.manifest),
        "split_digest_source": "corpus.info" if info_split else "computed (pats.corpus.split_digest)",
        "pats_version": __version__, "torch_version": torch.__version__, "seeds": config["seeds"],
        "classifier": clf_info, "timings": timings, "world_size": distributed.world_size(),
        "windows": {"train": len(data.train), "dev": len(data.splits["dev"]), "test": len(data.splits["test"])},
    }
    results = _nan_to_none({"schema": SCHEMA, "config": config, "provenance": provenance, "runs": runs,
                            "summary": summary})
    (out / "results.json").write_text(json.dumps(results, indent=1))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "seed", "speaker", "metric", "value"])
        for name, r in runs.items():
            for sk_, res in r.items():
                s = int(sk_[4:])
                for spk, d in list(res["per_speaker"].items()) + [("pooled", res["pooled"])]:
                    for k, v in d.items():
                        w.writerow([name, s, spk, k, repr(float(v))])
                for pair, d in (res.get("transfer") or {}).get("pairs", {}).items():
                    for k, v in d.items():
                        w.writerow([name, s, pair, k, repr(float(v))])
                for k, v in (res.get("transfer") or {}).get("pooled", {}).items():
                    w.writerow([name, s, "transfer_pooled", k, repr(float(v))])
    (out / "table.md").write_text(tables.run_table(summary, speakers, f"{model}, preset {preset}, {steps} steps",
                                                        runs))
    return results


def corpus_speakers(corpus) -> list[str]:
    """The speakers of a corpus with at least one complete interval, sorted."""
    return sorted(corpus.summary()["speaker"].astype(str).unique())


def run_suite(corpus, suite="table1", models=None, out="bench", progress=None, **settings) -> dict:
    """Run one of the paper's grids (``pats.suites``: ``table1`` or ``table2``) with :func:`run_bench`, one run
    folder per (speaker set, model) under ``out/<set>/<model>/`` (the runs of a set share
    ``out/<set>/classifier``), and write ``out/<suite>.md`` (the paper's layout, its numbers beside ours) and
    ``out/suite.json``. Speaker sets the corpus lacks are skipped with a message (``progress`` event
    ``skipped``, and listed in the table file); ``ValueError`` when none can run. ``settings`` go to
    run_bench (preset, seeds, steps, ...). Re-running resumes every run."""
    from . import suites
    from .corpus import Corpus
    corpus = corpus if isinstance(corpus, Corpus) else Corpus(corpus)
    entries, skipped = suites.plan(suite, corpus_speakers(corpus))
    for message in skipped:
        if progress:
            progress({"event": "skipped", "message": message})
    if not entries:
        raise ValueError(f"{corpus.path}: no speaker set of {suite} can run: " + "; ".join(skipped))
    models = list(models or suites.SUITE_MODELS[suite])
    out = Path(out)
    results: dict = {}
    for entry in entries:
        for name in models:
            results.setdefault(entry.key, {})[name] = run_bench(
                corpus, model=name, speakers=list(entry.speakers), out=out / entry.key / name, progress=progress,
                classifier_dir=out / entry.key / "classifier", **settings)
    if not distributed.is_main():
        return {}
    render = tables.table1 if suite == "table1" else tables.table2
    text = render(results, entries, models)
    if skipped:
        text += "\nNot run:\n\n" + "\n".join(f"- {m}" for m in skipped) + "\n"
    (out / f"{suite}.md").write_text(text, encoding="utf-8")
    summary = {"schema": "pats.suite/1", "suite": suite, "models": models, "skipped": skipped,
               "entries": [{"label": e.label, "key": e.key, "speakers": list(e.speakers),
                            "runs": {m: str(out / e.key / m) for m in models}} for e in entries]}
    (out / "suite.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    return {**summary, "table": text, "results": results}


__all__ = ["run_bench", "run_suite", "corpus_speakers", "score", "train_classifier", "train_run", "sha256_file", "REFERENCES", "STYLE_METRICS"]


# ------------------------------------------------------------------------------------------ pictures

def render_run(run_dir, out=None, corpus=None, windows: int = 4, seed: int = 0, run_seed: int = 0) -> list[Path]:
    """Pictures of a finished bench run into ``out`` (default ``<run_dir>/render``): for ``windows`` random
    test windows a video of the ground truth beside the generated gestures (shoulder-normalised pixels,
    root-relative; the masked neck, nose and eyes at the root), the style x content grid of style transfer
    (multi-speaker models: the fraction of outputs classified as the target style), a t-SNE of ground-truth and generated test windows, and the
    dev-score curve of every trained model. ``corpus`` overrides the path recorded in results.json."""
    from . import render
    from .corpus import Corpus
    from .models import checkpoint

    run_dir = Path(run_dir)
    results = json.loads((run_dir / "results.json").read_text(encoding="utf-8"))
    cfg = results["config"]
    name = safe_component(cfg["model"], "model")  # results.json is input here: its names become file names
    speakers = [safe_component(str(s), "speaker") for s in cfg["speakers"]]
    out = Path(out) if out is not None else run_dir / "render"
    data = _Data(Corpus(corpus or cfg["corpus"]), speakers, cfg["batch_size"])
    test = data.windows("test")
    style = test["style"].numpy()
    seed_dir = run_dir / f"seed{run_seed}"
    pred = np.zeros(test[POSE].shape, np.float32)
    if (seed_dir / name).is_dir():  # one multi-speaker model: each window in its own speaker's style
        pred[:] = _generate(checkpoint.load(seed_dir / name / "best"), test[AUDIO], test["style"])
    else:  # one model per speaker
        for i, spk in enumerate(speakers):
            m = style == i
            if m.any():
                model = checkpoint.load(seed_dir / f"{name}_{spk}" / "best")
                pred[m] = _generate(model, test[AUDIO][m], torch.zeros(int(m.sum()), dtype=torch.long))
    gt_px, pred_px = _to104(data.pixels(test[POSE].numpy())), _to104(data.pixels(pred))
    written = []
    rng = np.random.default_rng(seed)
    for k, i in enumerate(sorted(rng.choice(len(gt_px), size=min(windows, len(gt_px)), replace=False))):
        written.append(render.render_video(out / f"window{k}_{speakers[style[i]]}.mp4",
                                           {"ground truth": gt_px[i], name: pred_px[i]}))
    transfer = results["runs"][name][f"seed{run_seed}"].get("transfer", {}).get("pairs", {})
    if transfer:
        grid = np.full((len(speakers), len(speakers)), np.nan)
        for pair, value in transfer.items():
            src, tgt = pair.split("->")
            grid[speakers.index(tgt), speakers.index(src)] = value["transfer_acc"]
        # per pair the IS is 1 by construction (every output should be the one target): show the hit rate
        written.append(render.heatmap_grid(out / "transfer_grid.png", grid, speakers, speakers,
                                           title=f"{name}: style transfer, fraction classified as the target"))
    features = np.concatenate([gt_px, pred_px])[:, ::4].reshape(2 * len(gt_px), -1)
    labels = [f"{speakers[s]} (truth)" for s in style] + [f"{speakers[s]} ({name})" for s in style]
    written.append(render.tsne_plot(out / "tsne.png", features, np.array(labels), seed=seed))
    curves = {}
    for state in sorted(seed_dir.glob("*/state.json")):
        history = json.loads(state.read_text(encoding="utf-8"))["history"]
        curves[state.parent.name] = [(h["step"], h["dev"]) for h in history]
    written.append(render.loss_curves(out / "dev_curves.png", curves, title=f"dev {cfg['select']}",
                                      ylabel=cfg["select"]))
    return written
