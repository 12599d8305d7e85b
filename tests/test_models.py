"""Tests for pats.models: shapes, gradients, overfitting, style/audio sensitivity, paper parameter counts,
checkpoints and seeding. Random tensors of the documented shapes, small batches and tiny widths."""

import json

import pytest
import torch

import pats.models as pm
from helpers import F_POSE, GAN_MODELS, TINY, T, make_batch, tiny
from pats.models import checkpoint
from pats.models.choices import CHOICES


def calibrate_bn(m, b, n=30):
    """Train-mode forward passes so that BN running statistics match the activations (as after training)."""
    for mod in m.modules():
        if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm):
            mod.momentum = None  # cumulative average
    m.train()
    with torch.no_grad():
        for _ in range(n):
            m.fake(b)


@pytest.mark.parametrize("name", GAN_MODELS)
@pytest.mark.parametrize("audio_rows", [64, 427])
def test_generate_shapes(name, audio_rows):
    m = tiny(name)
    b = make_batch(audio_rows=audio_rows)
    y = m.generate(b["audio/log_mel_400"], b["style"])
    assert y.shape == (4, T, F_POSE)
    if name == "munit":  # style from a pose sequence (any length multiple of 16) or a code
        assert m.generate(b["audio/log_mel_400"], b["pose/normalize"][:, :32]).shape == (4, T, F_POSE)
        assert m.generate(b["audio/log_mel_400"], torch.randn(4, 8)).shape == (4, T, F_POSE)
    assert torch.isfinite(y).all()
    logs = m.train_step(b)
    assert "loss_rec" in logs or "loss_d" in logs
    assert all(isinstance(v, float) for v in logs.values())


def test_blocks_shapes():
    from pats.models import blocks

    x = torch.randn(2, 96, 64)
    assert blocks.PatchDiscriminator(96, 8)(x).shape == (2, 12)
    assert blocks.UNet1D(16)(torch.randn(2, 16, 64)).shape == (2, 16, 64)
    assert blocks.AudioEncoder((4, 8, 16), 16)(torch.randn(2, 64, 64), 64).shape == (2, 16, 64)
    assert blocks.PoseStyleEncoder(96, 5, (8,) * 6)(x).shape == (2, 5)
    assert blocks.SubGenerators(20, 16, 96, 3)(torch.randn(2, 20, 64)).shape == (2, 3, 96, 64)
    with pytest.raises(ValueError):
        blocks.UNet1D(16)(torch.randn(2, 16, 48))


def test_classifier_shapes_and_step():
    m = tiny("classifier")
    b = make_batch()
    p = m.predict_proba(b["pose/normalize"])
    assert p.shape == (4, 25)
    assert torch.allclose(p.sum(1), torch.ones(4))
    logs = m.train_step(b)
    assert logs["loss_ce"] > 0


@pytest.mark.parametrize("name", GAN_MODELS)
@pytest.mark.parametrize("official", [False, True])
def test_gradients_reach_every_parameter(name, official):
    m = tiny(name, official=official)
    if official and hasattr(m, "g_steps"):
        m.g_steps += 10**6  # curriculum over: the audio path (the pose path is tested with official=False)
    b = make_batch()
    m.train_step(b, phase="d")
    assert all(p.grad is not None for p in m.D.parameters())
    d_zero = [n for n, p in m.D.named_parameters() if not p.grad.abs().sum() > 0]
    if m.config.gan == "l1":  # sign gradients of the last bias can cancel exactly: |s - 1| + |s - 0|
        d_zero = [n for n in d_zero if n != "net.4.bias"]
    assert not d_zero
    m.train_step(b, phase="g")
    g_missing = [
        n for n, p in m.named_parameters() if not n.startswith("D.") and (p.grad is None or not p.grad.abs().sum() > 0)
    ]
    if official and hasattr(m, "g_steps"):  # the curriculum leaves the pose encoder out once it is over
        g_missing = [n for n in g_missing if not n.startswith("pose_enc.")]
    if name == "stage":  # M = 1: phi = softmax of one logit = 1 and L_mix = 0, so H is dead, as in the code
        g_missing = [n for n in g_missing if not n.startswith("H.")]
    assert not g_missing


def test_classifier_gradients():
    m = tiny("classifier")
    m.train_step(make_batch())
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in m.parameters())


@pytest.mark.parametrize("name", GAN_MODELS + ["classifier"])
def test_overfits_one_batch(name):
    """150 G updates (each with its adversarial term against the current D) on one fixed batch, lr 1e-2.
    (With D updates interleaved, the GAN game slows a tiny model's memorisation of a fixed batch too much
    for a fast test; D learning is tested in test_discriminator_learns.)"""
    torch.manual_seed(0)
    phase = "g" if name != "classifier" else None
    m = tiny(name, lr=1e-2 if name != "classifier" else 3e-3)
    b = make_batch(B=4)
    t = torch.linspace(0, 6.28, T)
    g = torch.Generator().manual_seed(1)
    latent = torch.stack([torch.sin((k + 1) * t[None] + torch.rand(4, 1, generator=g) * 6) for k in range(4)], -1)
    b["pose/normalize"] = latent @ torch.randn(4, F_POSE, generator=g)  # pose-like: smooth, low rank
    key = "loss_rec" if name != "classifier" else "loss_ce"
    first = None
    last = []
    for _ in range(150):
        logs = m.train_step(b, phase=phase)
        if key in logs:
            first = logs[key] if first is None else first
            last.append(logs[key])
    assert sum(last[-10:]) / 10 < 0.5 * first, (first, last[-10:])


@pytest.mark.parametrize("name", ["mixstage", "s2g"])
def test_discriminator_learns(name):
    m = tiny(name, lr=1e-2)
    b = make_batch()
    losses = [m.train_step(b, phase="d")["loss_d"] for _ in range(30)]
    assert sum(losses[-5:]) / 5 < 0.7 * losses[0]


def _style_and_audio_matter(m, a):
    """Assert that another speaker id and other audio each change m's output; returns the output for id 0."""
    y0 = m.generate(a, torch.zeros(4, dtype=torch.long))
    y1 = m.generate(a, torch.ones(4, dtype=torch.long))
    assert (y0 - y1).abs().max() > 1e-3 * y0.abs().max()
    y2 = m.generate(a + torch.randn_like(a), torch.zeros(4, dtype=torch.long))
    assert (y0 - y2).abs().max() > 1e-3 * y0.abs().max()
    return y0


@pytest.mark.parametrize("name", ["mixstage", "stage"])
def test_style_and_audio_change_output(name):
    m = tiny(name)
    b = make_batch()
    calibrate_bn(m, b)
    a = b["audio/log_mel_400"]
    y0 = _style_and_audio_matter(m, a)
    # transfer with per-frame ids equals the per-window id when constant; deterministic
    y3 = m.generate(a, torch.zeros(4, T, dtype=torch.long))
    assert torch.equal(y0, y3)
    # style as soft weights: one-hot weights equal the id lookup
    y4 = m.generate(a, torch.nn.functional.one_hot(torch.ones(4, dtype=torch.long), 3).float())
    assert torch.allclose(m.generate(a, torch.ones(4, dtype=torch.long)), y4, atol=1e-5)


def test_single_speaker_models_depend_on_audio():
    for name in ("cmixgan", "s2g"):
        m = tiny(name)
        calibrate_bn(m, make_batch())
        a = make_batch()["audio/log_mel_400"]
        y = m.generate(a)
        assert (y - m.generate(a + torch.randn_like(a))).abs().max() > 1e-3 * y.abs().max()


def _count(m, prefixes):
    return sum(pm.count_parameters(m, p) for p in prefixes)


INFERENCE = ["audio_enc", "unet", "H", "G", "S"]


def test_paper_parameter_counts():
    """Reference 3.10 (inference path, unused modules omitted): matched exactly; tested within 2 %."""

    def close(a, b):
        assert abs(a - b) <= 0.02 * b, (a, b)

    m = pm.build("mixstage", preset="paper", n_speakers=8, device="meta")
    close(_count(m, INFERENCE), 14_377_496)
    close(pm.count_parameters(m, "audio_enc"), 3_912_384)
    close(pm.count_parameters(m, "unet"), 2_696_192)
    close(pm.count_parameters(m, "H"), 1_193_992)
    close(pm.count_parameters(m, "G"), 6_574_848)
    close(pm.count_parameters(m, "style_enc"), 537_240)
    close(pm.count_parameters(m, "pose_enc"), 402_048)
    close(pm.count_parameters(m, "D"), 190_657)
    s = pm.build("stage", preset="paper", n_speakers=8, device="meta")
    close(_count(s, INFERENCE), 8_622_705)
    cm = pm.build("cmixgan", preset="paper", device="meta")
    close(_count(cm, ["audio_enc", "unet", "H", "G"]), 14_300_000)  # ref 1: "about 14.3 M", style removed
    g = pm.build("s2g", preset="paper", device="meta")
    close(pm.count_parameters(g) - pm.count_parameters(g, "D"), 7_422_752)
    c = pm.build("classifier", preset="paper", n_speakers=25, device="meta")
    close(pm.count_parameters(c), 544_267)
    # exact, so a regression in any layer shows
    assert _count(m, INFERENCE) == 14_377_496 and _count(s, INFERENCE) == 8_622_705


def test_cpu_preset_is_smaller_same_structure():
    p = pm.build("mixstage", preset="paper", n_speakers=4, device="meta")
    c = pm.build("mixstage", preset="cpu", n_speakers=4, device="meta")
    assert [n for n, _ in p.named_parameters()] == [n for n, _ in c.named_parameters()]
    assert pm.count_parameters(c) < pm.count_parameters(p) / 20


@pytest.mark.parametrize("name", GAN_MODELS + ["classifier"])
def test_save_load_identical(tmp_path, name):
    m = tiny(name)
    b = make_batch()
    m.train_step(b)
    pt, js = checkpoint.save(m, tmp_path / "ck")
    meta = json.loads(js.read_text())
    assert meta["name"] == name
    state = torch.load(pt, weights_only=True)
    assert all(torch.is_tensor(v) for v in state.values())
    m2 = checkpoint.load(tmp_path / "ck")
    if name == "classifier":
        assert torch.equal(m.predict_proba(b["pose/normalize"]), m2.predict_proba(b["pose/normalize"]))
    else:
        a = b["audio/log_mel_400"]
        assert torch.equal(m.generate(a, b["style"]), m2.generate(a, b["style"]))


def test_a_setting_the_model_has_not_is_an_error_naming_its_settings():
    with pytest.raises(ValueError, match=r"s2g has no setting M; its settings: .*\bgan\b"):
        pm.build("s2g", M=8)
    with pytest.raises(ValueError, match=r"mixstage has no setting gann"):
        pm.build("mixstage", gann="l1")
    with pytest.raises(ValueError, match=r"stage has no setting M \(M is fixed at 1\)"):
        pm.build("stage", M=8)
    with pytest.raises(ValueError, match=r"s2g has no setting d_input \(d_input is fixed at 'velocity'\)"):
        pm.build("s2g", d_input="pose")
    with pytest.raises(ValueError, match=r"mixstage: joint is one of 'loss', 'curriculum', not 'lossy'"):
        pm.build("mixstage", joint="lossy")
    # the fixed value itself is accepted, as bench passes n_speakers=1 to every single-speaker model
    assert pm.build("cmixgan", n_speakers=1, **TINY).config.n_speakers == 1
    assert pm.build("stage", n_speakers=2, **TINY).config.M == 1


def test_every_config_field_default_is_the_documented_one():
    from pats.models.config import CONFIGS

    for name, cls in CONFIGS.items():
        c = cls()
        assert c.preset == "paper" and c.scale == 1.0 and c.official is False, name
    assert CONFIGS["mixstage"]().d_input == "pose" and CONFIGS["s2g"]().d_input == "velocity"
    assert CONFIGS["munit"]().d_input == "pose" and CONFIGS["munit"]().mlp_dim == 256
    assert pm.config_for("munit", preset="cpu").mlp_dim == 32  # 256 x 1/8
    # the cpu preset scales every width field of a model, and only those it has
    cpu, paper = pm.config_for("mixstage", preset="cpu"), pm.config_for("mixstage", preset="paper")
    assert (cpu.width, cpu.ndf, cpu.audio_widths, cpu.M, cpu.style_dim) == (32, 8, (8, 16, 32), 8, 10)
    assert (paper.width, paper.pose_widths) == (256, (64, 64, 128, 128, 256, 256))


def test_a_checkpoint_from_before_the_typed_configs_loads(tmp_path):
    m = tiny("s2g", n_speakers=1)
    pt, js = checkpoint.save(m, tmp_path / "ck")
    meta = json.loads(js.read_text())
    # the old format: every model's width keys, the model's name, no fixed-field knowledge
    meta["config"].update(name="s2g", pose_widths=[4, 4], style_widths=[4, 4], widths=[4], munit_dim=4)
    js.write_text(json.dumps(meta))
    old = checkpoint.load(tmp_path / "ck")
    assert old.config == m.config
    meta["config"]["frobnicate"] = 3
    js.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"ck\.json: not a config of s2g .*frobnicate"):
        checkpoint.load(tmp_path / "ck")


@pytest.mark.parametrize("name", GAN_MODELS)
def test_seed_determinism(name):
    b = make_batch()
    m1, m2, m3 = tiny(name, seed=5), tiny(name, seed=5), tiny(name, seed=6)
    s1, s2, s3 = m1.state_dict(), m2.state_dict(), m3.state_dict()
    assert all(torch.equal(s1[k], s2[k]) for k in s1)
    assert any(not torch.equal(s1[k], s3[k]) for k in s1 if s1[k].is_floating_point())
    l1 = [m1.train_step(b) for _ in range(3)]
    l2 = [m2.train_step(b) for _ in range(3)]
    assert l1 == l2


@pytest.mark.parametrize("mixture", ["onehot", "soft"])
def test_the_d_step_sees_the_fakes_the_g_step_is_trained_on(mixture):
    # with a one-hot training mixture the G step's output is built from the k-means labels; a D trained on
    # the softmax(H) blend instead separates the two at once and its verdict on the G step's output is void
    m = tiny("mixstage", mixture=mixture)
    b = make_batch()
    m.eval()
    with torch.no_grad():
        _, g_fake = m.g_losses(b)
        d_fake = m.fake(b)
        blend = m.generate(b["audio/log_mel_400"], b["style"])
    assert torch.allclose(d_fake, g_fake, atol=1e-6)
    if mixture == "onehot":
        assert (d_fake - blend).abs().max() > 1e-3


def test_mixstage_needs_labels():
    m = tiny("mixstage")
    b = make_batch()
    del b["cluster"]
    with pytest.raises(ValueError, match="k-means"):
        m.train_step(b, phase="g")
    m.priors = lambda pose: torch.zeros(pose.shape[:2], dtype=torch.long)
    assert "loss_mix" in m.train_step(b, phase="g")


def test_choices_documented():
    from pats.models.choices import SETTINGS
    from pats.models.config import default, settable

    for key, c in CHOICES.items():
        assert {"paper", "code", "models"} <= set(c)
        # a setting's default lives in the model's config; fixed behaviour says which the toolkit has
        assert ("default" in c) == (key not in SETTINGS and key not in settable("classifier") + ("cmixgan_M",))
    for key in SETTINGS:  # the defaults follow the paper, or the code where the paper is silent
        c = CHOICES[key]
        assert default("mixstage", key) == (c["paper"] if c["paper"] is not None else c["code"]), key
    off = pm.build("mixstage", n_speakers=3, official=True, **TINY).config
    assert off.gan == "l1" and off.mixture == "soft" and off.joint == "curriculum"
    assert off.d_input == "velocity" and off.gan_lambda == "ramp"
    d = pm.build("mixstage", n_speakers=3, **TINY).config
    assert d.gan == "log" and d.mixture == "onehot" and d.joint == "loss" and d.d_input == "pose"


def test_gan_lambda_ramp():
    from pats.models.base import gan_lambda

    assert gan_lambda("ramp", 301) == 1.0
    assert gan_lambda("ramp", 302) == pytest.approx(1.1)
    assert gan_lambda("ramp", 3011) == pytest.approx(2.0)
    assert gan_lambda("ramp", 10**6) == 2.0
    assert gan_lambda("constant", 10**6) == 1.0


# ------------------------------------------------------------------------------------------ k-means priors


class _Source:
    """The reader interface (manifest + read) over arrays in memory."""

    def __init__(self, intervals):
        import numpy as np
        import pandas as pd

        rows, self.arrays = [], {}
        for n, (iid, spk, pose) in enumerate(intervals):
            T = len(pose)
            rows.append(
                {
                    "interval_id": iid,
                    "speaker": spk,
                    "video": f"v{n}",
                    "split": "train",
                    "start": 10.0 * n,
                    "end": 10.0 * n + T / 15,
                    "duration": T / 15,
                    "status": "ok",
                    "n_frames": T,
                    "pose_length": T,
                    "log_mel_400_length": 0,
                    "log_mel_512_length": 0,
                    "audio_sr": 44100,
                }
            )
            self.arrays[iid] = {"pose/normalize": pose.astype(np.float32)}
        self.manifest = pd.DataFrame(rows)

    def read(self, interval_id, key, start=0, stop=None):
        return self.arrays[interval_id][key][start:stop]


def test_kmeans_priors_cached(tmp_path, monkeypatch):
    import numpy as np

    from pats.models import priors

    rng = np.random.default_rng(0)
    # two speakers, each holding still in one of two far-apart poses: 2 clusters must separate them
    ivs = [("a0", "a", rng.normal(0, 1, (300, 104)) + 50), ("b0", "b", rng.normal(0, 1, (300, 104)) - 50)]
    src = _Source(ivs)
    p = priors.compute_priors(src, ["a", "b"], M=2, cache_dir=tmp_path)
    f = tmp_path / "kmeans" / "a_b.h5"
    assert f.is_file()
    import h5py

    with h5py.File(f) as h:
        assert h[priors.key(2)].shape == (2, 240)
    # a second call reads the cache (no dataset is built)
    monkeypatch.setattr("pats.dataset.PATSDataset", None)
    q = priors.compute_priors(src, ["a", "b"], M=2, cache_dir=tmp_path)
    assert np.array_equal(p.centers, q.centers)
    # the two speakers' frames fall in different clusters
    keep = np.setdiff1d(np.arange(104), [0, 7, 8, 9, 52, 59, 60, 61])
    la = p.labels(src.arrays["a0"]["pose/normalize"][None, :, keep])
    lb = p.labels(src.arrays["b0"]["pose/normalize"][None, :, keep])
    assert la.shape == (1, 300)
    assert len(set(la.ravel())) == 1 and len(set(lb.ravel())) == 1 and la[0, 0] != lb[0, 0]


def test_priors_features_and_model_hook():
    import numpy as np

    from pats.models import priors

    pose = np.zeros((1, 3, 96))
    pose[0, 1, 0] = 3.0
    pose[0, 1, 48] = 4.0
    f = priors.features(pose)
    assert f.shape == (3, 240)
    assert f[1, 192] == 5.0 and f[0, 96:].sum() == 0  # speed of joint 0 at frame 1; first frame velocity 0
    pr = priors.Priors(np.random.default_rng(0).normal(size=(8, 240)))
    m = tiny("mixstage")
    m.priors = pr
    b = make_batch()
    del b["cluster"]
    assert "loss_mix" in m.train_step(b, phase="g")


def test_munit_style_and_audio_change_output():
    m = tiny("munit")
    b = make_batch()
    for _ in range(3):
        m.train_step(b, phase="g")  # also fills the per-speaker style codes
    assert (m.speaker_counts[:3] > 0).all()
    a = b["audio/log_mel_400"]
    _style_and_audio_matter(m, a)
    ys = m.generate(a, b["pose/normalize"].flip(0))  # transfer from another window's pose
    assert (ys - m.generate(a, b["pose/normalize"])).abs().max() > 1e-3 * ys.abs().max()


def test_schedules_and_epoch_decay():
    m = tiny("mixstage", d_schedule="alternate")
    logs = m.train_step(make_batch())
    assert logs["d_step"] == 1.0 and logs["g_step"] == 1.0
    m = tiny("mixstage")  # coin: exactly one update per call, both kinds occur
    kinds = [m.train_step(make_batch(B=2))["d_step"] for _ in range(12)]
    assert set(kinds) == {0.0, 1.0}
    lr0 = m.opt_g.param_groups[0]["lr"]
    m.end_epoch()
    assert m.opt_g.param_groups[0]["lr"] == pytest.approx(0.99 * lr0)
    assert m.opt_d.param_groups[0]["lr"] == pytest.approx(0.99 * lr0)


def test_official_curriculum_starts_on_the_pose_path():
    m = tiny("mixstage", official=True)
    b = make_batch()
    m.train_step(b, phase="g")  # g_steps = 0: threshold 0, the pose content path for sure
    assert all(p.grad is None for p in m.audio_enc.parameters())
    assert any(p.grad is not None for p in m.pose_enc.parameters())
    assert int(m.g_steps) == 1 and "loss_joint" not in m.train_step(b, phase="g")


def test_unknown_names_are_errors():
    with pytest.raises(ValueError):
        pm.build("nope")
    with pytest.raises(ValueError):
        pm.build("s2g", preset="huge")
    with pytest.raises(ValueError):
        tiny("mixstage", gan="wgan").train_step(make_batch(), phase="d")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", GAN_MODELS + ["classifier"])
def test_cuda(name):
    m = tiny(name, device="cuda")
    b = make_batch()
    logs = m.train_step(b)
    assert all(v == v for v in logs.values())
    if name != "classifier":
        assert m.generate(b["audio/log_mel_400"], b["style"]).device.type == "cuda"


@pytest.mark.parametrize("audio", ["resample", "time"])
def test_trains_on_a_patsdataset_batch(audio):
    """End to end: PATSDataset items (drop_joints='mixstage') -> k-means labels -> train_step / generate."""
    import numpy as np
    from torch.utils.data import DataLoader

    from pats.dataset import PATSDataset
    from pats.models import priors

    rng = np.random.default_rng(0)
    src = _Source([("a0", "a", rng.normal(0, 1, (200, 104))), ("b0", "b", rng.normal(0, 1, (200, 104)))])
    for iid in src.arrays:
        src.arrays[iid]["audio/log_mel_400"] = rng.normal(0, 1, (1400, 64)).astype(np.float32)
    src.manifest["log_mel_400_length"] = 1400
    ds = PATSDataset(
        src,
        ["a", "b"],
        modalities=("pose/normalize", "audio/log_mel_400"),
        window=64,
        hop=16,
        drop_joints="mixstage",
        audio=audio,
    )
    b = next(iter(DataLoader(ds, batch_size=4, shuffle=True)))
    assert b["pose/normalize"].shape == (4, 64, 96)
    pr = priors.Priors(rng.normal(size=(8, 240)))
    b["cluster"] = torch.from_numpy(pr.labels(b["pose/normalize"]))
    m = tiny("mixstage", n_speakers=2)
    assert "loss_rec" in m.train_step(b, phase="g")
    assert m.generate(b["audio/log_mel_400"], b["style"]).shape == (4, 64, 96)


def test_released_kmeans_priors_give_the_official_mode_labels(shared_data):
    import h5py
    import numpy as np

    from pats import metrics as pmet
    from pats.models import priors

    files = sorted((shared_data / "pats" / "kmeans").glob("*.h5"))
    assert files
    with h5py.File(shared_data / "pats/processed/noah/cmu0000033570.h5", "r") as h5:
        pose = h5["pose/normalize"][()]  # (109, 104): the real released pose
    windows = np.stack([pose[0:64], pose[40:104]])
    for path in files:
        pri = priors.read_priors(path, M=8)
        assert pri.feats == priors.OFFICIAL_FEATS == ("pose", "velocity") and pri.centers.shape == (8, 192)
        assert pri.name == f"{path}:{priors.key(8, feats=priors.OFFICIAL_FEATS)}"
        labels = pmet.mode_labels(windows, pri)  # the 104 columns, the mask dropped by mode_labels
        assert labels.shape == (2, 64) and labels.dtype == np.int64 and ((labels >= 0) & (labels < 8)).all()
        # by hand: nearest centre of pose + velocity (0 on each window's first frame) of the 96 kept columns
        keep = np.setdiff1d(np.arange(104), [0, 7, 8, 9, 52, 59, 60, 61])
        w = windows[:, :, keep]
        f = np.concatenate([w, np.concatenate([np.zeros((2, 1, 96)), np.diff(w, axis=1)], axis=1)], axis=-1)
        d = ((f[:, :, None, :] - pri.centers[None, None]) ** 2).sum(-1)
        assert np.array_equal(labels, d.argmin(-1))
        with pytest.raises(ValueError, match=r"centers/8_pose_velocity_0_7_8_9_pose_normalize are 192 wide.*98"):
            pri.labels(np.zeros((1, 64, 98)))
        with pytest.raises(ValueError, match=r"192 wide, but pose\+velocity\+speed .* 240 wide.*read_priors"):
            priors.Priors(pri.centers).labels(w)  # the fitting default's features: a clear error, not numpy's
    with pytest.raises(ValueError, match="no centers/4_"):
        priors.read_priors(files[0], key_name="centers/4_pose_0_7_8_9_pose_normalize")


def test_compute_priors_reads_a_released_cache_for_the_official_features(shared_data, tmp_path, monkeypatch):
    import shutil

    import numpy as np

    from pats.models import priors

    (tmp_path / "kmeans").mkdir()
    shutil.copy(shared_data / "pats/kmeans/oliver.h5", tmp_path / "kmeans/oliver.h5")
    monkeypatch.setattr("pats.dataset.PATSDataset", None)  # nothing is fitted: the cache answers
    pri = priors.compute_priors(None, ["oliver"], M=8, cache_dir=tmp_path, feats=priors.OFFICIAL_FEATS)
    assert pri.centers.shape == (8, 192) and pri.feats == ("pose", "velocity")
    assert np.array_equal(pri.centers, priors.read_priors(shared_data / "pats/kmeans/oliver.h5").centers)
    assert priors.parse_key(priors.key(8)) == (8, priors.FEATS, (0, 7, 8, 9), "pose/normalize")
