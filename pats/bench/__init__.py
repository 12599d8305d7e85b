"""Benchmark harness core: train, select, evaluate and tabulate gesture models on a pats corpus.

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
  (non-overlapping, ``select="l1"``: z-space L1, lower is better; ``"pck"``, higher is better; or
  ``"spatialNorm"``, lower is better) and the best weights are kept in ``best.pt/json``
  (pats.models.checkpoint).
* **Resume**: at every evaluation ``last.pt/json`` (weights, buffers, the model RNG), ``last_opt.pt`` (the
  optimiser and LR-scheduler state dicts, a plain dict read with ``torch.load(weights_only=True)``) and
  ``state.json`` (step, best score/step, history, ``losses``: every step's logged losses; dev scores in their
  true sign, ``dev_sign: "true"``, where states before it stored PCK negated) are written.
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
  paper's single-speaker runs used per-speaker clusters). Metrics a static or mistimed output cannot pass
  (:data:`MOTION_METRICS`): ``f1_macro`` (``mode_f1_by_group`` over speakers: per-speaker macro F1 of the 8
  modes), ``diversity_within`` (pixels, about each speaker's own mean frame: 0 for a held pose), ``fid``
  (z-space, 48 kept joints), ``beat_consistency`` (``velocity_peaks`` of the output in pixels against the
  ``audio_onsets`` of the window's de-normalised ``audio/log_mel_400`` at 15 fps; nan, stored as null, for
  an output without motion beats); with ``truth`` also ``timing_f1`` / ``timing_precision`` /
  ``timing_recall`` (:data:`TIMING_METRICS`: the output's ``velocity_peaks`` against the window's true
  audio-caused strokes, ``strokes/time`` where ``strokes/audio``, at the window's 15-fps frames, ±2 frames).
  Multi-speaker models also get style transfer for every ordered pair (src audio, tgt style): the inception
  score (10 splits, mean and std) of a speaker classifier's p(y|x) on the outputs, per pair and pooled, plus
  ``transfer_acc`` (the fraction classified as the target), and the same from a second classifier that sees
  motion alone (``motion_features(window, "velocity")`` of the z-space windows): ``is_motion``,
  ``transfer_acc_motion``; a held pose has all-zero velocities, so every such window gets one class.
* **Classifiers**: ``build("classifier", preset, n_speakers=len(speakers))`` trained ``classifier_steps``
  on the same train windows (the run's speaker set and statistics: a "subset" IS, not the paper's
  25-speaker one), once per ``out`` (``out/classifier/``), its path and the sha256 of its ``.pt`` recorded;
  the motion classifier likewise on the velocities of the same batches (``classifier_velocity.pt`` beside
  it).
* **Controls** (:data:`CONTROLS`), scored exactly like a model (per speaker, pooled, per test interval):
  ``mean_pose`` (each speaker's mean training pose, every frame), ``pooled_mean_pose`` (the mean training pose
  over all the set's speakers), ``random_window`` (for each test window a random training window of the same
  speaker, rng = seed); ``shuffled_audio``: the trained model itself, told the window's own speaker, driven by
  the audio of another test interval (:func:`shuffled_audio_donors`: a seeded derangement of the test
  intervals, within each speaker where the speaker has two or more test intervals; window k of an interval gets
  window k mod n of its donor), so a model that uses the audio scores below its matched-audio self; with
  ``truth`` (``pats synth``'s ``truth/truth.h5``), ``oracle``: the audio-determined clean pose of the synthetic
  corpus (:func:`oracle_windows`), cut and normalised like the test windows. For style transfer,
  ``target_mean_pose`` (the target speaker's mean training pose held still) and ``target_random_window`` (a
  random training window of the target speaker), classified like the model's transfer outputs.
* **Significance**: :func:`pats.tables.headline`: per model, the bootstrap over training seeds and test
  intervals of its pooled PCK minus that of the strongest trivial control, of its shuffled-audio control and
  of the oracle.

Protocols (:data:`PROTOCOLS`, docs/bench.md "Protocols"): the above is ``protocol="paper"``. Under
``protocol="official"``, as the official code (``trainer.py``: ``train_loop``, ``sample_loop``,
``calculate_metrics``, ``update_kwargs``): ``audio="strided"`` for train, dev and test (the original loader's
windows); each test interval's windows joined into one sequence and generated at once (:func:`_generate`
with ``sizes``), the metrics ``compat="mixstage"`` with one call per test interval; transfer pairs
(s, (s + 1) mod N) (:func:`transfer_pairs`), one-split IS; selection on the official dev ``spatialNorm`` of
hop-5 strided dev windows in calls of ``batch_size`` (:func:`_dev_calls`). Both protocols also score the
official :data:`EXPRESSIVE_METRICS` (clean under ``paper``). The protocol is part of ``config`` and of every
``state.json``; a folder made under the other one is refused.

Outputs: ``out/results.json`` (``schema`` = :data:`SCHEMA`, ``config``, ``provenance``, ``controls``, ``runs``,
``summary``, ``headline``), ``out/results.csv`` (columns model, seed, speaker, metric, value; speaker
``pooled`` for the pooled rows, ``<src>-><tgt>`` for transfer) and ``out/table.md`` (the headline, then Table
1 layout: PCK and F1 per speaker and pooled, mean ± std over seeds, the pooled motion metrics and transfer).
"""

from __future__ import annotations

from .classifier import _transfer, _transfer_controls, _transfer_scores, _view, pooled_transfer, train_classifier  # noqa: F401
from .controls import PERMUTATIONS, _cycle, _pooled_pck, audio_null, derangement, shuffled_audio_donors  # noqa: F401
from .core import (  # noqa: F401
    _KEEP,
    AUDIO,
    CONTROL_DOC,
    CONTROLS,
    DEV_ORDER_SEED,
    EXPRESSIVE_METRICS,
    HIGHER_IS_BETTER,
    METRICS,
    MOTION_METRICS,
    MOTION_VIEW,
    POSE,
    PROTOCOL_SETTINGS,
    REFERENCES,
    SCHEMA,
    SELECT_NAMES,
    SINGLE_SPEAKER,
    STYLE_METRICS,
    TIMING_METRICS,
    TIMING_TOL,
    TRANSFER_CONTROLS,
    TRIVIAL,
    _Data,
    _intervals,
    _labels,
    _metrics,
    _protocol,
    _protocol_message,
    _runs,
    _score_all,
    _Scorer,
    _stack,
    _to104,
    normalize_pose,
    score,
    sha256_file,
    transfer_pairs,
)
from .pictures import read_results, render_run  # noqa: F401
from .run import (  # noqa: F401
    GridProgress,
    _check_model,
    _check_protocol,
    _check_seeds,
    _nan_to_none,
    _references,
    _summarise,
    check_device,
    corpus_speakers,
    device_choices,
    run_bench,
    run_suite,
    suite_steps,
)
from .training import (  # noqa: F401
    _better,
    _dev_calls,
    _dev_score,
    _generate,
    _load_state,
    _optimizers,
    _save_state,
    _seed_step,
    _true_sign,
    dev_history,
    train_run,
)
from .truth import _check_truth_file, _oracle_pose, read_truth, windows_from_intervals  # noqa: F401

__all__ = [
    "run_bench",
    "run_suite",
    "suite_steps",
    "GridProgress",
    "corpus_speakers",
    "check_device",
    "device_choices",
    "dev_history",
    "read_results",
    "render_run",
    "SELECT_NAMES",
    "HIGHER_IS_BETTER",
    "score",
    "train_classifier",
    "train_run",
    "sha256_file",
    "read_truth",
    "shuffled_audio_donors",
    "derangement",
    "audio_null",
    "PERMUTATIONS",
    "windows_from_intervals",
    "normalize_pose",
    "transfer_pairs",
    "REFERENCES",
    "TRIVIAL",
    "CONTROLS",
    "TRANSFER_CONTROLS",
    "STYLE_METRICS",
    "MOTION_METRICS",
    "TIMING_METRICS",
    "EXPRESSIVE_METRICS",
    "METRICS",
    "SCHEMA",
    "PROTOCOLS",
    "PROTOCOL_SETTINGS",
    "SELECT_KEYS",
]
