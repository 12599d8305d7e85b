"""Checkpoints without pickled code: ``<path>.pt`` is a plain dict of tensors written by ``torch.save`` and read
with ``torch.load(weights_only=True)``; ``<path>.json`` holds the model name and its full config. Weights include the buffers (BN statistics, the
iteration counters) and the model's RNG state; the optimiser states are not saved."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from .. import atomic
from .choices import CHOICES
from .config import CONFIGS, WIDTH_FIELDS, make

if TYPE_CHECKING:
    from .base import Trainable

RNG_KEY = "__rng_state__"


def _paths(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".pt", ".json") else p
    return stem.with_suffix(".pt"), stem.with_suffix(".json")


def save(model: Trainable, path: str | Path, extra: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write the weights (parameters and buffers, on the CPU) and the config; returns the two paths."""
    pt, js = _paths(path)
    pt.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    if getattr(model, "_rng", None) is not None:
        state[RNG_KEY] = model._rng.get_state()  # the schedule's coin flips / noise continue where they were
    with atomic.replacing(pt) as tmp:
        torch.save(state, tmp)
    cfg = model.config.to_dict()
    atomic.write_text(
        json.dumps(
            {"format": "pats.models/1", "name": model.name, "config": cfg, "extra": extra or {}},
            indent=1,
            sort_keys=True,
        ),
        js,
    )
    return pt, js


def _settings(name: str, stored: dict[str, Any]) -> dict[str, Any]:
    """The settings of a stored config that the model's config takes, older checkpoints' extras dropped."""
    fields = {f.name: f for f in dataclasses.fields(CONFIGS[name])}
    cfg = dict(stored)
    # before the typed configs, checkpoints also held the model's name and every model's width keys
    for k in ["name", *WIDTH_FIELDS]:
        if k not in fields:
            cfg.pop(k, None)
    if name in CHOICES["audio_layer8"]["models"]:
        cfg.setdefault("audio_layer8", "narrow")  # the only geometry before the setting existed
    return cfg


def load(path: str | Path, device: str | torch.device | None = None) -> Trainable:
    """Rebuild the model from the JSON config and load the tensors (no code is unpickled)."""
    from . import _registry

    pt, js = _paths(path)
    meta = json.loads(js.read_text())
    name = meta["name"]
    try:
        cfg = make(name, _settings(name, meta["config"]))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{js}: not a config of {name} this version reads: {e}") from None
    cls = _registry()[name]
    with torch.random.fork_rng(devices=[]):
        model = cls(cfg)
    state = torch.load(pt, map_location="cpu", weights_only=True)
    rng = state.pop(RNG_KEY, None)
    model.load_state_dict(state, strict=True)
    if rng is not None:
        model._rng.set_state(rng)
    if device is not None:
        model.to(device)
        model.configure_optimizers()
    return model
