"""Mix-StAGE (paper Sec. 4), StAGE (M = 1) and CMix-GAN (no style, one speaker) (paper Sec. 5.1)."""

from __future__ import annotations

from typing import Any, cast

import torch
import torch.nn as nn
import torch.nn.functional as F

from .base import GANModel, default_n_frames, style_ids
from .blocks import (
    AudioEncoder,
    ClusterClassifier,
    PatchDiscriminator,
    PoseEncoder,
    PoseStyleEncoder,
    SubGenerators,
    UNet1D,
)
from .config import CMixGANConfig, MixStAGEConfig, StAGEConfig


class MixStAGE(GANModel):
    name = "mixstage"

    config: MixStAGEConfig
    Config: type[MixStAGEConfig] = MixStAGEConfig
    g_steps: torch.Tensor  # a buffer: the G steps so far (the 'curriculum' schedule)

    def __init__(self, config: MixStAGEConfig | None = None) -> None:
        super().__init__()
        cfg = self.Config() if config is None else config
        if type(cfg) is not self.Config:
            raise TypeError(f"{self.name} takes a {self.Config.__name__}, not a {type(cfg).__name__}")
        self._setup(cfg)
        C = cfg.width
        self.use_style = cfg.use_style
        self.audio_enc = AudioEncoder(tuple(cfg.audio_widths), C, cfg.n_mels, cfg.audio_layer8)
        self.pose_enc = PoseEncoder(cfg.out_feats, tuple(cfg.pose_widths)[:-1] + (C,))
        self.unet = UNet1D(C, 5)
        zc = C + (cfg.style_dim if cfg.use_style else 0)
        if cfg.use_style:
            self.style_enc = PoseStyleEncoder(cfg.out_feats, cfg.n_speakers, tuple(cfg.style_widths))
            self.S = nn.Embedding(cfg.n_speakers, cfg.style_dim)
        self.H = ClusterClassifier(zc, C, cfg.M)
        self.G = SubGenerators(zc, C, cfg.out_feats, cfg.M)
        self.D = PatchDiscriminator(cfg.out_feats, cfg.ndf)
        self.register_buffer("g_steps", torch.zeros((), dtype=torch.long))
        self.configure_optimizers()

    def g_modules(self) -> list[nn.Module]:
        """Every child module but D: the encoders, the U-Net, H, the sub-generators (and E_p^s and S)."""
        return [m for n, m in self.named_children() if n != "D"]

    # --- forward pieces -------------------------------------------------------------------------
    def _style_vec(self, style: Any, B: int, T: int) -> torch.Tensor:
        """style: (B,) or (B, T) int ids -> S rows; (B, N) float weights -> weights @ S. Returns (B, D, T)."""
        s = style_ids(style, B, T, self.device)
        if s.is_floating_point():
            v = (s @ self.S.weight)[:, :, None].expand(-1, -1, T)
        else:
            v = self.S(s).transpose(1, 2)
        return v

    def _decode(
        self, content: torch.Tensor, style_vec: torch.Tensor | None, phi: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """content (B, C, T) -> (Y_hat (B, T, F), H logits (B, M, T)); phi (B, M, T) overrides softmax(H)."""
        z = self.unet(content)
        if style_vec is not None:
            z = torch.cat([z, style_vec], 1)
        logits = self.H(z)
        if phi is None:
            phi = logits.softmax(1)
        outs = self.G(z)  # (B, M, F, T)
        y = (phi[:, :, None, :] * outs).sum(1)
        return y.transpose(1, 2), logits

    def _train_style(
        self, pose: torch.Tensor, style: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """The training-time style (B, D, T) and E_p^s's logits of ``pose`` (B, N); (None, None) without style."""
        if not self.use_style:
            return None, None
        logits_in = self.style_enc(pose.transpose(1, 2))
        B, T = pose.shape[:2]
        if self.config.style_train == "predicted":
            sid = logits_in.argmax(1)
        else:
            sid = style
        return self._style_vec(sid, B, T), logits_in

    def _labels(self, batch: dict[str, Any], pose: torch.Tensor) -> torch.Tensor:
        """The per-frame k-means labels (B, T): zeros for M = 1, else the batch's 'cluster', else ``self.priors``."""
        M = self.config.M
        if M == 1:  # StAGE: one class, L_mix is identically 0
            return torch.zeros(pose.shape[:2], dtype=torch.long, device=pose.device)
        if "cluster" in batch:
            return batch["cluster"].long()
        priors = getattr(self, "priors", None)  # a plain attribute (pats.models.priors.Priors), not a module
        if priors is not None:
            return priors(pose).to(pose.device)
        raise ValueError(
            "Mix-StAGE with M > 1 needs per-frame k-means labels: batch['cluster'] (B, T) "
            "(pats.models.priors.Priors.labels) or model.priors = callable(pose) -> labels"
        )

    def _train_mixture(self, batch: dict[str, Any], pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The k-means labels (B, T) and the training-time phi: one-hot of them ('onehot'), None ('soft')."""
        labels = self._labels(batch, pose)
        mixture = self.config.mixture
        if mixture == "onehot":
            return labels, F.one_hot(labels, self.config.M).permute(0, 2, 1).to(pose.dtype)
        if mixture != "soft":
            raise ValueError(f"mixture: 'onehot' or 'soft', not {mixture!r}")
        return labels, None

    def fake(self, batch: dict[str, Any]) -> torch.Tensor:
        """The generated pose the D step sees: the audio path with the training-time style and mixture, i.e.
        what the G step's adversarial term is computed on."""
        audio, pose = batch[self.config.audio_key], batch[self.config.pose_key]
        T = pose.shape[1]
        sv, _ = self._train_style(pose, batch.get("style"))
        _, phi = self._train_mixture(batch, pose)
        return self._decode(self.audio_enc(audio, T), sv, phi)[0]

    def g_losses(self, batch: dict[str, Any]) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """L_rec, L_joint (or the curriculum), L_mix and with style the two L_id terms; and the audio path's pose."""
        cfg = self.config
        audio, pose = batch[cfg.audio_key], batch[cfg.pose_key]
        B, T = pose.shape[:2]
        labels, phi = self._train_mixture(batch, pose)
        sv, logits_in = self._train_style(pose, batch.get("style"))
        terms: dict[str, torch.Tensor] = {}
        if cfg.joint == "loss":
            fake, h = self._decode(self.audio_enc(audio, T), sv, phi)
            terms["rec"] = (fake - pose).abs().mean()
            y_pp, _ = self._decode(self.pose_enc(pose.transpose(1, 2)), sv, phi)
            terms["joint"] = (y_pp - pose).abs().mean()
        elif cfg.joint == "curriculum":
            thresh = min(1.0, float(self.g_steps) / max(1, cfg.curriculum_steps))
            self.g_steps += 1
            if self._rand() > thresh:
                content = self.pose_enc(pose.transpose(1, 2))
            else:
                content = self.audio_enc(audio, T)
            fake, h = self._decode(content, sv, phi)
            terms["rec"] = (fake - pose).abs().mean()
        else:
            raise ValueError(f"joint: 'loss' or 'curriculum', not {cfg.joint!r}")
        terms["mix"] = F.cross_entropy(h, labels)
        if self.use_style:
            sid = batch["style"].long()
            terms["id_in"] = cfg.lambda_id * F.cross_entropy(cast(torch.Tensor, logits_in), sid)  # set with style
            for p in self.style_enc.parameters():
                p.requires_grad_(False)
            try:
                logits_out = self.style_enc(fake.transpose(1, 2))
            finally:
                for p in self.style_enc.parameters():
                    p.requires_grad_(True)
            terms["id_out"] = cfg.lambda_id * F.cross_entropy(logits_out, sid)
        return terms, fake

    # --- inference --------------------------------------------------------------------------------
    @torch.no_grad()
    def generate(
        self, audio: torch.Tensor, style: Any = None, n_frames: int | None = None, return_phi: bool = False
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """audio (B, T_a, n_mels) -> pose (B, T, F) in z-space, style = S[style] (style preservation with the
        speaker's own id, transfer with another's). style: int, (B,) or (B, T) ids, or (B, N) float weights."""
        was = self.training
        self.eval()
        try:
            audio = audio.to(self.device)
            B = audio.shape[0]
            T = n_frames or default_n_frames(audio.shape[1])
            sv = None
            if self.use_style:
                if style is None:
                    raise ValueError("generate: a multi-speaker model needs style")
                sv = self._style_vec(style, B, T)
            y, logits = self._decode(self.audio_enc(audio, T), sv)
        finally:
            self.train(was)
        return (y, logits.softmax(1)) if return_phi else y


class StAGE(MixStAGE):
    name = "stage"

    Config = StAGEConfig


class CMixGAN(MixStAGE):
    """Mix-StAGE without S, E_p^s, the style channels and L_id; one model per speaker (paper Sec. 5.1)."""

    name = "cmixgan"

    Config = CMixGANConfig
