"""MUNIT (Huang et al. 2018) adapted to audio -> pose (paper Sec. 5.1; docs/models.md). The paper gives only "1-D convolutions,
the loss functions retained"; the adaptation below is ours (docs/models.md):

- content encoders (audio: 64 mel channels; pose: 96) = MUNIT's: conv k7 + 2 stride-2 k4 convs, InstanceNorm,
  ReLU, reflect padding, + 4 residual blocks; the audio content is resized to the pose content's length;
- pose style encoder = conv k7 + 4 stride-2 convs (no norm) + global average pool + 1x1 conv to 8;
- decoder = 4 AdaIN residual blocks (AdaIN parameters from a 3-layer MLP on the style code) + 2 x [nearest
  x2, conv k5, LayerNorm, ReLU] + conv k7 to 96, no tanh (z-space data);
- D = 3-scale 1-D PatchGAN on poses, LSGAN; Adam 1e-4, betas (0.5, 0.999), weight decay 1e-4; a D update
  then a G update per step;
- G losses: gan_w 1 on dec(c_audio, s ~ N(0, I)); L1 audio->pose against the paired pose (dec(c_audio,
  E_s(Y))) with weight recon_x_w = 10 ("rec"); L1 pose->pose recon_x (10); content recon (1) and style
  recon (1) of the random-style translation; no audio reconstruction (cross-modal, paper 4.2).
- Inference: the style code is E_s(a pose sequence of the target speaker), or for an int speaker id the
  running mean of E_s over that speaker's training windows (buffer ``speaker_codes``).
"""

from __future__ import annotations

from typing import Any, cast

import torch
import torch.nn as nn
import torch.nn.functional as F

from .base import GANModel, default_n_frames
from .config import MUNITConfig


def _conv(cin: int, cout: int, k: int, s: int = 1, norm: str | None = "in", act: str | None = "relu") -> nn.Sequential:
    """Reflect padding, conv k (stride s), optional InstanceNorm ('in') or LayerNorm ('ln'), optional ReLU."""
    layers: list[nn.Module] = [nn.ReflectionPad1d((k - s) // 2 if s > 1 else k // 2), nn.Conv1d(cin, cout, k, s)]
    if norm == "in":
        layers.append(nn.InstanceNorm1d(cout, affine=False))
    elif norm == "ln":
        layers.append(nn.GroupNorm(1, cout))  # MUNIT's LayerNorm: over (C, T) per sample, per-channel affine
    if act == "relu":
        layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ResBlock(nn.Module):
    """Two k3 convs with a skip; with ``norm='adain'`` their norm is AdaIN with ``params`` set by the Decoder."""

    def __init__(self, c: int, norm: str = "in") -> None:
        super().__init__()
        self.a = _conv(c, c, 3, norm=norm if norm != "adain" else None)
        self.b = _conv(c, c, 3, norm=norm if norm != "adain" else None, act=None)
        self.adain = norm == "adain"
        self.params: torch.Tensor | None = None  # (B, 4C) for AdaIN: w1, b1, w2, b2

    def _ad(self, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return F.instance_norm(x) * w[..., None] + b[..., None]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, T) -> (B, C, T)."""
        if not self.adain:
            return x + self.b(self.a(x))
        w1, b1, w2, b2 = cast(torch.Tensor, self.params).chunk(4, dim=1)  # set by Decoder.forward
        h = self.a[1](self.a[0](x))
        h = F.relu(self._ad(h, w1, b1))
        h = self.b[1](self.b[0](h))
        return x + self._ad(h, w2, b2)


class ContentEncoder(nn.Module):
    """MUNIT's content encoder: conv k7, ``n_down`` stride-2 convs, ``n_res`` residual blocks (InstanceNorm)."""

    def __init__(self, cin: int, dim: int = 64, n_down: int = 2, n_res: int = 4) -> None:
        super().__init__()
        layers: list[nn.Module] = [_conv(cin, dim, 7)]
        for _ in range(n_down):
            layers.append(_conv(dim, 2 * dim, 4, 2))
            dim *= 2
        layers += [ResBlock(dim) for _ in range(n_res)]
        self.net, self.out_dim = nn.Sequential(*layers), dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, cin, T) -> content (B, out_dim, T / 2 ** n_down)."""
        return self.net(x)


class StyleEncoder(nn.Module):
    """MUNIT's style encoder: conv k7, ``n_down`` stride-2 convs (no norm), global average pool, 1x1 conv."""

    def __init__(self, cin: int, dim: int = 64, style_dim: int = 8, n_down: int = 4) -> None:
        super().__init__()
        layers = [_conv(cin, dim, 7, norm=None)]
        for i in range(n_down):
            nd = dim * 2 if i < 2 else dim
            layers.append(_conv(dim, nd, 4, 2, norm=None))
            dim = nd
        self.net = nn.Sequential(*layers)
        self.out = nn.Conv1d(dim, style_dim, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, cin, T) -> style code (B, style_dim)."""
        return self.out(self.net(x).mean(-1, keepdim=True)).squeeze(-1)


class Decoder(nn.Module):
    """MUNIT's decoder: AdaIN residual blocks (parameters from an MLP on the style code), ``n_up`` x2 upsamplings."""

    def __init__(
        self, dim: int, out_feats: int = 96, style_dim: int = 8, mlp_dim: int = 256, n_up: int = 2, n_res: int = 4
    ) -> None:
        super().__init__()
        self.res = nn.ModuleList([ResBlock(dim, "adain") for _ in range(n_res)])
        ups: list[nn.Module] = []
        for _ in range(n_up):
            ups += [nn.Upsample(scale_factor=2, mode="nearest"), _conv(dim, dim // 2, 5, norm="ln")]
            dim //= 2
        ups.append(_conv(dim, out_feats, 7, norm=None, act=None))
        self.up = nn.Sequential(*ups)
        n_ad = sum(_n_adain(r) for r in self.res)
        self.mlp = nn.Sequential(
            nn.Linear(style_dim, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, n_ad)
        )

    def forward(self, content: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        """content (B, dim, T), style code (B, style_dim) -> pose (B, out_feats, T * 2 ** n_up)."""
        p = self.mlp(style)
        i = 0
        for r in self.res:
            n = _n_adain(r)
            r.params = p[:, i : i + n]
            i += n
        x = content
        for r in self.res:
            x = r(x)
        return self.up(x)


class MsDiscriminator(nn.Module):
    """MUNIT's multi-scale 1-D PatchGAN: ``n_scales`` discriminators, each on the input average-pooled once more."""

    def __init__(self, cin: int = 96, dim: int = 64, n_layers: int = 4, n_scales: int = 3) -> None:
        super().__init__()
        nets = []
        for _ in range(n_scales):
            layers: list[nn.Module] = []
            d, c = dim, cin
            for _ in range(n_layers):
                layers += [nn.Conv1d(c, d, 4, 2, 1), nn.LeakyReLU(0.2)]
                c, d = d, d * 2
            layers.append(nn.Conv1d(c, 1, 1))
            nets.append(nn.Sequential(*layers))
        self.nets = nn.ModuleList(nets)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, cin, T) -> raw patch scores per scale, (B, T / 16) then (B, T / 32), ..."""
        outs = []
        for i, n in enumerate(self.nets):
            outs.append(n(x).squeeze(1))
            if i + 1 < len(self.nets):
                x = F.avg_pool1d(x, 3, 2, 1, count_include_pad=False)
        return outs


def _n_adain(r: nn.Module) -> int:
    """The AdaIN parameters (w1, b1, w2, b2) an adain ResBlock takes: 4 x its channels."""
    return 4 * cast(nn.Conv1d, cast(ResBlock, r).a[1]).out_channels


def n_dtype(m: MUNIT) -> torch.dtype:
    """The dtype of MUNIT's per-speaker window counts (the buffer ``speaker_counts``)."""
    return m.speaker_counts.dtype


class MUNIT(GANModel):
    name = "munit"

    config: MUNITConfig
    speaker_codes: torch.Tensor  # buffers: the running mean style code and window count of each speaker
    speaker_counts: torch.Tensor

    def __init__(self, config: MUNITConfig | None = None) -> None:
        super().__init__()
        cfg = MUNITConfig() if config is None else config
        self._setup(cfg)
        assert cfg.mlp_dim is not None  # MUNITConfig resolves None from the scale
        dim, out_feats, style_dim = cfg.munit_dim, cfg.out_feats, cfg.style_dim
        self.enc_a = ContentEncoder(cfg.n_mels, dim)
        self.enc_p = ContentEncoder(out_feats, dim)
        self.enc_s = StyleEncoder(out_feats, dim, style_dim)
        self.dec = Decoder(self.enc_p.out_dim, out_feats, style_dim, cfg.mlp_dim)
        self.D = MsDiscriminator(out_feats, dim)
        for mod in self.modules():
            if isinstance(mod, (nn.Conv1d, nn.Linear)) and not any(mod is m for m in self.D.modules()):
                nn.init.kaiming_normal_(mod.weight, a=0, mode="fan_in")
                if mod.bias is not None:  # every G conv and linear has one
                    nn.init.zeros_(mod.bias)
        self.register_buffer("speaker_codes", torch.zeros(cfg.n_speakers, style_dim))
        self.register_buffer("speaker_counts", torch.zeros(cfg.n_speakers))
        self.configure_optimizers()

    def g_modules(self) -> list[nn.Module]:
        """The audio and pose content encoders, the style encoder and the decoder."""
        return [self.enc_a, self.enc_p, self.enc_s, self.dec]

    def _content_audio(self, audio: torch.Tensor, T: int) -> torch.Tensor:
        c = self.enc_a(audio.transpose(1, 2))
        return F.interpolate(c, size=T // 4, mode="linear", align_corners=False)

    def _rand_style(self, B: int, like: torch.Tensor) -> torch.Tensor:
        return self._randn(B, self.config.style_dim).to(like.device, like.dtype)

    def fake(self, batch: dict[str, Any]) -> torch.Tensor:
        """The audio -> pose translation with a random style (B, T, F): what D sees as fake."""
        pose = batch[self.config.pose_key]
        c = self._content_audio(batch[self.config.audio_key], pose.shape[1])
        return self.dec(c, self._rand_style(pose.shape[0], pose)).transpose(1, 2)

    def g_losses(self, batch: dict[str, Any]) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The weighted reconstruction terms (and the speakers' style codes updated); the random-style translation."""
        cfg = self.config
        pose = batch[cfg.pose_key]
        B, T = pose.shape[:2]
        y = pose.transpose(1, 2)
        c_a = self._content_audio(batch[cfg.audio_key], T)
        c_p, s_p = self.enc_p(y), self.enc_s(y)
        if "style" in batch:
            with torch.no_grad():
                sid = batch["style"].long()
                sums = torch.zeros_like(self.speaker_codes).index_add_(0, sid, s_p.detach())
                n = torch.zeros_like(self.speaker_counts).index_add_(0, sid, torch.ones_like(sid, dtype=n_dtype(self)))
                total = self.speaker_counts + n
                upd = (self.speaker_codes * self.speaker_counts[:, None] + sums) / total.clamp(min=1)[:, None]
                self.speaker_codes.copy_(torch.where((n > 0)[:, None], upd, self.speaker_codes))
                self.speaker_counts.copy_(total.clamp(max=1000))  # a running mean over the latest ~1000 windows
        s_r = self._rand_style(B, pose)
        y_ap = self.dec(c_a, s_p)  # audio -> pose with the pose's own style (paired)
        y_pp = self.dec(c_p, s_p)  # pose -> pose
        y_ar = self.dec(c_a, s_r)  # audio -> pose with a random style (the GAN input)
        terms = {
            "rec": cfg.recon_x_w * (y_ap - y).abs().mean(),
            "recon_x": cfg.recon_x_w * (y_pp - y).abs().mean(),
            "recon_c": cfg.recon_c_w * (self.enc_p(y_ar) - c_a).abs().mean(),
            "recon_s": cfg.recon_s_w * (self.enc_s(y_ar) - s_r).abs().mean(),
        }
        self._last_rec = terms["rec"].detach() / cfg.recon_x_w
        return terms, y_ar.transpose(1, 2)

    def _g_step(self, batch: dict[str, Any], lam: float) -> dict[str, float]:
        out = super()._g_step(batch, lam * self.config.gan_w)
        out["loss_rec"] = float(self._last_rec)  # the unweighted L1 audio->pose reconstruction
        return out

    @torch.no_grad()
    def generate(self, audio: torch.Tensor, style: Any, n_frames: int | None = None) -> torch.Tensor:
        """style: a (B, T', 96) pose sequence of the target speaker, a (B, style_dim) code, or int speaker ids
        (the mean training style code of that speaker)."""
        was = self.training
        self.eval()
        try:
            audio = audio.to(self.device)
            B, T = audio.shape[0], n_frames or default_n_frames(audio.shape[1])
            s = torch.as_tensor(style, device=self.device)
            if s.is_floating_point() and s.dim() == 3:
                s = self.enc_s(s.transpose(1, 2))
            elif not s.is_floating_point():
                s = self.speaker_codes[s.expand(B) if s.dim() == 0 else s]
            y = self.dec(self._content_audio(audio, T), s).transpose(1, 2)
        finally:
            self.train(was)
        return y
