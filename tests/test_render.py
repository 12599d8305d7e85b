"""`pats.render`: skeleton video frames show a skeleton, videos are H.264 with their audio, and the plots are written."""

from __future__ import annotations

import logging
import re
import shutil
import subprocess
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import pytest
import soundfile as sf

import rawcorpus as rc
from pats import pose, render
from pats import skeleton as sk
from pats.corpus import Corpus
from pats.ingest import ingest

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
    return np.abs(img.astype(np.int16) - np.array(render.BACKGROUND, dtype=np.int16)).max(axis=-1) > 60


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
    out = render.render_video(
        tmp_path / "v" / "clip.mp4", {"ground truth": truth, "generated": generated}, fps=15, size=PANEL
    )
    assert out.exists() and out.suffix == ".mp4"
    cap = cv2.VideoCapture(str(out))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == T
    cap.release()
    frames = _read_frames(out)
    assert len(frames) == T
    expected = list(render.video_frames({"ground truth": truth, "generated": generated}, size=PANEL))
    h, w = frames[0].shape[:2]
    assert (h, w) == expected[0].shape[:2]
    title = render.VIDEO_TITLE_HEIGHT
    left = slice(0, PANEL[1])
    right = slice(PANEL[1] + 2, 2 * PANEL[1] + 2)
    fitted = render.fit(np.stack([pose.from_pats(truth), pose.from_pats(generated)]), size=PANEL)
    for t, frame in enumerate(frames):
        body = frame[title : title + PANEL[0]]
        for panel in (left, right):
            assert _not_background(body[:, panel]).sum() > 300  # a skeleton, not a blank panel
        # the pixel at the middle of the left upper arm of the ground truth is drawn (blue)
        x, y = np.round((fitted[0, t, sk.LELBOW] + fitted[0, t, sk.LSHOULDER]) / 2).astype(int)
        patch = body[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).astype(int)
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


# ------------------------------------------------------------------------------------- encoded video

FPS = 15


def _ffmpeg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", *args], capture_output=True)


def _probe(path) -> dict:
    """What `ffmpeg -i` says of a file: its duration (s) and its video and audio stream lines."""
    text = _ffmpeg("-i", str(path)).stderr.decode()
    h, m, s = re.search(r"Duration: (\d+):(\d+):([\d.]+)", text).groups()
    streams = re.findall(r"Stream #\d+:\d+.*?: (Video|Audio): (.*)", text)
    return {
        "duration": int(h) * 3600 + int(m) * 60 + float(s),
        "video": [d for kind, d in streams if kind == "Video"],
        "audio": [d for kind, d in streams if kind == "Audio"],
    }


def _decoded_frames(path, width: int, height: int) -> np.ndarray:
    """Every frame of the video as (n, h, w, 3) BGR, decoded by ffmpeg."""
    res = _ffmpeg("-i", str(path), "-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "bgr24", "pipe:1")
    assert res.returncode == 0, res.stderr.decode()
    return np.frombuffer(res.stdout, np.uint8).reshape(-1, height, width, 3)


def _decoded_audio(path, sr: int, channels: int = 1) -> np.ndarray:
    res = _ffmpeg("-i", str(path), "-map", "0:a:0", "-f", "f32le", "-ac", str(channels), "-ar", str(sr), "pipe:1")
    assert res.returncode == 0, res.stderr.decode()
    return np.frombuffer(res.stdout, np.float32).reshape(-1, channels)


def _top_boxes(path) -> list[str]:
    """The types of the top-level MP4 boxes, in file order."""
    data, out, i = Path(path).read_bytes(), [], 0
    while i + 8 <= len(data):
        size, kind = int.from_bytes(data[i : i + 4], "big"), data[i + 4 : i + 8].decode("latin-1")
        if size == 1:
            size = int.from_bytes(data[i + 8 : i + 16], "big")
        out.append(kind)
        if size < 8:
            break
        i += size
    return out


def _best_lag(x: np.ndarray, y: np.ndarray, max_lag: int) -> tuple[int, float]:
    """The shift of y against x (samples) where their normalised correlation peaks, and the peak."""
    n = min(len(x), len(y)) - 2 * max_lag
    a = x[max_lag : max_lag + n]
    best = (0, -1.0)
    for lag in range(-max_lag, max_lag + 1):
        b = y[max_lag + lag : max_lag + lag + n]
        r = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12))
        best = max(best, (lag, r), key=lambda v: v[1])
    return best


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    """A one-interval corpus ingested from a raw folder whose audio is gated noise (and one interval without audio)."""
    root = tmp_path_factory.mktemp("ingested")
    raw = root / "raw"
    raw.mkdir()
    rc.video(raw, "v1", 4.0)
    rc.video(raw, "deaf", 2.0, words=False)
    (raw / "audio" / "deaf.wav").unlink()
    rc.table(
        raw,
        [("i1", "oliver", "test", "1.0", "3.5", "v1"), ("i2", "seth", "test", "0.0", "2.0", "deaf")],
        {"v1": 30.0, "deaf": 30.0},
    )
    ingest(raw, root / "corpus", jobs=1)
    return raw, Corpus(root / "corpus")


def test_render_video_is_h264_faststart_with_the_interval_audio_in_sync(ingested, tmp_path):
    raw, corpus = ingested
    source = render.audio_source(corpus, "i1", raw)
    assert source == (raw / "audio" / "v1.wav", 1.0)  # a per-video file: the interval starts 1 s into it
    first = 8  # the window starts at frame 8 of the interval
    pose_px = corpus.read("i1", "pose/data")[first : first + T]
    out_dir = tmp_path / "v"
    out = render.render_video(
        out_dir / "i1.mp4",
        {"ground truth": pose_px, "generated": pose_px[::-1]},
        fps=FPS,
        size=PANEL,
        audio=source[0],
        audio_offset=source[1] + first / FPS,
        speaker="oliver",
    )
    assert [p.name for p in out_dir.iterdir()] == ["i1.mp4"]  # no temporary left
    info = _probe(out)
    assert len(info["video"]) == 1 and info["video"][0].startswith("h264") and "yuv420p" in info["video"][0]
    assert f"{FPS} fps" in info["video"][0]
    assert len(info["audio"]) == 1 and info["audio"][0].startswith("aac") and "48000 Hz" in info["audio"][0]
    assert abs(info["duration"] - T / FPS) < 0.05
    boxes = _top_boxes(out)
    assert boxes.index("moov") < boxes.index("mdat")  # +faststart: a browser can start before the end
    expected = list(
        render.video_frames({"ground truth": pose_px, "generated": pose_px[::-1]}, size=PANEL, speaker="oliver")
    )
    h, w = expected[0].shape[:2]
    frames = _decoded_frames(out, w, h)
    assert len(frames) == T and len(_read_frames(out)) == T
    assert all(np.abs(f.astype(int) - e.astype(int)).mean() < 6 for f, e in zip(frames, expected))
    # the sound is the raw file's, from the window's start: it lines up with the source to a few samples
    sr = 16000
    wav, file_sr = sf.read(raw / "audio" / "v1.wav", dtype="float32")
    assert file_sr == sr
    start = round((1.0 + first / FPS) * sr)
    truth = wav[start : start + round(T / FPS * sr)]
    heard = _decoded_audio(out, sr)[:, 0]
    assert abs(len(heard) - len(truth)) < 0.03 * sr
    assert np.sqrt(np.mean(heard**2)) > 0.02  # the source is not silent, nor is the video
    lag, r = _best_lag(truth, heard, max_lag=400)
    assert abs(lag) <= 16 and r > 0.9, (lag, r)  # within 1 ms
    wrong = wav[round(1.0 * sr) : round(1.0 * sr) + len(truth)]  # the interval start, not the window's
    assert _best_lag(wrong, heard, max_lag=400)[1] < 0.5


def test_audio_source_is_none_without_audio_and_names_a_missing_file(ingested, tmp_path):
    raw, corpus = ingested
    assert corpus.row("i2")["missing"] == "audio"
    assert render.audio_source(corpus, "i2", raw) is None
    with pytest.raises(FileNotFoundError, match=r"elsewhere/audio/v1\.wav"):
        render.audio_source(corpus, "i1", tmp_path / "elsewhere")


def test_render_video_from_samples_pads_short_audio_and_keeps_channels(tmp_path):
    sr = 22050
    rng = np.random.default_rng(0)
    noise = (0.2 * rng.standard_normal((sr // 2, 2))).astype(np.float32)  # 0.5 s, stereo; the clip is 1.33 s
    out = render.render_video(
        tmp_path / "s.mp4", {"generated": _sequence()}, fps=FPS, size=PANEL, audio=noise, sample_rate=sr
    )
    info = _probe(out)
    assert len(info["audio"]) == 1 and "stereo" in info["audio"][0]
    assert abs(info["duration"] - T / FPS) < 0.05
    heard = _decoded_audio(out, sr, channels=2)
    assert abs(len(heard) / sr - T / FPS) < 0.03
    rms = lambda a, b: float(np.sqrt(np.mean(heard[round(a * sr) : round(b * sr)] ** 2)))  # noqa: E731
    assert rms(0.05, 0.45) > 0.1 and rms(0.6, 1.3) < 0.005  # the noise, then the padding's silence
    with pytest.raises(ValueError, match="sample_rate"):
        render.render_video(tmp_path / "x.mp4", {"generated": _sequence()}, size=PANEL, audio=noise)
    with pytest.raises(ValueError, match="ends at"):  # a file that ends before the clip starts
        path = tmp_path / "short.wav"
        sf.write(path, noise, sr)
        render.render_video(tmp_path / "x.mp4", {"generated": _sequence()}, size=PANEL, audio=path, audio_offset=2.0)
    assert not (tmp_path / "x.mp4").exists()


def test_render_video_without_audio_has_no_audio_track_and_warns_once(tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(render, "_warned_silent", False)
    with caplog.at_level(logging.WARNING, logger="pats.render"):
        a = render.render_video(tmp_path / "a.mp4", {"generated": _sequence()}, size=PANEL)
        b = render.render_video(tmp_path / "b.mp4", {"generated": _sequence(1.0)}, size=PANEL)
    warned = [r.getMessage() for r in caplog.records if "no audio" in r.getMessage()]
    assert len(warned) == 1 and str(a) in warned[0]
    for path in (a, b):
        info = _probe(path)
        assert info["audio"] == [] and info["video"][0].startswith("h264")
        assert len(_read_frames(path)) == T


def test_the_legend_names_every_bone_colour_and_the_speaker_is_written(tmp_path):
    panels = {"ground truth": _sequence(), "generated": _sequence(1.0)}
    below = render.VIDEO_TITLE_HEIGHT + PANEL[0]
    frames = {name: next(render.video_frames(panels, size=PANEL, speaker=name)) for name in ("oliver", "seth")}
    bare = next(render.video_frames(panels, size=PANEL, speaker=None, legend=False))
    assert bare.shape[0] < frames["oliver"].shape[0]  # no legend: no strip under the panels
    footer = frames["oliver"][below + 1 :]
    for part, colour in render.PART_COLORS.items():
        assert (footer == colour).all(axis=-1).sum() >= 100, part  # a swatch of each colour
    # the speaker's name is drawn: the strips of two speakers differ, in dark text pixels
    differ = np.abs(frames["oliver"][below:].astype(int) - frames["seth"][below:].astype(int)).max(axis=-1) > 60
    assert differ.sum() > 20
    assert np.array_equal(frames["oliver"][:below], frames["seth"][:below])  # only the name differs
    # one narrow panel: the legend wraps into more rows and keeps every colour
    narrow = next(render.video_frames({"generated": _sequence()}, size=PANEL, speaker="oliver"))
    assert narrow.shape[0] > frames["oliver"].shape[0]
    for colour in render.PART_COLORS.values():
        assert (narrow[below + 1 :] == colour).all(axis=-1).sum() >= 100
    # and it survives the encoder: the swatches are there in the decoded video
    out = render.render_video(tmp_path / "l.mp4", panels, size=PANEL, speaker="oliver")
    h, w = frames["oliver"].shape[:2]
    decoded = _decoded_frames(out, w, h)[0][below + 1 :]
    for part, colour in render.PART_COLORS.items():
        assert (np.abs(decoded.astype(int) - colour).max(axis=-1) <= 30).sum() >= 60, part
    assert _not_background(decoded[:, :60]).sum() > 30  # "speaker: oliver" at the left


@pytest.mark.parametrize("reads", [True, False])
def test_a_failing_ffmpeg_raises_naming_the_file_and_its_last_line(tmp_path, monkeypatch, reads):
    fake = tmp_path / "ffmpeg"
    fake.write_text(
        "#!/bin/sh\n"
        + ("head -c 10000 > /dev/null\n" if reads else "")
        + "echo 'first line' >&2\necho \"Unknown encoder 'libx264'\" >&2\nexit 1\n"
    )
    fake.chmod(0o755)
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(fake))
    out_dir = tmp_path / "out"
    with pytest.raises(render.VideoError) as info:
        render.render_video(out_dir / "talk.mp4", {"generated": _sequence()}, size=PANEL)
    message = str(info.value)
    assert str(out_dir / "talk.mp4") in message and message.endswith("Unknown encoder 'libx264'")
    assert "first line" not in message
    assert list(out_dir.iterdir()) == []  # neither the video nor a partial one
    assert isinstance(info.value, OSError)  # the CLI reports it as a clean error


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
    curves = {
        "train": list(zip(steps, 2.0 * np.exp(-steps / 300) + 0.1)),
        "dev": list(zip(steps[::5], 2.2 * np.exp(-steps[::5] / 350) + 0.2)),
    }
    out = render.loss_curves(tmp_path / "c" / "loss.png", curves, size=(360, 540))
    img = _assert_picture(out, (360, 540))
    for colour in render.palette(2):
        assert (np.abs(img.astype(int) - np.array(colour)).max(axis=-1) <= 3).sum() > 100
    assert list(render.nice_ticks(0, 990, 6)) == [0, 200, 400, 600, 800, 1000]
    render.loss_curves(tmp_path / "empty.png", {}, size=(200, 300))
    assert cv2.imread(str(tmp_path / "empty.png")).shape == (200, 300, 3)


def test_markdown_html_makes_the_tables_lists_and_paragraphs_of_a_table_file():
    from pats.render import markdown_html

    text = (
        "Headline: a < b & **c**.\nsecond line\n\n- one `x`\n- two\n\n| model | PCK |\n|---|---|\n"
        "| mixstage | **0.27** |\n| mean_pose | 0.26 |\n\n## Part\n"
    )
    assert markdown_html(text) == (
        "<p>Headline: a &lt; b &amp; <strong>c</strong>. second line</p>\n"
        "<ul><li>one <code>x</code></li><li>two</li></ul>\n"
        "<table><thead><tr><th>model</th><th>PCK</th></tr></thead><tbody>"
        "<tr><td>mixstage</td><td><strong>0.27</strong></td></tr><tr><td>mean_pose</td><td>0.26</td></tr>"
        "</tbody></table>\n<h3>Part</h3>"
    )


def test_a_report_links_its_media_relatively_and_escapes_its_text(tmp_path):
    from pats.render import write_report

    media = [tmp_path / "render" / "window0_a.mp4", tmp_path / "render" / "tsne.png", tmp_path / "render" / "x.txt"]
    page = write_report(
        tmp_path / "render" / "report.html", "run <1>", {"speakers": "a & b"}, "| m |\n|---|\n| 1 |", media
    ).read_text(encoding="utf-8")
    assert '<video controls preload="metadata" src="window0_a.mp4">' in page and '<img src="tsne.png"' in page
    assert "x.txt" not in page  # neither a picture nor a video
    assert "<title>run &lt;1&gt;</title>" in page and "<td>a &amp; b</td>" in page
    assert not list((tmp_path / "render").glob(".*partial"))


@pytest.mark.skipif(
    shutil.which("chromium") is None, reason="no headless Chromium (Debian's chromium package) to open the report in"
)
def test_the_report_renders_its_tables_and_a_video_frame_in_headless_chromium(tmp_path):
    from pats.render import PART_COLORS, render_video, write_report

    pose = _sequence()
    video = render_video(
        tmp_path / "window0_a.mp4", {"ground truth": pose, "model": pose[::-1]}, speaker="a", poster=True
    )
    report = write_report(
        tmp_path / "report.html",
        "run",
        {"model": "mixstage"},
        "| model | PCK |\n|---|---|\n| mixstage | 0.27 |\n| mean_pose | 0.26 |",
        [video],
    )
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=900,1000",
            "--virtual-time-budget=5000",
            f"--screenshot={shot}",
            report.as_uri(),
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (1000, 900)
    top = img[:300]  # the title, the facts and the results table: dark text on white
    assert (top.max(axis=2) < 90).mean() > 0.005
    # the video's frame (its poster, the first frame) is on the page: the legend's bone colours appear
    for part, bgr in PART_COLORS.items():
        near = (np.abs(img.astype(int) - np.array(bgr)).max(axis=2) < 40).sum()
        assert near > 20, part
