"""Speech2Gesture (Ginosar et al. 2019; the PyTorch port in the official src/model/speech2gesture.py): audio encoder -> 1-D U-Net ->
4 conv decoder -> 1x1 to pose; L1 + adversarial loss on pose velocities; one model per speaker."""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn

from .base import GANModel, default_n_frames
from .blocks import AudioEncoder, ConvNormAct, PatchDiscriminator, UNet1D
from .config import S2GConfig


class Speech2Gesture(GANModel):
    name = "s2g"

    config: S2GConfig

    def __init__(self, config: S2GConfig | None = None) -> None:
        super().__init__()
        cfg = S2GConfig() if config is None else config
        self._setup(cfg)
        C = cfg.width
        self.audio_enc = AudioEncoder(tuple(cfg.audio_widths), C, cfg.n_mels, cfg.audio_layer8)
        self.unet = UNet1D(C, 5)
        self.dec = nn.Sequential(*[ConvNormAct(C, C) for _ in range(4)], nn.Conv1d(C, cfg.out_feats, 1))
        self.D = PatchDiscriminator(cfg.out_feats, cfg.ndf)
        self.configure_optimizers()

    def g_modules(self) -> list[nn.Module]:
        """The audio encoder, the U-Net and the decoder."""
        return [self.audio_enc, self.unet, self.dec]

    def _forward(self, audio: torch.Tensor, T: int) -> torch.Tensor:
        return self.dec(self.unet(self.audio_enc(audio, T))).transpose(1, 2)

    def fake(self, batch: dict[str, Any]) -> torch.Tensor:
        """The generated pose (B, T, F) of the batch's audio, T the batch's pose length."""
        pose = batch[self.config.pose_key]
        return self._forward(batch[self.config.audio_key], pose.shape[1])

    def g_losses(self, batch: dict[str, Any]) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The L1 reconstruction against the batch's pose, and the generated pose."""
        pose = batch[self.config.pose_key]
        fake = self.fake(batch)
        return {"rec": (fake - pose).abs().mean()}, fake

    @torch.no_grad()
    def generate(self, audio: torch.Tensor, style: Any = None, n_frames: int | None = None) -> torch.Tensor:
        """audio (B, T_a, n_mels) -> pose (B, T, F); ``style`` is ignored (single-speaker model)."""
        was = self.training
        self.eval()
        try:
            audio = audio.to(self.device)
            y = self._forward(audio, n_frames or default_n_frames(audio.shape[1]))
        finally:
            self.train(was)
        return y
