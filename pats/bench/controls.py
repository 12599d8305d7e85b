"""The controls that use the model: shuffled audio and the permutation test of audio use."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .. import metrics as pm
from .core import AUDIO, POSE, _to104

if TYPE_CHECKING:
    from .core import Progress, _Data

# ------------------------------------------------------------------------------------- shuffled audio


def _cycle(keys: list, rng: np.random.Generator) -> dict:
    """A random cyclic permutation of ``keys`` (Sattolo's algorithm): a derangement, key -> image."""
    a = list(keys)
    for i in range(len(a) - 1, 0, -1):
        j = int(rng.integers(0, i))
        a[i], a[j] = a[j], a[i]
    return dict(zip(keys, a))


def derangement(keys: Iterable[Hashable], groups: Mapping[Any, Hashable], rng: np.random.Generator) -> dict | None:
    """A seeded derangement of ``keys`` (no key maps to itself), within each group of two or more keys (a
    random cycle); the keys alone in their group form one cycle among themselves, or, a single one, are put
    into another group's cycle. None when there are fewer than two keys."""
    keys = list(keys)
    if len(keys) < 2:
        return None
    by: dict = {}
    for k in keys:
        by.setdefault(groups[k], []).append(k)
    perm, single = {}, []
    for members in by.values():
        if len(members) >= 2:
            perm.update(_cycle(members, rng))
        else:
            single += members
    if len(single) >= 2:
        perm.update(_cycle(single, rng))
    elif single:
        x = single[0]
        i = list(perm)[int(rng.integers(0, len(perm)))]
        perm[x], perm[i] = perm[i], x
    return perm


def shuffled_audio_donors(data: _Data, seed: int, draw: int = 0) -> tuple[np.ndarray | None, dict | None]:
    """For the shuffled-audio control: per test window the index of the test window whose audio it gets, and
    the interval map ``{interval: donor interval}``; ``(None, None)`` with fewer than two test intervals.

    The donors are a derangement (:func:`derangement`, ``numpy.random.default_rng([seed, 7])``, or
    ``[seed, 7, draw]`` for the further draws of the permutation test, :func:`audio_null`) of the test
    intervals (source intervals: a virtual speaker's ``id|transform`` counts as ``id``, its audio being the
    same), within a speaker wherever the speaker has two or more test intervals. Window k of an interval gets
    window ``k mod n`` of its donor's n windows."""
    table = data.splits["test"].window_table()
    iid = table["interval_id"].astype(str).to_numpy()
    src = np.array([i.split("|")[0] for i in iid], dtype=object)
    spk = np.array([str(s).split("|")[0] for s in table["speaker"]], dtype=object)
    keys = list(dict.fromkeys(src))
    rng = np.random.default_rng([int(seed), 7] + ([int(draw)] if draw else []))
    perm = derangement(keys, {k: spk[src == k][0] for k in keys}, rng)
    if perm is None:
        return None, None
    unit: dict[str, str] = {}
    for i, s_ in zip(iid, src):
        unit.setdefault(s_, i)  # the first unit (speaker) holding a source interval
    rows = {s_: np.flatnonzero(iid == unit[s_]) for s_ in keys}
    idx = table["idx"].to_numpy(np.int64)
    donor = np.array([rows[perm[s_]][idx[k] % len(rows[perm[s_]])] for k, s_ in enumerate(src)], dtype=np.int64)
    return donor, {k: perm[k] for k in keys}


#: Re-pairings of audio and test intervals in the permutation test of audio use (the smallest p is 1 / 200).
PERMUTATIONS = 199


def _pooled_pck(data: _Data, pred: np.ndarray, gt: np.ndarray, style: np.ndarray) -> dict:
    """Pooled PCK of predictions, over all test windows and per speaker: {"pooled": x, "per_speaker": {...}}."""
    frame = pm.pck_frames(_to104(data.pixels(pred)), _to104(data.pixels(gt)), compat=data.compat).mean(-1)
    out: dict[str, Any] = {"pooled": float(frame.mean()), "per_speaker": {}}
    for i, spk in enumerate(data.speakers):
        if (style == i).any():
            out["per_speaker"][spk] = float(frame[style == i].mean())
    return out


def audio_null(
    gen: Callable[[torch.Tensor], np.ndarray],
    data: _Data,
    seed: int,
    permutations: int = PERMUTATIONS,
    progress: Progress | None = None,
) -> dict | None:
    """The permutation null of audio use: the model's pooled PCK (over all test windows and per speaker) when
    driven by ``permutations`` random re-pairings of audio and test intervals (:func:`shuffled_audio_donors`
    draws 0 .. permutations - 1, the first being the scored ``shuffled_audio`` control), beside its PCK on the
    matched audio (``own``). Under the null that the model's PCK does not depend on which interval's audio it
    hears, the matched pairing is one more exchangeable draw, so ``p = (1 + #{null >= own}) / (1 + K)`` is exact
    (:func:`pats.tables.audio_test`); the interval bootstrap of one re-pairing is not (it leaves out the
    pairing's own randomness). None with fewer than two test intervals. ``progress`` gets an event
    ``{"event": "progress", "stage": "permutation test", "unit": "re-pairings", "done": k, "total": permutations}``
    per re-pairing."""
    test = data.windows("test")
    gt, style = test[POSE].numpy(), test["style"].numpy()
    null: dict[str, Any] = {
        "pooled": [],
        "per_speaker": {spk: [] for spk in data.speakers if (style == data.speakers.index(spk)).any()},
    }
    for k in range(int(permutations)):
        donor, _ = shuffled_audio_donors(data, seed, k)
        if donor is None:
            return None
        x = _pooled_pck(data, gen(test[AUDIO][torch.from_numpy(donor)]), gt, style)
        null["pooled"].append(x["pooled"])
        for spk, v in x["per_speaker"].items():
            null["per_speaker"][spk].append(v)
        if progress:
            progress(
                {
                    "event": "progress",
                    "stage": "permutation test",
                    "unit": "re-pairings",
                    "done": k + 1,
                    "total": int(permutations),
                }
            )
    own = _pooled_pck(data, gen(test[AUDIO]), gt, style)
    return {"permutations": int(permutations), "own": own, "null": null}
