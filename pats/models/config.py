"""Every model's settings as one typed, frozen dataclass: the fields are what the model code reads and their
defaults are the only defaults (the paper's where it says, else the official code's; pats/models/choices.py
documents each paper-vs-code choice and its two values).

Widths are written at the paper's size (scale 1); ``build`` scales every width field of a config together
(``preset`` and ``scale``). A field that a model fixes (StAGE's M = 1, CMix-GAN's single speaker without
style, S2G's velocity discriminator, MUNIT's pose discriminator) is not a constructor argument, so asking
for another value is an error rather than silently ignored.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

AUDIO_KEY = "audio/log_mel_400"
POSE_KEY = "pose/normalize"

#: the fields that hold channel widths, scaled together by a preset (blocks.scaled)
WIDTH_FIELDS = ("width", "audio_widths", "pose_widths", "style_widths", "ndf", "widths", "munit_dim")

#: the values each enumerated setting accepts
ALLOWED: dict[str, tuple[str, ...]] = {
    "mixture": ("onehot", "soft"),
    "joint": ("loss", "curriculum"),
    "gan": ("log", "l1", "lsgan"),
    "gan_lambda": ("constant", "ramp"),
    "d_input": ("pose", "velocity"),
    "d_schedule": ("coin", "alternate"),
    "style_train": ("predicted", "true"),
    "audio_layer8": ("wide", "narrow"),
}


@dataclass(frozen=True)
class TrainConfig:
    """What every trainable model reads: its seed, optimiser, batch keys, and how build made it."""

    model: ClassVar[str] = "?"

    seed: int = 0
    lr: float = 1e-4
    lr_gamma: float = 0.99  # ExponentialLR, one step per epoch
    clip: float = 1.0  # gradient-norm clip of every update
    pose_key: str = POSE_KEY
    # provenance, written by build and kept in checkpoints
    preset: str = "paper"
    scale: float = 1.0
    official: bool = False

    def __post_init__(self) -> None:
        for name, allowed in ALLOWED.items():
            value = getattr(self, name, None)
            if value is not None and value not in allowed:
                raise ValueError(f"{self.model}: {name} is one of {', '.join(map(repr, allowed))}, not {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """Every field (fixed ones included) as JSON-ready values: tuples become lists."""
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in dataclasses.fields(self)
        }


@dataclass(frozen=True)
class GANConfig(TrainConfig):
    """What the shared GAN step reads (pats/models/base.py): losses, schedules, Adam's betas."""

    audio_key: str = AUDIO_KEY
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.0
    gan: str = "log"
    gan_lambda: str = "constant"
    d_input: str = "pose"
    d_schedule: str = "coin"


@dataclass(frozen=True)
class AudioGANConfig(GANConfig):
    """What the models built on the official audio encoder, U-Net and patch discriminator read (S2G, Mix-StAGE)."""

    width: int = 256  # C, the U-Net's channels
    audio_widths: tuple[int, ...] = (64, 128, 256)
    ndf: int = 64
    out_feats: int = 96
    n_mels: int = 64
    audio_layer8: str = "wide"


@dataclass(frozen=True)
class MixStAGEConfig(AudioGANConfig):
    """Mix-StAGE (paper Sec. 4): M sub-generators mixed by H, a style embedding S per speaker."""

    model: ClassVar[str] = "mixstage"

    n_speakers: int = 8
    M: int = 8
    pose_widths: tuple[int, ...] = (64, 64, 128, 128, 256, 256)
    style_widths: tuple[int, ...] = (64, 64, 128, 128, 256, 256)
    style_dim: int = 10
    use_style: bool = True
    mixture: str = "onehot"
    joint: str = "loss"
    curriculum_steps: int = 1000
    style_train: str = "predicted"
    lambda_id: float = 0.1


@dataclass(frozen=True)
class StAGEConfig(MixStAGEConfig):
    """StAGE: Mix-StAGE with one generator (paper Sec. 5.1)."""

    model: ClassVar[str] = "stage"

    M: int = field(default=1, init=False)


@dataclass(frozen=True)
class CMixGANConfig(MixStAGEConfig):
    """CMix-GAN: Mix-StAGE without style, one model per speaker (paper Sec. 5.1); its M = 8 is assumed."""

    model: ClassVar[str] = "cmixgan"

    n_speakers: int = field(default=1, init=False)
    use_style: bool = field(default=False, init=False)


@dataclass(frozen=True)
class S2GConfig(AudioGANConfig):
    """Speech2Gesture: one model per speaker; its discriminator always sees pose velocities."""

    model: ClassVar[str] = "s2g"

    n_speakers: int = 1
    gan: str = "lsgan"  # the TF original's loss (the paper says S2G was replicated)
    d_schedule: str = "alternate"
    d_input: str = field(default="velocity", init=False)


@dataclass(frozen=True)
class MUNITConfig(GANConfig):
    """MUNIT adapted to audio -> pose (pats/models/munit.py); its discriminator sees poses."""

    model: ClassVar[str] = "munit"

    n_speakers: int = 8
    munit_dim: int = 64
    style_dim: int = 8
    mlp_dim: int | None = None  # None: 256 x scale, at least 8
    out_feats: int = 96
    n_mels: int = 64
    gan: str = "lsgan"
    d_schedule: str = "alternate"
    gan_w: float = 1.0
    recon_x_w: float = 10.0
    recon_c_w: float = 1.0
    recon_s_w: float = 1.0
    betas: tuple[float, float] = (0.5, 0.999)
    weight_decay: float = 1e-4
    d_input: str = field(default="pose", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mlp_dim is None:
            object.__setattr__(self, "mlp_dim", max(8, int(round(256 * self.scale))))


@dataclass(frozen=True)
class ClassifierConfig(TrainConfig):
    """The inception-score speaker classifier (paper Sec. 5.2)."""

    model: ClassVar[str] = "classifier"

    n_speakers: int = 25
    widths: tuple[int, ...] = (64, 128, 128, 256, 256)
    in_feats: int = 96
    classifier_final_activation: bool = True


CONFIGS: dict[str, type[TrainConfig]] = {
    c.model: c for c in (MixStAGEConfig, StAGEConfig, CMixGANConfig, S2GConfig, MUNITConfig, ClassifierConfig)
}


def settable(name: str) -> tuple[str, ...]:
    """The settings ``build(name, ...)`` accepts: the config's constructor fields."""
    return tuple(f.name for f in dataclasses.fields(CONFIGS[name]) if f.init)


def default(name: str, key: str) -> Any:
    """The default of setting ``key`` of model ``name``."""
    return next(f.default for f in dataclasses.fields(CONFIGS[name]) if f.name == key)


def make(name: str, settings: dict[str, Any]) -> TrainConfig:
    """The config of model ``name`` with these settings; ValueError naming any setting the model has not, or a
    fixed one asked for at another value (the fixed value itself is accepted: ``n_speakers=1`` for CMix-GAN)."""
    cls = CONFIGS[name]
    fixed = {f.name: f.default for f in dataclasses.fields(cls) if not f.init}
    values: dict[str, Any] = {
        k: (tuple(v) if isinstance(v, list) else v) for k, v in settings.items() if not (k in fixed and v == fixed[k])
    }
    allowed = settable(name)
    unknown = sorted(set(values) - set(allowed))
    if unknown:
        why = "; ".join(f"{k} is fixed at {fixed[k]!r}" for k in unknown if k in fixed)
        raise ValueError(
            f"{name} has no setting {', '.join(unknown)}"
            + (f" ({why})" if why else "")
            + f"; its settings: {', '.join(allowed)}"
        )
    return cls(**values)
