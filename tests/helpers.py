"""Plain helpers the tests share (the shared fixtures are in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import torch

import pats.models as pm
from pats.validate import validate

#: the speakers of the bench_corpus fixture (conftest.py)
BENCH_SPEAKERS = ["corden", "lec_cosmic"]


def assert_valid(corpus: Path) -> None:
    """`pats validate` finds nothing wrong with a corpus a test made."""
    problems = validate(corpus).problems
    assert not problems, "\n".join(map(str, problems))


def tree(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` (relative name -> bytes)."""
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def same_weights(a, b):
    """The last checkpoints of two Mix-StAGE runs (seed 0) hold equal tensors."""
    wa = torch.load(a / "seed0" / "mixstage" / "last.pt", weights_only=True)
    wb = torch.load(b / "seed0" / "mixstage" / "last.pt", weights_only=True)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


# tiny models on random tensors of the documented shapes
T, F_POSE, N_MELS = 64, 96, 64
GAN_MODELS = ["mixstage", "stage", "cmixgan", "s2g", "munit"]
TINY = {"scale": 1 / 16}


def make_batch(B=4, n_speakers=3, M=8, audio_rows=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "audio/log_mel_400": torch.randn(B, audio_rows, N_MELS, generator=g),
        "pose/normalize": torch.randn(B, T, F_POSE, generator=g),
        "style": torch.arange(B) % n_speakers,
        "cluster": torch.randint(0, M, (B, T), generator=g),
    }


def tiny(name, **kw):
    n = kw.pop("n_speakers", 25 if name == "classifier" else 1 if name == "cmixgan" else 3)
    return pm.build(name, preset="cpu", n_speakers=n, **{**TINY, **kw})
