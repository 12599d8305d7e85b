"""PATSDataset: windows, alignment of the modalities, the original loader's strided rule, virtual speakers,
normalisation statistics, samplers and DataLoader workers (pats.dataset, pats.transforms, pats.samplers)."""

from __future__ import annotations

import pickle
import warnings

import h5py
import numpy as np
import pandas as pd
import pytest
import torch
from torch.utils.data import DataLoader

import pats.stats as pstats
from helpers import assert_valid
from pats import Corpus
from pats import skeleton as sk
from pats import transforms as tf
from pats.audio import frame_times_400
from pats.dataset import PATSDataset, available_speakers
from pats.ingest import ingest
from pats.samplers import BalancedBatchSampler, DistributedWindowSampler
from pats.speakers import PATS_SPEAKERS, speaker_id
from pats.stats import compute_stats
from pats.synth import synthesize

# ------------------------------------------------------------------------------------------ sources


class ArraySource:
    """The reader interface (manifest + read) over arrays in memory: exact control of every length."""

    def __init__(self, intervals):
        rows, self.arrays = [], {}
        for n, iv in enumerate(intervals):
            arrays = iv["arrays"]
            T = len(arrays["pose/normalize"])
            rows.append(
                {
                    "interval_id": iv["id"],
                    "speaker": iv["speaker"],
                    "video": f"v{n}",
                    "split": iv.get("split", "train"),
                    "start": float(iv.get("start", 10.0 * n)),
                    "end": float(iv.get("start", 10.0 * n)) + T / 15,
                    "duration": T / 15,
                    "status": "ok",
                    "n_frames": T,
                    "pose_length": T,
                    "log_mel_400_length": len(arrays.get("audio/log_mel_400", ())),
                    "log_mel_512_length": len(arrays.get("audio/log_mel_512", ())),
                    "audio_sr": 44100,
                }
            )
            self.arrays[iv["id"]] = arrays
        self.manifest = pd.DataFrame(rows)

    def read(self, interval_id, key, start=0, stop=None):
        return self.arrays[interval_id][key][start:stop]


def _ramp(n, f):
    """(n, f) rows whose every value is the row number: an item then shows which rows it took."""
    return np.repeat(np.arange(n, dtype=np.float64)[:, None], f, axis=1)


def _interval(iid, speaker, T, a400=None, a512=None, split="train", start=None):
    arrays = {
        "pose/normalize": _ramp(T, 104),
        "audio/log_mel_400": _ramp(a400 or int(T / 15 * 100) - 2, 64),
        "audio/log_mel_512": _ramp(a512 or int(T / 15 * 86), 128),
    }
    iv = {"id": iid, "speaker": speaker, "split": split, "arrays": arrays}
    if start is not None:
        iv["start"] = start
    return iv


@pytest.fixture(scope="module")
def small():
    # speaker a (train): 63, 64, 127, 128, 200 frames; speaker b: 90 (train) and 300 (dev)
    ivs = [_interval(f"a{T}", "a", T) for T in (63, 64, 127, 128, 200)]
    ivs += [_interval("b90", "b", 90), _interval("b300", "b", 300, split="dev")]
    return ArraySource(ivs)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    raw = tmp_path_factory.mktemp("ds_raw")
    synthesize(raw, speakers=3, minutes=3.0, seed=5)  # corden (both arms), lec_cosmic (right), ytch_prof (left)
    out = tmp_path_factory.mktemp("ds_corpus")
    ingest(raw, out, jobs=1)
    assert_valid(out)
    return raw, out


# ------------------------------------------------------------------------------------------ windows


def test_window_counts_non_overlapping_and_with_a_hop(small):
    d = PATSDataset(small, ["a"], window=64)
    # whole windows of 64 frames: 63 -> 0, 64 -> 1, 127 -> 1, 128 -> 2, 200 -> 3
    assert len(d) == 7
    assert d.window_table().groupby("interval_id").size().to_dict() == {"a64": 1, "a127": 1, "a128": 2, "a200": 3}
    h = PATSDataset(small, ["a"], window=64, hop=16)
    # (T - 64) // 16 + 1: 64 -> 1, 127 -> 4, 128 -> 5, 200 -> 9
    assert len(h) == 19
    assert PATSDataset(small, ["a", "b"], window=64).counts() == {"a": 7, "b": 1}
    assert PATSDataset(small, ["b"], split="dev", window=100, hop=50).counts() == {"b": 5}  # 0, 50 ... 200
    assert len(PATSDataset(small, ["a", "b"], split=None)) == 7 + 1 + 4


def test_every_window_lies_inside_one_interval_and_items_have_their_shapes(small):
    d = PATSDataset(small, ["a", "b"], window=64, hop=7)
    table = d.window_table()
    T = small.manifest.set_index("interval_id")["n_frames"]
    assert (table.start_frame >= 0).all() and (table.start_frame + 64 <= table.interval_id.map(T)).all()
    assert (table.start_frame == table.idx * 7).all()
    for i in (0, len(d) // 2, len(d) - 1):
        item = d[i]
        row = table.iloc[i]
        pose = item["pose/normalize"].numpy()
        assert pose.shape == (64, 104) and item["pose/normalize"].dtype == torch.float64  # the source's dtype
        assert np.array_equal(pose[:, 0], np.arange(row.start_frame, row.start_frame + 64))  # the ramp
        assert item["audio/log_mel_400"].shape == (427, 64)  # round(64 / 15 * 100)
        assert item["style"].dtype == torch.int64 and item["style"].shape == ()
        assert item["meta"]["interval_id"] == row.interval_id and item["meta"]["idx"] == row.idx
    assert d.shapes == {"pose/normalize": (64, 104), "audio/log_mel_400": (427, 64)}


def test_drop_joints_mixstage_removes_the_neck_nose_and_eye_columns():
    pose = np.random.default_rng(0).normal(size=(64, 104))
    src = ArraySource([{"id": "x", "speaker": "s", "arrays": {"pose/normalize": pose}}])
    f = PATSDataset(src, ["s"], modalities=("pose/normalize",))[0]["pose/normalize"].numpy()
    m = PATSDataset(src, ["s"], modalities=("pose/normalize",), drop_joints="mixstage")[0]["pose/normalize"].numpy()
    c = PATSDataset(src, ["s"], modalities=("pose/normalize",), drop_joints=[0])[0]["pose/normalize"].numpy()
    assert np.allclose(f, pose)
    assert m.shape == (64, 96) and c.shape == (64, 102)
    # kept joints 1-6 and 10-51: x columns 0-47, then their y columns 48-95
    assert np.array_equal(m[:, 0], f[:, 1]) and np.array_equal(m[:, 5], f[:, 6])
    assert np.array_equal(m[:, 6], f[:, 10]) and np.array_equal(m[:, 47], f[:, 51])
    assert np.array_equal(m[:, 48], f[:, 53]) and np.array_equal(m[:, 54], f[:, 62])
    assert np.array_equal(m[:, 95], f[:, 103])
    for col in (0, 7, 8, 9, 52, 59, 60, 61):
        assert not any(np.array_equal(f[:, col], m[:, j]) for j in range(96))
    assert np.array_equal(c, np.delete(f, [0, 52], axis=1))


# ---------------------------------------------------------------------------------------- alignment


def test_time_mode_audio_frames_are_those_centred_in_the_pose_span(small):
    d = PATSDataset(small, ["a"], hop=13, modalities=("pose/normalize", "audio/log_mel_400"))
    centres = frame_times_400(10_000)
    table = d.window_table()
    for i in range(len(d)):
        item, row = d[i], table.iloc[i]
        got = item["audio/log_mel_400"].numpy()[:, 0].astype(int)  # the ramp: row numbers taken
        t0, t1 = row.start_frame / 15, (row.start_frame + 64) / 15
        inside = np.flatnonzero((centres >= t0 - 1e-9) & (centres < t1 - 1e-9))
        L = small.manifest.set_index("interval_id").loc[row.interval_id, "log_mel_400_length"]
        inside = inside[inside < L]
        assert got[0] == inside[0] and len(got) == 427
        assert set(inside) <= set(got)
        assert (np.diff(got) <= 1).all() and (np.diff(got) >= 0).all()
        assert got[-1] <= inside[-1] + 1  # at most one frame past the span, or the last frame repeated
        assert (got < L).all()


def test_resample_mode_averages_the_audio_frames_of_each_pose_frame(small):
    d = PATSDataset(small, ["a"], hop=9, audio="resample")
    centres = frame_times_400(10_000)
    for i in (0, 3, len(d) - 1):
        item, row = d[i], d.window_table().iloc[i]
        got = item["audio/log_mel_400"].numpy()
        assert got.shape == (64, 64) and d.shapes["audio/log_mel_400"] == (64, 64)
        L = small.manifest.set_index("interval_id").loc[row.interval_id, "log_mel_400_length"]
        for k in (0, 17, 63):
            lo, hi = (row.start_frame + k) / 15, (row.start_frame + k + 1) / 15
            idx = np.flatnonzero((centres >= lo - 1e-9) & (centres < hi - 1e-9))
            idx = idx[idx < L]
            want = idx.mean() if len(idx) else np.argmin(np.abs(centres[:L] - (lo + hi) / 2))
            assert got[k, 0] == pytest.approx(want, abs=1e-4)


def test_all_modalities_of_an_item_cover_the_window_time(synth):
    """Against the generator's truth: the loudness envelope (100 Hz, video time) over the window's span
    follows the item's log_mel_400 energy, and the true wrist follows the item's pose; a 0.5 s shift
    destroys both, and 50 ms (audio) or one pose frame (pose) is measurably worse."""
    raw, out = synth
    c = Corpus(out)
    d = PATSDataset(c, "all", split=None, modalities=("pose/data", "audio/log_mel_400"), hop=32)
    m = c.manifest.set_index("interval_id")
    shifts = (0.0, -0.05, 0.05, -1 / 15, 1 / 15, 0.5)
    energy, pose, loud, true_pose = [], [], {s: [] for s in shifts}, {s: [] for s in shifts}
    table = d.window_table()
    with h5py.File(raw / "truth/truth.h5", "r") as truth:
        for i in range(0, len(d), 2):
            item = d[i]
            meta, row = item["meta"], m.loc[item["meta"]["interval_id"]]
            s = table.iloc[i].start_frame
            assert meta["start"] == pytest.approx(row.start + s / 15, abs=1e-9)
            assert meta["end"] == pytest.approx(row.start + (s + 64) / 15, abs=1e-9)
            g = truth[f"videos/{row.video}"]
            mel = item["audio/log_mel_400"].numpy().astype(np.float64)
            energy.append(np.log(np.exp(mel).sum(axis=1)))
            a0 = int(np.searchsorted(frame_times_400(100_000), s / 15 - 1e-9))
            t_audio = row.start + frame_times_400(a0 + len(mel))[a0:]
            env = g["loudness"][()]
            tp, fps = g["pose"][()], g.attrs["fps"]
            t_pose = meta["start"] + np.arange(64) / 15
            for shift in loud:  # pose: the motion within the window (minus its mean), not the speaker's offset
                loud[shift].append(np.interp((t_audio + shift) * 100, np.arange(len(env)), env))
                x = np.interp((t_pose + shift) * fps, np.arange(len(tp)), tp[:, 3, 0] - tp[:, 0, 0])
                true_pose[shift].append(x - x.mean())
            x = item["pose/data"].numpy()[:, sk.RWRIST]
            pose.append(x - x.mean())
    energy, pose = np.concatenate(energy), np.concatenate(pose)
    r = {s: np.corrcoef(energy, np.concatenate(v))[0, 1] for s, v in loud.items()}
    p = {s: np.corrcoef(pose, np.concatenate(v))[0, 1] for s, v in true_pose.items()}
    assert r[0.0] > 0.9 and r[0.0] > r[0.5] + 0.5 and r[0.0] > max(r[-0.05], r[0.05]) + 0.05, r
    assert p[0.0] > 0.95 and p[0.0] > p[0.5] + 0.5 and p[0.0] > max(p[-1 / 15], p[1 / 15]) + 0.05, p


# ------------------------------------------------------------------------------------------ strided


@pytest.fixture(scope="module")
def pats109():
    """Intervals with the lengths of the real PATS interval cmu0000033570: 109 pose frames, 721
    log_mel_400 rows, 624 log_mel_512 rows; and the T = 292 example of pats-format.md 6.3."""
    return ArraySource(
        [_interval("r109", "noah", 109, a400=721, a512=624), _interval("r292", "noah", 292, a400=1947, a512=1680)]
    )


def test_strided_mode_reproduces_the_original_loaders_window_counts(pats109):
    both = ("pose/normalize", "audio/log_mel_400", "audio/log_mel_512")
    # window_hop=0: pose range(0, 109-64=45, 64) -> 1; log_mel_400 range(0, 721-442=279, 442) -> 1;
    # log_mel_512 range(0, 624-382=242, 382) -> 1.   T=292: pose range(0, 228, 64) -> 4 (0, 64, 128, 192);
    # log_mel_400 range(0, 1505, 442) -> 4; log_mel_512 range(0, 1298, 382) -> 4
    d = PATSDataset(pats109, ["noah"], modalities=both, audio="strided")
    assert d.window_table().groupby("interval_id").size().to_dict() == {"r109": 1, "r292": 4}

    # window_hop=5: pose steps 5 -> range(0, 45, 5) = 9; log_mel_400 step int(5*7)=35 -> range(0, 279, 35) = 8;
    # log_mel_512 step int(5*6)=30 -> range(0, 242, 30) = 9.   T=292: 46 pose starts; 400: ceil(1505/35) = 43;
    # 512: ceil(1298/30) = 44
    def counts(mods):
        return (
            PATSDataset(pats109, ["noah"], modalities=mods, audio="strided", hop=5)
            .window_table()
            .groupby("interval_id")
            .size()
            .to_dict()
        )

    assert counts(("pose/normalize",)) == {"r109": 9, "r292": 46}
    assert counts(("pose/normalize", "audio/log_mel_400")) == {"r109": 8, "r292": 43}
    assert counts(("pose/normalize", "audio/log_mel_512")) == {"r109": 9, "r292": 44}
    assert counts(both) == {"r109": 8, "r292": 43}
    # an item is data[start:start+window:stride] of each modality with its own k-th start
    d = PATSDataset(pats109, ["noah"], modalities=both, audio="strided", hop=5)
    k = 7
    item = d[k]
    assert item["meta"]["idx"] == k
    assert np.array_equal(item["pose/normalize"].numpy()[:, 0], np.arange(35, 99))
    assert np.array_equal(item["audio/log_mel_400"].numpy()[:, 0], np.arange(245, 245 + 442, 7))
    assert np.array_equal(item["audio/log_mel_512"].numpy()[:, 0], np.arange(210, 210 + 382, 6))
    assert {v.shape[0] for k_, v in item.items() if k_ in both} == {64}


def test_strided_mode_on_the_real_pats_interval(shared_data, pats109):
    path = shared_data / "pats/processed/noah/cmu0000033570.h5"
    with h5py.File(path, "r") as f:
        arrays = {k: f[k][()] for k in ("pose/normalize", "audio/log_mel_400", "audio/log_mel_512")}
    src = ArraySource([{"id": "cmu0000033570", "speaker": "noah", "arrays": arrays}])
    d = PATSDataset(src, ["noah"], modalities=tuple(arrays), audio="strided", hop=5)
    assert len(d) == 8
    assert np.allclose(d[3]["audio/log_mel_400"].numpy(), arrays["audio/log_mel_400"][105 : 105 + 442 : 7])


# ----------------------------------------------------------------------------------------- speakers


def test_speaker_ids_and_available_speakers(synth, small):
    assert len(PATS_SPEAKERS) == 25 and PATS_SPEAKERS[0] == "oliver" and PATS_SPEAKERS[24] == "noah"
    assert speaker_id("lec_cosmic") == 15 and speaker_id("lec_cosmic|mirror") == 15 and speaker_id("spk03") == -1
    names = available_speakers(synth[1])
    assert names[:5] == ["corden", "corden|mirror", "corden|leftarm", "corden|rightarm", "corden|botharm"]
    assert len(names) == 15 and "lec_cosmic|botharm" in names and "ytch_prof|mirror" in names
    d = PATSDataset(synth[1], ["ytch_prof", "corden|mirror"])
    item = d[len(d) - 1]
    assert item["style"].item() == 1 and item["speaker_id"].item() == 11
    assert item["meta"]["interval_id"].endswith("|mirror") and item["meta"]["speaker"] == "corden|mirror"
    assert PATSDataset(synth[1], "all").speakers == ["corden", "lec_cosmic", "ytch_prof"]  # PATS order
    with pytest.raises(ValueError, match="'nobody'"):
        PATSDataset(small, ["a", "nobody"])
    with pytest.raises(ValueError, match="unknown speaker transform"):
        PATSDataset(small, ["a|upside"])


# --------------------------------------------------------------------------------------- transforms


def _speed(pose, joint, ref=None):
    x, y = pose[:, joint], pose[:, sk.N_JOINTS + joint]
    if ref is not None:
        x, y = x - pose[:, ref], y - pose[:, sk.N_JOINTS + ref]
    return float(np.hypot(np.diff(x), np.diff(y)).mean())


def test_mirror_twice_is_the_identity_and_swaps_the_wrists(synth):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, 104)).astype(np.float32)
    assert np.array_equal(tf.mirror(tf.mirror(x)), x)
    assert np.array_equal(tf.mirror(x)[:, 0], x[:, 0]) and np.array_equal(tf.mirror(x)[:, 52], x[:, 52])
    assert np.array_equal(tf.mirror(x)[:, sk.LWRIST], -x[:, sk.RWRIST])
    assert np.array_equal(tf.mirror(x, positions=False)[:, sk.LWRIST], x[:, sk.RWRIST])
    base = PATSDataset(synth[1], ["lec_cosmic"], modalities=("pose/normalize",))
    mir = PATSDataset(synth[1], ["lec_cosmic|mirror"], modalities=("pose/normalize",))
    assert len(base) == len(mir) > 3
    for i in range(len(base)):
        b, m = base[i]["pose/normalize"].numpy(), mir[i]["pose/normalize"].numpy()
        assert np.allclose(tf.mirror(m), b)
        assert _speed(m, sk.LWRIST) == pytest.approx(_speed(b, sk.RWRIST), rel=1e-5)
        assert _speed(m, sk.RWRIST) == pytest.approx(_speed(b, sk.LWRIST), rel=1e-5)
    # lec_cosmic gestures with the right arm: its mirror with the left
    rs = np.mean([_speed(mir[i]["pose/normalize"].numpy(), sk.RWRIST) for i in range(len(mir))])
    ls = np.mean([_speed(mir[i]["pose/normalize"].numpy(), sk.LWRIST) for i in range(len(mir))])
    assert ls > 1.5 * rs


@pytest.mark.parametrize("speaker", ["lec_cosmic", "ytch_prof", "corden"])
def test_arm_variants_make_the_chosen_arm_the_one_that_moves(synth, speaker):
    out = synth[1]
    mods = ("pose/normalize", "pose/confidence")
    base = PATSDataset(out, [speaker], modalities=mods, split=None)
    variants = {
        t: PATSDataset(out, [f"{speaker}|{t}"], modalities=mods, split=None) for t in ("rightarm", "leftarm", "botharm")
    }

    def speeds(d, ref):
        r = np.mean(
            [_speed(d[i]["pose/normalize"].numpy(), sk.RWRIST, sk.RSHOULDER if ref else None) for i in range(len(d))]
        )
        l = np.mean(
            [_speed(d[i]["pose/normalize"].numpy(), sk.LWRIST, sk.LSHOULDER if ref else None) for i in range(len(d))]
        )
        return r, l

    br, bl = speeds(base, True)
    r, l = speeds(variants["rightarm"], True)
    assert l == pytest.approx(0.0, abs=1e-3) and r > 0.5 * max(br, bl)  # the left arm is held still
    r, l = speeds(variants["leftarm"], True)
    assert r == pytest.approx(0.0, abs=1e-3) and l > 0.5 * max(br, bl)
    r, l = speeds(variants["rightarm"], False)  # seen from the neck, too
    assert r > 3 * l
    r, l = speeds(variants["leftarm"], False)
    assert l > 3 * r
    r, l = speeds(variants["botharm"], True)
    assert r == pytest.approx(l, rel=1e-4) and r > 0.5 * max(br, bl)
    item, ref = variants["rightarm"][0], base[0]
    for j in (sk.NECK, sk.RSHOULDER, sk.LSHOULDER, sk.NOSE):  # shoulders, neck and head unchanged
        assert np.array_equal(item["pose/normalize"][:, j], ref["pose/normalize"][:, j])
    assert item["pose/confidence"].shape == (64, 104)


def test_the_primary_arm_variants_follow_the_active_arm_exactly():
    """On a made-up interval whose left arm alone moves, rightarm carries the left arm's motion mirrored."""
    T = 80
    rng = np.random.default_rng(3)
    pose = np.zeros((T, 104))
    pose[:, 0], pose[:, 52] = 640, 300
    for j in range(1, 52):
        pose[:, j], pose[:, 52 + j] = rng.normal(0, 50), rng.normal(0, 50)
    moving = np.array([sk.LELBOW, sk.LWRIST, *sk.LEFT_HAND])
    pose[:, moving] += np.sin(np.arange(T) / 5)[:, None] * 30
    src = ArraySource([{"id": "x", "speaker": "s", "arrays": {"pose/normalize": pose}}])
    right = PATSDataset(src, ["s|rightarm"], modalities=("pose/normalize",))[0]["pose/normalize"].numpy()
    base = PATSDataset(src, ["s"], modalities=("pose/normalize",))[0]["pose/normalize"].numpy()
    off = right[:, sk.RWRIST] - right[:, sk.RSHOULDER]
    assert np.allclose(off, -(base[:, sk.LWRIST] - base[:, sk.LSHOULDER]))
    assert np.allclose(np.diff(right[:, sk.LWRIST]), 0)


# -------------------------------------------------------------------------------------------- stats

MODS = ("pose/normalize", "audio/log_mel_400")


def test_stats_equal_numpy_over_the_same_frames(synth):
    out = synth[1]
    c = Corpus(out)
    speakers = ["corden", "lec_cosmic|mirror"]
    stats = compute_stats(c, speakers, MODS, split="train")
    assert stats["pose/normalize"][0].shape == (1, 1, 104) and stats["audio/log_mel_400"][1].shape == (1, 1, 64)
    assert stats["pose/normalize"][0].dtype == np.float32
    d = PATSDataset(c, speakers, split="train", modalities=("pose/normalize",))  # non-overlapping: each frame once
    pose = np.concatenate([d[i]["pose/normalize"].numpy() for i in range(len(d))]).astype(np.float64)
    assert np.allclose(stats["pose/normalize"][0].ravel(), pose.mean(0), rtol=1e-5, atol=1e-3)
    assert np.allclose(stats["pose/normalize"][1].ravel(), pose.var(0), rtol=1e-4, atol=1e-3)
    m = c.manifest
    mel = []
    for name in speakers:
        rows = m[(m.speaker == name.split("|")[0]) & (m.split == "train") & (m.n_frames >= 64)]
        for r in rows.itertuples():
            span = (r.n_frames // 64) * 64 / 15
            a = c.read(r.interval_id, "audio/log_mel_400")
            mel.append(a[frame_times_400(len(a)) < span])
    mel = np.concatenate(mel).astype(np.float64)
    assert np.allclose(stats["audio/log_mel_400"][0].ravel(), mel.mean(0), rtol=1e-5, atol=1e-5)
    assert np.allclose(stats["audio/log_mel_400"][1].ravel(), mel.var(0), rtol=1e-4, atol=1e-5)
    # normalised items of the training set have mean 0 and variance 1
    z = PATSDataset(c, speakers, split="train", modalities=("pose/normalize",), stats=stats, drop_joints="mixstage")
    zp = np.concatenate([z[i]["pose/normalize"].numpy() for i in range(len(z))])
    assert np.allclose(zp.mean(0), 0, atol=1e-3) and np.allclose(zp.var(0), 1, atol=1e-3)
    back = z.denormalize("pose/normalize", z[0]["pose/normalize"])
    assert torch.allclose(back, d[0]["pose/normalize"][:, z._keep], rtol=1e-4, atol=1e-2)


def test_stats_are_cached_reused_and_invalidated_by_a_new_split(synth, monkeypatch):
    out = synth[1]
    speakers = ["ytch_prof"]
    first = compute_stats(out, speakers, MODS)
    path = pstats.stats_path(out, speakers, MODS)
    assert path.parent == out / "stats" and path.is_file()
    with h5py.File(path, "r") as f:
        assert f["pose/normalize/mean"].shape == (1, 1, 104) and f["audio/log_mel_400/var"].shape == (1, 1, 64)
    mtime = path.stat().st_mtime_ns
    calls = []
    real = pstats._compute
    monkeypatch.setattr(pstats, "_compute", lambda *a: calls.append(1) or real(*a))
    again = compute_stats(out, speakers, MODS)
    assert calls == [] and path.stat().st_mtime_ns == mtime
    for key in first:
        assert np.array_equal(first[key][0], again[key][0]) and np.array_equal(first[key][1], again[key][1])
    c = Corpus(out)  # move one training interval to dev: a new file, computed anew
    m = c.manifest
    row = m.index[(m.speaker == "ytch_prof") & (m.split == "train") & (m.n_frames >= 64)][0]
    m.loc[row, "split"] = "dev"
    moved = compute_stats(c, speakers, MODS)
    assert calls == [1]
    assert pstats.stats_path(c, speakers, MODS) != path
    assert not np.allclose(moved["pose/normalize"][0], first["pose/normalize"][0])
    assert pstats.read_stats(path)["pose/normalize"][0].shape == (1, 1, 104)
    assert compute_stats(ArraySource([_interval("q", "s", 70)]), ["s"], MODS)  # no cache folder: computed


def test_muvar_files_read_with_the_same_layout(shared_data):
    stats = pstats.read_stats(shared_data / "pats/muvar/oliver.h5")
    assert stats["pose/normalize"][0].shape == (1, 1, 104) and stats["audio/log_mel_400"][1].shape == (1, 1, 64)


# ----------------------------------------------------------------------------------------- samplers


def _three_speakers(n=(10, 7, 4)):
    ivs = []
    for spk, count in zip("abc", n):
        ivs += [_interval(f"{spk}{i}", spk, 64) for i in range(count)]  # one window each
    return ArraySource(ivs)


@pytest.mark.parametrize("speakers", [["a", "b"], ["a", "b", "c"]])
@pytest.mark.parametrize("batch_size", [3, 4, 7])
def test_balanced_batches(speakers, batch_size):
    d = PATSDataset(_three_speakers(), speakers, modalities=("pose/normalize",))
    styles = d.window_style
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every speaker has at least its per-batch share of windows
        sampler = BalancedBatchSampler(d, batch_size, seed=3, batches=12)
    batches = list(sampler)
    assert len(batches) == 12 and all(len(b) == batch_size for b in batches)
    S = len(speakers)
    totals = np.zeros(S, int)
    for b in batches:
        counts = np.bincount(styles[b], minlength=S)
        assert counts.max() - counts.min() <= 1, counts
        totals += counts
    assert totals.max() - totals.min() <= 1  # the extra places rotate
    drawn = np.concatenate(batches)  # 12 batches draw each speaker's windows at least once
    for s in range(S):  # without replacement until a speaker's windows are exhausted
        n = int((styles == s).sum())
        first = []
        for b in batches:
            mine = [int(i) for i in b if styles[i] == s]
            if len(first) + len(mine) > n:
                break
            first += mine
        assert len(set(first)) == len(first) > 0
        assert set(int(i) for i in drawn if styles[i] == s) == set(np.flatnonzero(styles == s).tolist())
    again = list(BalancedBatchSampler(d, batch_size, seed=3, batches=12))
    assert again == batches
    assert list(BalancedBatchSampler(d, batch_size, seed=4, batches=12)) != batches
    sampler.set_epoch(0)
    assert list(sampler) == batches and list(sampler) != batches  # the next pass is the next epoch


def test_balanced_sampler_names_a_speaker_without_windows(small):
    d = PATSDataset(small, ["a", "b"], split="train", window=91)  # b's only training interval has 90 frames
    with pytest.raises(ValueError, match="'b'"):
        BalancedBatchSampler(d, 4)
    d = PATSDataset(_three_speakers((10, 7, 1)), ["a", "c"], modalities=("pose/normalize",))
    with pytest.warns(UserWarning, match="'c' has 1 windows"):
        BalancedBatchSampler(d, 4)


def test_distributed_ranks_are_disjoint_and_cover_every_window():
    d = PATSDataset(_three_speakers(), ["a", "b", "c"], modalities=("pose/normalize",))
    n = len(d)
    assert n == 21
    for replicas in (1, 2, 4):
        parts = [list(DistributedWindowSampler(d, replicas, r, seed=1)) for r in range(replicas)]
        flat = [i for p in parts for i in p]
        assert sorted(flat) == list(range(n)) and len(set(flat)) == n
        sizes = [len(p) for p in parts]
        assert max(sizes) - min(sizes) <= 1
        assert sizes == [len(DistributedWindowSampler(d, replicas, r)) for r in range(replicas)]
    s = DistributedWindowSampler(d, 2, 0, seed=1)
    e0 = list(s)
    s.set_epoch(1)
    assert list(s) != e0
    s1 = DistributedWindowSampler(d, 2, 1, seed=1)
    s1.set_epoch(1)
    assert sorted(list(s) + list(s1)) == list(range(n))
    assert list(DistributedWindowSampler(d, 2, 1, shuffle=False)) == list(range(1, n, 2))


# -------------------------------------------------------------------------------- workers and memory


def _key(item):
    return item["meta"]["interval_id"], int(item["meta"]["idx"])


def test_dataloader_with_two_workers_gives_the_same_items(synth):
    d = PATSDataset(synth[1], ["corden", "lec_cosmic|leftarm"], split="train", hop=32)
    d = torch.utils.data.Subset(d, range(0, len(d), max(1, len(d) // 24)))

    def collect(workers):
        got = {}
        for batch in DataLoader(d, batch_size=4, num_workers=workers):
            for j, (iid, idx) in enumerate(zip(batch["meta"]["interval_id"], batch["meta"]["idx"].tolist())):
                got[(iid, idx)] = (
                    batch["pose/normalize"][j].double().sum().item(),
                    batch["audio/log_mel_400"][j].double().sum().item(),
                    batch["style"][j].item(),
                )
        return got

    zero, two = collect(0), collect(2)
    assert len(zero) == len(d) and zero.keys() == two.keys()
    for k in zero:
        assert zero[k] == pytest.approx(two[k])


def test_in_memory_and_pickled_datasets_give_the_same_items(synth):
    args = dict(
        speakers=["ytch_prof", "corden|botharm"],
        split=None,
        hop=40,
        modalities=("pose/normalize", "audio/log_mel_400", "audio/silence", "text/tokens"),
    )
    lazy = PATSDataset(synth[1], **args)
    mem = PATSDataset(synth[1], in_memory=True, **args)
    clone = pickle.loads(pickle.dumps(lazy))
    assert mem._sel._mem and lazy._sel._mem is None
    assert len(pickle.dumps(lazy)) < 200_000  # nothing read into the pickle
    for i in range(0, len(lazy), 5):
        a, b, c = lazy[i], mem[i], clone[i]
        for key in args["modalities"]:
            assert torch.equal(a[key], b[key]) and torch.equal(a[key], c[key])
        assert a["meta"] == b["meta"] == c["meta"]
    assert a["text/tokens"].dtype == torch.int64 and a["audio/silence"].shape == (64,)


def test_bad_requests_are_clear_errors(synth, small):
    with pytest.raises(ValueError, match="text/bert"):  # ingest computes no BERT features
        PATSDataset(synth[1], ["corden"], modalities=("pose/normalize", "text/bert"))
    with pytest.raises(ValueError, match="audio must be one of"):
        PATSDataset(small, ["a"], audio="nearest")
    with pytest.raises(ValueError, match="no time axis"):
        PATSDataset(small, ["a"], modalities=("text/words/word",))
    with pytest.raises(ValueError, match="mixstage"):
        PATSDataset(small, ["a"], drop_joints="s2g")
    empty = PATSDataset(small, ["a"], split="test")
    assert len(empty) == 0 and empty.counts() == {"a": 0}
    with pytest.raises(IndexError):
        empty[0]


# -------------------------------------------------------------------------------- whole batches


def _same_batch(a, b, keys):
    for key in keys + ("style", "speaker_id"):
        assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key
    for key in ("interval_id", "speaker"):
        assert list(a["meta"][key]) == list(b["meta"][key])
    for key in ("start", "end", "idx"):
        assert torch.equal(torch.as_tensor(a["meta"][key]), torch.as_tensor(b["meta"][key])), key


@pytest.mark.parametrize("audio", ["time", "resample", "strided"])
def test_a_batch_read_at_once_equals_its_items_collated(synth, audio):
    from torch.utils.data import default_collate

    keys = ("pose/normalize", "pose/confidence", "audio/log_mel_400", "audio/silence", "text/tokens")
    speakers = ["corden", "lec_cosmic|mirror", "ytch_prof|leftarm", "corden|botharm"]
    stats = compute_stats(synth[1], speakers, keys, split=None)
    for in_memory in (False, True):
        d = PATSDataset(
            synth[1],
            speakers,
            split=None,
            modalities=keys,
            hop=9,
            audio=audio,
            drop_joints="mixstage",
            stats=stats,
            in_memory=in_memory,
        )
        idx = np.random.default_rng(3).permutation(len(d))[:40].tolist() + [len(d) - 1, 0, -1]  # last windows: edges
        items = d.__getitems__(idx)
        by_item = default_collate([d[i] for i in idx])
        _same_batch(d.collate(items), by_item, keys)
        _same_batch(default_collate(d.__getitems__(idx)), by_item, keys)  # torch's collate on the batch's items
        _same_batch(d.batch(idx), by_item, keys)


def test_batches_of_a_source_with_read_only_pad_past_the_end_as_items_do(small):
    from torch.utils.data import default_collate

    for audio in ("time", "resample", "strided"):
        d = PATSDataset(
            small,
            ["a", "b"],
            split=None,
            hop=3,
            audio=audio,
            modalities=("pose/normalize", "audio/log_mel_400", "audio/log_mel_512"),
        )
        idx = list(range(len(d)))  # every window, the last ones of each interval past the end of its audio
        _same_batch(d.batch(idx), default_collate([d[i] for i in idx]), d.modalities)


def test_items_keep_the_stored_dtype_unless_a_float_dtype_is_asked(small, synth):
    stats = {"pose/normalize": (np.full((1, 1, 104), 2.0), np.full((1, 1, 104), 4.0))}
    d64 = PATSDataset(small, ["a"], stats=stats)  # arrays of float64
    d32 = PATSDataset(small, ["a"], stats=stats, dtype="float32")
    assert d64.dtypes["pose/normalize"] == np.float64 and d32.dtypes["pose/normalize"] == np.float32
    a, b = d64[3], d32[3]
    assert a["pose/normalize"].dtype == torch.float64 and b["pose/normalize"].dtype == torch.float32
    want = (_ramp(128, 104)[a["meta"]["idx"] * 64 :][:64] - 2.0) / np.sqrt(4.0 + 1e-8)
    assert np.array_equal(a["pose/normalize"].numpy(), want)
    assert torch.allclose(a["pose/normalize"].float(), b["pose/normalize"])
    assert PATSDataset(small, ["a"], dtype=torch.float64).dtypes["audio/log_mel_400"] == np.float64
    ingested = PATSDataset(synth[1], ["corden"], modalities=("pose/normalize", "audio/silence", "text/tokens"))
    assert ingested.dtypes == {"pose/normalize": np.float32, "audio/silence": np.float32, "text/tokens": np.int64}
    with pytest.raises(ValueError, match="float dtype"):
        PATSDataset(small, ["a"], dtype="int32")


def test_workers_hand_over_the_same_batches_kept_or_not(synth):
    d = PATSDataset(
        synth[1],
        ["corden", "ytch_prof|mirror"],
        split=None,
        hop=4,
        drop_joints="mixstage",
        modalities=("pose/normalize", "audio/log_mel_400", "audio/silence"),
    )
    order = np.random.default_rng(0).permutation(len(d))[: 32 * 20].tolist()
    want = [d.batch(order[i : i + 32]) for i in range(0, len(order), 32)]
    loader = d.loader(batch_size=32, sampler=order, num_workers=2)
    assert loader.persistent_workers and loader.collate_fn is d.collate
    for _epoch in range(2):  # the second epoch reuses the workers and their shared memory
        streamed = []
        for got, ref in zip(loader, want):
            _same_batch(got, ref, d.modalities)
            streamed.append(got["pose/normalize"][1:3].clone())
        assert len(streamed) == len(want)
    kept = list(loader)  # every batch held: more than the workers' shared slots
    for got, ref in zip(kept, want):
        _same_batch(got, ref, d.modalities)
    plain = list(DataLoader(d, batch_size=32, sampler=order, num_workers=2))  # torch's default collate
    for got, ref in zip(plain, want):
        _same_batch(got, ref, d.modalities)


def test_chunk_reader_reads_windows_across_chunks_and_scattered_runs(tmp_path):
    import os

    from pats.corpus import _ChunkReader

    path = tmp_path / "chunks.h5"
    rows = np.random.default_rng(0).normal(size=(1000, 64)).astype(np.float32)
    with h5py.File(path, "w", rdcc_nbytes=0) as h5:  # written in parts, another dataset between: several runs
        ds = h5.create_dataset("x", shape=(0, 64), maxshape=(None, 64), chunks=(16, 64), dtype=np.float32)
        other = h5.create_dataset("y", shape=(0, 64), maxshape=(None, 64), chunks=(16, 64), dtype=np.float32)
        for a in range(0, 1000, 300):
            ds.resize(min(a + 300, 1000), axis=0)
            ds[a : a + 300] = rows[a : a + 300]
            other.resize(len(other) + 64, axis=0)
            other[-64:] = 1.0
    with h5py.File(path, "r") as h5:
        reader = _ChunkReader(h5["x"], os.dup(h5.id.get_vfd_handle()))
        assert len(reader.run_row) > 1  # the case where a window's rows are not one byte range
        first = np.array([0, 5, 290, 295, 599, 900, 930])
        out = np.zeros((len(first) + 2, 70, 64), np.float32)
        reader.read_many(first, 70, out, list(range(2, 2 + len(first))))
        for slot, a in enumerate(first.tolist(), start=2):
            assert np.array_equal(out[slot], rows[a : a + 70]), a
        assert not out[:2].any()
        os.close(reader.fd)


def test_a_missing_or_file_path_is_named_as_such(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere: no such folder"):
        PATSDataset(tmp_path / "nowhere", "all")
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(NotADirectoryError, match="file.txt: a file, not a folder"):
        PATSDataset(f, "all")


@pytest.mark.parametrize("split", ["validation", ["train", "val"], []])
def test_an_unknown_split_is_refused_not_an_empty_dataset(small, split):
    with pytest.raises(ValueError, match="split: one of train, dev, test"):
        PATSDataset(small, ["a", "b"], split=split)
    assert len(PATSDataset(small, ["a", "b"], split=["train", "dev"])) == len(
        PATSDataset(small, ["a", "b"], split=None)
    )
