"""The harness's names, the data of a speaker set (`_Data`) and the scoring of outputs (`score`, `_Scorer`)."""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import torch

from .. import metrics as pm
from .. import skeleton as sk
from .. import tables
from ..registry import PROTOCOLS

if TYPE_CHECKING:
    import numpy.typing as npt

    from ..corpus import Corpus
    from ..dataset import PATSDataset
    from ..models.priors import Priors

    #: A pats.models model as the harness builds, trains, loads and runs it (``generate``, ``train_step``,
    #: ``predict_proba``, which pats.models.base.Trainable does not declare).
    Model: TypeAlias = Any
    #: A progress callback of the harness: it gets each event dict.
    Progress: TypeAlias = Callable[[dict], None]

POSE = "pose/normalize"
AUDIO = "audio/log_mel_400"
SINGLE_SPEAKER = ("s2g", "cmixgan")
REFERENCES = tables.REFERENCES
TRIVIAL = tables.TRIVIAL
CONTROLS = tables.CONTROLS
TRANSFER_CONTROLS = tables.TRANSFER_CONTROLS
STYLE_METRICS = ("pck_0.1", "pck_0.2", "pck", "l1", "velocity_l1", "diversity", "f1")
#: Scored on every corpus beside STYLE_METRICS: what a static or mistimed output cannot pass.
MOTION_METRICS = ("f1_macro", "diversity_within", "fid", "beat_consistency")
#: Scored where a ground-truth file gives the true strokes.
TIMING_METRICS = ("timing_f1", "timing_precision", "timing_recall")
#: The official code's Expressiveness metrics and W1 of speeds and accelerations (pats.metrics), scored beside
#: the others: clean definitions under the paper protocol, ``compat="mixstage"`` under the official one.
EXPRESSIVE_METRICS = ("spatialNorm", "spatial", "energy", "power", "w1_velocity", "w1_acceleration")
METRICS = STYLE_METRICS + MOTION_METRICS + EXPRESSIVE_METRICS
#: The selection keys as printed and plotted.
SELECT_NAMES = {"l1": "L1", "pck": "PCK", "spatialNorm": "spatialNorm"}
#: Selection keys where a higher dev score is better.
HIGHER_IS_BETTER = ("pck",)
#: Per protocol: the audio alignment (PATSDataset ``audio=``), the hop of the dev windows of the selection pass
#: and the default selection key.
PROTOCOL_SETTINGS: dict[str, dict[str, Any]] = {
    "paper": {"audio": "resample", "dev_hop": None, "select": "l1"},
    "official": {"audio": "strided", "dev_hop": 5, "select": "spatialNorm"},
}
#: Seed of the fixed shuffle of the dev windows before they are cut into the official selection pass's calls.
DEV_ORDER_SEED = 0
#: Tolerance of timing_f1, pose frames at 15 fps.
TIMING_TOL = 2
#: What the second style-transfer classifier sees (pats.metrics.motion_features).
MOTION_VIEW = "velocity"
SCHEMA = "pats.bench/2"
#: One line per control, written into results.json.
CONTROL_DOC = {
    "mean_pose": "each speaker's mean training pose, held still",
    "pooled_mean_pose": "the mean training pose over all the set's speakers, held still",
    "random_window": "for each test window a random training window of the same speaker (rng = seed)",
    "shuffled_audio": "the trained model, told the window's own speaker, driven by the audio of another test "
    "interval (seeded derangement of the test intervals, within a speaker where it has two or "
    "more; window k gets window k mod n of its donor)",
    "oracle": "the audio-determined clean pose of the synthetic corpus (truth.h5 videos/<video>/oracle) at the "
    "pose times, in the PATS layout, cut and z-normalised like the test windows",
    "target_mean_pose": "style transfer: the target speaker's mean training pose, held still",
    "target_random_window": "style transfer: a random training window of the target speaker (rng = seed)",
}
_KEEP = sk.feature_columns(pm.KEPT_JOINTS)  # the 96 columns kept by drop_joints="mixstage", in order


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _to104(x96: np.ndarray) -> np.ndarray:
    out = np.zeros(x96.shape[:-1] + (sk.N_FEATURES,), dtype=np.float64)
    out[..., _KEEP] = x96
    return out


def _stack(ds: PATSDataset, idx: Iterable[int]) -> dict[str, torch.Tensor]:
    items = [ds[int(i)] for i in idx]
    return {k: torch.stack([it[k] for it in items]) for k in (POSE, AUDIO, "style")}


def _runs(ids: npt.ArrayLike) -> list[int]:
    """Lengths of the runs of equal consecutive values of ``ids``, in order."""
    ids = np.asarray(ids)
    if not len(ids):
        return []
    cut = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    return np.diff(np.concatenate([[0], cut, [len(ids)]])).tolist()


class _Data:
    """The datasets, statistics and k-means priors of one speaker set, under one protocol (:data:`PROTOCOLS`)."""

    def __init__(
        self,
        corpus: Corpus,
        speakers: Iterable[str],
        batch_size: int,
        protocol: str = "paper",
        progress: Progress | None = None,
    ) -> None:
        from ..dataset import PATSDataset
        from ..models import priors as pr
        from ..stats import compute_stats

        self.speakers = list(speakers)
        self.protocol = _protocol(protocol)
        settings = PROTOCOL_SETTINGS[self.protocol]
        self.audio = settings["audio"]
        self.compat = "mixstage" if self.protocol == "official" else None

        def done(k: int) -> None:  # the statistics, then each split read into memory
            if progress:
                progress({"event": "progress", "stage": "load data", "unit": "parts", "done": k, "total": 4})

        done(0)
        self.stats = compute_stats(corpus, self.speakers, (POSE, AUDIO), split="train")
        done(1)
        kw = dict(
            modalities=(POSE, AUDIO),
            drop_joints="mixstage",
            audio=self.audio,
            stats=self.stats,
            in_memory=True,
            dtype="float32",
        )  # the models run float32, whatever the corpus stores
        self.train = PATSDataset(corpus, self.speakers, split="train", hop=5, **kw)
        done(2)
        self.splits = {"dev": PATSDataset(corpus, self.speakers, split="dev", hop=settings["dev_hop"], **kw)}
        done(3)
        self.splits["test"] = PATSDataset(corpus, self.speakers, split="test", hop=None, **kw)
        done(4)
        self.batch_size = batch_size
        self._priors: dict[int, Priors] = {}
        self._corpus = corpus
        self._pr: ModuleType = pr
        self._cache: dict[str, dict[str, torch.Tensor]] = {}
        self._iids: dict[str, np.ndarray] = {}

    @property
    def mean_pose(self) -> np.ndarray:
        """(104,) pixels: the pose at z = 0, i.e. the mean of the normalisation statistics (the official
        Expressiveness mean), 0 in the masked joints' columns."""
        return _to104(self.pixels(np.zeros((1, len(_KEEP)))))[0]

    def calls(self, split: str = "test", mask: npt.ArrayLike | None = None) -> list[int] | None:
        """The official calls of a split's windows (restricted to ``mask``): one per interval, its number of
        windows, in window order; None under the paper protocol (windows are generated and scored as such)."""
        if self.protocol != "official":
            return None
        if split not in self._iids:
            ds = self.train if split == "train" else self.splits[split]
            self._iids[split] = ds.window_table()["interval_id"].to_numpy(str)
        iid = self._iids[split]
        return _runs(iid if mask is None else iid[np.asarray(mask)])

    def priors(self, M: int) -> Priors:
        if M not in self._priors:
            self._priors[M] = self._pr.compute_priors(self._corpus, self.speakers, M=M)
        return self._priors[M]

    def windows(self, split: str) -> dict[str, torch.Tensor]:
        """All windows of a split (dev/test/train) as stacked tensors, cached."""
        if split not in self._cache:
            ds = self.train if split == "train" else self.splits[split]
            self._cache[split] = _stack(ds, range(len(ds)))
        return self._cache[split]

    def pixels(self, z: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self.train.denormalize(POSE, np.asarray(z, np.float32)), np.float64)


def _protocol(protocol: str) -> str:
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol: one of {', '.join(map(repr, PROTOCOLS))}, not {protocol!r}")
    return protocol


def transfer_pairs(n: int, protocol: str = "paper") -> list[tuple[int, int]]:
    """The style-transfer pairs (source, target) of ``n`` speakers, as indices into the run's speaker order:
    every ordered pair under the paper protocol, each source with the next speaker, ``(s, (s + 1) mod n)``,
    under the official one (the official ``update_kwargs``: ``style = (style + 1) % num_styles``)."""
    if _protocol(protocol) == "official":
        return [(i, (i + 1) % n) for i in range(n) if n > 1]
    return [(i, j) for i in range(n) for j in range(n) if i != j]


def _labels(data: _Data, z: np.ndarray, compat: str | None = None, sizes: Sequence[int] | None = None) -> np.ndarray:
    if compat is None:
        return data.priors(8).labels(data.pixels(z))
    return pm.mode_labels(data.pixels(z), data.priors(8), compat=compat, sizes=sizes)


def normalize_pose(data: _Data, px96: npt.ArrayLike) -> np.ndarray:
    """``pose/normalize`` pixels with the masked joints dropped, (..., 96), to the z-space of the run's
    statistics, exactly as PATSDataset does: ``(x - mean) / sqrt(var + EPS)`` in float32 (the counterpart of
    ``data.pixels``)."""
    from ..dataset import EPS

    mean, var = data.stats[POSE]
    mean = np.asarray(mean, np.float64).reshape(-1)[_KEEP].astype(np.float32)
    inv = (1.0 / np.sqrt(np.asarray(var, np.float64).reshape(-1)[_KEEP] + EPS)).astype(np.float32)
    return (np.asarray(px96, np.float32) - mean) * inv


def _metrics(
    pred_z: np.ndarray,
    gt_z: np.ndarray,
    p_px: np.ndarray,
    g_px: np.ndarray,
    p_lab: np.ndarray,
    g_lab: np.ndarray,
    mean_px104: np.ndarray,
    groups: npt.ArrayLike,
    onsets: Iterable[np.ndarray] | None = None,
    strokes: Iterable[np.ndarray] | None = None,
    spatial_mean: np.ndarray | None = None,
    compat: str | None = None,
    sizes: Sequence[int] | None = None,
) -> dict[str, float]:
    """``compat="mixstage"``: the official definitions, the windows of each call (``sizes``, windows per call)
    joined into one sequence (one call per test interval)."""
    if compat is None:
        out = pm.pck(p_px, g_px)
    else:
        assert sizes is not None  # the official calls come with compat
        frames = [int(n) * p_px.shape[1] for n in sizes]
        p_seq, g_seq = p_px.reshape(-1, sk.N_FEATURES), g_px.reshape(-1, sk.N_FEATURES)
        out = pm.pck(p_seq, g_seq, compat=compat, sizes=frames)
    out["l1"] = pm.l1(pred_z, gt_z, joints=None)
    out["velocity_l1"] = pm.velocity_l1(pred_z, gt_z, joints=None)
    out["diversity"] = pm.diversity(p_px, mean_px104)
    out["f1"] = pm.mode_f1(p_lab, g_lab, n_classes=8)
    out["f1_macro"] = pm.mode_f1_by_group(p_lab, g_lab, groups, n_classes=8)
    out["diversity_within"] = pm.diversity_within(p_px, groups)
    with warnings.catch_warnings():  # a held pose has a singular covariance; fid regularises it
        warnings.simplefilter("ignore")
        out["fid"] = pm.fid(pred_z, gt_z, joints=None)  # the 96 z-space columns: the 48 kept joints
    keys = list(STYLE_METRICS) + ["f1_macro", "diversity_within", "fid"]
    peaks = pm.velocity_peaks(p_px) if onsets is not None or strokes is not None else None
    if onsets is not None:
        assert peaks is not None  # found where onsets or strokes are given
        out["beat_consistency"] = pm.beat_consistency(peaks, list(onsets))
        keys.append("beat_consistency")
    if strokes is not None:
        assert peaks is not None
        t = pm.timing_f1(peaks, list(strokes), tol=TIMING_TOL)
        out.update(timing_f1=t["f1"], timing_precision=t["precision"], timing_recall=t["recall"])
        keys += list(TIMING_METRICS)
    if spatial_mean is not None:
        if compat is None:  # velocities and accelerations within each window
            ex = pm.expressiveness(p_px, g_px, spatial_mean)
        else:  # along each call's frames joined, as the official meters
            ex = pm.expressiveness(p_seq, g_seq, spatial_mean, compat=compat, sizes=frames)
        out.update({k: ex[k] for k in ("spatialNorm", "spatial", "energy", "power")})
        out["w1_velocity"] = pm.w1_velocity(p_px, g_px, compat=compat)  # per window, in both: as the official W1
        out["w1_acceleration"] = pm.w1_acceleration(p_px, g_px, compat=compat)
        keys += list(EXPRESSIVE_METRICS)
    return {k: float(out[k]) for k in keys}


def score(
    data: _Data,
    pred_z: npt.ArrayLike,
    gt_z: npt.ArrayLike,
    mean_px104: np.ndarray,
    groups: npt.ArrayLike | None = None,
    onsets: Iterable[np.ndarray] | None = None,
    strokes: Iterable[np.ndarray] | None = None,
) -> dict[str, float]:
    """Metrics of z-space (N, T, 96) predictions against the GT, clean definitions: STYLE_METRICS,
    ``f1_macro``, ``diversity_within``, ``fid`` and the EXPRESSIVE_METRICS (about ``data.mean_pose``);
    ``beat_consistency`` with ``onsets`` (per window the audio onset frames) and the TIMING_METRICS with
    ``strokes`` (per window the true stroke frames). ``groups``: one speaker label per window (default: one
    group)."""
    pred_z, gt_z = np.asarray(pred_z, np.float64), np.asarray(gt_z, np.float64)
    groups = np.zeros(len(pred_z), np.int64) if groups is None else np.asarray(groups)
    return _metrics(
        pred_z,
        gt_z,
        _to104(data.pixels(pred_z)),
        _to104(data.pixels(gt_z)),
        _labels(data, pred_z),
        _labels(data, gt_z),
        mean_px104,
        groups,
        onsets,
        strokes,
        spatial_mean=data.mean_pose,
    )


def _intervals(data: _Data, pred: np.ndarray, gt: np.ndarray) -> dict[str, list]:
    """Per test interval: its speaker, the sum of per-frame PCK over its windows' frames and the frame count
    (what the paired bootstrap resamples; ``sum(pck_sum) / sum(frames)`` is the pooled PCK; under the official
    protocol the per-frame PCK of the official definition, whose pooled mean is the mean of its ``pck_0.1``
    and ``pck_0.2``, not its running ``pck``)."""
    table = data.splits["test"].window_table()
    frame_pck = pm.pck_frames(_to104(data.pixels(pred)), _to104(data.pixels(gt)), compat=data.compat).sum(-1)
    ids, first, inv = np.unique(table["interval_id"].to_numpy(str), return_index=True, return_inverse=True)
    return {
        "id": ids.tolist(),
        "speaker": table["speaker"].to_numpy()[first].tolist(),
        "pck_sum": np.bincount(inv, weights=frame_pck).tolist(),
        "frames": (np.bincount(inv) * gt.shape[1]).tolist(),
    }


class _Scorer:
    """What every scored entry shares on the test windows: the GT in pixels and modes, the speakers, the audio
    onsets and (with a truth file) the true strokes."""

    def __init__(self, data: _Data, truth: dict | None = None) -> None:
        test = data.windows("test")
        self.data = data
        self.gt = test[POSE].numpy().astype(np.float64)
        self.style = test["style"].numpy()
        self.gt_px = _to104(data.pixels(self.gt))
        self.gt_labels = _labels(data, self.gt, data.compat, data.calls("test"))
        self.spatial_mean = data.mean_pose
        if data.protocol == "official":  # the official Diversity is about the normalisation mean too
            self.mean_px = self.spatial_mean
        else:
            self.mean_px = _to104(data.pixels(data.windows("train")[POSE].numpy().mean((0, 1))))
        mel = np.asarray(data.splits["test"].denormalize(AUDIO, test[AUDIO].numpy()), np.float64)
        self.onsets = pm.audio_onsets(mel) if len(mel) else []
        self.strokes = None if truth is None else truth["strokes"]

    def __call__(self, pred: npt.ArrayLike) -> dict[str, Any]:
        """Per speaker and pooled, from predictions aligned with the test windows, and the per-interval PCK."""
        pred = np.asarray(pred, np.float64)
        data = self.data
        p_px, p_lab = _to104(data.pixels(pred)), _labels(data, pred, data.compat, data.calls("test"))

        def one(m: np.ndarray) -> dict[str, float]:
            idx = np.flatnonzero(m)
            return _metrics(
                pred[idx],
                self.gt[idx],
                p_px[idx],
                self.gt_px[idx],
                p_lab[idx],
                self.gt_labels[idx],
                self.mean_px,
                self.style[idx],
                [self.onsets[i] for i in idx],
                None if self.strokes is None else [self.strokes[i] for i in idx],
                spatial_mean=self.spatial_mean,
                compat=data.compat,
                sizes=data.calls("test", m),
            )

        per = {spk: one(self.style == i) for i, spk in enumerate(self.data.speakers) if (self.style == i).any()}
        return {
            "per_speaker": per,
            "pooled": one(np.ones(len(pred), bool)),
            "intervals": _intervals(self.data, pred, self.gt),
        }


def _score_all(data: _Data, pred: npt.ArrayLike, test: object = None) -> dict[str, Any]:
    """Per speaker and pooled, from predictions aligned with the test windows (no truth file)."""
    return _Scorer(data)(pred)


def _protocol_message(where: str | os.PathLike, found: str, wanted: str) -> str:
    return (
        f"{where} was made under protocol {found!r}; it is not resumed under protocol {wanted!r} "
        f"(give another --out, or --protocol {found})"
    )
