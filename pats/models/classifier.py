"""The inception-score speaker classifier ``StyleClassifier_G`` (paper Sec. 5.2; the official src/model/style_classifier.py): 6 k4 s2 ConvNormAct (ReLU) layers,
(B, 64, 96) -> (B, n_speakers) logits; CrossEntropy, Adam 1e-4."""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

from .base import Trainable
from .blocks import ConvNormAct
from .config import ClassifierConfig


class SpeakerClassifier(Trainable):
    name = "classifier"

    config: ClassifierConfig

    def __init__(self, config: ClassifierConfig | None = None) -> None:
        super().__init__()
        cfg = ClassifierConfig() if config is None else config
        self._setup(cfg)
        chans = (cfg.in_feats,) + tuple(cfg.widths)
        layers: list[nn.Module] = [
            ConvNormAct(i, o, downsample=True, act="relu") for i, o in zip(chans[:-1], chans[1:])
        ]
        if cfg.classifier_final_activation:
            layers.append(ConvNormAct(chans[-1], cfg.n_speakers, downsample=True, act="relu"))
        else:
            layers.append(nn.Conv1d(chans[-1], cfg.n_speakers, 4, 2, 1))
        self.net = nn.Sequential(*layers)
        self.configure_optimizers()

    def configure_optimizers(self) -> torch.optim.Optimizer:
        """Adam at ``lr`` over every parameter, with an exponential learning-rate decay per epoch."""
        self.opt = torch.optim.Adam(self.parameters(), lr=self.config.lr)
        self.schedulers = [torch.optim.lr_scheduler.ExponentialLR(self.opt, self.config.lr_gamma)]
        return self.opt

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        """pose (B, T, F) -> logits (B, n_speakers), mean over any remaining time steps (T = 64 gives 1)."""
        return self.net(pose.transpose(1, 2)).mean(-1)

    def train_step(self, batch: dict[str, Any], phase: str | None = None) -> dict[str, float]:
        """One cross-entropy update on the batch's poses and speaker ids (``phase`` is ignored); loss and accuracy."""
        batch = self._to(batch)
        self.train()
        self.iteration += 1
        logits = self(batch[self.config.pose_key])
        loss = F.cross_entropy(logits, batch["style"].long())
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.parameters(), self.config.clip)
        self.opt.step()
        acc = (logits.argmax(1) == batch["style"]).float().mean()
        return {"loss_ce": loss.item(), "loss_rec": loss.item(), "acc": acc.item()}

    @torch.no_grad()
    def predict_proba(self, pose: torch.Tensor) -> torch.Tensor:
        """pose (B, T, F) -> p(y|x) (B, n_speakers), the input cast to the parameters' device and dtype."""
        was = self.training
        self.eval()
        w = next(self.parameters())
        try:
            return self(pose.to(w.device, w.dtype)).softmax(-1)
        finally:
            self.train(was)

    def generate(self, pose: torch.Tensor, style: Any = None, n_frames: int | None = None) -> torch.Tensor:
        """The speaker probabilities of ``pose`` (predict_proba); ``style`` and ``n_frames`` are ignored."""
        return self.predict_proba(pose)
