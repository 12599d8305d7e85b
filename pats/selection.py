"""Which windows a dataset is made of: the source (a corpus or a release folder), the speakers (real and
virtual), the split and the modalities, resolved into units (interval, requested speaker) with their
lengths, and their rows read with the speaker's transform. `PATSDataset` and `compute_stats` share it;
it needs neither torch nor, until a selection is built, pandas."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import shards
from . import transforms as tf
from .alignment import HOP_400, HOP_512, N_FFT_400, RATE_400, SR_400, frame_times_400, frame_times_512
from .speakers import pats_order, split_name

if TYPE_CHECKING:  # pandas is imported when a selection is built
    import pandas as pd

FPS = 15
DEFAULT_MODALITIES: tuple[str, ...] = ("pose/normalize", "audio/log_mel_400")
#: Keys with one row per 15-fps pose frame.
FRAME_KEYS: tuple[str, ...] = (
    "pose/data",
    "pose/normalize",
    "pose/confidence",
    "audio/silence",
    "text/tokens",
    "text/bert",
    "text/w2v",
)
#: Keys at an audio frame rate.
AUDIO_KEYS: tuple[str, ...] = ("audio/log_mel_400", "audio/log_mel_512")
#: Keys whose items are integer ids (int64 tensors); every other key gives a float tensor.
INT_KEYS: tuple[str, ...] = ("text/tokens",)
_T_EPS = 1e-9
_STANDARD_RATES = (8000, 11025, 16000, 22050, 24000, 32000, 44100, 48000, 88200, 96000)
_USABLE = ("ok", "partial")
#: A data source: a Corpus, a Release, or any object with `.manifest` and `.read` (see `open_source`).
Source = Any


# ----------------------------------------------------------------------------------------- sources


def open_source(
    source: str | os.PathLike | Source,
    speakers: str | Iterable[str] | None = None,
    modalities: str | Iterable[str] | None = None,
) -> Source:
    """A Corpus or Release object as it is; a path: a pats corpus folder (corpus.json) or a PATS release.

    For a release folder, `speakers` (names; "all" or None: every speaker) limits what is read to those
    speakers (and the bases of virtual ones), and its `text/meta` words are checked only when a text key
    is among `modalities` (None: always).
    """
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.exists():
            raise FileNotFoundError(
                f"{path}: no such folder; give a pats corpus folder (`pats ingest` or "
                "`pats import` writes one) or a PATS release folder"
            )
        if not path.is_dir():
            raise NotADirectoryError(
                f"{path}: a file, not a folder; give a pats corpus folder or a PATS release folder"
            )
        if (path / shards.CORPUS_JSON).is_file():
            from .corpus import Corpus

            return Corpus(path)
        from .release import Release  # imported here: only a release folder needs it

        names = None
        if speakers is not None and speakers != "all":
            names = [speakers] if isinstance(speakers, str) else [str(s) for s in speakers]
            names = None if "all" in names else sorted({n for s in names for n in (s, split_name(s)[0])})
        keys = (modalities,) if isinstance(modalities, str) else modalities
        text = keys is None or any(str(k).startswith("text/") for k in keys)
        return Release(path, speakers=names, check_words=text, strict=False)
    if not hasattr(source, "manifest") or not hasattr(source, "read"):
        raise TypeError(f"not a data source (needs .manifest and .read): {type(source).__name__}")
    return source


def _group(key: str) -> str:
    if key not in shards.KEYS:
        raise ValueError(f"unknown key {key!r}; keys are {', '.join(shards.KEYS)}")
    return shards.KEYS[key][0]


def _check_modalities(modalities: str | Iterable[str]) -> tuple[str, ...]:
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


def _splits(split: str | Iterable[str] | None) -> tuple[str, ...] | None:
    if split is None or split == "all":
        return None
    names = (split,) if isinstance(split, str) else tuple(split)
    bad = [s for s in names if s not in shards.SPLITS]
    if bad or not names:
        raise ValueError(f"split: one of {', '.join(shards.SPLITS)}, a list of them, or 'all'/None; not {split!r}")
    return names


def _usable_rows(manifest: pd.DataFrame) -> pd.DataFrame:
    return manifest[manifest["status"].astype(str).isin(_USABLE)]


def resolve_speakers(
    manifest: pd.DataFrame, speakers: str | Iterable[str], known: Iterable[str] | None = None
) -> list[tuple[str, str, str | None]]:
    """(name, speaker whose rows it uses, transform or None) per requested name, in the requested order.

    A name present in the manifest is used as it is (a release's own `x|mirror` rows included); else
    `base|transform` with a base present and a known transform is a virtual speaker; "all" is every
    speaker present without a `|`, in PATS order (the 25 PATS names first, then the others by name).
    `known`: the speakers to name in the error for an unknown one (default: those present).
    """
    present = set(_usable_rows(manifest)["speaker"].astype(str))
    if isinstance(speakers, str):
        speakers = pats_order(s for s in present if "|" not in s) if speakers == "all" else [speakers]
    names = list(speakers)
    if not names:
        raise ValueError("no speaker requested")
    if len(set(names)) != len(names):
        raise ValueError(f"a speaker is requested twice: {names}")
    out: list[tuple[str, str, str | None]] = []
    for name in names:
        name = str(name)
        if name in present:
            out.append((name, name, None))
            continue
        base, transform = split_name(name)
        if transform is not None and base in present:
            out.append((name, base, tf.check(transform)))
            continue
        have = ", ".join(pats_order(s for s in (known or present) if "|" not in s)) or "none"
        raise ValueError(
            f"speaker {name!r} is not in this source (speakers present: {have}; "
            f"each also as name|{'/'.join(tf.TRANSFORMS)})"
        )
    return out


def available_speakers(source: str | os.PathLike | Source) -> list[str]:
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
    import pandas as pd

    sr = np.zeros(len(rows))
    if "audio_sr" in rows:
        sr = pd.to_numeric(rows["audio_sr"], errors="coerce").fillna(0).to_numpy(float)
    if "log_mel_512_length" in rows:
        n = rows["log_mel_512_length"].to_numpy(float)
        dur = rows["duration"].to_numpy(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            est = np.where(dur > 0, float(HOP_512) * np.maximum(n - 1, 0) / dur, 0.0)
        std = np.asarray(_STANDARD_RATES, float)
        near = std[np.abs(std[None, :] - est[:, None]).argmin(axis=1)]
        est = np.where(np.abs(near - est) <= 0.02 * near, near, est)
        sr = np.where(sr > 0, sr, est)
    return sr


def _read_each(
    source: Source, ids: list[str], key: str, starts: np.ndarray, out: np.ndarray, slots: Sequence[int]
) -> None:
    """`read_batch` for a source that has only `read`: window by window."""
    n = out.shape[1]
    for slot, iid, s in zip(slots, ids, np.asarray(starts).tolist()):
        out[slot] = source.read(iid, key, s, s + n)


# ----------------------------------------------------------------------------------- the selection


class Selection:
    """The units of a dataset, (interval, requested speaker) pairs, as arrays, and reading their rows with
    the speaker's transform applied. Shared by PATSDataset and compute_stats."""

    def __init__(
        self,
        source: Source,
        speakers: str | Iterable[str],
        split: str | Iterable[str] | None,
        modalities: str | Iterable[str],
        in_memory: bool = False,
    ):
        import pandas as pd

        self.source = source
        self.keys = _check_modalities(modalities)
        manifest = source.manifest
        self.resolved = resolve_speakers(manifest, speakers, getattr(source, "table_speakers", None))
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
        for style, (_name, src, transform) in enumerate(self.resolved):
            part = rows[rows["speaker"].astype(str) == src]
            parts.append(
                pd.DataFrame(
                    {
                        "src_id": part["interval_id"].astype(str).to_numpy(),
                        "style": style,
                        "transform": transform or "",
                    },
                    index=part.index,
                )
            )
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
        #: The dtype each key is read in (None: as the source gives it); set by PATSDataset.
        self.dtypes: dict[str, np.dtype] = {}
        self._arm: dict = {}
        self._mem: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
        self._extra: dict = {}
        if in_memory:
            self.load()

    def __len__(self) -> int:
        return len(self.src_id)

    def load(self) -> None:
        """Read every needed array of the selected intervals once into memory: per key, the intervals one
        after another in one array (in `dtypes`), so that a batch of windows is one gather."""
        mem = {}
        for key in self.keys:
            first: dict[str, int] = {}
            for u, sid in enumerate(self.src_id):
                first.setdefault(sid, int(self.length[key][u]))
            offsets, total = {}, 0
            for sid, n in first.items():
                offsets[sid], total = total, total + n
            probe = np.asarray(self.source.read(self.src_id[0], key, 0, 1)) if len(self) else np.zeros((0,))
            dtype = self.dtypes.get(key, probe.dtype)
            cat = np.empty((total,) + probe.shape[1:], dtype)
            for sid, off in offsets.items():
                x = np.asarray(self.source.read(sid, key))
                cat[off : off + len(x)] = x
            mem[key] = (cat, np.array([offsets[sid] for sid in self.src_id], np.int64))
        self._mem = mem
        self._extra = {}
        for u in range(len(self)):  # the activity pose of the arm variants, where it is not requested
            if self.transform[u] in ("leftarm", "rightarm", "botharm") and tf.ACTIVITY_KEY not in mem:
                self._extra.setdefault(self.src_id[u], np.asarray(self.source.read(self.src_id[u], tf.ACTIVITY_KEY)))

    def raw(self, u: int, key: str, a: int, b: int) -> np.ndarray:
        """Rows [a, b) of `key` of unit u as stored (no transform), 0 <= a <= b."""
        if self._mem is not None and key in self._mem:
            cat, off = self._mem[key]
            return cat[off[u] + a : off[u] + min(b, int(self.length[key][u]))]
        x = np.asarray(self.source.read(self.src_id[u], key, a, b))
        return x.astype(self.dtypes[key], copy=False) if key in self.dtypes else x

    def padded(self, u: int, key: str, a: int, b: int) -> np.ndarray:
        """Rows [a, b) of `key` of unit u, no transform; rows outside [0, L) repeat the edge."""
        n = int(self.length[key][u])
        lo = min(max(a, 0), n - 1)
        hi = min(max(b, lo + 1), n)
        x = self.raw(u, key, lo, hi)
        if a != lo or b != hi:
            x = x[np.clip(np.arange(a, b), lo, hi - 1) - lo]
        return x

    def rows(self, u: int, key: str, a: int, b: int) -> np.ndarray:
        """Rows [a, b) of `key` of unit u with the speaker's transform; rows outside [0, L) repeat the edge."""
        return self.transformed(u, key, self.padded(u, key, a, b))

    def gather(self, key: str, units: np.ndarray, starts: np.ndarray, out: np.ndarray) -> None:
        """Rows [starts[j], starts[j] + n) of `key` of units[j] into out[j] (n = out.shape[1]), no transform;
        rows outside an interval repeat its edge."""
        n = out.shape[1]
        length = self.length[key][units]
        if self._mem is not None and key in self._mem:
            cat, off = self._mem[key]
            rows = np.clip(starts[:, None] + np.arange(n), 0, length[:, None] - 1) + off[units][:, None]
            np.take(cat, rows, axis=0, out=out, mode="clip")  # clip: take() buffers `out` otherwise
            return
        inside = (starts >= 0) & (starts + n <= length)
        # A window running past its interval's end (its last audio window, often) is read as the interval's
        # last n rows, with the others, and moved into place below; only intervals shorter than n are not.
        tail = ~inside & (starts >= 0) & (length >= n)
        readable = inside | tail
        every = bool(readable.all())
        slots = None if every else np.flatnonzero(readable).tolist()
        if every or slots:
            ids = self.src_id[units if every else units[slots]].tolist()
            first = np.where(tail, length - n, starts)
            first = first if every else first[slots]
            read_batch = getattr(self.source, "read_batch", None)
            if read_batch is not None:
                read_batch(ids, key, first, out, slots)
            else:
                _read_each(self.source, ids, key, first, out, range(len(ids)) if slots is None else slots)
        for j in np.flatnonzero(tail).tolist():
            x, m = out[j], int(length[j] - starts[j])  # rows [a, L) are the last m of those read
            last = x[n - 1].copy()
            if m:
                x[:m] = x[n - m :].copy()
            x[m:] = last
        if not every:
            for j in np.flatnonzero(~readable).tolist():
                out[j] = self.padded(int(units[j]), key, int(starts[j]), int(starts[j]) + n)

    def transformed(self, u: int, key: str, x: np.ndarray) -> np.ndarray:
        transform = self.transform[u]
        if not transform or key not in tf.POSITION_KEYS:
            return x
        positions = tf.POSITION_KEYS[key]
        if transform == "mirror":
            return tf.mirror(x, positions)
        plan, rest = self._arm_info(u, key)
        return tf.arm_variant(x, transform, plan, rest, positions)

    def _arm_info(self, u: int, key: str) -> tuple[tuple[str, str], tuple[np.ndarray, np.ndarray] | None]:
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
        if self._mem is not None and key in self._mem:
            return self.raw(u, key, 0, int(self.length[key][u]))
        if sid in self._extra:
            return self._extra[sid]
        x = np.asarray(self.source.read(sid, key))
        return x.astype(self.dtypes[key], copy=False) if key in self.dtypes else x

    def audio_times(self, u: int, key: str, n: int) -> np.ndarray:
        """Centre times (s from the interval start) of the first n frames of an audio key of unit u."""
        if key == "audio/log_mel_400":
            return frame_times_400(n)
        return frame_times_512(n, self.sr[u])

    def audio_rate(self, u: int, key: str) -> float:
        return RATE_400 if key == "audio/log_mel_400" else float(self.sr[u]) / HOP_512

    def first_at(self, u: int, key: str, t: float) -> int:
        """Index of the first audio frame whose centre is at or after t (s from the interval start).

        The closed form of searching `audio_times` (centres (160 i + 256) / 16000 and 512 i / sr), which
        would cost a pass over the interval's frames for every window.
        """
        if key == "audio/log_mel_400":
            i = math.ceil(((t - _T_EPS) * SR_400 - N_FFT_400 / 2) / HOP_400 - 1e-9)
        else:
            i = math.ceil((t - _T_EPS) * float(self.sr[u]) / HOP_512 - 1e-9)
        return min(max(i, 0), int(self.length[key][u]))

    def first_at_many(self, units: np.ndarray, key: str, t: np.ndarray) -> np.ndarray:
        """`first_at` of many (unit, time) pairs at once."""
        if key == "audio/log_mel_400":
            i = np.ceil(((t - _T_EPS) * SR_400 - N_FFT_400 / 2) / HOP_400 - 1e-9)
        else:
            i = np.ceil((t - _T_EPS) * self.sr[units] / HOP_512 - 1e-9)
        return np.minimum(np.maximum(i, 0), self.length[key][units]).astype(np.int64)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_arm"] = {}
        return state
