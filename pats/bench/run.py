"""Orchestration: `run_bench` (a model beside its controls, seeds, results files) and `run_suite`."""

from __future__ import annotations

import csv
import inspect
import json
import os
import re
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .. import __version__, distributed, tables
from .. import metrics as pm
from ..names import safe_component
from ..registry import GENERATORS, SELECT_KEYS
from .classifier import _transfer, _transfer_controls, train_classifier
from .controls import PERMUTATIONS, audio_null, shuffled_audio_donors
from .core import (
    AUDIO,
    CONTROL_DOC,
    CONTROLS,
    MOTION_VIEW,
    POSE,
    PROTOCOL_SETTINGS,
    SCHEMA,
    SINGLE_SPEAKER,
    TIMING_TOL,
    TRANSFER_CONTROLS,
    TRIVIAL,
    _Data,
    _protocol,
    _protocol_message,
    _Scorer,
    sha256_file,
)
from .training import _generate, train_run
from .truth import _check_truth_file, read_truth

if TYPE_CHECKING:
    from ..corpus import Corpus
    from ..suites import Entry
    from .core import Model, Progress

# ------------------------------------------------------------------------------------------ the bench


def _references(data: _Data, seed: int) -> dict[str, np.ndarray]:
    test = data.windows("test")
    train = data.windows("train")
    n, T = test[POSE].shape[:2]
    tr_pose, tr_style, te_style = train[POSE].numpy(), train["style"].numpy(), test["style"].numpy()
    # each speaker's own mean pose: a model is told the speaker, so a pooled mean would be a straw man
    means = {int(s): tr_pose[tr_style == s].mean((0, 1)) for s in np.unique(te_style)}
    out = {
        "mean_pose": np.stack([np.broadcast_to(means[int(s)], (T, tr_pose.shape[-1])) for s in te_style]),
        "pooled_mean_pose": np.broadcast_to(tr_pose.mean((0, 1)), (n, T, tr_pose.shape[-1])).copy(),
    }
    rng = np.random.default_rng(seed)
    pick = np.empty(n, dtype=np.int64)
    for k, s in enumerate(te_style):
        pick[k] = rng.choice(np.flatnonzero(tr_style == s))
    out["random_window"] = tr_pose[pick]
    return out


def _summarise(per_seed: dict) -> dict:
    """{seed: {"per_speaker": {spk: {m: v}}, "pooled": {...}}} -> same layout with (mean, std); an entry
    holding only ``transfer`` (the style-transfer controls) gives only ``transfer``."""
    seeds = list(per_seed.values())
    out = {}
    if all("pooled" in s for s in seeds):
        spk = [k for k in seeds[0]["per_speaker"] if all(k in s["per_speaker"] for s in seeds)]
        out = {
            "per_speaker": {k: pm.mean_std([s["per_speaker"][k] for s in seeds]) for k in spk},
            "pooled": pm.mean_std([s["pooled"] for s in seeds]),
        }
    if all(s.get("transfer", {}).get("pooled") for s in seeds):
        out["transfer"] = pm.mean_std([s["transfer"]["pooled"] for s in seeds])
    return out


def _nan_to_none(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def run_bench(
    corpus: Corpus | str | os.PathLike,
    model: str = "mixstage",
    speakers: Sequence[str] | None = None,
    preset: str = "cpu",
    seeds: Iterable[int] = (0,),
    steps: int = 1000,
    device: str = "cpu",
    out: str | os.PathLike = "bench",
    batch_size: int = 16,
    eval_every: int | None = None,
    progress: Progress | None = None,
    select: str | None = None,
    classifier_steps: int = 300,
    model_settings: Mapping[str, Any] | None = None,
    classifier_settings: Mapping[str, Any] | None = None,
    classifier_dir: str | os.PathLike | None = None,
    truth: str | os.PathLike | None = None,
    permutations: int = PERMUTATIONS,
    protocol: str = "paper",
    rescore: bool = False,
) -> dict:
    """Train ``model`` for ``steps`` iterations per seed (one model per speaker for s2g/cmixgan), select on
    dev, evaluate on test beside the controls (:data:`CONTROLS`), and write results.json / results.csv /
    table.md into ``out``. Re-running with the same ``out`` resumes (under the same ``protocol`` only).
    ``classifier_dir`` (default ``out/classifier``) lets runs on one speaker set share their inception-score
    classifiers. ``truth``: the ground truth of a synthetic corpus (``RAW/truth/truth.h5`` of ``pats synth``),
    which adds the ``oracle`` control and the timing metrics (:func:`read_truth`). ``permutations``:
    re-pairings of audio and test intervals in the permutation test of audio use (:func:`audio_null`).
    ``protocol`` (:data:`PROTOCOLS`): ``"paper"``, 64-frame test windows with resampled audio and clean
    metrics, transfer to every other speaker; or ``"official"``, the official code's: strided audio, whole test
    intervals generated and scored as one call each with the ``compat="mixstage"`` metrics, transfer to the
    next speaker, selection on the official dev ``spatialNorm`` (docs/bench.md, "Protocols"). ``select``:
    one of :data:`SELECT_KEYS`, default the protocol's (``l1``; ``spatialNorm``, the only one the official
    protocol takes). A run folder whose results.json was made with the same settings on the same corpus
    (manifest, split and truth file unchanged) is not scored again: its results are returned as they are (a
    ``reused`` progress event), unless ``rescore``. Returns the results dict; under torchrun
    (:mod:`pats.distributed`) rank 0 evaluates and writes, the other ranks only train and return ``{}``."""
    from .. import shards
    from ..corpus import Corpus
    from ..models import build

    t_start = time.perf_counter()
    # every argument is checked before anything is written into out
    check_device(device)
    _check_model(model)
    seeds = _check_seeds(seeds)
    corpus = corpus if isinstance(corpus, Corpus) else Corpus(corpus)
    if not speakers:
        raise ValueError("speakers: give the speaker set (a list of names)")
    speakers = [safe_component(str(s), "speaker") for s in speakers]  # they name run folders
    twice = sorted({s for s in speakers if speakers.count(s) > 1})
    if twice:
        raise ValueError(f"speakers: {', '.join(twice)} given more than once")
    protocol = _protocol(protocol)
    select = PROTOCOL_SETTINGS[protocol]["select"] if select is None else select
    if select not in SELECT_KEYS:
        raise ValueError(f"select: one of {', '.join(map(repr, SELECT_KEYS))}, not {select!r}")
    if protocol == "official" and select != "spatialNorm":
        raise ValueError(f"select: the official protocol selects on dev spatialNorm, not {select!r}")
    if truth is not None:
        _check_truth_file(truth)
    out = Path(out)
    _check_protocol(out, Path(classifier_dir or out / "classifier"), protocol)
    eval_every = int(eval_every or max(1, steps // 10))
    model_settings = dict(model_settings or {})
    classifier_settings = dict(classifier_settings or {})
    dev = None if device == "cpu" else device
    main = distributed.is_main()  # under torchrun the other ranks only train
    progress = progress if main else None
    config = {
        "corpus": str(corpus.path),
        "model": model,
        "speakers": speakers,
        "preset": preset,
        "seeds": seeds,
        "steps": int(steps),
        "device": str(device),
        "batch_size": int(batch_size),
        "eval_every": eval_every,
        "select": select,
        "classifier_steps": int(classifier_steps),
        "model_settings": model_settings,
        "classifier_settings": classifier_settings,
        "audio": PROTOCOL_SETTINGS[protocol]["audio"],
        "window": 64,
        "train_hop": 5,
        "eval_hop": None,
        "drop_joints": "mixstage",
        "f1_clusters": 8,
        "truth": None if truth is None else str(truth),
        "timing_tol": TIMING_TOL,
        "motion_classifier": MOTION_VIEW,
        "permutations": int(permutations),
        "protocol": protocol,
        "dev_hop": PROTOCOL_SETTINGS[protocol]["dev_hop"],
        "transfer_pairs": "(s + 1) mod N" if protocol == "official" else "all ordered pairs",
    }
    if not rescore and (kept := finished_results(out, config, corpus)) is not None:
        if progress:
            progress({"event": "reused", "message": f"{out}: finished with these settings; its results are kept"})
        return kept if main else {}
    timings: dict[str, float] = {}
    t = time.perf_counter()
    data = _Data(corpus, speakers, batch_size, protocol, progress)  # an unknown speaker fails here
    if int(batch_size) > len(data.train):
        raise ValueError(
            f"batch_size {batch_size}: more than the {len(data.train)} training windows of "
            f"{', '.join(speakers)}; give at most {len(data.train)}"
        )
    gt = read_truth(truth, data) if truth is not None else None  # before training: a wrong file fails fast
    out.mkdir(parents=True, exist_ok=True)
    timings["data_seconds"] = time.perf_counter() - t
    multi = model not in SINGLE_SPEAKER and len(speakers) > 1
    clf_info: dict | None
    clf_m_info: dict | None
    clf, clf_info, clf_m, clf_m_info = None, None, None, None
    if multi and main:
        t = time.perf_counter()
        cdir = classifier_dir or out / "classifier"
        clf, clf_info = train_classifier(
            data, cdir, preset, classifier_steps, seed=0, device=dev, progress=progress, **classifier_settings
        )
        clf_m, clf_m_info = train_classifier(
            data,
            cdir,
            preset,
            classifier_steps,
            seed=0,
            device=dev,
            features=MOTION_VIEW,
            progress=progress,
            **classifier_settings,
        )
        timings["classifier_seconds"] = time.perf_counter() - t
    test = data.windows("test")
    scorer = _Scorer(data, gt) if main else None
    names = [model, *TRIVIAL, "shuffled_audio"] + (["oracle"] if gt is not None and gt["oracle"] is not None else [])
    runs: dict[str, dict[str, Any]] = {r: {} for r in names + (list(TRANSFER_CONTROLS) if multi else [])}
    oracle_res = None
    for seed in seeds:
        seed = int(seed)
        t = time.perf_counter()
        sdir = out / f"seed{seed}"
        mk: Callable[[], Model]
        gen: Callable[[torch.Tensor], np.ndarray]
        if model in SINGLE_SPEAKER:
            bests: dict[str, tuple[Model, Callable[[torch.Tensor], torch.Tensor]]] = {}
            sel: dict[str, dict] = {}
            for spk in speakers:

                def mk(spk: str = spk, seed: int = seed) -> Model:
                    return build(model, preset=preset, n_speakers=1, seed=seed, device=dev, **model_settings)

                best, info, style_of = train_run(
                    mk,
                    data,
                    [spk],
                    sdir / f"{model}_{spk}",
                    seed,
                    steps,
                    eval_every,
                    dev,
                    select,
                    progress,
                    f"{model}_{spk}",
                )
                bests[spk], sel[spk] = (best, style_of), info
            if not main:
                continue

            def gen(audio: torch.Tensor, bests: dict = bests) -> np.ndarray:
                pred = np.zeros(test[POSE].shape, np.float64)
                for spk, (best, style_of) in bests.items():
                    m = test["style"].numpy() == speakers.index(spk)
                    if m.any():
                        pred[m] = _generate(best, audio[m], style_of(test["style"][m]), sizes=data.calls("test", m))
                return pred
        else:

            def mk(seed: int = seed) -> Model:
                return build(model, preset=preset, n_speakers=len(speakers), seed=seed, device=dev, **model_settings)

            best, sel, style_of = train_run(
                mk, data, speakers, sdir / model, seed, steps, eval_every, dev, select, progress, model
            )
            if not main:
                continue

            def gen(
                audio: torch.Tensor, best: Model = best, style_of: Callable[[torch.Tensor], torch.Tensor] = style_of
            ) -> np.ndarray:
                return _generate(best, audio, style_of(test["style"]), sizes=data.calls("test"))

        assert scorer is not None  # main
        res = scorer(gen(test[AUDIO]))
        res["selection"] = sel
        if multi:
            res["transfer"] = _transfer(best, clf, data, style_of, clf_m)
        runs[model][f"seed{seed}"] = res
        timings[f"seed{seed}_seconds"] = time.perf_counter() - t
        for name, ref in _references(data, seed).items():
            runs[name][f"seed{seed}"] = scorer(ref)
        donor, donors = shuffled_audio_donors(data, seed)
        if donor is not None:
            runs["shuffled_audio"][f"seed{seed}"] = {
                **scorer(gen(test[AUDIO][torch.from_numpy(donor)])),
                "donors": donors,
                "permutation": audio_null(gen, data, seed, permutations, progress),
            }
        if "oracle" in runs:
            assert gt is not None  # the oracle is the truth file's
            oracle_res = oracle_res or scorer(gt["oracle"])  # the same for every seed
            runs["oracle"][f"seed{seed}"] = oracle_res
        if multi:
            for name, r in _transfer_controls(data, seed, clf, clf_m).items():
                runs[name][f"seed{seed}"] = {"transfer": r}
        if progress:
            progress({"event": "seed_done", "seed": seed, "pooled": res["pooled"]})
    if not main:
        return {}
    skipped: dict[str, str] = {}
    if not runs["shuffled_audio"]:
        skipped["shuffled_audio"] = "the test split has fewer than two intervals"
    if gt is not None and gt["oracle"] is None:
        skipped["oracle"] = gt["note"]
    elif gt is None:
        skipped["oracle"] = "no truth file (run_bench(truth=...), pats bench --truth)"
    runs = {k: v for k, v in runs.items() if v}
    summary = {name: _summarise(r) for name, r in runs.items()}
    timings["total_seconds"] = time.perf_counter() - t_start
    manifest = corpus.path / shards.MANIFEST
    split, split_source = _split_digest(corpus)
    provenance = {
        "corpus": str(corpus.path),
        "manifest_sha256": sha256_file(manifest),
        "split_digest": split,
        "split_digest_source": split_source,
        "pats_version": __version__,
        "torch_version": torch.__version__,
        "seeds": config["seeds"],
        "classifier": clf_info,
        "motion_classifier": clf_m_info,
        "timings": timings,
        "world_size": distributed.world_size(),
        "windows": {"train": len(data.train), "dev": len(data.splits["dev"]), "test": len(data.splits["test"])},
        "truth": None if gt is None else {"path": gt["path"], "sha256": gt["sha256"]},
        "controls_skipped": skipped,
    }
    head = tables.headline(runs)
    results = _nan_to_none(
        {
            "schema": SCHEMA,
            "config": config,
            "provenance": provenance,
            "controls": {k: CONTROL_DOC[k] for k in CONTROLS if k in runs},
            "runs": runs,
            "summary": summary,
            "headline": head,
        }
    )
    (out / "results.json").write_text(json.dumps(results, indent=1))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "seed", "speaker", "metric", "value"])
        for name, r in runs.items():
            for sk_, res in r.items():
                s = int(sk_[4:])
                rows = list(res.get("per_speaker", {}).items()) + (
                    [("pooled", res["pooled"])] if "pooled" in res else []
                )
                for spk, d in rows:
                    for k, v in d.items():
                        w.writerow([name, s, spk, k, repr(float(v))])
                for pair, d in (res.get("transfer") or {}).get("pairs", {}).items():
                    for k, v in d.items():
                        w.writerow([name, s, pair, k, repr(float(v))])
                for k, v in (res.get("transfer") or {}).get("pooled", {}).items():
                    w.writerow([name, s, "transfer_pooled", k, repr(float(v))])
    (out / "table.md").write_text(
        tables.run_table(summary, speakers, f"{model}, preset {preset}, {steps} steps", runs, head, protocol=protocol)
    )
    return results


def _check_model(model: str) -> None:
    """ValueError unless ``model`` is one of the benchmarked models."""
    names = list(GENERATORS)
    if model not in names:
        what = "the name of a control" if model in CONTROLS else "not a benchmarked model"
        raise ValueError(f"model {model!r}: {what}; give one of {', '.join(names)}")


def _split_digest(corpus: Corpus) -> tuple[str, str]:
    """The corpus' split digest and where it came from: corpus.json's, else computed from the manifest."""
    from ..corpus import split_digest

    recorded = (corpus.info.get("split") or {}).get("digest")
    return (
        (recorded, "corpus.info")
        if recorded
        else (split_digest(corpus.manifest), "computed (pats.corpus.split_digest)")
    )


def finished_results(out: str | os.PathLike, config: dict, corpus: Corpus) -> dict | None:
    """The results.json in ``out`` where it was made with exactly ``config`` on ``corpus`` as it is now (its
    manifest and split, and the truth file's bytes), else None."""
    from .. import shards

    path = Path(out) / "results.json"
    try:
        results = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(results, dict) or results.get("schema") != SCHEMA:
        return None
    if results.get("config") != json.loads(json.dumps(config)):
        return None
    prov = results.get("provenance") or {}
    truth = config["truth"]
    same = (
        prov.get("manifest_sha256") == sha256_file(corpus.path / shards.MANIFEST)
        and prov.get("split_digest") == _split_digest(corpus)[0]
        and (prov.get("truth") or {}).get("sha256") == (sha256_file(truth) if truth else None)
    )
    return results if same else None


def _check_seeds(seeds: Iterable[int]) -> list[int]:
    """The training seeds as a list of distinct non-negative integers; ValueError otherwise."""
    try:
        out = [int(s) for s in seeds]
    except (TypeError, ValueError):
        raise ValueError(f"seeds: integers, not {seeds!r}") from None
    if not out or min(out) < 0 or len(set(out)) != len(out):
        given = ", ".join(map(str, out)) or "none"
        raise ValueError(f"seeds: give one or more distinct integers >= 0, not {given}")
    return out


def device_choices() -> tuple[str, ...]:
    """The --device forms this torch build takes: cpu, cuda, cuda:N, and mps where torch was built with it."""
    mps = getattr(torch.backends, "mps", None)
    return ("cpu", "cuda", "cuda:N") + (("mps",) if mps is not None and mps.is_built() else ())


def check_device(device: str) -> str:
    """``device`` if training can run on it here; ValueError naming the valid choices, or what is missing."""
    device = str(device)
    choices = device_choices()
    m = re.fullmatch(r"cpu|mps|cuda(?::(0|[1-9][0-9]*))?", device)
    if m is None or (device == "mps" and "mps" not in choices):
        raise ValueError(f"device {device!r}: give one of {', '.join(choices)}")
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ValueError(
                f"device {device!r}: this torch ({torch.__version__}) sees no CUDA device; give cpu, "
                "or install a CUDA build of torch on a machine with an NVIDIA GPU"
            )
        n = torch.cuda.device_count()
        if m.group(1) is not None and int(m.group(1)) >= n:
            raise ValueError(f"device {device!r}: this machine has {n} CUDA device(s), cuda:0 to cuda:{n - 1}")
    if device == "mps" and not torch.backends.mps.is_available():
        raise ValueError(
            "device 'mps': this torch was built with MPS but it is not available on this machine; give cpu"
        )
    return device


def _check_protocol(out: Path, cdir: Path, protocol: str) -> None:
    """Refuse a run folder (its results.json, any run's state.json) or classifier folder made under another
    protocol; folders written before protocols existed count as ``paper``."""
    found = []
    if (out / "results.json").is_file():
        cfg = json.loads((out / "results.json").read_text(encoding="utf-8")).get("config", {})
        found.append((out / "results.json", cfg.get("protocol", "paper")))
    for state in sorted(out.glob("seed*/*/state.json")):
        found.append((state, json.loads(state.read_text(encoding="utf-8")).get("protocol", "paper")))
    for info in sorted(cdir.glob("info*.json")):
        found.append((info, json.loads(info.read_text(encoding="utf-8")).get("protocol", "paper")))
    for where, p in found:
        if p != protocol:
            raise ValueError(_protocol_message(where, p, protocol))


def corpus_speakers(corpus: Corpus) -> list[str]:
    """The speakers of a corpus with at least one complete interval, sorted."""
    return sorted(corpus.summary()["speaker"].astype(str).unique())


def suite_steps(
    entries: Iterable[Entry], models: Iterable[str], seeds: Sequence[int], steps: int, classifier_steps: int
) -> dict[tuple[str, str], int]:
    """The training steps of every run of a suite, (set key, model) -> steps: each seed's training (one a
    speaker for the single-speaker models), and the set's two style classifiers in its first multi-speaker
    model's run (the runs of a set share them)."""
    plan: dict[tuple[str, str], int] = {}
    for entry in entries:
        classifiers = len(entry.speakers) > 1
        for name in models:
            units = len(entry.speakers) if name in SINGLE_SPEAKER else 1
            n = len(seeds) * units * int(steps)
            if classifiers and name not in SINGLE_SPEAKER:
                n += 2 * int(classifier_steps)
                classifiers = False
            plan[(entry.key, name)] = n
    return plan


class GridProgress:
    """A bench progress callback for a whole suite: passes every event on, and adds ``{"event": "grid", "suite",
    "runs_done", "runs", "done", "total", "eta_s"}`` events, steps done of the whole grid (a finished run
    counts whole, resumed or not) and the seconds left at the rate of the steps trained in this process
    (None before the first), after each step and each finished run."""

    first: float | None

    def __init__(
        self,
        progress: Progress,
        suite: str,
        plan: dict[tuple[str, str], int],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.progress, self.suite, self.plan, self.clock = progress, suite, plan, clock
        self.finished = 0  # steps of the finished runs
        self.runs_done = 0
        self.current = 0  # steps trained so far in the run under way
        self.last: dict[str, int] = {}  # training label -> its last step seen
        self.trained, self.first = 0, None

    def begin(self) -> None:
        """A run starts."""
        self.current, self.last = 0, {}
        self._grid()

    def end(self, key: str, name: str) -> None:
        """The run (key, name) has finished (trained now, or found finished)."""
        self.finished += self.plan[(key, name)]
        self.runs_done += 1
        self.current, self.last = 0, {}
        self._grid()

    def __call__(self, event: dict) -> None:
        self.progress(event)
        if event["event"] != "step":
            return
        step, label = int(event["step"]), event["run"]
        seen = label in self.last
        delta = step - self.last[label] if seen and step > self.last[label] else step  # a new seed starts at 1
        self.last[label] = step
        self.current += delta
        if self.first is None:
            self.first = self.clock()
        self.trained += delta if seen or step == 1 else 1  # a resumed training's earlier steps were not trained now
        self._grid()

    def _grid(self) -> None:
        total = sum(self.plan.values())
        done = min(self.finished + self.current, total)
        eta = None
        if self.first is not None and self.trained:
            elapsed = self.clock() - self.first
            eta = (total - done) * elapsed / self.trained if elapsed > 0 else None
        self.progress(
            {
                "event": "grid",
                "suite": self.suite,
                "runs_done": self.runs_done,
                "runs": len(self.plan),
                "done": done,
                "total": total,
                "eta_s": eta,
            }
        )


def run_suite(
    corpus: Corpus | str | os.PathLike,
    suite: str = "table1",
    models: Iterable[str] | None = None,
    out: str | os.PathLike = "bench",
    progress: Progress | None = None,
    protocol: str = "paper",
    **settings: Any,
) -> dict:
    """Run one of the paper's grids (``pats.suites``: ``table1`` or ``table2``) with :func:`run_bench`, one run
    folder per (speaker set, model) under ``out/<set>/<model>/`` (the runs of a set share
    ``out/<set>/classifier``), and write ``out/<suite>.md`` (the paper's layout, its numbers beside ours) and
    ``out/suite.json``. Speaker sets the corpus lacks are skipped with a message (``progress`` event
    ``skipped``, and listed in the table file); ``ValueError`` when none can run. ``protocol`` and
    ``settings`` go to run_bench (preset, seeds, steps, ...). Re-running resumes every run."""
    from .. import suites
    from ..corpus import Corpus

    if suite not in suites.SUITE_MODELS:
        raise ValueError(f"suite {suite!r}: give one of {', '.join(suites.SUITE_MODELS)}")
    models = list(models or suites.SUITE_MODELS[suite])
    for name in models:
        _check_model(name)
    check_device(settings.get("device", "cpu"))
    _check_seeds(settings.get("seeds", (0,)))
    _protocol(protocol)
    corpus = corpus if isinstance(corpus, Corpus) else Corpus(corpus)
    entries, skipped = suites.plan(suite, corpus_speakers(corpus))
    for message in skipped:
        if progress:
            progress({"event": "skipped", "message": message})
    if not entries:
        raise ValueError(f"{corpus.path}: no speaker set of {suite} can run: " + "; ".join(skipped))
    out = Path(out)
    results: dict = {}
    grid = None
    if progress:
        default = inspect.signature(run_bench).parameters
        plan = suite_steps(
            entries, models, *(settings.get(k, default[k].default) for k in ("seeds", "steps", "classifier_steps"))
        )
        grid = progress = GridProgress(progress, suite, plan)
    for entry in entries:
        for name in models:
            if grid:
                grid.begin()
            results.setdefault(entry.key, {})[name] = run_bench(
                corpus,
                model=name,
                speakers=list(entry.speakers),
                out=out / entry.key / name,
                progress=progress,
                classifier_dir=out / entry.key / "classifier",
                protocol=protocol,
                **settings,
            )
            if grid:
                grid.end(entry.key, name)
    if not distributed.is_main():
        return {}
    render = tables.table1 if suite == "table1" else tables.table2
    text = render(results, entries, models)
    if skipped:
        text += "\nNot run:\n\n" + "\n".join(f"- {m}" for m in skipped) + "\n"
    (out / f"{suite}.md").write_text(text, encoding="utf-8")
    summary = {
        "schema": "pats.suite/1",
        "suite": suite,
        "protocol": protocol,
        "models": models,
        "skipped": skipped,
        "entries": [
            {
                "label": e.label,
                "key": e.key,
                "speakers": list(e.speakers),
                "runs": {m: str(out / e.key / m) for m in models},
            }
            for e in entries
        ],
    }
    (out / "suite.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    return {**summary, "table": text, "results": results}
