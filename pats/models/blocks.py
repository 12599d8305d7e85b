"""Shared building blocks for the gesture models (paper Sec. 4.5; the official src/model/layers.py).

All blocks take explicit channel widths so that a preset can scale every width together.
Tensors are channel-first inside the blocks: pose (B, C, T), audio spectrogram (B, 1, T_a, F).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F


class ConvNormAct(nn.Module):
    """Conv -> norm -> activation (the official ``ConvNormRelu``). ``downsample`` selects k4 s2; padding int((k - s) / 2)."""

    def __init__(
        self,
        cin: int,
        cout: int,
        dim: int = 1,
        kernel: int | tuple[int, ...] = 3,
        stride: int = 1,
        padding: int | tuple[int, ...] | None = None,
        groups: int = 1,
        downsample: bool = False,
        norm: str | None = "bn",
        act: str | None = "lrelu",
    ) -> None:
        super().__init__()
        if downsample:
            kernel, stride = 4, 2
        if padding is None:
            if isinstance(kernel, tuple):
                padding = tuple(int((k - stride) / 2) for k in kernel)
            else:
                padding = int((kernel - stride) / 2)
        conv: Callable[..., nn.Conv1d | nn.Conv2d] = nn.Conv1d if dim == 1 else nn.Conv2d  # their size types differ
        self.conv = conv(cin, cout, kernel, stride, padding, groups=groups)
        if norm == "bn":
            self.norm: nn.Module = (nn.BatchNorm1d if dim == 1 else nn.BatchNorm2d)(cout)
        elif norm == "in":
            self.norm = (nn.InstanceNorm1d if dim == 1 else nn.InstanceNorm2d)(cout, affine=True)
        else:
            self.norm = nn.Identity()
        self.act = {"lrelu": nn.LeakyReLU(0.2), "relu": nn.ReLU(), None: nn.Identity()}[act]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, cin, T) -> (B, cout, T / stride) with the default padding; dim 2: (B, cin, H, W) -> (B, cout, H', W')."""
        return self.act(self.norm(self.conv(x)))


AUDIO_LAYER8 = ("wide", "narrow")


class AudioEncoder(nn.Module):
    """E_a^c (the official ``AudioEncoder``): 2-D conv stack on (B, T_a, n_mels), output (B, C_out, T_pose).

    Layer 8 has a (3, F/8) kernel (F/8 = 8 frequency columns for 64 mels), then the output is resized
    bilinearly (align_corners False) to (T_pose, 1) after the layer's BN and LeakyReLU. ``layer8``:

    - ``"wide"`` (the official code): frequency padding (F/8 - 1) // 2 = 3, so 7 columns, BN over all 7;
      the resize to width 1 samples exactly the centre column, the only one that sees every frequency bin.
    - ``"narrow"``: frequency padding 0, only that centre column is computed (it saves 0.15 of the 2.08 GFLOP of
      a Mix-StAGE inference window at the paper widths).

    The weights have the same shapes in both, so a checkpoint loads into either. In eval mode (same weights
    and running statistics) both give the same output; in training they differ, because BN takes its batch
    statistics over the 7 columns in "wide" and over the one column in "narrow".
    Works for any T_a (64 resampled/strided rows, or the 427 rows of the "time" alignment).
    """

    def __init__(
        self, widths: Sequence[int] = (64, 128, 256), out_channels: int = 256, n_mels: int = 64, layer8: str = "wide"
    ) -> None:
        super().__init__()
        if layer8 not in AUDIO_LAYER8:
            raise ValueError(f"audio_layer8: one of {AUDIO_LAYER8}, not {layer8!r}")
        a, b, c = widths
        kf = n_mels // 8
        pad_f = (kf - 1) // 2 if layer8 == "wide" else 0
        self.net = nn.Sequential(
            ConvNormAct(1, a, 2),
            ConvNormAct(a, a, 2, downsample=True),
            ConvNormAct(a, b, 2),
            ConvNormAct(b, b, 2, downsample=True),
            ConvNormAct(b, c, 2),
            ConvNormAct(c, c, 2, downsample=True),
            ConvNormAct(c, c, 2),
            ConvNormAct(c, out_channels, 2, kernel=(3, kf), padding=(1, pad_f)),
        )

    def forward(self, audio: torch.Tensor, n_frames: int) -> torch.Tensor:
        """(B, T_a, n_mels) -> (B, out_channels, n_frames)."""
        x = self.net(audio.unsqueeze(1))  # (B, C, T_a/8, 7 or 1)
        x = F.interpolate(x, size=(n_frames, 1), mode="bilinear", align_corners=False)
        return x.squeeze(-1)


class PoseEncoder(nn.Module):
    """E_p^c (the official ``PoseEncoder``): 6 k3 s1 ConvNormAct layers, (B, F, T) -> (B, widths[-1], T)."""

    def __init__(self, in_feats: int = 96, widths: Sequence[int] = (64, 64, 128, 128, 256, 256)) -> None:
        super().__init__()
        chans = (in_feats,) + tuple(widths)
        self.net = nn.Sequential(*[ConvNormAct(i, o) for i, o in zip(chans[:-1], chans[1:])])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_feats, T) -> (B, widths[-1], T)."""
        return self.net(x)


class UNet1D(nn.Module):
    """1-D U-Net (the official ``UNet1D``): 2 pre-convs, ``depth`` k4 s2 downs, nearest-x2 ups with additive skips."""

    def __init__(self, channels: int = 256, depth: int = 5) -> None:
        super().__init__()
        self.depth = depth
        self.pre = nn.Sequential(ConvNormAct(channels, channels), ConvNormAct(channels, channels))
        self.down = nn.ModuleList([ConvNormAct(channels, channels, downsample=True) for _ in range(depth)])
        self.up = nn.ModuleList([ConvNormAct(channels, channels) for _ in range(depth)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, T) -> (B, C, T), T a multiple of 2 ** depth."""
        if x.shape[-1] % (2**self.depth):
            raise ValueError(f"UNet1D: length {x.shape[-1]} is not a multiple of {2**self.depth}")
        x = self.pre(x)
        skips = [x]
        for d in self.down:
            x = d(x)
            skips.append(x)
        skips.pop()  # the bottleneck itself is not a skip
        for u in self.up:
            x = F.interpolate(x, scale_factor=2, mode="nearest") + skips.pop()
            x = u(x)
        return x


class PoseStyleEncoder(nn.Module):
    """E_p^s (paper Sec. 4.3): conv stack to N logits (BN + LReLU on the last layer too, as the code), mean over time."""

    def __init__(
        self, in_feats: int = 96, n_speakers: int = 8, widths: Sequence[int] = (64, 64, 128, 128, 256, 256)
    ) -> None:
        super().__init__()
        chans = (in_feats,) + tuple(widths) + (n_speakers,)
        layers = [ConvNormAct(chans[0], chans[1])]
        layers += [ConvNormAct(i, o, downsample=True) for i, o in zip(chans[1:-1], chans[2:])]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """pose (B, in_feats, T) -> speaker logits (B, n_speakers)."""
        return self.net(x).mean(-1)


class ClusterClassifier(nn.Module):
    """H (paper Sec. 4.1): 6 k3 ConvNormAct layers and a 1x1 conv to per-frame mixture logits (B, M, T)."""

    def __init__(self, in_channels: int = 266, channels: int = 256, n_clusters: int = 8, n_layers: int = 6) -> None:
        super().__init__()
        chans = (in_channels,) + (channels,) * n_layers
        self.net = nn.Sequential(
            *[ConvNormAct(i, o) for i, o in zip(chans[:-1], chans[1:])], nn.Conv1d(channels, n_clusters, 1)
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(B, in_channels, T) -> mixture logits (B, n_clusters, T)."""
        return self.net(z)


class SubGenerators(nn.Module):
    """M sub-generators as grouped convs (paper Eq. 2): 4 k3 layers of width C and a 1x1 output layer each.

    Input (B, C_in, T); returns (B, M, out_feats, T), one output per sub-generator.
    """

    def __init__(
        self, in_channels: int = 266, channels: int = 256, out_feats: int = 96, n_gen: int = 8, n_layers: int = 4
    ) -> None:
        super().__init__()
        self.m, self.out_feats = n_gen, out_feats
        chans = (in_channels,) + (channels,) * n_layers
        self.net = nn.Sequential(
            *[ConvNormAct(i * n_gen, o * n_gen, groups=n_gen) for i, o in zip(chans[:-1], chans[1:])],
            nn.Conv1d(channels * n_gen, out_feats * n_gen, 1, groups=n_gen),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(B, in_channels, T) -> (B, n_gen, out_feats, T)."""
        y = self.net(z.repeat(1, self.m, 1))
        return y.view(y.shape[0], self.m, self.out_feats, y.shape[-1])


class PatchDiscriminator(nn.Module):
    """D (the official ``Speech2Gesture_D``, src/model/speech2gesture.py): PatchGAN-1D, (B, F, 64) -> (B, 12) raw scores."""

    def __init__(self, in_feats: int = 96, ndf: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv1d(in_feats, ndf, 4, 2, 1),
            nn.LeakyReLU(0.2),
            ConvNormAct(ndf, 2 * ndf, kernel=4, stride=2, padding=1),
            ConvNormAct(2 * ndf, 4 * ndf, kernel=4, stride=1, padding=1),
            nn.Conv1d(4 * ndf, 1, 4, 1, 0),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_feats, T) -> patch scores (B, T / 4 - 4)."""
        return self.net(x).squeeze(1)


def velocity(y: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Frame differences with a zero first frame (the official ``get_velocity``, src/model/gan.py)."""
    d = torch.diff(y, dim=dim)
    shape = list(y.shape)
    shape[dim] = 1
    return torch.cat([y.new_zeros(shape), d], dim=dim)


def scaled(widths: Iterable[int], scale: float) -> tuple[int, ...]:
    """Channel widths times ``scale``, rounded, at least 1 (how a preset scales a model's widths)."""
    return tuple(max(1, int(round(w * scale))) for w in widths)
