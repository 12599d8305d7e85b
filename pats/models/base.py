"""The shared GAN training step: generator and discriminator updates, loss weights, schedules, clipping."""

from __future__ import annotations

from typing import Any, cast

import torch
import torch.nn as nn
import torch.nn.functional as F

from .config import AUDIO_KEY, POSE_KEY, GANConfig, TrainConfig

__all__ = ["AUDIO_KEY", "POSE_KEY", "GANModel", "Trainable", "gan_lambda", "gan_loss", "velocity_ch"]


def gan_loss(
    kind: str, scores: torch.Tensor | list[torch.Tensor] | tuple[torch.Tensor, ...], target: float
) -> torch.Tensor:
    """The GAN loss of discriminator ``scores`` against ``target`` (1 real, 0 fake): 'log', 'l1' or 'lsgan'."""
    if isinstance(scores, (list, tuple)):  # multi-scale D: the sum of the per-scale losses (as MUNIT)
        return cast(torch.Tensor, sum(gan_loss(kind, s, target) for s in scores))
    if kind == "log":
        return F.binary_cross_entropy_with_logits(scores, torch.full_like(scores, target))
    if kind == "l1":
        return (scores - target).abs().mean()
    if kind == "lsgan":
        return ((scores - target) ** 2).mean()
    raise ValueError(f"gan: 'log', 'l1' or 'lsgan', not {kind!r}")


def gan_lambda(kind: str, iteration: int, interval: int = 301, step: float = 0.1, max_lambda: float = 2.0) -> float:
    """'constant' -> 1; 'ramp' -> the code's LambdaScheduler: +0.1 every 301 calls, from 1 up to 2 (chahuja/pycasper torchUtils.py)."""
    if kind == "constant":
        return 1.0
    if kind == "ramp":
        return min(max_lambda, 1.0 + step * ((iteration - 1) // interval))
    raise ValueError(f"gan_lambda: 'constant' or 'ramp', not {kind!r}")


class Trainable(nn.Module):
    """Base: config bookkeeping, seeded RNG for schedules, batch to device, ``generate``."""

    name = "?"
    config: TrainConfig
    iteration: torch.Tensor  # a buffer (_setup): the number of train_step calls

    def _setup(self, config: TrainConfig) -> None:
        self.config = config
        self.register_buffer("iteration", torch.zeros((), dtype=torch.long))
        self._rng = torch.Generator().manual_seed(int(config.seed) + 1)

    @property
    def device(self) -> torch.device:
        """The device of the model's parameters."""
        return next(self.parameters()).device

    def _to(self, batch: dict[str, Any]) -> dict[str, Any]:
        dev = self.device
        return {k: (v.to(dev) if torch.is_tensor(v) else v) for k, v in batch.items()}

    def _rand(self) -> float:
        return float(torch.rand((), generator=self._rng))

    #: (this rank, number of ranks), set by pats.distributed.replicate; the ranks hold the global batch's
    #: positions r, r + n, r + 2n, ... (pats.samplers)
    replica = (0, 1)

    def _randn(self, batch: int, *shape: int) -> torch.Tensor:
        """Per-window N(0, 1) noise: the rows of this rank's windows in the global batch's draw, so that
        n ranks use what one process would, and the model RNG stays the same on every rank."""
        r, n = self.replica
        return torch.randn(batch * n, *shape, generator=self._rng)[r::n]

    def configure_optimizers(self) -> Any:
        """Make the model's optimisers and learning-rate schedulers (after a move to another device too)."""
        raise NotImplementedError

    def end_epoch(self) -> None:
        """Step every learning-rate scheduler once."""
        for s in getattr(self, "schedulers", ()):
            s.step()


class GANModel(Trainable):
    """A generator/discriminator pair. Subclasses define ``g_modules``, ``self.D``, ``g_losses`` and ``fake``.

    ``train_step(batch, phase=None)``: phase None follows ``d_schedule`` ('coin': one D step with p = 0.5,
    else one G step; 'alternate': one D step then one G step); 'g' or 'd' forces one update.
    Returns a dict of floats (the loss terms, 'loss_rec' always, and 'd_step'/'g_step' flags).
    """

    config: GANConfig
    D: nn.Module

    def configure_optimizers(self) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        """Adam for G and for D, each with an exponential learning-rate decay per epoch."""
        cfg = self.config
        lr, betas, wd = cfg.lr, cast(tuple[float, float], tuple(cfg.betas)), cfg.weight_decay
        self.opt_g = torch.optim.Adam(self.g_parameters(), lr=lr, betas=betas, weight_decay=wd)
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=lr, betas=betas, weight_decay=wd)
        gamma = cfg.lr_gamma
        self.schedulers = [torch.optim.lr_scheduler.ExponentialLR(o, gamma) for o in (self.opt_g, self.opt_d)]
        return self.opt_g, self.opt_d

    def g_modules(self) -> list[nn.Module]:
        """The generator's modules (everything but D)."""
        raise NotImplementedError

    def fake(self, batch: dict[str, Any]) -> torch.Tensor:
        """The generator's output for a training batch, (B, T, F)."""
        raise NotImplementedError

    def g_losses(self, batch: dict[str, Any]) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The generator's loss terms (weighted) and its output for a training batch."""
        raise NotImplementedError

    def g_parameters(self) -> list[nn.Parameter]:
        """The generator's parameters (every parameter outside D, each once)."""
        seen = set()
        out = []
        for n, p in self.named_parameters():
            if not n.startswith("D.") and id(p) not in seen:
                seen.add(id(p))
                out.append(p)
        return out

    def d_input(self, pose_btf: torch.Tensor) -> torch.Tensor:
        """What D sees of a (B, T, F) pose sequence: (B, F, T) poses or their frame differences."""
        x = pose_btf.transpose(1, 2)
        return velocity_ch(x) if self.config.d_input == "velocity" else x

    def train_step(self, batch: dict[str, Any], phase: str | None = None) -> dict[str, float]:
        """One update or two (``d_schedule``); ``phase`` 'g' or 'd' forces one. Returns the loss terms."""
        batch = self._to(batch)
        self.iteration += 1
        it = int(self.iteration)
        lam = gan_lambda(self.config.gan_lambda, it)
        if phase is None:
            sched = self.config.d_schedule
            if sched == "coin":
                phases = ["d" if self._rand() < 0.5 else "g"]
            elif sched == "alternate":
                phases = ["d", "g"]
            else:
                raise ValueError(f"d_schedule: 'coin' or 'alternate', not {sched!r}")
        else:
            phases = [phase]
        out = {"lambda": lam, "d_step": 0.0, "g_step": 0.0}
        for ph in phases:
            out.update(self._d_step(batch, lam) if ph == "d" else self._g_step(batch, lam))
        return out

    def _d_step(self, batch: dict[str, Any], lam: float) -> dict[str, float]:
        kind = self.config.gan
        was = self.training
        self.train()
        for m in self.g_modules():
            m.eval()
        with torch.no_grad():
            fake = self.fake(batch)
        for m in self.g_modules():
            m.train(was)
        real = batch[self.config.pose_key]
        self.opt_d.zero_grad(set_to_none=True)
        l_real = gan_loss(kind, self.D(self.d_input(real)), 1.0)
        l_fake = gan_loss(kind, self.D(self.d_input(fake)), 0.0)
        loss = l_real + lam * l_fake
        loss.backward()
        nn.utils.clip_grad_norm_(self.D.parameters(), self.config.clip)
        self.opt_d.step()
        return {"d_step": 1.0, "loss_d_real": l_real.item(), "loss_d_fake": l_fake.item(), "loss_d": loss.item()}

    def _g_step(self, batch: dict[str, Any], lam: float) -> dict[str, float]:
        self.train()
        kind = self.config.gan
        terms, fake = self.g_losses(batch)
        adv = gan_loss(kind, self.D(self.d_input(fake)), 1.0)
        total = sum(terms.values()) + lam * adv
        self.opt_g.zero_grad(set_to_none=True)
        self.opt_d.zero_grad(set_to_none=True)
        total.backward()
        nn.utils.clip_grad_norm_(self.g_parameters(), self.config.clip)
        self.opt_g.step()
        out = {f"loss_{k}": v.item() for k, v in terms.items()}
        out.update({"g_step": 1.0, "loss_gan": adv.item(), "loss_g": total.item()})
        return out


def velocity_ch(x: torch.Tensor) -> torch.Tensor:
    """Frame differences along the last axis, zero at the first frame."""
    d = x[..., 1:] - x[..., :-1]
    return torch.cat([torch.zeros_like(x[..., :1]), d], dim=-1)


def default_n_frames(n_audio: int) -> int:
    """Pose frames for an audio sequence: n_audio if a multiple of 32 (15-fps audio), else the 100-Hz
    log_mel_400 rows at 15 fps, rounded to a multiple of 32 (427 rows -> 64 frames)."""
    if n_audio % 32 == 0:
        return n_audio
    return max(32, int(round(n_audio * 15 / 100 / 32)) * 32)


def style_ids(style: Any, batch: int, n_frames: int, device: torch.device) -> torch.Tensor:
    """A style as a tensor: one int id or (B,) ids become (B, T) ids; (B, T) ids and (B, N) weights stay."""
    s = torch.as_tensor(style, device=device)
    if s.dim() == 0:
        s = s.expand(batch)
    if s.dim() == 1 and not s.is_floating_point():
        s = s[:, None].expand(batch, n_frames)
    return s
