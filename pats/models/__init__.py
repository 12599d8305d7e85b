"""Gesture-generation models on PATS: Mix-StAGE, StAGE, CMix-GAN, Speech2Gesture, MUNIT (adapted) and the
inception-score speaker classifier, all built by name::

    model = pats.models.build("mixstage", preset="cpu", n_speakers=4, M=8, seed=0)
    logs = model.train_step(batch)            # one G or D update (its own optimisers), dict of floats
    pose = model.generate(audio, style)       # (B, T, 96), z-space

See docs/models.md and pats/models/choices.py for the paper-vs-code choices.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch

from ..registry import GENERATORS, PRESET_SCALES
from . import choices as _choices
from .blocks import scaled
from .config import CONFIGS, WIDTH_FIELDS, TrainConfig, default, make, settable

if TYPE_CHECKING:
    from .base import Trainable

PRESETS = {name: {"scale": scale} for name, scale in PRESET_SCALES.items()}


def _registry() -> dict[str, type[Trainable]]:
    from .classifier import SpeakerClassifier
    from .mixstage import CMixGAN, MixStAGE, StAGE
    from .s2g import Speech2Gesture

    reg: dict[str, type[Trainable]] = {
        "mixstage": MixStAGE,
        "stage": StAGE,
        "cmixgan": CMixGAN,
        "s2g": Speech2Gesture,
        "classifier": SpeakerClassifier,
    }
    try:
        from .munit import MUNIT

        reg["munit"] = MUNIT
    except ImportError:  # pragma: no cover
        pass
    return reg


MODELS = GENERATORS + ("classifier",)


def widths_for(name: str, scale: float) -> dict[str, Any]:
    """The width fields of model ``name``'s config, scaled from the paper's widths."""
    out: dict[str, Any] = {}
    for k in WIDTH_FIELDS:
        if k in settable(name):
            v = default(name, k)
            out[k] = scaled(v, scale) if isinstance(v, tuple) else max(1, int(round(v * scale)))
    return out


def config_for(name: str, preset: str = "cpu", official: bool = False, **settings: Any) -> TrainConfig:
    """The typed config of model ``name``: ``preset``'s widths, the official code's choices where ``official``,
    then ``settings``; ValueError for a preset or setting the model has not."""
    if preset not in PRESETS:
        raise ValueError(f"preset: one of {sorted(PRESETS)}, not {preset!r}")
    if name not in CONFIGS:
        raise ValueError(f"model: one of {sorted(CONFIGS)}, not {name!r}")
    scale = settings.pop("scale", None)
    if scale is None:
        scale = settings["width"] / 256 if "width" in settings else PRESETS[preset]["scale"]
    values = widths_for(name, scale)
    if official:
        values.update(_choices.official(name))
    values.update(settings)
    values.update(preset=preset, scale=scale, official=official)
    return make(name, values)


def build(
    name: str,
    preset: str = "cpu",
    n_speakers: int | None = None,
    seed: int = 0,
    device: str | torch.device | None = None,
    official: bool = False,
    **settings: Any,
) -> Trainable:
    """Build model ``name`` (one of MODELS) at ``preset`` ('paper' or 'cpu'), seeded: the same seed gives the
    same weights. ``official=True`` selects the official code's behaviour for every paper-vs-code choice;
    any setting of the model's config (pats/models/config.py: width, M, gan, ...) may be given directly; one the
    model has not is a ValueError. ``device='meta'`` builds without memory."""
    reg = _registry()
    if name not in reg:
        raise ValueError(f"model: one of {sorted(reg)}, not {name!r}")
    if n_speakers is not None:
        settings["n_speakers"] = n_speakers
    cfg = config_for(name, preset, official, seed=seed, **settings)
    if device == "meta":
        with torch.device("meta"):
            return reg[name](cfg)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = reg[name](cfg)
    if device is not None:
        model.to(device)
        model.configure_optimizers()
    return model


def count_parameters(model: torch.nn.Module, prefix: str | None = None, trainable: bool = True) -> int:
    """Parameters of ``model`` (those under ``prefix``; only trainable ones unless ``trainable=False``)."""
    return sum(
        p.numel()
        for n, p in model.named_parameters()
        if (prefix is None or n.startswith(prefix)) and (p.requires_grad or not trainable)
    )


__all__ = ["build", "PRESETS", "MODELS", "count_parameters", "config_for", "CONFIGS"]
