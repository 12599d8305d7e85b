"""The PyTorch Dataset of a pats corpus (or of the released PATS folder): fixed-length windows of every
requested modality, aligned in time, with the speaker's style id.

```python
from pats.dataset import PATSDataset, available_speakers
from pats.samplers import BalancedBatchSampler
from pats.stats import compute_stats

stats = compute_stats("corpus", ["corden", "lec_cosmic"], ("pose/normalize", "audio/log_mel_400"))
train = PATSDataset("corpus", ["corden", "lec_cosmic"], split="train", drop_joints="mixstage", stats=stats)
item = train[0]   # {"pose/normalize": (64, 96), "audio/log_mel_400": (427, 64), "style", "speaker_id", "meta"}
loader = DataLoader(train, batch_sampler=BalancedBatchSampler(train, 32), num_workers=2)
```

Windows. A window is `window` pose frames [s, s + window) of one interval, s = k * hop (k = 0, 1, ...),
whole windows only; the windows are held as two int32 arrays (unit, k), built once from the manifest,
so a window costs 8 bytes and looking one up does not depend on the size of the corpus. Nothing is
read before an item is asked for (unless `in_memory=True`); HDF5 files are opened by the source in each
process that reads, so the Dataset pickles and works with DataLoader workers.

Audio alignment (`audio=`); t0 = s/15 and t1 = (s + window)/15 seconds from the interval start:

* `"time"` (default): the audio frames at their own rate whose centres (`pats.audio.frame_times_400`,
  `frame_times_512`) lie in the window's span. To give every item of a key the same length, the first
  frame is the first whose centre is at or after t0, and exactly n = round(window/15 x rate) frames are
  taken from there (rate 100 Hz for `log_mel_400`: n = 427 for 64 frames; sr/512 Hz for `log_mel_512`,
  so n depends on the interval's sample rate: 368 at 44.1 kHz, 133 at 16 kHz). The span holds n or n - 1
  centres, so the last frame's centre may lie up to one audio frame after t1. Rows past the end of the
  interval's audio repeat its last frame.
* `"resample"`: the audio brought to the window's 15 fps: row k is the mean of the audio frames whose
  centres lie in pose frame k's span [(s+k)/15, (s+k+1)/15); a pose frame without any (only at the end
  of an interval, or for audio slower than 15 fps) takes the frame whose centre is nearest to its middle.
  Every key then has `window` rows.
* `"strided"`: the original loader's rule (`MiniData`, pats-format.md 6.3-6.4), for comparisons with the
  original code. Per modality: `w = int(time * fs)` native frames at the loader's nominal rate fs (103
  for log_mel_400, 89 for log_mel_512, 15 for everything else), subsampled with stride round(fs / 15)
  (7, 6, 1) to 64 rows; starts `range(0, L - w, step)` over that modality's length L, step = w when
  `hop` is None (the original's `window_hop=0`) else `int(hop * stride)`; an interval gives the minimum
  over modalities of the number of starts, and window k takes each modality's own k-th start. `time`
  defaults to (window + 0.5)/15 (4.3 s for 64 frames, the original default), so int(time * 15) = window.
  The nominal rates are not the physical ones (100 Hz, sr/512), so audio drifts against pose along long
  intervals, as in the original.

15-fps keys (`pose/*`, `audio/silence`, `text/tokens`, `text/bert`, `text/w2v`) always give the pose
rows [s, s + window).

An item, window 64 (each requested modality, then `style`, `speaker_id`, `meta`):

| key | "time" | "resample" / "strided" | dtype |
|---|---|---|---|
| `pose/*` | (64, 104 - 2 x dropped joints) | same | float32 |
| `audio/log_mel_400` | (427, 64) | (64, 64) | float32 |
| `audio/log_mel_512` | (round(64/15 x sr/512), 128) | (64, 128) | float32 |
| `audio/silence` | (64,) | (64,) | float32 |
| `text/tokens` | (64,) | (64,) | int64 (ids) |
| `text/bert`, `text/w2v` | (64, 768), (64, 300) | same | float32 |
| `style` | () index of the speaker in `speakers` | | int64 |
| `speaker_id` | () global PATS id (`pats.speakers`), -1 if not a PATS name | | int64 |
| `meta` | dict, below | | |

`meta`: `interval_id` (`id|transform` for a virtual speaker), `speaker`, `start` and `end` (the pose
window's span in video time, s), `idx` (the window's index k in its interval).

The original's `style` is the id repeated per frame, float64; ours is one int64 per item.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch.utils.data import Dataset

from . import shards
from . import skeleton as sk
from . import transforms as tf
from .audio import frame_times_400, frame_times_512
from .samplers import BalancedBatchSampler, DistributedWindowSampler  # noqa: F401  (also importable from here)
from .speakers import pats_order, speaker_id, split_name

FPS = 15
MODES: tuple[str, ...] = ("time", "resample", "strided")
DEFAULT_MODALITIES: tuple[str, ...] = ("pose/normalize", "audio/log_mel_400")
#: Keys with one row per 15-fps pose frame.
FRAME_KEYS: tuple[str, ...] = ("pose/data", "pose/normalize", "pose/confidence", "audio/silence",
                               "text/tokens", "text/bert", "text/w2v")
#: Keys at an audio frame rate.
AUDIO_KEYS: tuple[str, ...] = ("audio/log_mel_400", "audio/log_mel_512")
#: The original loader's nominal rates (`fs_map`), used by the "strided" mode only.
FS_MAP: dict[str, int] = {"audio/log_mel_400": int(16.52 * 1000 / 160), "audio/log_mel_512": int(45.6 * 1000 / 512)}
#: Keys whose items are integer ids (int64 tensors); every other key gives float32.
INT_KEYS: tuple[str, ...] = ("text/tokens",)
#: Added to the variance in the z-normalisation (x - mean) / sqrt(var + EPS).
EPS = 1e-8
_T_EPS = 1e-9
_STANDARD_RATES = (8000, 11025, 16000, 22050, 24000, 32000, 44100, 48000, 88200, 96000)
_USABLE = ("ok", "partial")


# ----------------------------------------------------------------------------------------- sources

def open_source(source):
    """A Corpus or Release object as it is; a path: a pats corpus folder (corpus.json) or a PATS release."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if (path / shards.CORPUS_JSON).is_file():
            from .corpus import Corpus
            return Corpus(path)
        from .release import Release  # imported here: only a release folder needs it
        return Release(path)
    if not hasattr(source, "manifest") or not hasattr(source, "read"):
        raise TypeError(f"not a data source (needs .manifest and .read): {type(source).__name__}")
    return source


def _group(key: str) -> str:
    if key not in shards.KEYS:
        raise ValueError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
    return shards.KEYS[key][0]


def _check_modalities(modalities) -> tuple[str, ...]:
    if isinstance(modalities, str):
        modalities = (modalities,)
    keys = tuple(dict.fromkeys(modalities))
    if not keys:
        raise ValueError("no modality requested")
    for key in keys:
        _group(key)
        if key not in FRAME_KEYS and key not in AUDIO_KEYS:
            windowed = ", ".join(FRAME_KEYS + AUDIO_KEYS)
            raise ValueError(f"{key!r} has no time axis to window (windowed keys: {windowed})")
    return keys


def _splits(split) -> tuple[str, ...] | None:
    if split is None or split == "all":
        return None
    return (split,) if isinstance(split, str) else tuple(split)


def _usable_rows(manifest: pd.DataFrame) -> pd.DataFrame:
    return manifest[manifest["status"].astype(str).isin(_USABLE)]


def resolve_speakers(manifest: pd.DataFrame, speakers) -> list[tuple[str, str, str | None]]:
    """(name, speaker whose rows it uses, transform or None) per requested name, in the requested order.

    A name present in the manifest is used as it is (a release's own `x|mirror` rows included); else
    `base|transform` with a base present and a known transform is a virtual speaker; "all" is every
    speaker present without a `|`, in PATS order (the 25 PATS names first, then the others by name).
    """
    present = set(_usable_rows(manifest)["speaker"].astype(str))
    if isinstance(speakers, str):
        speakers = pats_order(s for s in present if "|" not in s) if speakers == "all" else [speakers]
    names = list(speakers)
    if not names:
        raise ValueError("no speaker requested")
    if len(set(names)) != len(names):
        raise ValueError(f"a speaker is requested twice: {names}")
    out = []
    for name in names:
        name = str(name)
        if name in present:
            out.append((name, name, None))
            continue
        base, transform = split_name(name)
        if transform is not None and base in present:
            out.append((name, base, tf.check(transform)))
            continue
        have = ", ".join(pats_order(s for s in present if "|" not in s)) or "none"
        raise ValueError(f"speaker {name!r} is not in this source (speakers present: {have}; "
                         f"each also as name|{'/'.join(tf.TRANSFORMS)})")
    return out


def available_speakers(source) -> list[str]:
    """Every speaker name the source can serve: each base speaker present, each followed by its 4 virtual
    variants (`|mirror`, `|leftarm`, `|rightarm`, `|botharm`), in PATS order; then names with a `|` that
    the source holds itself (a release's transform rows)."""
    source = open_source(source)
    present = set(_usable_rows(source.manifest)["speaker"].astype(str))
    out = []
    for base in pats_order(s for s in present if "|" not in s):
        out += [base] + [f"{base}|{t}" for t in tf.TRANSFORMS]
    out += [s for s in pats_order(s for s in present if "|" in s) if s not in out]
    return out


def _sample_rates(rows: pd.DataFrame) -> np.ndarray:
    """Native audio rate per row: the manifest's `audio_sr` where there is one, else estimated from the
    log_mel_512 length (frames = 1 + N // 512) and the duration, snapped to a standard rate within 2 %."""
    sr = np.zeros(len(rows))
    if "audio_sr" in rows:
        sr = pd.to_numeric(rows["audio_sr"], errors="coerce").fillna(0).to_numpy(float)
    if "log_mel_512_length" in rows:
        n = rows["log_mel_512_length"].to_numpy(float)
        dur = rows["duration"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            est = np.where(dur > 0, 512.0 * np.maximum(n - 1, 0) / dur, 0.0)
        std = np.asarray(_STANDARD_RATES, float)
        near = std[np.abs(std[None, :] - est[:, None]).argmin(axis=1)]
        est = np.where(np.abs(near - est) <= 0.02 * near, near, est)
        sr = np.where(sr > 0, sr, est)
    return sr


# ----------------------------------------------------------------------------------- the selection

class _Selection:
    """The units of a dataset, (interval, requested speaker) pairs, as arrays, and reading their rows with
    the speaker's transform applied. Shared by PATSDataset and compute_stats."""

    def __init__(self, source, speakers, split, modalities, in_memory: bool = False):
        self.source = source
        self.keys = _check_modalities(modalities)
        manifest = source.manifest
        self.resolved = resolve_speakers(manifest, speakers)
        self.speakers = [name for name, _, _ in self.resolved]
        self.splits = _splits(split)
        rows = _usable_rows(manifest)
        rows = rows[pd.to_numeric(rows["n_frames"], errors="coerce").fillna(0) > 0].reset_index(drop=True)
        groups = list(dict.fromkeys(_group(k) for k in self.keys))
        for g in groups:
            col = f"{g}_length"
            if col not in rows:  # a source without the column: every usable row is taken to hold it
                continue
            have = pd.to_numeric(rows[col], errors="coerce").fillna(0) > 0
            used = rows["speaker"].isin({src for _, src, _ in self.resolved})
            if used.any() and not (have & used).any():
                key = next(k for k in self.keys if _group(k) == g)
                raise ValueError(f"no interval of {', '.join(self.speakers)} has {key} (an empty key in this source)")
            rows = rows[have].reset_index(drop=True)
        if self.splits is not None:
            rows = rows[rows["split"].astype(str).isin(self.splits)].reset_index(drop=True)
        parts = []
        for style, (name, src, transform) in enumerate(self.resolved):
            part = rows[rows["speaker"].astype(str) == src]
            parts.append(pd.DataFrame({
                "src_id": part["interval_id"].astype(str).to_numpy(),
                "style": style, "transform": transform or "",
            }, index=part.index))
        units = pd.concat(parts) if parts else pd.DataFrame(columns=["src_id", "style", "transform"])
        base = rows.loc[units.index]
        self.src_id = units["src_id"].to_numpy(object)
        self.transform = units["transform"].to_numpy(object)
        self.style = units["style"].to_numpy(np.int64)
        self.iid = np.array([i if not t else f"{i}|{t}" for i, t in zip(self.src_id, self.transform)], dtype=object)
        self.start = base["start"].to_numpy(float)
        self.n_frames = base["n_frames"].to_numpy(np.int64)
        self.length = {}
        for key in self.keys:
            col = f"{_group(key)}_length"
            self.length[key] = base[col].to_numpy(np.int64) if col in base else self.n_frames.copy()
        self.sr = _sample_rates(base) if "audio/log_mel_512" in self.keys else np.zeros(len(base))
        self._arm: dict = {}
        self._mem: dict | None = None
        if in_memory:
            self.load()

    def __len__(self) -> int:
        return len(self.src_id)

    def load(self) -> None:
        """Read every needed array of the selected intervals once into memory."""
        mem = {}
        for u in range(len(self)):
            sid = self.src_id[u]
            keys = list(self.keys)
            if self.transform[u] in ("leftarm", "rightarm", "botharm"):
                keys.append(tf.ACTIVITY_KEY)
            for key in keys:
                if (sid, key) not in mem:
                    mem[(sid, key)] = np.asarray(self.source.read(sid, key))
        self._mem = mem

    def raw(self, u: int, key: str, a: int, b: int) -> np.ndarray:
        """Rows [a, b) of `key` of unit u as stored (no transform), 0 <= a <= b."""
        sid = self.src_id[u]
        if self._mem is not None and (sid, key) in self._mem:
            return self._mem[(sid, key)][a:b]
        return np.asarray(self.source.read(sid, key, a, b))

    def rows(self, u: int, key: str, a: int, b: int) -> np.ndarray:
        """Rows [a, b) of `key` of unit u with the speaker's transform; rows outside [0, L) repeat the edge."""
        n = int(self.length[key][u])
        lo = min(max(a, 0), n - 1)
        hi = min(max(b, lo + 1), n)
        x = self.raw(u, key, lo, hi)
        if a != lo or b != hi:
            x = x[np.clip(np.arange(a, b), lo, hi - 1) - lo]
        return self.transformed(u, key, x)

    def transformed(self, u: int, key: str, x: np.ndarray) -> np.ndarray:
        transform = self.transform[u]
        if not transform or key not in tf.POSITION_KEYS:
            return x
        positions = tf.POSITION_KEYS[key]
        if transform == "mirror":
            return tf.mirror(x, positions)
        plan, rest = self._arm_info(u, key)
        return tf.arm_variant(x, transform, plan, rest, positions)

    def _arm_info(self, u: int, key: str):
        sid = self.src_id[u]
        if (sid, key) not in self._arm:
            if (sid, None) not in self._arm:
                self._arm[(sid, None)] = tf.arm_plan(self._whole(u, tf.ACTIVITY_KEY))
            plan = self._arm[(sid, None)]
            rest = tf.rest_offsets(self._whole(u, key), plan[1]) if tf.POSITION_KEYS[key] else None
            self._arm[(sid, key)] = (plan, rest)
        return self._arm[(sid, key)]

    def _whole(self, u: int, key: str) -> np.ndarray:
        sid = self.src_id[u]
        if self._mem is not None and (sid, key) in self._mem:
            return self._mem[(sid, key)]
        return np.asarray(self.source.read(sid, key))

    def audio_times(self, u: int, key: str, n: int) -> np.ndarray:
        """Centre times (s from the interval start) of the first n frames of an audio key of unit u."""
        if key == "audio/log_mel_400":
            return frame_times_400(n)
        return frame_times_512(n, self.sr[u])

    def audio_rate(self, u: int, key: str) -> float:
        return 100.0 if key == "audio/log_mel_400" else float(self.sr[u]) / 512.0

    def first_at(self, u: int, key: str, t: float) -> int:
        """Index of the first audio frame whose centre is at or after t (s from the interval start).

        The closed form of searching `audio_times` (centres (160 i + 256) / 16000 and 512 i / sr), which
        would cost a pass over the interval's frames for every window.
        """
        if key == "audio/log_mel_400":
            i = math.ceil(((t - _T_EPS) * 16000.0 - 256.0) / 160.0 - 1e-9)
        else:
            i = math.ceil((t - _T_EPS) * float(self.sr[u]) / 512.0 - 1e-9)
        return min(max(i, 0), int(self.length[key][u]))

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_arm"] = {}
        return state


# ------------------------------------------------------------------------------------------- dataset

def _drop_columns(drop_joints) -> tuple[tuple[int, ...], np.ndarray]:
    if isinstance(drop_joints, str):
        if drop_joints != "mixstage":
            raise ValueError(f"drop_joints: the named preset is 'mixstage', not {drop_joints!r}")
        joints = tuple(sk.MIXSTAGE_MASK)
    else:
        joints = tuple(sorted({int(j) for j in (drop_joints or ())}))
    bad = [j for j in joints if not 0 <= j < sk.N_JOINTS]
    if bad:
        raise ValueError(f"drop_joints: joint indices must be 0-{sk.N_JOINTS - 1}, got {bad}")
    keep = np.setdiff1d(np.arange(sk.N_FEATURES), sk.feature_columns(joints)) if joints else np.arange(sk.N_FEATURES)
    return joints, keep


class PATSDataset(Dataset):
    """Windows of a corpus or release as dicts of tensors; see the module doc for windows, alignment and items.

    source      a Corpus, a Release, or a path (a folder with corpus.json -> Corpus; else a PATS release)
    speakers    "all" or a list of names; `name|mirror`, `|leftarm`, `|rightarm`, `|botharm` are virtual
                speakers (pats.transforms); `style` = position in this list
    split       "train", "dev", "test", a list of them, or None (every split): the manifest's `split` column
    modalities  keys of the source (pats.shards.KEYS) with a time axis
    window      pose frames per window (15 fps); hop: start-to-start distance in pose frames, None = window
    drop_joints (), "mixstage" (= skeleton.MIXSTAGE_MASK: neck, nose, eyes) or joint indices: their x and
                y columns are removed from every pose key
    audio       "time", "resample" or "strided" (module doc)
    in_memory   read every needed array of the selected intervals into memory once (else lazily, per item)
    stats       None (no normalisation), a dict key -> (mean, var) as made by compute_stats (arrays of
                shape (1, 1, F) over the full F features), or "train": compute_stats over the train split of
                the same speakers and modalities; keys with statistics are z-normalised,
                (x - mean) / sqrt(var + EPS), after the speaker's transform and the joint drop
    time        "strided" mode only: the original loader's `time` in seconds (default (window + 0.5)/15)
    """

    def __init__(self, source, speakers="all", split="train", modalities=DEFAULT_MODALITIES, window: int = 64,
                 hop: int | None = None, drop_joints=(), audio: str = "time", in_memory: bool = False,
                 stats=None, time: float | None = None):
        if audio not in MODES:
            raise ValueError(f"audio must be one of {', '.join(MODES)}, not {audio!r}")
        window = int(window)
        if window < 1:
            raise ValueError(f"window must be at least 1 frame, not {window}")
        if hop is not None and int(hop) < 1:
            raise ValueError(f"hop must be at least 1 frame (or None for non-overlapping windows), not {hop}")
        self.source = open_source(source)
        self.audio = audio
        self.hop = None if hop is None else int(hop)
        self.time = (window + 0.5) / FPS if time is None else float(time)
        self.window = int(self.time * FPS) if audio == "strided" else window
        self.split = split
        self.dropped_joints, self._keep = _drop_columns(drop_joints)
        self._sel = _Selection(self.source, speakers, split, modalities, in_memory=in_memory)
        self.modalities = self._sel.keys
        self.speakers = list(self._sel.speakers)
        self.speaker_ids = [speaker_id(s) for s in self.speakers]
        self._build_windows()
        if isinstance(stats, str):
            if stats != "train":
                raise ValueError(f"stats must be None, a dict or 'train', not {stats!r}")
            from .stats import compute_stats  # the statistics module builds on this one

            stats = compute_stats(self.source, self.speakers, self.modalities, split="train",
                                  window=window if audio != "strided" else self.window)
        self.stats = stats
        self._norm = {}
        for key, (mean, var) in (stats or {}).items():
            if key not in self.modalities:
                continue
            mean, var = np.asarray(mean, np.float64).reshape(-1), np.asarray(var, np.float64).reshape(-1)
            cols = self._keep if key.startswith("pose/") else np.arange(len(mean))
            self._norm[key] = (mean[cols].astype(np.float32), (1.0 / np.sqrt(var[cols] + EPS)).astype(np.float32))

    # -------------------------------------------------------------------------------- windows
    def _strided(self, key: str) -> tuple[int, int, int]:
        """(native window, stride, step) of a key in "strided" mode."""
        fs = FS_MAP.get(key, FPS)
        w, stride = int(self.time * fs), round(fs / FPS)
        step = w if self.hop is None else int(self.hop * stride)
        return w, stride, step

    def _build_windows(self) -> None:
        sel = self._sel
        T = sel.n_frames
        if self.audio == "strided":
            counts = None
            for key in self.modalities:
                w, _, step = self._strided(key)
                L = sel.length[key]
                c = np.where(L - w > 0, -(-(L - w) // max(step, 1)), 0)  # len(range(0, L - w, step))
                counts = c if counts is None else np.minimum(counts, c)
            self._pose_step = self.window if self.hop is None else self.hop  # the 15-fps rule
        else:
            hop = self.window if self.hop is None else self.hop
            counts = np.where(T >= self.window, (T - self.window) // hop + 1, 0)
            self._pose_step = hop
        counts = np.asarray(counts if counts is not None else np.zeros(len(T)), np.int64)
        self._units_windows = counts
        total = int(counts.sum())
        self._win_unit = np.repeat(np.arange(len(counts), dtype=np.int32), counts)
        first = np.cumsum(counts) - counts
        self._win_k = (np.arange(total, dtype=np.int64) - np.repeat(first, counts)).astype(np.int32)
        if total and total - 1 > np.iinfo(np.int32).max:
            raise OverflowError("more than 2**31 windows")
        n_time = {}
        for key in AUDIO_KEYS:
            if key in self.modalities:
                rate = 100.0 if key == "audio/log_mel_400" else sel.sr / 512.0
                n_time[key] = np.rint(self.window / FPS * np.asarray(rate, float) * np.ones(len(T))).astype(np.int64)
        self._n_time = n_time

    def __len__(self) -> int:
        return len(self._win_unit)

    @property
    def window_style(self) -> np.ndarray:
        """Style id (index in `speakers`) of every window, int64."""
        return self._sel.style[self._win_unit]

    def counts(self) -> dict[str, int]:
        """Number of windows per requested speaker."""
        c = np.bincount(self.window_style, minlength=len(self.speakers))
        return {s: int(n) for s, n in zip(self.speakers, c)}

    def window_table(self) -> pd.DataFrame:
        """One row per window (built on demand, for inspection): interval_id, speaker, style, idx,
        start_frame (the pose window's first frame), start and end (video time, s)."""
        u, k = self._win_unit, self._win_k.astype(np.int64)
        sel = self._sel
        s = k * self._pose_step
        return pd.DataFrame({
            "interval_id": sel.iid[u], "speaker": np.asarray(self.speakers, object)[sel.style[u]],
            "style": sel.style[u], "idx": k, "start_frame": s,
            "start": sel.start[u] + s / FPS, "end": sel.start[u] + (s + self.window) / FPS,
        })

    @property
    def shapes(self) -> dict[str, tuple]:
        """Shape of each modality's tensor in an item; None for a length that differs between intervals
        (log_mel_512 in "time" mode over several sample rates)."""
        out = {}
        for key in self.modalities:
            feat = shards.KEYS[key][1]
            if key.startswith("pose/"):
                feat = (len(self._keep),)
            rows = self.window
            if self.audio == "time" and key in AUDIO_KEYS:
                used = np.unique(self._win_unit) if len(self) else slice(None)
                n = np.unique(self._n_time[key][used])
                rows = int(n[0]) if len(n) == 1 else None
            out[key] = (rows,) + tuple(feat)
        return out

    # ---------------------------------------------------------------------------------- items
    def _read(self, u: int, k: int, key: str) -> np.ndarray:
        sel = self._sel
        if self.audio == "strided":
            w, stride, step = self._strided(key)
            start = k * step
            return sel.rows(u, key, start, start + w)[::stride]
        s = k * self._pose_step
        if key in FRAME_KEYS:
            return sel.rows(u, key, s, s + self.window)
        t0, t1 = s / FPS, (s + self.window) / FPS
        if self.audio == "time":
            a = sel.first_at(u, key, t0)
            return sel.rows(u, key, a, a + int(self._n_time[key][u]))
        return self._resampled(u, key, s, t0, t1)

    def _resampled(self, u: int, key: str, s: int, t0: float, t1: float) -> np.ndarray:
        sel = self._sel
        L = int(sel.length[key][u])
        times = sel.audio_times(u, key, L)
        lo = int(np.searchsorted(times, t0 - _T_EPS))
        hi = int(np.searchsorted(times, t1 - _T_EPS))
        a, b = max(lo - 1, 0), min(hi + 1, L)
        x = sel.rows(u, key, a, b).astype(np.float64)
        c = times[a:b]
        bins = np.floor(c * FPS + _T_EPS).astype(np.int64) - s
        out = np.empty((self.window, x.shape[1]))
        inside = np.flatnonzero((bins >= 0) & (bins < self.window))
        filled = np.zeros(self.window, bool)
        if len(inside):
            b_in = bins[inside]
            cut = np.flatnonzero(np.diff(b_in)) + 1
            starts = np.concatenate([[0], cut])
            sums = np.add.reduceat(x[inside], starts, axis=0)
            n = np.diff(np.concatenate([starts, [len(inside)]]))
            out[b_in[starts]] = sums / n[:, None]
            filled[b_in[starts]] = True
        if not filled.all():
            empty = np.flatnonzero(~filled)
            mid = (s + empty + 0.5) / FPS
            j = np.clip(np.searchsorted(c, mid), 1, len(c) - 1) if len(c) > 1 else np.zeros(len(mid), np.int64)
            if len(c) > 1:
                j = np.where(np.abs(c[j - 1] - mid) <= np.abs(c[j] - mid), j - 1, j)
            out[empty] = x[j]
        return out

    def __getitem__(self, i: int) -> dict:
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"window {i} out of range (the dataset has {len(self)})")
        u, k = int(self._win_unit[i]), int(self._win_k[i])
        sel = self._sel
        item = {}
        for key in self.modalities:
            x = self._read(u, k, key)
            if key.startswith("pose/") and len(self._keep) < x.shape[1]:
                x = x[:, self._keep]
            if key in INT_KEYS:
                item[key] = torch.from_numpy(np.asarray(x, np.int64))
                continue
            x = np.asarray(x, np.float32)
            if key in self._norm:
                mean, inv = self._norm[key]
                x = (x - mean) * inv
            item[key] = torch.from_numpy(np.ascontiguousarray(x))
        style = int(sel.style[u])
        s = k * self._pose_step
        item["style"] = torch.tensor(style, dtype=torch.int64)
        item["speaker_id"] = torch.tensor(self.speaker_ids[style], dtype=torch.int64)
        item["meta"] = {"interval_id": str(sel.iid[u]), "speaker": self.speakers[style],
                        "start": float(sel.start[u] + s / FPS),
                        "end": float(sel.start[u] + (s + self.window) / FPS), "idx": k}
        return item

    def denormalize(self, key: str, x):
        """Undo the z-normalisation of `key` (tensor or array, last axis = the item's features)."""
        if key not in self._norm:
            return x
        mean, inv = self._norm[key]
        if isinstance(x, torch.Tensor):
            return x / torch.from_numpy(inv).to(x) + torch.from_numpy(mean).to(x)
        return np.asarray(x) / inv + mean

    def __repr__(self) -> str:
        return (f"PATSDataset({len(self)} windows of {self.window} frames, speakers={self.speakers}, "
                f"split={self.split!r}, audio={self.audio!r}, modalities={list(self.modalities)})")
