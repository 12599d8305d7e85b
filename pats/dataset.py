"""The PyTorch Dataset of a pats corpus (or of the released PATS folder): fixed-length windows of every
requested modality, aligned in time, with the speaker's style id.

```python
from pats.dataset import PATSDataset, available_speakers
from pats.samplers import BalancedBatchSampler
from pats.stats import compute_stats

stats = compute_stats("corpus", ["corden", "lec_cosmic"], ("pose/normalize", "audio/log_mel_400"))
train = PATSDataset("corpus", ["corden", "lec_cosmic"], split="train", drop_joints="mixstage", stats=stats)
item = train[0]   # {"pose/normalize": (64, 96), "audio/log_mel_400": (427, 64), "style", "speaker_id", "meta"}
loader = train.loader(batch_sampler=BalancedBatchSampler(train, 32), num_workers=2)
```

Batches. `__getitems__` (which torch's DataLoader calls with a whole batch of indices) reads a batch at
once: per key, one read a window from the source (`read_batch`) or one gather from memory, into the batch
tensors, which a DataLoader worker allocates in shared memory. `collate` (`loader()` passes it) takes that
batch as it is; torch's default collate gets the same batch, item by item, with one more copy.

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
* `"strided"`: the original loader's rule (`MiniData`, chahuja/pats data/dataUtils.py), for comparisons with the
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
| `pose/*` | (64, 104 - 2 x dropped joints) | same | stored |
| `audio/log_mel_400` | (427, 64) | (64, 64) | stored |
| `audio/log_mel_512` | (round(64/15 x sr/512), 128) | (64, 128) | stored |
| `audio/silence` | (64,) | (64,) | float32 |
| `text/tokens` | (64,) | (64,) | int64 (ids) |
| `text/bert`, `text/w2v` | (64, 768), (64, 300) | same | stored |
| `style` | () index of the speaker in `speakers` | | int64 |
| `speaker_id` | () global PATS id (`pats.speakers`), -1 if not a PATS name | | int64 |
| `meta` | dict, below | | |

`meta`: `interval_id` (`id|transform` for a virtual speaker), `speaker`, `start` and `end` (the pose
window's span in video time, s), `idx` (the window's index k in its interval).

"stored": the source's dtype of the key (float32 in an ingested corpus, float64 in the PATS release and in
a lossless import of it), unless `dtype=` asks for another float dtype (then every float key, silence too).
The original's `style` is the id repeated per frame, float64; ours is one int64 per item.
"""

from __future__ import annotations

import ctypes
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast, overload

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, get_worker_info
from torch.utils.data._utils.collate import default_collate

from . import shards
from . import skeleton as sk
from . import transforms as tf
from .alignment import HOP_400, HOP_512, RATE_400
from .samplers import BalancedBatchSampler, DistributedWindowSampler  # noqa: F401  (also importable from here)
from .selection import (  # noqa: F401  (open_source, resolve_speakers, available_speakers: importable from here too)
    _T_EPS,
    AUDIO_KEYS,
    DEFAULT_MODALITIES,
    FPS,
    FRAME_KEYS,
    INT_KEYS,
    Selection,
    Source,
    _check_modalities,
    _group,
    _splits,
    available_speakers,
    open_source,
    resolve_speakers,
)
from .speakers import speaker_id

if TYPE_CHECKING:  # pandas is imported when a dataset is built: `from pats import PATSDataset` stays light
    import pandas as pd
    from numpy.typing import ArrayLike, DTypeLike

MODES: tuple[str, ...] = ("time", "resample", "strided")
#: The original loader's nominal rates (`fs_map`), used by the "strided" mode only.
FS_MAP: dict[str, int] = {
    "audio/log_mel_400": int(16.52 * 1000 / HOP_400),
    "audio/log_mel_512": int(45.6 * 1000 / HOP_512),
}
#: Added to the variance in the z-normalisation (x - mean) / sqrt(var + EPS).
EPS = 1e-8
_TORCH_DTYPES = {
    np.dtype(np.float16): torch.float16,
    np.dtype(np.float32): torch.float32,
    np.dtype(np.float64): torch.float64,
    np.dtype(np.int64): torch.int64,
    np.dtype(np.uint8): torch.uint8,
}


def _float_dtype(dtype: DTypeLike | torch.dtype | None) -> np.dtype | None:
    """None, or the numpy float dtype named by a numpy/torch dtype or a string ("float32")."""
    if dtype is None:
        return None
    name = str(dtype).removeprefix("torch.") if isinstance(dtype, torch.dtype) else dtype
    try:
        out = np.dtype(name)
    except TypeError:
        out = None
    if out is None or out not in _TORCH_DTYPES or out.kind != "f":
        raise ValueError(
            f"dtype must be None (the stored dtype) or a float dtype (float32, float64, float16, "
            f"as numpy, torch or a string), not {dtype!r}"
        )
    return out


# ------------------------------------------------------------------------------------------- dataset


def _drop_columns(drop_joints: str | Iterable[int] | None) -> tuple[tuple[int, ...], np.ndarray]:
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


#: The small per-window arrays of a batch besides the modalities, and their dtypes.
_SMALL = (
    ("style", np.int64),
    ("speaker_id", np.int64),
    ("meta/start", np.float64),
    ("meta/end", np.float64),
    ("meta/idx", np.int64),
)
#: Batches a DataLoader worker keeps in its shared-memory ring: its prefetch (2 by default), the batches the
#: main process holds (the current and the one before), and a margin; more in flight fall back to fresh memory.
RING_SLOTS = 6
_ALIGN = 64


def _new_tensor(shape: tuple[int, ...], dtype: np.dtype, shared: bool = False) -> tuple[torch.Tensor, np.ndarray]:
    """An uninitialised tensor and its numpy view; `shared`: in shared memory (as torch's collate allocates
    in a DataLoader worker)."""
    tdtype = _TORCH_DTYPES[np.dtype(dtype)]
    if shared:
        proto = torch.empty(0, dtype=tdtype)
        storage = proto._typed_storage()._new_shared(math.prod(shape))
        t = proto.new(storage).resize_(shape)
    else:
        t = torch.empty(shape, dtype=tdtype)
    return t, t.numpy()


class _Ring:
    """The shared-memory slots a DataLoader worker writes its batches into. Fresh shared memory for every
    batch (what torch's collate allocates), and a file descriptor passed for it, cost more than reading the
    batch does; so the main process is handed a slot's memory once, its batches' tensors are views of it
    (`_receive`), and the slot is reused when the last of them is gone."""

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.token = f"{self.pid}-{id(self)}-{time.monotonic_ns()}"
        self.flags = torch.zeros(RING_SLOTS, dtype=torch.int8).share_memory_()  # 1: a batch in flight
        self.buffers: list[torch.Tensor | None] = [None] * RING_SLOTS
        self.sent = [False] * RING_SLOTS

    def take(self, nbytes: int) -> tuple[int, torch.Tensor] | None:
        """A free slot of at least `nbytes`, marked in flight; None when every slot is in flight."""
        free = np.flatnonzero(self.flags.numpy() == 0)
        if not len(free):
            return None
        slot = int(free[0])
        buf = self.buffers[slot]
        if buf is None or buf.numel() < nbytes:
            buf = self.buffers[slot] = _new_tensor((nbytes + nbytes // 8,), np.dtype(np.uint8), shared=True)[0]
            self.sent[slot] = False
        self.flags[slot] = 1
        return slot, buf


class _SlotBatch(dict):
    """A batch whose arrays lie in a slot of a worker's ring: pickled (to the main process) as the slot and
    its layout (with the slot's memory the first time), and made into tensors there by `_receive`."""

    ring: _Ring
    slot: int
    buffer: torch.Tensor
    layout: list[tuple[str, int, tuple[int, ...], str]]

    def __reduce__(self) -> tuple[Callable[..., dict], tuple]:
        names = {name for name, *_ in self.layout}
        rest = {k: v for k, v in self.items() if k not in names and k != "meta"}
        rest["meta"] = {k: v for k, v in self["meta"].items() if f"meta/{k}" not in names}
        ring, slot = self.ring, self.slot
        memory = None if ring.sent[slot] else (self.buffer, ring.flags)
        ring.sent[slot] = True
        return _receive, (ring.token, ring.pid, slot, memory, self.layout, rest)

    def detach(self) -> dict:
        """The batch in memory of its own, its slot freed."""
        return _unpack(self.buffer, self.ring.flags, self.slot, self.layout, {"meta": dict(self["meta"])})


#: In the main process, the rings of the DataLoader workers it has received batches from:
#: token -> (worker pid, flags, {slot: the slot's memory as numpy}).
_RINGS: dict[str, tuple[int, np.ndarray | None, dict[int, np.ndarray]]] = {}
#: The ctypes array type (made at run time, see `_lease`) of each slot size.
_LEASES: dict[int, Any] = {}


def _alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill(pid, 0) would end the process there
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _return_slot(lease: Any) -> None:
    lease.flags[lease.slot] = 0


def _lease(memory: np.ndarray, flags: np.ndarray, slot: int) -> ctypes.Array[ctypes.c_ubyte]:
    """A ctypes view of a slot's memory that frees the slot when it is garbage: the batch tensors are numpy
    views of it, so it dies with the last tensor (or view of one) that uses the slot."""
    kind: Any = _LEASES.get(len(memory))
    if kind is None:
        kind = _LEASES[len(memory)] = type("_Lease", (ctypes.c_ubyte * len(memory),), {"__del__": _return_slot})
    lease = kind.from_buffer(memory)
    lease.flags, lease.slot = flags, slot
    return lease


def _receive(
    token: str, pid: int, slot: int, memory: tuple[torch.Tensor, torch.Tensor] | None, layout: list, rest: dict
) -> dict:
    """A batch from a DataLoader worker's ring, unpickled in the main process (see `_SlotBatch`): its
    tensors are views of the slot's shared memory, and the slot is the worker's again when they are gone."""
    if token not in _RINGS:
        for old in [t for t, (p, _, _) in _RINGS.items() if not _alive(p)]:  # workers that have exited
            del _RINGS[old]
        _RINGS[token] = (pid, None, {})
    if memory is not None:
        buffer, flag_tensor = memory
        _RINGS[token][2][slot] = buffer.numpy()
        _RINGS[token] = (pid, flag_tensor.numpy(), _RINGS[token][2])
    _, flags, buffers = _RINGS[token]
    if flags is None or slot not in buffers:
        raise RuntimeError(
            "a batch of a DataLoader worker refers to shared memory this process never received "
            "(batches of PATSDataset workers are unpacked in the process that started the workers)"
        )
    # numpy's stubs before Python 3.12 name the buffer types, ctypes arrays not among them
    root = np.frombuffer(_lease(buffers[slot], flags, slot), np.uint8)  # type: ignore[call-overload]
    out = dict(rest)
    meta = dict(rest.get("meta", {}))
    for name, offset, shape, dtype in layout:
        dtype = np.dtype(dtype)
        t = torch.from_numpy(root[offset : offset + math.prod(shape) * dtype.itemsize].view(dtype).reshape(shape))
        if name.startswith("meta/"):
            meta[name[5:]] = t
        else:
            out[name] = t
    out["meta"] = {k: meta[k] for k in ("interval_id", "speaker", "start", "end", "idx") if k in meta}
    return out


def _unpack(buffer: torch.Tensor, flags: torch.Tensor, slot: int, layout: list, rest: dict) -> dict:
    """A ring slot's batch copied into memory of its own, the slot freed."""
    out = dict(rest)
    meta = dict(rest.get("meta", {}))
    for name, offset, shape, dtype in layout:
        tdtype = _TORCH_DTYPES[np.dtype(dtype)]
        nbytes = math.prod(shape) * np.dtype(dtype).itemsize
        t = torch.empty(shape, dtype=tdtype)
        t.copy_(buffer[offset : offset + nbytes].view(tdtype).view(shape))
        if name.startswith("meta/"):
            meta[name[5:]] = t
        else:
            out[name] = t
    out["meta"] = {k: meta[k] for k in ("interval_id", "speaker", "start", "end", "idx") if k in meta}
    flags[slot] = 0
    return out


def _allocate(
    dataset: PATSDataset, layout: list[tuple[str, tuple[int, ...], np.dtype]]
) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays of a batch (numpy views of its tensors) and the batch dict holding the tensors: private
    memory, or in a DataLoader worker one slot of its ring (fresh shared tensors when every slot is in flight)."""
    offsets, total = [], 0
    for _, shape, dtype in layout:
        offsets.append(total)
        total += -(-math.prod(shape) * np.dtype(dtype).itemsize // _ALIGN) * _ALIGN
    taken = None
    if get_worker_info() is not None:
        ring = dataset.__dict__.get("_ring")
        if ring is None or ring.pid != os.getpid():
            ring = dataset.__dict__["_ring"] = _Ring()
        taken = ring.take(max(total, _ALIGN))
    batch: dict = _SlotBatch() if taken else {}
    batch["meta"] = {}
    arrays = {}
    for (name, shape, dtype), offset in zip(layout, offsets):
        if taken:
            nbytes = math.prod(shape) * np.dtype(dtype).itemsize
            t = taken[1][offset : offset + nbytes].view(_TORCH_DTYPES[np.dtype(dtype)]).view(shape)
            a = t.numpy()
        else:
            t, a = _new_tensor(shape, dtype, shared=get_worker_info() is not None)
        arrays[name] = a
        if name.startswith("meta/"):
            batch["meta"][name[5:]] = t
        else:
            batch[name] = t
    if taken:
        slot_batch = cast(_SlotBatch, batch)  # made one above, as `taken` is a slot of the worker's ring
        slot_batch.ring, slot_batch.slot, slot_batch.buffer = cast(_Ring, ring), taken[0], taken[1]
        slot_batch.layout = [
            (name, offset, shape, np.dtype(dtype).str) for (name, shape, dtype), offset in zip(layout, offsets)
        ]
    return arrays, batch


class _Items(Sequence):
    """The items of one batch read by `PATSDataset.__getitems__`, each made from the batch tensors when asked
    for (torch's default collate asks for all of them and stacks them again); `collate` takes `batch` itself."""

    def __init__(self, batch: dict, keys: tuple[str, ...]):
        self.batch, self._keys = batch, keys
        self._n = len(batch["style"])
        self._made: list[dict | None] = [None] * self._n

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, j: int) -> dict: ...
    @overload
    def __getitem__(self, j: slice) -> list[dict]: ...
    def __getitem__(self, j: int | slice) -> dict | list[dict]:
        if isinstance(j, slice):
            return [self[i] for i in range(*j.indices(self._n))]
        j = range(self._n)[j]
        if isinstance(self.batch, _SlotBatch):  # items outlive the slot (a collate stacks them elsewhere)
            self.batch = self.batch.detach()
        item = self._made[j]
        if item is None:
            b, meta = self.batch, self.batch["meta"]
            item = {key: b[key][j] for key in self._keys}
            item["style"], item["speaker_id"] = b["style"][j], b["speaker_id"][j]
            item["meta"] = {
                "interval_id": meta["interval_id"][j],
                "speaker": meta["speaker"][j],
                "start": float(meta["start"][j]),
                "end": float(meta["end"][j]),
                "idx": int(meta["idx"][j]),
            }
            self._made[j] = item
        return item


def collate(items: Sequence) -> dict:
    """DataLoader `collate_fn` for PATSDataset: a batch that `__getitems__` read is passed on as it is (no
    copy); any other list of items goes through torch's default collate."""
    if isinstance(items, _Items):
        return items.batch
    return default_collate(items)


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
    in_memory   read every needed array of the selected intervals into memory once (else lazily, per batch)
    stats       None (no normalisation), a dict key -> (mean, var) as made by compute_stats (arrays of
                shape (1, 1, F) over the full F features), or "train": compute_stats over the train split of
                the same speakers and modalities; keys with statistics are z-normalised,
                (x - mean) / sqrt(var + EPS), after the speaker's transform and the joint drop
    time        "strided" mode only: the original loader's `time` in seconds (default (window + 0.5)/15)
    dtype       None: float keys keep the source's dtype (float64 of the PATS release stays float64;
                `audio/silence` float32); a float dtype ("float32", np.float32, torch.float32): every float
                key in it. `text/tokens` are int64 either way.
    """

    def __init__(
        self,
        source: str | os.PathLike | Source,
        speakers: str | Iterable[str] = "all",
        split: str | Iterable[str] | None = "train",
        modalities: str | Iterable[str] = DEFAULT_MODALITIES,
        window: int = 64,
        hop: int | None = None,
        drop_joints: str | Iterable[int] | None = (),
        audio: str = "time",
        in_memory: bool = False,
        stats: Mapping[str, tuple[ArrayLike, ArrayLike]] | str | None = None,
        time: float | None = None,
        dtype: DTypeLike | torch.dtype | None = None,
    ):
        if audio not in MODES:
            raise ValueError(f"audio must be one of {', '.join(MODES)}, not {audio!r}")
        window = int(window)
        if window < 1:
            raise ValueError(f"window must be at least 1 frame, not {window}")
        if hop is not None and int(hop) < 1:
            raise ValueError(f"hop must be at least 1 frame (or None for non-overlapping windows), not {hop}")
        self._dtype = _float_dtype(dtype)
        self.source = open_source(source, speakers, _check_modalities(modalities))
        self.audio = audio
        self.hop = None if hop is None else int(hop)
        self.time = (window + 0.5) / FPS if time is None else float(time)
        self.window = int(self.time * FPS) if audio == "strided" else window
        self.split = split
        self.dropped_joints, self._keep = _drop_columns(drop_joints)
        self._sel = Selection(self.source, speakers, split, modalities)
        self.modalities = self._sel.keys
        self.speakers = list(self._sel.speakers)
        self.speaker_ids = [speaker_id(s) for s in self.speakers]
        self._speaker_ids = np.asarray(self.speaker_ids, np.int64)
        #: The numpy dtype of each modality's tensors.
        self.dtypes: dict[str, np.dtype] = {key: self._item_dtype(key) for key in self.modalities}
        self._sel.dtypes = dict(self.dtypes)
        if in_memory:
            self._sel.load()
        self._build_windows()
        if isinstance(stats, str):
            if stats != "train":
                raise ValueError(f"stats must be None, a dict or 'train', not {stats!r}")
            from .stats import compute_stats  # the statistics module builds on this one

            stats = compute_stats(
                self.source,
                self.speakers,
                self.modalities,
                split="train",
                window=window if audio != "strided" else self.window,
            )
        self.stats = stats
        self._norm = {}
        for key, (mean, var) in (stats or {}).items():
            if key not in self.modalities or key in INT_KEYS:
                continue
            mean, var = np.asarray(mean, np.float64).reshape(-1), np.asarray(var, np.float64).reshape(-1)
            cols = self._keep if key.startswith("pose/") else np.arange(len(mean))
            dt = self.dtypes[key]
            self._norm[key] = (mean[cols].astype(dt), (1.0 / np.sqrt(var[cols] + EPS)).astype(dt))

    def _item_dtype(self, key: str) -> np.dtype:
        if key in INT_KEYS:
            return np.dtype(np.int64)
        if self._dtype is not None:
            return self._dtype
        if key == "audio/silence":
            return np.dtype(np.float32)
        stored = None
        try:
            stored = np.dtype(self.source.dtype(key))
        except (AttributeError, NotImplementedError, TypeError):
            sel = self._sel
            have = np.flatnonzero(sel.length[key] > 0)
            if len(have):  # a source without dtype(): the dtype of what it reads
                stored = np.asarray(self.source.read(sel.src_id[have[0]], key, 0, 1)).dtype
        return stored if stored is not None and stored in _TORCH_DTYPES and stored.kind == "f" else np.dtype(np.float32)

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
                rate = RATE_400 if key == "audio/log_mel_400" else sel.sr / HOP_512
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
        import pandas as pd

        u, k = self._win_unit, self._win_k.astype(np.int64)
        sel = self._sel
        s = k * self._pose_step
        return pd.DataFrame(
            {
                "interval_id": sel.iid[u],
                "speaker": np.asarray(self.speakers, object)[sel.style[u]],
                "style": sel.style[u],
                "idx": k,
                "start_frame": s,
                "start": sel.start[u] + s / FPS,
                "end": sel.start[u] + (s + self.window) / FPS,
            }
        )

    @property
    def shapes(self) -> dict[str, tuple]:
        """Shape of each modality's tensor in an item; None for a length that differs between intervals
        (log_mel_512 in "time" mode over several sample rates)."""
        out = {}
        for key in self.modalities:
            feat = shards.KEYS[key][1]
            if key.startswith("pose/"):
                feat = (len(self._keep),)
            rows: int | None = self.window
            if self.audio == "time" and key in AUDIO_KEYS:
                used = np.unique(self._win_unit) if len(self) else slice(None)
                n = np.unique(self._n_time[key][used])
                rows = int(n[0]) if len(n) == 1 else None
            out[key] = (rows,) + tuple(feat)
        return out

    # ---------------------------------------------------------------------------------- items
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

    def _key_rows(self, key: str, u: np.ndarray, k: np.ndarray) -> tuple[int, int, int, np.ndarray | None]:
        """(rows of the item, native rows read, stride, first native row of each window or None: "resample")."""
        sel = self._sel
        if self.audio == "strided":
            n, stride, step = self._strided(key)
            return -(-n // stride), n, stride, k.astype(np.int64) * step
        s = k.astype(np.int64) * self._pose_step
        if key in FRAME_KEYS:
            return self.window, self.window, 1, s
        if self.audio == "time":
            sizes = self._n_time[key][u]
            if len(sizes) and (sizes != sizes[0]).any():
                raise ValueError(
                    f"the windows of this batch hold different numbers of {key} rows (audio at several "
                    f"sample rates: {sorted(set(sel.sr[u].tolist()))} Hz); use audio='resample'"
                )
            n = int(sizes[0]) if len(sizes) else 0
            return n, n, 1, sel.first_at_many(u, key, s / FPS)
        return self.window, self.window, 1, None

    def _fill(self, key: str, u: np.ndarray, k: np.ndarray, plan: tuple, out: np.ndarray) -> None:
        """One modality of windows (u, k) into out (B, rows, features): read, transformed, columns dropped,
        normalised."""
        sel = self._sel
        B = len(u)
        dtype = self.dtypes[key]
        feat = tuple(shards.KEYS[key][1])
        drop = key.startswith("pose/") and len(self._keep) < feat[0]
        rows, n, stride, first = plan
        moved = key in tf.POSITION_KEYS and bool(sel.transform[u].any())
        if first is None:  # "resample": window by window
            s = k.astype(np.int64) * self._pose_step
            x = np.empty((B, rows) + feat, dtype) if drop or moved else out
            for j in range(B):
                uj, sj = int(u[j]), int(s[j])
                x[j] = self._resampled(uj, key, sj, sj / FPS, (sj + self.window) / FPS)
        else:
            x = out if stride == 1 and not drop and not moved else np.empty((B, n) + feat, dtype)
            sel.gather(key, u, first, x)
            if stride > 1:
                x = x[:, ::stride]
        if moved:
            t = sel.transform[u]
            mirrored = np.flatnonzero(t == "mirror")
            if len(mirrored):
                x[mirrored] = tf.mirror(x[mirrored], tf.POSITION_KEYS[key])
            for j in np.flatnonzero((t != "") & (t != "mirror")).tolist():
                x[j] = sel.transformed(int(u[j]), key, x[j])
        if drop:
            np.take(x, self._keep, axis=-1, out=out, mode="clip")
        elif x is not out:
            out[...] = x
        if key in self._norm:
            mean, inv = self._norm[key]
            out -= mean
            out *= inv

    def _fetch(self, indices: ArrayLike) -> dict:
        """The batch of windows `indices`: each modality (B, rows, features), style, speaker_id, meta. In a
        DataLoader worker its tensors lie in one slot of the worker's shared-memory ring (`_Ring`)."""
        i = np.asarray(indices, dtype=np.int64).reshape(-1)
        n = len(self)
        bad = (i < -n) | (i >= n)
        if bad.any():
            raise IndexError(f"window {int(i[bad][0])} out of range (the dataset has {n})")
        i = np.where(i < 0, i + n, i)
        u, k = self._win_unit[i].astype(np.int64), self._win_k[i]
        B = len(i)
        sel = self._sel
        plans = {key: self._key_rows(key, u, k) for key in self.modalities}
        layout = []
        for key in self.modalities:
            feat = (len(self._keep),) if key.startswith("pose/") else tuple(shards.KEYS[key][1])
            layout.append((key, (B, plans[key][0]) + feat, self.dtypes[key]))
        layout += [(name, (B,), np.dtype(dt)) for name, dt in _SMALL]
        arrays, batch = _allocate(self, layout)
        for key in self.modalities:
            self._fill(key, u, k, plans[key], arrays[key])
        style = sel.style[u]
        s = k.astype(np.int64) * self._pose_step
        arrays["style"][:] = style
        arrays["speaker_id"][:] = self._speaker_ids[style]
        arrays["meta/start"][:] = sel.start[u] + s / FPS
        arrays["meta/end"][:] = sel.start[u] + (s + self.window) / FPS
        arrays["meta/idx"][:] = k
        meta = batch["meta"]
        meta["interval_id"] = sel.iid[u].tolist()
        meta["speaker"] = [self.speakers[j] for j in style.tolist()]
        batch["meta"] = {k: meta[k] for k in ("interval_id", "speaker", "start", "end", "idx")}
        return batch

    def __getitems__(self, indices: Sequence[int]) -> _Items:
        """A batch of windows, read at once (torch's DataLoader calls this with each batch of indices)."""
        return _Items(self._fetch(indices), self.modalities)

    def _item_rows(self, u: int, k: int, key: str) -> np.ndarray:
        """The rows of one modality of window k of unit u, in the items' dtype, with the speaker's transform
        (what `_fill` makes of a whole batch)."""
        sel = self._sel
        dtype = self.dtypes[key]
        if self.audio == "strided":
            w, stride, step = self._strided(key)
            x = np.asarray(sel.padded(u, key, k * step, k * step + w), dtype)[::stride]
        else:
            s = k * self._pose_step
            if key in FRAME_KEYS:
                x = sel.padded(u, key, s, s + self.window)
            elif self.audio == "time":
                a = sel.first_at(u, key, s / FPS)
                x = sel.padded(u, key, a, a + int(self._n_time[key][u]))
            else:
                x = self._resampled(u, key, s, s / FPS, (s + self.window) / FPS)
            x = np.asarray(x, dtype)
        return sel.transformed(u, key, x)

    def __getitem__(self, i: int) -> dict:
        """One window (`batch` reads many at once)."""
        i = int(i)
        if not -len(self) <= i < len(self):
            raise IndexError(f"window {i} out of range (the dataset has {len(self)})")
        if i < 0:
            i += len(self)
        u, k = int(self._win_unit[i]), int(self._win_k[i])
        sel = self._sel
        item: dict[str, Any] = {}
        for key in self.modalities:
            x = self._item_rows(u, k, key)
            if key.startswith("pose/") and len(self._keep) < x.shape[1]:
                x = x[:, self._keep]
            if key in self._norm:
                mean, inv = self._norm[key]
                x = (x - mean) * inv
            item[key] = torch.from_numpy(np.ascontiguousarray(x))
        style = int(sel.style[u])
        s = k * self._pose_step
        item["style"] = torch.tensor(style, dtype=torch.int64)
        item["speaker_id"] = torch.tensor(self.speaker_ids[style], dtype=torch.int64)
        item["meta"] = {
            "interval_id": str(sel.iid[u]),
            "speaker": self.speakers[style],
            "start": float(sel.start[u] + s / FPS),
            "end": float(sel.start[u] + (s + self.window) / FPS),
            "idx": k,
        }
        return item

    def batch(self, indices: ArrayLike) -> dict:
        """The windows `indices` as one batch (what a DataLoader with `collate` yields), without a DataLoader."""
        return self._fetch(indices)

    #: The collate function for batches read by `__getitems__` (see `loader`).
    collate = staticmethod(collate)

    def loader(
        self, batch_size: int | None = 32, shuffle: bool = False, num_workers: int = 0, **kwargs: Any
    ) -> DataLoader:
        """A DataLoader over this dataset that reads whole batches and passes them on without copies:
        `collate`, and with workers persistent ones (not restarted every epoch). Other keyword arguments
        (sampler, batch_sampler, pin_memory, seed generator ...) go to the DataLoader."""
        if "batch_sampler" in kwargs:
            batch_size = 1  # the DataLoader's default; the batch sampler makes the batches
        kwargs.setdefault("persistent_workers", num_workers > 0)
        return DataLoader(
            self, batch_size=batch_size, shuffle=shuffle, num_workers=num_workers, collate_fn=collate, **kwargs
        )

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_ring", None)  # a DataLoader worker's own
        return state

    @overload
    def denormalize(self, key: str, x: torch.Tensor) -> torch.Tensor: ...
    @overload
    def denormalize(self, key: str, x: np.ndarray) -> np.ndarray: ...
    def denormalize(self, key: str, x: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
        """Undo the z-normalisation of `key` (tensor or array, last axis = the item's features)."""
        if key not in self._norm:
            return x
        mean, inv = self._norm[key]
        if isinstance(x, torch.Tensor):
            return x / torch.from_numpy(inv).to(x) + torch.from_numpy(mean).to(x)
        return np.asarray(x) / inv + mean

    def __repr__(self) -> str:
        return (
            f"PATSDataset({len(self)} windows of {self.window} frames, speakers={self.speakers}, "
            f"split={self.split!r}, audio={self.audio!r}, modalities={list(self.modalities)})"
        )
