"""Data-parallel training for ``pats bench`` under ``torchrun``.

    torchrun --nproc_per_node=2 -m pats_cli.main bench --model mixstage --corpus corpus/ --speakers a,b --batch-size 16

:func:`init_from_env` initialises the process group from torchrun's environment (``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT``): backend gloo on the CPU, nccl on CUDA (rank r on
``cuda:<LOCAL_RANK>``). Without ``WORLD_SIZE > 1`` every function here is a no-op and the bench runs as
one process.

:func:`replicate` turns a model into one replica of a data-parallel job. The models' ``train_step`` calls
their submodules and two optimisers directly (a coin flip picks a D or a G step, the D step runs G under
no_grad), so a ``DistributedDataParallel`` wrapper would never see a forward; instead gradient hooks average every
gradient over the ranks at the end of each backward pass (one all-reduce), so the models' gradient clipping
and optimiser steps see the global gradient, unchanged code. Every rank takes ``batch_size / world``
windows of each global batch (``BalancedBatchSampler(num_replicas=, rank=)``); the mean-reduced losses
make the average of the ranks' gradients the gradient of the global batch. Before each step the model's
RNG (coin flips, noise) and the global torch RNG (re-seeded from (seed, step)) are checked to be identical
on every rank; after it the floating-point buffers (BatchNorm running statistics) and the logged losses
are averaged. BatchNorm normalises with per-rank batch statistics (``SyncBatchNorm`` has no CPU kernel).
"""

from __future__ import annotations

import contextlib
import os
import zlib
from collections.abc import Callable, Iterator, Sequence
from datetime import timedelta
from typing import TYPE_CHECKING, cast

import torch
import torch.distributed as dist
from torch._utils import _flatten_dense_tensors, _unflatten_dense_tensors

if TYPE_CHECKING:
    from .models.base import GANModel

# rank 0 trains the IS classifier and evaluates while the others wait in a collective
TIMEOUT = timedelta(hours=2)


def _active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def world_size() -> int:
    """The number of ranks (1 without a process group)."""
    return dist.get_world_size() if _active() else 1


def rank() -> int:
    """This process's rank (0 without a process group)."""
    return dist.get_rank() if _active() else 0


def is_main() -> bool:
    """Whether this process is rank 0, the one that evaluates and writes."""
    return rank() == 0


def barrier() -> None:
    """Wait for every rank (no-op in one process)."""
    if _active():
        dist.barrier()


@contextlib.contextmanager
def main_first() -> Iterator[None]:
    """Rank 0 runs the block first (to fill a cache), the other ranks after it."""
    if not is_main():
        barrier()
    yield
    if is_main():
        barrier()


def init_from_env(device: str = "cpu") -> str:
    """Initialise the process group from torchrun's environment when WORLD_SIZE > 1 (gloo on the CPU, nccl
    on CUDA); returns this rank's device (``cuda`` becomes ``cuda:<LOCAL_RANK>``)."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        return device
    cuda = str(device).startswith("cuda")
    if cuda:
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        device = f"cuda:{local}"
    dist.init_process_group("nccl" if cuda else "gloo", timeout=TIMEOUT)
    return device


def cleanup() -> None:
    """Destroy the process group, if any."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def _all_reduce(tensors: list[torch.Tensor]) -> None:
    """Sum a list of same-dtype tensors over the ranks, in place, in one collective."""
    if not tensors:
        return
    flat = _flatten_dense_tensors(tensors)
    dist.all_reduce(flat)
    for t, v in zip(tensors, _unflatten_dense_tensors(flat, tensors)):
        t.copy_(v)


class _GradAverager:
    """Averages the gradients over the ranks at the end of every backward pass, in one collective per dtype
    (as DDP's reducer: post-accumulate hooks note the parameters, an engine callback reduces them). The
    models zero their gradients (set_to_none) before each backward, so ``.grad`` is that pass's gradient."""

    pending: set[int]

    def __init__(self, params: list[torch.nn.Parameter]):
        self.params, self.pending = params, set()
        for i, p in enumerate(params):
            if p.requires_grad:
                p.register_post_accumulate_grad_hook(lambda _p, i=i: self._note(i))

    def _note(self, i: int) -> None:
        if not self.pending:
            torch.autograd.Variable._execution_engine.queue_callback(self._reduce)
        self.pending.add(i)

    def _reduce(self) -> None:
        # the same order on every rank; a noted parameter has its .grad (its post-accumulate hook ran)
        grads = cast("list[torch.Tensor]", [self.params[i].grad for i in sorted(self.pending)])
        self.pending.clear()
        with torch.no_grad():
            for g in grads:
                g.div_(world_size())
            for dtype in {g.dtype for g in grads}:
                _all_reduce([g for g in grads if g.dtype == dtype])


def _check_same(values: Sequence[float], what: str) -> None:
    here = torch.tensor(values, dtype=torch.float64, device=_device())
    both = torch.cat([here, -here])
    dist.all_reduce(both, op=dist.ReduceOp.MAX)
    if not torch.allclose(both[: len(values)], -both[len(values) :], rtol=0, atol=0, equal_nan=True):
        raise RuntimeError(f"rank {rank()}: {what} differs between the ranks")


def _device() -> torch.device:
    return torch.device("cuda", torch.cuda.current_device()) if dist.get_backend() == "nccl" else torch.device("cpu")


def _crc(state: torch.Tensor) -> int:
    return zlib.crc32(state.cpu().numpy().tobytes())


def replicate(model: GANModel, batch_size: int) -> Callable[[dict], dict]:
    """Make ``model`` one replica of the data-parallel job; returns its train step, which takes this rank's
    share of the global batch and returns the losses averaged over the ranks (``model.train_step`` itself
    in one process). ``ValueError`` unless the world size divides ``batch_size``."""
    n = world_size()
    if n == 1:
        return model.train_step
    if batch_size % n:
        raise ValueError(
            f"batch size {batch_size} is not a multiple of the {n} ranks: each rank takes an "
            "equal share of every global batch"
        )
    for t in model.state_dict().values():
        dist.broadcast(t, 0)
    model.replica = (rank(), n)  # its per-window noise: this rank's rows of the global batch's draw
    params = list(model.parameters())
    _GradAverager(params)  # its hooks keep it alive
    buffers = [b for b in model.buffers() if b.is_floating_point()]
    rng = getattr(model, "_rng", None)

    def step(batch: dict) -> dict:
        _check_same(
            [_crc(torch.get_rng_state())] + ([_crc(rng.get_state())] if rng is not None else []),
            "the RNG state (the D/G coin flip)",
        )
        logs = model.train_step(batch)
        with torch.no_grad():
            for b in buffers:
                b.div_(n)
            _all_reduce(buffers)
            weights = float(sum(p.double().sum() for p in params))
        keys = sorted(logs)
        # bitwise-equal weights follow from equal averaged gradients; the logged terms name the step taken
        _check_same([zlib.crc32(",".join(keys).encode()), weights], "the step taken (D or G) or the weights")
        values = torch.tensor([float(logs[k]) for k in keys], dtype=torch.float64, device=_device())
        dist.all_reduce(values)
        return {k: v / n for k, v in zip(keys, values.tolist())}

    return step


__all__ = ["TIMEOUT", "barrier", "cleanup", "init_from_env", "is_main", "main_first", "rank", "replicate", "world_size"]
