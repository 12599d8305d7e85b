"""Samplers for PATSDataset: speaker-balanced batches, and windows split across distributed ranks.

* `BalancedBatchSampler(dataset, batch_size, seed=0, batches=None)` (a batch sampler: pass it as
  `DataLoader(dataset, batch_sampler=...)`). With S speakers, every batch holds batch_size // S windows of
  each speaker plus one more for batch_size % S of them, so counts within a batch differ by at most one
  whatever the batch size. The extra ones go round the speakers in turn (batch b gives them to speakers
  (b * r + i) mod S for i < r, r = batch_size mod S), so the speakers' totals over any run of batches
  differ by at most one as well. Each speaker's windows
  are drawn without replacement, in a random order, until they are exhausted; then they are reshuffled
  and drawing goes on. One epoch is `batches` batches (default len(dataset) // batch_size, at least 1).
  Deterministic for a seed: epoch e uses the random stream (seed, e); `set_epoch(e)` chooses e, and each
  pass over the sampler otherwise moves to the next epoch. A requested speaker with no window is an
  error naming it; a speaker with fewer windows than its per-batch share (ceil(batch_size / S)) gets a
  warning: its windows then repeat within a batch. The original `AlternateClassSampler` drew with
  replacement and was balanced only when S divides the batch size. Rank-aware: with
  `num_replicas=W, rank=r` every rank draws the same global batches (the seed, not the rank, decides them)
  and yields its share, the global batch's positions r, r + W, r + 2W, ...: the ranks' shares are disjoint
  and together are exactly the batch one process draws (balanced globally; per rank the speaker counts are
  random, as the batch is shuffled).
* `DistributedWindowSampler(dataset, num_replicas, rank, shuffle=True, seed=0)`: rank r takes every
  num_replicas-th window of one permutation (seeded by seed + epoch, shared by every rank), starting at
  r. The ranks' windows are disjoint and cover every window; nothing is dropped or repeated, so the ranks
  differ by at most one window (torch's DistributedSampler instead repeats windows to equalise them).
  With unequal counts, a collective operation after the last batch may wait on the ranks that have one
  batch fewer: use `torch.distributed.algorithms.join.Join` or drop the last batch there.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sized
from typing import TYPE_CHECKING

import numpy as np
from torch.utils.data import Sampler

if TYPE_CHECKING:  # the samplers are importable without building a dataset
    from .dataset import PATSDataset


def _split_name(dataset: object) -> str:
    split = getattr(dataset, "split", None)
    return "every split" if split is None else f"split {split!r}"


def _check_rank(num_replicas: int, rank: int) -> None:
    if int(num_replicas) < 1 or not 0 <= int(rank) < int(num_replicas):
        raise ValueError(f"need 0 <= rank < num_replicas, got rank {rank} of {num_replicas}")


class BalancedBatchSampler(Sampler[list[int]]):
    """Batches of window indices holding the dataset's speakers as evenly as possible (module doc)."""

    def __init__(
        self,
        dataset: PATSDataset,
        batch_size: int,
        seed: int = 0,
        batches: int | None = None,
        num_replicas: int = 1,
        rank: int = 0,
    ):
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be at least 1, not {batch_size}")
        _check_rank(num_replicas, rank)
        self.num_replicas, self.rank = int(num_replicas), int(rank)
        self.batch_size = int(batch_size)
        self.seed = int(seed)
        self.speakers = list(dataset.speakers)
        styles = np.asarray(dataset.window_style)
        self.pools = [np.flatnonzero(styles == s) for s in range(len(self.speakers))]
        n_spk = len(self.speakers)
        share = math.ceil(self.batch_size / n_spk)
        for name, pool in zip(self.speakers, self.pools):
            if len(pool) == 0:
                raise ValueError(
                    f"speaker {name!r} has no window in {_split_name(dataset)} "
                    f"(window {getattr(dataset, 'window', '?')} frames): it cannot be balanced in"
                )
        for name, pool in zip(self.speakers, self.pools):
            if len(pool) < share:
                warnings.warn(
                    f"speaker {name!r} has {len(pool)} windows, fewer than its {share} per batch: "
                    "its windows repeat within a batch",
                    stacklevel=2,
                )
        self.batches = max(1, len(styles) // self.batch_size) if batches is None else int(batches)
        if self.batches < 1:
            raise ValueError(f"batches must be at least 1, not {batches}")
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.batches

    def __iter__(self) -> Iterator[list[int]]:
        rng = np.random.default_rng([self.seed, self.epoch])
        self.epoch += 1
        n_spk = len(self.speakers)
        base, extra = divmod(self.batch_size, n_spk)
        orders = [rng.permutation(p) for p in self.pools]
        pos = [0] * n_spk
        for b in range(self.batches):
            lucky = {(b * extra + i) % n_spk for i in range(extra)}
            batch = []
            for s in range(n_spk):
                need = base + (s in lucky)
                while need:
                    if pos[s] == len(orders[s]):
                        orders[s], pos[s] = rng.permutation(self.pools[s]), 0
                    take = min(need, len(orders[s]) - pos[s])
                    batch += orders[s][pos[s] : pos[s] + take].tolist()
                    pos[s] += take
                    need -= take
            yield [int(i) for i in rng.permutation(batch)[self.rank :: self.num_replicas]]


class DistributedWindowSampler(Sampler[int]):
    """This rank's share of the windows: disjoint from the other ranks', all together covering every window."""

    def __init__(self, dataset: Sized, num_replicas: int, rank: int, shuffle: bool = True, seed: int = 0):
        _check_rank(num_replicas, rank)
        self.n = len(dataset)
        self.num_replicas, self.rank = int(num_replicas), int(rank)
        self.shuffle, self.seed = bool(shuffle), int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(range(self.rank, self.n, self.num_replicas))

    def __iter__(self) -> Iterator[int]:
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(self.n)
        else:
            order = np.arange(self.n)
        return iter(order[self.rank :: self.num_replicas].tolist())
