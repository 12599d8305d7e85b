"""Training one model with dev selection, checkpoints and resume; generating from it."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .. import atomic, distributed
from .. import metrics as pm
from .core import (
    AUDIO,
    DEV_ORDER_SEED,
    HIGHER_IS_BETTER,
    POSE,
    SELECT_NAMES,
    _protocol_message,
    _stack,
    _to104,
)

if TYPE_CHECKING:
    import numpy.typing as npt

    from .core import Model, Progress, _Data

# ------------------------------------------------------------------------------------------ training


def _seed_step(seed: int, step: int) -> None:
    torch.manual_seed((int(seed) * 1_000_003 + int(step)) % (2**63))


def _generate(
    model: Model, audio: torch.Tensor, style: torch.Tensor | None, bs: int = 64, sizes: Sequence[int] | None = None
) -> np.ndarray:
    """z-space poses of (N, T, mels) audio windows, in batches of ``bs`` windows; with ``sizes`` (windows per
    call, in order: :meth:`_Data.calls`) the windows of each call joined along time into one sequence and
    generated at once, as the official ``sample_loop`` does per test interval, and cut back into windows."""
    if sizes is not None:
        outs, i = [], 0
        for n in sizes:
            seq = audio[i : i + n].reshape(1, -1, audio.shape[-1])
            y = model.generate(seq, style[i : i + 1] if torch.is_tensor(style) else style).cpu()
            outs.append(y.reshape(n, -1, y.shape[-1]))
            i += n
        if i != len(audio):
            raise ValueError(f"sizes add up to {i} windows, not {len(audio)}")
        return torch.cat(outs).numpy()
    outs = [
        model.generate(audio[i : i + bs], style[i : i + bs] if torch.is_tensor(style) else style).cpu()
        for i in range(0, len(audio), bs)
    ]
    return torch.cat(outs).numpy()


def _dev_calls(data: _Data, keep: npt.ArrayLike) -> tuple[np.ndarray, list[int]]:
    """The official selection pass over the dev windows of ``keep`` (a mask over ``data.windows("dev")``): their
    positions among the kept windows in a fixed shuffled order (``default_rng(DEV_ORDER_SEED)``, the same at
    every evaluation), and the calls (windows per call) that order is cut into, ``batch_size`` windows each,
    as the official training-time dev pass scores one shuffled batch per call."""
    keep = np.asarray(keep, bool)
    pos = np.full(len(keep), -1)
    pos[keep] = np.arange(int(keep.sum()))
    order = pos[np.random.default_rng(DEV_ORDER_SEED).permutation(len(keep))]
    order = order[order >= 0]
    bs = int(data.batch_size)
    return order, [min(bs, len(order) - i) for i in range(0, len(order), bs)]


def _dev_score(
    model: Model, data: _Data, ds_speakers: Iterable[str], style_of: Callable[[torch.Tensor], torch.Tensor], select: str
) -> float | None:
    """The dev score of ``select`` with its true sign (PCK: higher is better), None without dev windows."""
    dev = data.windows("dev")
    keep = np.isin(dev["style"].numpy(), [data.speakers.index(s) for s in ds_speakers])
    if not keep.any():
        return None
    # torch's stub leaves out numpy arrays as indices, which torch takes (a bool array: a mask)
    audio, gt = dev[AUDIO][keep], dev[POSE][keep].numpy()  # type: ignore[index]
    pred = _generate(model, audio, style_of(dev["style"][keep]))  # type: ignore[index]
    if select == "pck":
        return pm.pck(_to104(data.pixels(pred)), _to104(data.pixels(gt)))["pck"]
    if select == "spatialNorm":
        p_px, g_px = _to104(data.pixels(pred)), _to104(data.pixels(gt))
        if data.compat is None:
            return pm.spatial_norm(p_px, g_px, data.mean_pose)
        order, sizes = _dev_calls(data, keep)
        return pm.spatial_norm(p_px[order], g_px[order], data.mean_pose, compat=data.compat, sizes=sizes)
    return pm.l1(pred, gt, joints=None)


def _save_state(run_dir: Path, model: Model, state: dict) -> None:
    from ..models import checkpoint

    checkpoint.save(model, run_dir / "last", extra={"step": state["step"]})
    opt = {
        "optimizers": [o.state_dict() for o in _optimizers(model)],
        "schedulers": [s.state_dict() for s in getattr(model, "schedulers", ())],
    }
    with atomic.replacing(run_dir / "last_opt.pt") as tmp:
        torch.save(opt, tmp)
    atomic.write_text(json.dumps(state, indent=1), run_dir / "state.json")


def _optimizers(model: Model) -> list[torch.optim.Optimizer]:
    return [
        o
        for o in (getattr(model, "opt_g", None), getattr(model, "opt_d", None), getattr(model, "opt", None))
        if o is not None
    ]


def _better(select: str, score: float, best: float | None) -> bool:
    """Whether a dev ``score`` of ``select`` beats ``best`` (None: nothing yet)."""
    if best is None:
        return True
    return score > best if select in HIGHER_IS_BETTER else score < best


def _true_sign(state: dict, select: str) -> dict:
    """A run's state.json with its dev scores in their true sign: older states stored PCK negated."""
    if state.get("dev_sign") == "true" or select not in HIGHER_IS_BETTER:
        return {**state, "dev_sign": "true"}
    flip = [{**h, "dev": None if h["dev"] is None else -h["dev"]} for h in state.get("history", [])]
    best = state.get("best")
    return {**state, "history": flip, "best": None if best is None else -best, "dev_sign": "true"}


def dev_history(state: dict, select: str) -> list[tuple[int, float]]:
    """(step, dev score in its true sign) of every evaluation recorded in a run's state.json."""
    return [(h["step"], h["dev"]) for h in _true_sign(state, select)["history"]]


def _load_state(run_dir: Path, device: str | torch.device | None, select: str) -> tuple[Model, dict | None]:
    from ..models import checkpoint

    if not (run_dir / "state.json").is_file():
        return None, None
    state = _true_sign(json.loads((run_dir / "state.json").read_text()), select)
    model = checkpoint.load(run_dir / "last", device=device)  # its optimisers are fresh; restored below
    opt = torch.load(run_dir / "last_opt.pt", map_location="cpu", weights_only=True)
    for o, sd in zip(_optimizers(model), opt["optimizers"]):
        o.load_state_dict(sd)
    for s, sd in zip(getattr(model, "schedulers", ()), opt["schedulers"]):
        s.load_state_dict(sd)
    return model, state


def train_run(
    build_model: Callable[[], Model],
    data: _Data,
    run_speakers: Sequence[str],
    run_dir: str | os.PathLike,
    seed: int,
    steps: int,
    eval_every: int,
    device: str | torch.device | None,
    select: str = "l1",
    progress: Progress | None = None,
    label: str = "model",
) -> tuple[Model, dict, Callable[[torch.Tensor], torch.Tensor]]:
    """Train (or resume) one model on ``run_speakers`` (a subset of data.speakers); returns (best model, info,
    style_of): ``style_of`` maps the styles of ``data``'s windows to the model's own style ids."""
    from ..dataset import PATSDataset
    from ..models import checkpoint
    from ..samplers import BalancedBatchSampler

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    single = list(run_speakers) != data.speakers
    if single:
        train = PATSDataset(
            data.train.source,
            list(run_speakers),
            split="train",
            hop=5,
            modalities=(POSE, AUDIO),
            drop_joints="mixstage",
            audio=data.audio,
            stats=data.stats,
            in_memory=True,
            dtype="float32",
        )
    else:
        train = data.train
    bs = data.batch_size
    sampler = BalancedBatchSampler(train, bs, seed=seed, num_replicas=distributed.world_size(), rank=distributed.rank())
    per_epoch = len(sampler)
    model, state = _load_state(run_dir, device, select)
    if model is None:
        model = build_model()
        state = {
            "step": 0,
            "best": None,
            "best_step": None,
            "history": [],
            "protocol": data.protocol,
            "dev_sign": "true",
        }
    else:
        assert state is not None  # a model loaded comes with its state
        if state.get("protocol", "paper") != data.protocol:
            raise ValueError(_protocol_message(run_dir / "state.json", state.get("protocol", "paper"), data.protocol))
    M = int(getattr(model.config, "M", 1) or 1)
    with distributed.main_first():  # rank 0 fits and caches the k-means priors
        pri = data.priors(M) if M > 1 and model.name in ("mixstage", "cmixgan") else None
    train_step = distributed.replicate(model, bs)
    # style for dev/test: the run's own index of the speaker (0 for single-speaker runs)
    idx = {data.speakers.index(s): j for j, s in enumerate(run_speakers)}

    def style_of(st: Iterable[Any]) -> torch.Tensor:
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
            if dev is not None and _better(select, dev, state["best"]):
                state["best"], state["best_step"] = dev, step
                checkpoint.save(model, run_dir / "best", extra={"step": step, "dev": dev})
            state["step"] = step
            _save_state(run_dir, model, state)
            if progress:
                progress(
                    {
                        "event": "eval",
                        "run": label,
                        "step": step,
                        "dev": dev,
                        "select": select,
                        "metric": SELECT_NAMES[select],
                        "loss_rec": logs.get("loss_rec"),
                    }
                )
    elapsed = time.perf_counter() - t0
    distributed.barrier()  # rank 0 has written best and last
    best_path = run_dir / ("best" if (run_dir / "best.json").is_file() else "last")
    best = checkpoint.load(best_path, device=device)
    info = {
        "best_step": state["best_step"],
        "best_dev": state["best"],
        "select": select,
        "history": state["history"],
        "checkpoint": str(best_path) + ".pt",
        "steps": step,
        "train_seconds_this_call": elapsed,
    }
    return best, info, style_of
