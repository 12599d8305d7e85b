"""`pats.render`: skeleton video frames show a skeleton, and the plots are written."""
from __future__ import annotations

import shutil
import subprocess
import wave

import cv2
import numpy as np
import pytest

from pats import pose
from pats import render
from pats import skeleton as sk

T = 20
PANEL = (240, 200)  # (h, w) of one panel


def _still() -> np.ndarray:
    """A plausible upright pose (52, 2) in pixels: arms down and bent, hands fanned at the wrists."""
    xy = np.zeros((sk.N_JOINTS, 2))
    xy[sk.NECK] = (400, 300)
    xy[sk.NOSE] = (400, 220)
    xy[sk.REYE], xy[sk.LEYE] = (380, 205), (420, 205)
    xy[sk.RSHOULDER], xy[sk.LSHOULDER] = (320, 305), (480, 305)
    xy[sk.RELBOW], xy[sk.LELBOW] = (300, 430), (500, 430)
    xy[sk.RWRIST], xy[sk.LWRIST] = (340, 540), (460, 540)
    for hand, wrist, side in ((sk.LEFT_HAND, sk.LWRIST, 1), (sk.RIGHT_HAND, sk.RWRIST, -1)):
        root = hand[0]
        xy[root] = xy[wrist] + (0, 10)
        for f in range(5):
            angle = np.deg2rad(60 + 15 * f) * side + np.pi / 2 * (1 - side)
            d = np.array([np.cos(angle), np.sin(angle)])
            for k in range(4):
                xy[root + 1 + 4 * f + k] = xy[root] + d * 12 * (k + 1)
    return xy


def _sequence(phase: float = 0.0, amplitude: float = 60.0, raise_left: float = 0.0) -> np.ndarray:
    """(T, 104) `pose/data`: the still pose with the right forearm and hand swinging (and the left
    forearm and hand raised by `raise_left` pixels)."""
    base = _still()
    base[[sk.LWRIST] + list(sk.LEFT_HAND)] += (raise_left / 2, -raise_left)
    kp = np.zeros((T, sk.N_JOINTS, 3))
    moving = [sk.RWRIST] + list(sk.RIGHT_HAND)
    for t in range(T):
        xy = base.copy()
        dx = amplitude * np.sin(2 * np.pi * t / T + phase)
        xy[moving] += (dx, -abs(dx))
        kp[t, :, :2] = xy
    kp[:, :, 2] = 1.0
    return pose.to_pats(kp)[0]


def _read_frames(path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def _not_background(img: np.ndarray) -> np.ndarray:
    return (np.abs(img.astype(np.int16) - np.array(render.BACKGROUND, dtype=np.int16)).max(axis=-1) > 60)


def test_skeleton_frame_draws_the_bones_in_part_colours():
    xy = render.fit(_still(), size=PANEL)
    img = render.skeleton_frame(xy, size=PANEL)
    assert img.shape == (*PANEL, 3) and img.dtype == np.uint8
    assert _not_background(img).sum() > 400
    # the midpoint of the right upper arm is red, of the left upper arm blue
    for joint, parent, channel in ((sk.RELBOW, sk.RSHOULDER, 2), (sk.LELBOW, sk.LSHOULDER, 0)):
        x, y = np.round((xy[joint] + xy[parent]) / 2).astype(int)
        px = img[y, x].astype(int)
        assert px[channel] > 150 and px[channel] - px.min() > 100, px
    assert (img == render.BACKGROUND).all(axis=-1).mean() > 0.8  # mostly background
    faded = render.skeleton_frame(xy, size=PANEL, confidence=np.zeros(52))
    assert _not_background(faded).sum() < _not_background(img).sum()


def test_fit_keeps_aspect_ratio_and_fills_the_canvas():
    xy = _still()
    out = render.fit(np.stack([xy, xy + 50]), size=PANEL, margin=0.1)
    lo, hi = out.reshape(-1, 2).min(axis=0), out.reshape(-1, 2).max(axis=0)
    assert (lo >= -1e-9).all() and hi[0] <= PANEL[1] + 1e-9 and hi[1] <= PANEL[0] + 1e-9
    span_in = np.ptp(np.concatenate([xy, xy + 50]), axis=0)
    span_out = hi - lo
    assert np.allclose(span_out / span_in, (span_out / span_in)[0])  # one scale for x and y
    canvas = np.array([PANEL[1], PANEL[0]])  # (w, h)
    assert np.isclose((span_out / canvas).max(), 0.8)  # the limiting side fills all but the margins
    assert np.allclose((lo + hi) / 2, canvas / 2)  # centred


def test_video_frames_show_a_skeleton_and_the_panels_differ(tmp_path):
    truth, generated = _sequence(0.0), _sequence(np.pi, amplitude=90, raise_left=120)
    out = render.render_video(tmp_path / "v" / "clip.mp4", {"ground truth": truth, "generated": generated},
                              fps=15, size=PANEL)
    assert out.exists() and out.suffix == ".mp4"
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == T
    cap.release()
    frames = _read_frames(out)
    assert len(frames) == T
    expected = list(render.video_frames({"ground truth": truth, "generated": generated}, size=PANEL))
    h, w = frames[0].shape[:2]
    assert (h, w) == expected[0].shape[:2]
    title = h - PANEL[0]
    left = slice(0, PANEL[1])
    right = slice(PANEL[1] + 2, 2 * PANEL[1] + 2)
    fitted = render.fit(np.stack([pose.from_pats(truth), pose.from_pats(generated)]), size=PANEL)
    for t, frame in enumerate(frames):
        body = frame[title:]
        for panel in (left, right):
            assert _not_background(body[:, panel]).sum() > 300  # a skeleton, not a blank panel
        # the pixel at the middle of the left upper arm of the ground truth is drawn (blue)
        x, y = np.round((fitted[0, t, sk.LELBOW] + fitted[0, t, sk.LSHOULDER]) / 2).astype(int)
        patch = body[y - 1: y + 2, x - 1: x + 2].reshape(-1, 3).astype(int)
        assert (patch[:, 0] - patch[:, 2]).max() > 80
        # the decoded frame is close to the frame that was drawn (lossy codec)
        assert np.abs(frame.astype(int) - expected[t].astype(int)).mean() < 6
        # the two panels differ where the poses differ
        diff = np.abs(body[:, left].astype(int) - body[:, right].astype(int)).max(axis=-1) > 60
        assert diff.sum() > 100
    # the animation moves
    assert np.abs(frames[0].astype(int) - frames[T // 4].astype(int)).max(axis=-1).__gt__(60).sum() > 50


def test_frames_are_deterministic():
    panels = {"ground truth": _sequence(), "generated": _sequence(1.0)}
    a = list(render.video_frames(panels, size=PANEL))
    b = list(render.video_frames(panels, size=PANEL))
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and len(a) == T


def test_render_video_without_ffmpeg_keeps_the_silent_video(tmp_path, monkeypatch, caplog):
    wav = _wav(tmp_path / "a.wav")
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    out = render.render_video(tmp_path / "silent.mp4", {"generated": _sequence()}, size=PANEL, audio=wav)
    assert len(_read_frames(out)) == T
    assert "ffmpeg not found" in caplog.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "silent.mp4"]


def test_render_video_calls_ffmpeg_to_mux_and_cleans_up(tmp_path, monkeypatch):
    """With an ffmpeg on PATH (a stand-in that copies the video), the mux call is made and no temporary is left."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "calls.txt"
    fake = bin_dir / "ffmpeg"
    fake.write_text(f'#!/bin/sh\necho "$@" >> {log}\nin=""; for a in "$@"; do last="$a"; done\n'
                    'while [ $# -gt 0 ]; do if [ "$1" = "-i" ] && [ -z "$in" ]; then in="$2"; fi; shift; done\n'
                    'cp "$in" "$last"\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:" + __import__("os").environ.get("PATH", ""))
    wav = _wav(tmp_path / "a.wav")
    out_dir = tmp_path / "out"
    out = render.render_video(out_dir / "talk.mp4", {"generated": _sequence()}, size=PANEL, audio=wav)
    args = log.read_text().split()
    assert str(wav) in args and args[-1] == str(out) and "-c:v" in args
    assert len(_read_frames(out)) == T
    assert [p.name for p in out_dir.iterdir()] == ["talk.mp4"]


def _wav(path, seconds: float = T / 15, sr: int = 16000):
    t = np.arange(int(seconds * sr)) / sr
    pcm = (0.3 * np.sin(2 * np.pi * 220 * t) * 32767).astype(np.int16)
    with wave.open(str(path), "wb") as f:
        f.setnchannels(1)
        f.setsampwidth(2)
        f.setframerate(sr)
        f.writeframes(pcm.tobytes())
    return path


@pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None,
                    reason="ffmpeg/ffprobe not installed: audio muxing is skipped by render_video")
def test_render_video_muxes_the_audio(tmp_path):
    wav = _wav(tmp_path / "a.wav")
    out = render.render_video(tmp_path / "talk.mp4", {"ground truth": _sequence(), "generated": _sequence(1.0)},
                              size=PANEL, audio=wav)
    probe = subprocess.run(["ffprobe", "-v", "error", "-show_entries", "stream=codec_type", "-of", "csv=p=0",
                            str(out)], capture_output=True, text=True, check=True)
    kinds = probe.stdout.split()
    assert "audio" in kinds and "video" in kinds
    assert len(_read_frames(out)) == T
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.wav", "talk.mp4"]  # no temporary left


def _assert_picture(path, shape=None):
    assert path.exists()
    img = cv2.imread(str(path))
    assert img is not None
    if shape is not None:
        assert img.shape[:2] == shape
    assert img.reshape(-1, 3).std(axis=0).max() > 10  # not uniform
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20
    return img


def test_heatmap_grid_colours_cells_by_value(tmp_path):
    names = ["oliver", "seth", "conan", "ellen"]
    m = np.arange(16, dtype=float).reshape(4, 4) / 15
    m[1, 2] = np.nan
    out = render.heatmap_grid(tmp_path / "h" / "grid.png", m, names, names, title="style x content", cell=60)
    img = _assert_picture(out)
    # cells are 60 px: the image holds the grid, and the low and high corners differ in colour
    assert img.shape[0] > 4 * 60 and img.shape[1] > 4 * 60
    again = render.heatmap_grid(tmp_path / "again.png", m, names, names, title="style x content", cell=60)
    assert np.array_equal(cv2.imread(str(again)), img)
    with pytest.raises(ValueError):
        render.heatmap_grid(tmp_path / "bad.png", m, names[:3], names)


def test_heatmap_cells_follow_the_colour_map(tmp_path):
    m = np.array([[0.0, 1.0], [1.0, 0.0]])
    out = render.heatmap_grid(tmp_path / "g.png", m, ["a", "b"], ["a", "b"], cell=80, fmt="{:.0f}")
    img = cv2.imread(str(out))
    low, high = render._colormap(np.array([0.0, 1.0]))
    for colour in (low, high):
        assert (np.abs(img.astype(int) - colour.astype(int)).max(axis=-1) <= 2).sum() > 2 * 60 * 60


def test_tsne_plot_writes_a_scatter_with_a_legend(tmp_path):
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 8, size=(3, 16))
    labels = np.repeat(["oliver", "seth", "conan"], 20)
    feats = centres[np.repeat(np.arange(3), 20)] + rng.normal(0, 1, size=(60, 16))
    out = render.tsne_plot(tmp_path / "t.png", feats, labels, seed=0, size=(400, 560), max_iter=250)
    img = _assert_picture(out, (400, 560))
    for colour in render.palette(3):
        assert (np.abs(img.astype(int) - np.array(colour)).max(axis=-1) <= 3).sum() > 30
    # few points: the perplexity is clipped and it still works
    small = render.tsne_plot(tmp_path / "s.png", feats[:5], labels[:5], size=(300, 400), max_iter=250)
    _assert_picture(small, (300, 400))
    again = render.tsne_plot(tmp_path / "t2.png", feats, labels, seed=0, size=(400, 560), max_iter=250)
    assert np.array_equal(cv2.imread(str(again)), img)  # deterministic for a seed
    assert render.tsne_embed(feats[:2]).shape == (2, 2)


def test_loss_curves_draw_one_polyline_per_curve(tmp_path):
    steps = np.arange(0, 1000, 10)
    curves = {"train": list(zip(steps, 2.0 * np.exp(-steps / 300) + 0.1)),
              "dev": list(zip(steps[::5], 2.2 * np.exp(-steps[::5] / 350) + 0.2))}
    out = render.loss_curves(tmp_path / "c" / "loss.png", curves, size=(360, 540))
    img = _assert_picture(out, (360, 540))
    for colour in render.palette(2):
        assert (np.abs(img.astype(int) - np.array(colour)).max(axis=-1) <= 3).sum() > 100
    assert list(render.nice_ticks(0, 990, 6)) == [0, 200, 400, 600, 800, 1000]
    render.loss_curves(tmp_path / "empty.png", {}, size=(200, 300))
    assert cv2.imread(str(tmp_path / "empty.png")).shape == (200, 300, 3)
