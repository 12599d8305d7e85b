"""The audio encoder's layer 8 (``audio_layer8``): the official "wide" geometry against a reference built from
torch primitives, "wide" against "narrow" in eval and in training, the setting in ``build`` and checkpoints."""

import json

import pytest
import torch
import torch.nn as nn
import torch.nn.functional as F

import pats.models as pm
from helpers import TINY, make_batch, tiny
from pats.models import checkpoint
from pats.models.blocks import AudioEncoder

WIDTHS, OUT, N_MELS, T = (4, 8, 16), 16, 64, 64


def official_reference(widths=WIDTHS, out_channels=OUT):
    """The official arrangement: 8 x (Conv2d, BatchNorm2d, LeakyReLU(0.2)), padding int((k - s) / 2) per axis,
    so layer 8's (3, 8) kernel gets padding (1, 3)."""
    a, b, c = widths
    specs = [
        (1, a, (3, 3), 1, (1, 1)),
        (a, a, (4, 4), 2, (1, 1)),
        (a, b, (3, 3), 1, (1, 1)),
        (b, b, (4, 4), 2, (1, 1)),
        (b, c, (3, 3), 1, (1, 1)),
        (c, c, (4, 4), 2, (1, 1)),
        (c, c, (3, 3), 1, (1, 1)),
        (c, out_channels, (3, 8), 1, (1, 3)),
    ]
    layers = []
    for cin, cout, k, s, pad in specs:
        layers += [nn.Conv2d(cin, cout, k, s, pad), nn.BatchNorm2d(cout), nn.LeakyReLU(0.2)]
    return nn.Sequential(*layers)


def reference_forward(net, audio, n_frames):
    """The conv stack, then (after the last BN and activation) the bilinear resize to (n_frames, 1)."""
    x = net(audio.unsqueeze(1))
    return F.interpolate(x, size=(n_frames, 1), mode="bilinear", align_corners=False).squeeze(-1)


def copy_into(dst: nn.Module, src: nn.Module):
    """Load src's parameters and buffers into dst, matched by position (the two register them in one order)."""
    s = src.state_dict()
    dst.load_state_dict(dict(zip(dst.state_dict().keys(), s.values())), strict=True)


def train_steps(forward, module, batches, target):
    """SGD steps on the MSE of forward(audio) to target (train mode); returns the outputs of every step."""
    module.train()
    opt = torch.optim.SGD(module.parameters(), lr=0.1)
    outs = []
    for audio in batches:
        y = forward(audio)
        loss = ((y - target) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        outs.append(y.detach())
    return outs


def _batches(n=2, B=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(B, T, N_MELS, generator=g) for _ in range(n)], torch.randn(B, OUT, T, generator=g)


def test_wide_training_step_matches_the_official_arrangement():
    torch.manual_seed(0)
    enc = AudioEncoder(WIDTHS, OUT, N_MELS, "wide")
    ref = official_reference()
    copy_into(ref, enc)
    assert enc.net[7].conv.padding == (1, 3)
    batches, target = _batches()
    got = train_steps(lambda a: enc(a, T), enc, batches, target)
    want = train_steps(lambda a: reference_forward(ref, a, T), ref, batches, target)
    for g, w in zip(got, want):  # the second output is computed with the updated weights
        torch.testing.assert_close(g, w)
    for (name, g), w in zip(enc.state_dict().items(), ref.state_dict().values()):
        torch.testing.assert_close(g, w, msg=name)  # weights after the steps and the BN running statistics

    narrow = AudioEncoder(WIDTHS, OUT, N_MELS, "narrow")
    torch.manual_seed(0)
    ref = official_reference()
    copy_into(narrow, ref)
    first = train_steps(lambda a: narrow(a, T), narrow, batches[:1], target)[0]
    assert not torch.allclose(first, want[0], atol=1e-3)  # the check above tells the geometries apart


def test_geometries_agree_in_eval_and_differ_in_training():
    torch.manual_seed(0)
    wide, narrow = AudioEncoder(WIDTHS, OUT, N_MELS, "wide"), AudioEncoder(WIDTHS, OUT, N_MELS, "narrow")
    batches, _ = _batches(n=5)
    wide.train()
    with torch.no_grad():
        for a in batches:  # non-trivial running statistics
            wide(a, T)
    narrow.load_state_dict(wide.state_dict())
    a = batches[0]
    wide.eval(), narrow.eval()
    with torch.no_grad():
        torch.testing.assert_close(wide(a, T), narrow(a, T))
        assert wide(a, 427).shape == narrow(a, 427).shape == (4, OUT, 427)
        wide.train(), narrow.train()
        assert (wide(a, T) - narrow(a, T)).abs().max() > 0.05  # BN batch statistics over 7 columns vs 1


def test_unknown_geometry_is_refused():
    with pytest.raises(ValueError, match="audio_layer8"):
        AudioEncoder(WIDTHS, OUT, N_MELS, "valid")


@pytest.mark.parametrize("name", ["mixstage", "stage", "cmixgan", "s2g"])
def test_build_selects_the_geometry(name):
    for kw, geometry, pad in [
        ({"official": True}, "wide", (1, 3)),
        ({}, "wide", (1, 3)),
        ({"audio_layer8": "narrow"}, "narrow", (1, 0)),
        ({"official": True, "audio_layer8": "narrow"}, "narrow", (1, 0)),
    ]:
        m = pm.build(name, n_speakers=1 if name == "cmixgan" else 3, **TINY, **kw)
        assert m.config.audio_layer8 == geometry
        assert m.audio_enc.net[7].conv.padding == pad
    assert pm.config_for(name, official=True).audio_layer8 == "wide"


def _weights(path):
    state = torch.load(path, weights_only=True)
    state.pop(checkpoint.RNG_KEY)
    return state


def test_checkpoint_loads_into_the_other_geometry(tmp_path):
    b = make_batch()
    a, style = b["audio/log_mel_400"], b["style"]
    wide = tiny("mixstage", official=True)
    wide.train_step(b, phase="g")
    checkpoint.save(wide, tmp_path / "wide")
    narrow = tiny("mixstage", official=True, audio_layer8="narrow")
    narrow.load_state_dict(_weights(tmp_path / "wide.pt"), strict=True)
    assert torch.equal(wide.generate(a, style), narrow.generate(a, style))  # eval mode: the same output
    checkpoint.save(narrow, tmp_path / "narrow")
    back = tiny("mixstage", official=True)
    back.load_state_dict(_weights(tmp_path / "narrow.pt"), strict=True)
    assert torch.equal(back.generate(a, style), wide.generate(a, style))
    assert checkpoint.load(tmp_path / "wide").config.audio_layer8 == "wide"
    assert checkpoint.load(tmp_path / "narrow").audio_enc.net[7].conv.padding == (1, 0)


def test_checkpoint_from_before_the_setting_loads_as_narrow(tmp_path):
    m = tiny("s2g", audio_layer8="narrow")
    _, js = checkpoint.save(m, tmp_path / "old")
    meta = json.loads(js.read_text())
    del meta["config"]["audio_layer8"]
    js.write_text(json.dumps(meta))
    old = checkpoint.load(tmp_path / "old")
    assert old.config.audio_layer8 == "narrow" and old.audio_enc.net[7].conv.padding == (1, 0)
