"""Pictures of poses and results, drawn with OpenCV only (no matplotlib).

* `skeleton_frame` / `fit`: one 52-joint skeleton drawn on a canvas, bones from `skeleton.PARENTS`;
* `render_video`: ground truth beside generated gestures as a browser-playable mp4 (H.264, yuv420p,
  faststart) with the interval's audio in AAC where it is given (`audio_source` finds it in the raw
  corpus), a legend of the bone colours and the speaker's name; encoded by the ffmpeg of imageio-ffmpeg;
* `heatmap_grid`: the style-content grid of Mix-StAGE Fig. 7 (rows = style speaker, columns =
  content/audio speaker), each cell coloured by its value with the number written in;
* `tsne_plot`: a t-SNE of the gesture space as in Fig. 2, points coloured by label, with a legend;
* `loss_curves`: one polyline per curve on axes with ticks, with a legend;
* `write_report`: one HTML page of a run, its tables, pictures and videos, for a browser.

Every picture is deterministic for the same input; every function returns the path it wrote.
"""

from __future__ import annotations

import contextlib
import html
import itertools
import logging
import math
import os
import re
import subprocess
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import cv2
import numpy as np
import soundfile as sf

from . import atomic, shards
from . import pose as _pose
from . import skeleton as sk

if TYPE_CHECKING:
    from .corpus import IntervalSource

log = logging.getLogger(__name__)

#: Canvas colour (BGR) of every picture.
BACKGROUND: tuple[int, int, int] = (255, 255, 255)
#: Bone colours (BGR) per part. As in the paper's figures, red is the right arm and blue the left.
PART_COLORS: dict[str, tuple[int, int, int]] = {
    "center": (90, 90, 90),  # neck, nose, eyes
    "right_arm": (40, 40, 220),  # red
    "left_arm": (220, 90, 30),  # blue
    "right_hand": (0, 140, 255),  # orange
    "left_hand": (200, 170, 0),  # teal
}
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_TEXT = (30, 30, 30)
_AXIS = (60, 60, 60)
_GRID = (225, 225, 225)


def part_of(j: int) -> str:
    """The colour part of joint `j` (the bone from j to its parent takes this part's colour)."""
    if j in sk.LEFT_HAND:
        return "left_hand"
    if j in sk.RIGHT_HAND:
        return "right_hand"
    if j in (sk.RSHOULDER, sk.RELBOW, sk.RWRIST):
        return "right_arm"
    if j in (sk.LSHOULDER, sk.LELBOW, sk.LWRIST):
        return "left_arm"
    return "center"


def palette(n: int) -> list[tuple[int, int, int]]:
    """`n` distinct, deterministic BGR colours (hues spread by the golden ratio)."""
    out: list[tuple[int, int, int]] = []
    for i in range(n):
        h = int((i * 0.618033988749895 % 1.0) * 180)
        s, v = (230, 210) if i % 2 == 0 else (200, 170)
        # numpy's stub types np.uint8() for scalars only; at run time it takes a nested list and makes an array
        bgr = cv2.cvtColor(np.uint8([[[h, s, v]]]), cv2.COLOR_HSV2BGR)[0, 0]  # type: ignore[arg-type]
        out.append(cast("tuple[int, int, int]", tuple(int(c) for c in bgr)))
    return out


def _ascii(text: object) -> str:
    """OpenCV's Hershey fonts draw ASCII only."""
    return str(text).encode("ascii", "replace").decode("ascii")


def _text(
    img: np.ndarray,
    text: object,
    org: tuple[int, int],
    scale: float = 0.5,
    color: tuple[int, int, int] = _TEXT,
    thickness: int = 1,
    anchor: str = "left",
) -> None:
    """Draw text with its baseline at org[1]; anchor 'left', 'center' or 'right' on org[0]."""
    t = _ascii(text)
    (w, _), _ = cv2.getTextSize(t, _FONT, scale, thickness)
    x = org[0] - (w // 2 if anchor == "center" else w if anchor == "right" else 0)
    cv2.putText(img, t, (int(x), int(org[1])), _FONT, scale, color, thickness, cv2.LINE_AA)


def _text_size(text: object, scale: float = 0.5, thickness: int = 1) -> tuple[int, int]:
    (w, h), base = cv2.getTextSize(_ascii(text), _FONT, scale, thickness)
    return w, h + base


def _write_png(out_png: str | os.PathLike, img: np.ndarray) -> Path:
    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"cv2.imwrite could not write {path}")
    return path


# --------------------------------------------------------------------------------------- skeletons


def fit(poses: np.ndarray, size: tuple[int, int] = (360, 320), margin: float = 0.08) -> np.ndarray:
    """Map poses (..., 52, 2) in pixels into a (h, w) canvas, one transform for all of them.

    The bounding box of every finite point over the whole sequence (and every panel, if the input
    stacks several) is scaled uniformly (aspect ratio kept) to fill the canvas less `margin` on each
    side, and centred. A degenerate box (one point) is centred unscaled. Non-finite points stay so.
    """
    p = np.asarray(poses, dtype=np.float64)
    h, w = size
    finite = np.isfinite(p).all(axis=-1)
    if not finite.any():
        return p.copy()
    pts = p[finite]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    avail = np.array([w, h], dtype=np.float64) * (1.0 - 2.0 * margin)
    with np.errstate(divide="ignore"):
        ratios = np.where(span > 0, avail / np.where(span > 0, span, 1.0), np.inf)
    scale = float(ratios.min()) if np.isfinite(ratios).any() else 1.0
    centre_src = (lo + hi) / 2.0
    centre_dst = np.array([w, h], dtype=np.float64) / 2.0
    return (p - centre_src) * scale + centre_dst


def skeleton_frame(
    pose_xy: np.ndarray,
    size: tuple[int, int] = (360, 320),
    color: tuple[int, int, int] | Mapping[str, tuple[int, int, int]] | None = None,
    confidence: np.ndarray | None = None,
    image: np.ndarray | None = None,
    thickness: int | None = None,
    background: tuple[int, int, int] = BACKGROUND,
) -> np.ndarray:
    """Draw one skeleton (52, 2), already in canvas pixels (see `fit`), as a (h, w, 3) uint8 BGR image.

    Bones go from each joint to its parent in `skeleton.PARENTS`, coloured by part (`PART_COLORS`:
    right arm red, left arm blue, hands orange / teal, head grey); `color` is one BGR colour for all
    bones or a dict overriding some parts. `confidence` (52,) fades a bone toward the background by
    the lower confidence of its two joints (a bone with a joint of confidence 0 is drawn at 25 %).
    Draws onto `image` (in place) when given, else onto a fresh canvas of `background`.
    """
    h, w = size
    img = np.full((h, w, 3), background, dtype=np.uint8) if image is None else image
    xy = np.asarray(pose_xy, dtype=np.float64).reshape(sk.N_JOINTS, 2)
    colors = dict(PART_COLORS)
    if isinstance(color, Mapping):
        colors.update(color)
    elif color is not None:
        colors = {k: cast("tuple[int, int, int]", tuple(color)) for k in colors}
    conf = None if confidence is None else np.asarray(confidence, dtype=np.float64).reshape(-1)[: sk.N_JOINTS]
    base = thickness or max(1, round(min(h, w) / 110))
    bg = np.asarray(background, dtype=np.float64)
    for j, parent in enumerate(sk.PARENTS):
        if parent < 0:
            continue
        a, b = xy[j], xy[parent]
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        part = part_of(j)
        c = np.asarray(colors[part], dtype=np.float64)
        if conf is not None:
            alpha = float(np.clip(min(conf[j], conf[parent]), 0.0, 1.0))
            alpha = 0.25 if alpha <= 0 else 0.25 + 0.75 * alpha
            c = alpha * c + (1 - alpha) * bg
        t = base if part.endswith("hand") else base * 2
        cv2.line(
            img,
            (int(round(a[0])), int(round(a[1]))),
            (int(round(b[0])), int(round(b[1]))),
            tuple(int(v) for v in c),
            t,
            cv2.LINE_AA,
        )
    for j in (sk.NECK, sk.NOSE, sk.RWRIST, sk.LWRIST):  # a few joint dots
        p = xy[j]
        if np.isfinite(p).all():
            cv2.circle(img, (int(round(p[0])), int(round(p[1]))), base + 1, colors[part_of(j)], -1, cv2.LINE_AA)
    return img


# ------------------------------------------------------------------------------------------- video

#: Height (px) of the title bar above the panels of a video frame.
VIDEO_TITLE_HEIGHT: int = 32
#: Sample rate (Hz) of a video's AAC track; the audio is resampled to it (AAC takes only a few rates).
VIDEO_AUDIO_RATE: int = 48000
#: What the legend under a video's panels calls each bone colour of `PART_COLORS` (the speaker's own
#: sides, as OpenPose names them).
PART_NAMES: dict[str, str] = {
    "right_arm": "right arm",
    "left_arm": "left arm",
    "right_hand": "right hand",
    "left_hand": "left hand",
    "center": "head",
}
_ROW = 22  # height of one legend row
_warned_silent = False


class VideoError(OSError):
    """A video that could not be written; the message names the file and ffmpeg's last error line."""


def ffmpeg_exe() -> str:
    """The ffmpeg that encodes videos: the binary in the imageio-ffmpeg wheel ($IMAGEIO_FFMPEG_EXE overrides it)."""
    import imageio_ffmpeg

    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise VideoError(f"no ffmpeg to encode videos with ({exc})") from None


@lru_cache(maxsize=4)
def _shard_records(path: str, mtime_ns: int) -> tuple[dict, ...]:
    # mtime_ns is in the key so that a shard rewritten by a later ingest is read again
    return tuple(shards.read_shard_index(path)[1])


def audio_source(corpus: IntervalSource, interval_id: str, raw: str | os.PathLike) -> tuple[Path, float] | None:
    """The raw audio file an ingested interval was made from, and the time (s) in that file of the interval's start.

    A corpus stores log-mel features, not waveforms; the file is found from the `sources` of the interval's
    shard record (DATASET.md, 3.3). Their paths are relative to the raw corpus (ingest records no absolute
    path), so `raw` is the raw folder that was ingested. None where no audio source is recorded (the audio
    was missing at ingest, or the corpus was imported from the release, whose sources name released shards).
    Raises FileNotFoundError naming the file when `raw` does not hold it.
    """
    row = corpus.row(interval_id)
    shard = row.get("shard")
    if not isinstance(shard, str) or not shard:
        return None
    path = Path(corpus.path) / shards.SHARDS_DIR / shard
    for record in _shard_records(str(path), path.stat().st_mtime_ns):
        if record.get("interval_id") != interval_id or record.get("row") != row["row"]:
            continue
        for source in record.get("sources") or []:
            if source.get("role") == "audio":
                file = Path(raw) / source["path"]
                if not file.is_file():
                    raise FileNotFoundError(f"{file}: the audio of interval {interval_id} is not in {raw}")
                return file, float(source["offset"])
        return None
    return None


def _footer(width: int, speaker: str | None, legend: bool, faded: bool) -> np.ndarray:
    """The strip under a video's panels: the speaker's name, then a swatch per bone colour, wrapped into rows."""
    items: list[tuple[str, tuple[int, int, int] | None]] = []
    if speaker is not None:
        items.append((f"speaker: {speaker}", None))
    if legend:
        items += [(name, PART_COLORS[part]) for part, name in PART_NAMES.items()]
        if faded:
            items.append(("pale: low confidence", None))
    if not items:
        return np.zeros((0, width, 3), np.uint8)
    pad, swatch, gap = 8, 16, 14
    rows: list[list[tuple[int, str, tuple[int, int, int] | None]]] = [[]]
    x = pad
    for text, colour in items:
        w = _text_size(text, 0.42)[0] + (swatch + 5 if colour is not None else 0)
        if rows[-1] and x + w > width - pad:
            rows.append([])
            x = pad
        rows[-1].append((x, text, colour))
        x += w + gap
    img = np.full((_ROW * len(rows) + 4, width, 3), BACKGROUND, dtype=np.uint8)
    for r, row in enumerate(rows):
        cy = 2 + r * _ROW + _ROW // 2
        for x, text, colour in row:
            if colour is not None:
                # a filled box, not a line: its colour survives the encoder's halved chroma resolution
                cv2.rectangle(img, (x, cy - 5), (x + swatch - 1, cy + 4), colour, -1)
                x += swatch + 5
            _text(img, text, (x, cy + 5), scale=0.42)
    return img


def video_frames(
    panels: Mapping[str, np.ndarray],
    size: tuple[int, int] = (360, 320),
    confidence: Mapping[str, np.ndarray] | None = None,
    title_height: int = VIDEO_TITLE_HEIGHT,
    speaker: str | None = None,
    legend: bool = True,
) -> Iterator[np.ndarray]:
    """Yield the frames of `render_video` (BGR uint8): panels side by side under their titles, a legend below.

    `panels` maps a title to a (T, 104) `pose/data` array (all the same T); they share one `fit`
    transform so that their sizes and positions compare. `confidence` optionally maps a title to
    its (T, 104) or (T, 52) confidences. Under the panels (rows from `title_height + size[0]` down) the
    speaker's name, when given, and with `legend` the name of each bone colour (`PART_NAMES`).
    """
    if not panels:
        raise ValueError("render_video needs at least one panel")
    names = list(panels)
    xy = [_pose.from_pats(np.asarray(panels[n], dtype=np.float64)) for n in names]
    lengths = {len(x) for x in xy}
    if len(lengths) != 1:
        raise ValueError(f"panels differ in length: { {n: len(x) for n, x in zip(names, xy)} }")
    t_len = lengths.pop()
    h, w = size
    fitted = fit(np.stack(xy), size=(h, w))
    confs = []
    for n in names:
        c = None if confidence is None or n not in confidence else np.asarray(confidence[n])[:, : sk.N_JOINTS]
        confs.append(c)
    sep = 2
    width = len(names) * w + (len(names) - 1) * sep
    width += width % 2  # H.264 in yuv420p needs even sizes
    footer = _footer(width, speaker, legend, faded=any(c is not None for c in confs))
    height = title_height + h + len(footer)
    height += height % 2
    header = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    for i, n in enumerate(names):
        x0 = i * (w + sep)
        _text(header, n, (x0 + w // 2, title_height - 10), scale=0.6, anchor="center")
        if i:
            header[:, x0 - sep : x0] = (200, 200, 200)
    header[title_height - 1, :] = (200, 200, 200)
    if len(footer):
        header[title_height + h : title_height + h + len(footer)] = footer
        header[title_height + h, :] = (200, 200, 200)
    for t in range(t_len):
        frame = header.copy()
        for i in range(len(names)):
            x0 = i * (w + sep)
            view = frame[title_height : title_height + h, x0 : x0 + w]
            conf_i = confs[i]
            skeleton_frame(fitted[i, t], size=(h, w), confidence=None if conf_i is None else conf_i[t], image=view)
        _text(
            frame,
            f"{t + 1}/{t_len}",
            (width - 6, title_height + h - 6),
            scale=0.4,
            color=(150, 150, 150),
            anchor="right",
        )
        yield frame


def _audio_track(
    audio: str | os.PathLike | np.ndarray, offset: float, sample_rate: int | None, duration: float
) -> tuple[np.ndarray, int]:
    """(samples (n, channels) float32, rate): `duration` s of `audio` from `offset` s, padded with silence."""
    if not offset >= 0:
        raise ValueError(f"audio_offset must be >= 0 seconds, not {offset}")
    if isinstance(audio, (str, os.PathLike)):
        from .audio import read_segment

        # the decoder ingest used, so the sound lines up with the frames as the features did; a file that
        # ends inside the clip is padded (tolerance = the whole clip), one that ends before it is an error
        y, sr = read_segment(audio, offset, duration, tolerance=duration)
        return y[:, None], sr
    if sample_rate is None or not sample_rate > 0:
        raise ValueError(f"audio given as samples needs their sample_rate (> 0), not {sample_rate}")
    y = np.asarray(audio, dtype=np.float32)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[1] < 1:
        raise ValueError(f"audio samples: an (n,) or (n, channels) array, not shape {y.shape}")
    if not np.isfinite(y).all():
        raise ValueError("audio samples contain NaN or infinite values")
    s0, n = round(offset * sample_rate), round(duration * sample_rate)
    y = y[s0 : s0 + n]
    if len(y) < n:
        y = np.concatenate([y, np.zeros((n - len(y), y.shape[1]), np.float32)])
    return y, int(sample_rate)


def _last_line(path: Path) -> str:
    lines = [ln.strip() for ln in path.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def render_video(
    out_path: str | os.PathLike,
    panels: Mapping[str, np.ndarray],
    fps: float = 15,
    size: tuple[int, int] = (360, 320),
    audio: str | os.PathLike | np.ndarray | None = None,
    audio_offset: float = 0.0,
    sample_rate: int | None = None,
    confidence: Mapping[str, np.ndarray] | None = None,
    speaker: str | None = None,
    legend: bool = True,
    poster: bool = False,
) -> Path:
    """Write the skeleton animation of `panels` (title -> (T, 104)) side by side as an mp4 a browser plays.

    Each panel is `size` = (h, w) under its title; below the panels, the speaker's name (`speaker`) and
    a legend of the bone colours (`legend`); frames are deterministic (see `video_frames`). They are
    piped raw to ffmpeg (`ffmpeg_exe`: the binary of the imageio-ffmpeg wheel, no system ffmpeg needed)
    and encoded as H.264 in yuv420p at `fps`, with the index at the front (`+faststart`) so that a
    browser plays the file while it loads.

    Audio: a corpus stores log-mel features, not waveforms, so the sound has to be given. `audio` is an
    audio file (wav, flac, mp3; decoded as ingest decodes it, mixed to mono) or an array of samples,
    (n,) or (n, channels) at `sample_rate`. The track is the T / fps seconds that start `audio_offset`
    seconds into it (for a window of an ingested interval: the file time `audio_source` gives plus the
    window's start in the interval), padded with silence where the audio ends first, in AAC at
    `VIDEO_AUDIO_RATE`. Without `audio` the video has no audio track, and a warning says so (once per
    process).

    With `poster`, the first frame is also written as a PNG beside it (`poster_path`), the picture a web
    page shows before the video plays. The video is written under a temporary name and renamed when complete. Raises VideoError naming
    `out_path` and ffmpeg's last error line where ffmpeg fails (nothing is left at `out_path` then),
    ValueError for panels or audio that cannot be used. Returns the path of the mp4.
    """
    global _warned_silent
    if not fps > 0:
        raise ValueError(f"fps must be > 0, not {fps}")
    out = Path(out_path)
    frames = video_frames(panels, size=size, confidence=confidence, speaker=speaker, legend=legend)
    first = next(frames)  # checks the panels before anything is started
    height, width = first.shape[:2]
    duration = len(next(iter(panels.values()))) / float(fps)
    track = None if audio is None else _audio_track(audio, audio_offset, sample_rate, duration)
    if track is None and not _warned_silent:
        _warned_silent = True
        log.warning(
            "no audio given: %s is written without an audio track (said once; later videos without "
            "audio are silent too)",
            out,
        )
    exe = ffmpeg_exe()
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = atomic.partial_path(out)
    with tempfile.TemporaryDirectory(prefix="pats-render-") as tmp:
        cmd = [
            exe,
            "-hide_banner",
            "-nostats",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "bgr24",
            "-s",
            f"{width}x{height}",
            "-r",
            f"{fps}",
            "-i",
            "pipe:0",
        ]
        if track is not None:
            wav = Path(tmp) / "audio.wav"
            sf.write(wav, track[0], track[1], subtype="FLOAT")
            cmd += [
                "-i",
                str(wav),
                "-map",
                "0:v:0",
                "-map",
                "1:a:0",
                "-c:a",
                "aac",
                "-b:a",
                "128k",
                "-ar",
                str(VIDEO_AUDIO_RATE),
            ]
        cmd += [
            "-c:v",
            "libx264",
            "-preset",
            "medium",
            "-crf",
            "18",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
            str(partial),
        ]
        errors = Path(tmp) / "stderr.txt"
        complete = False
        with open(errors, "wb") as err:
            # stderr to a file, not a pipe: a pipe nobody reads while frames are written could fill and block
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err)
            assert proc.stdin is not None  # stdin=subprocess.PIPE
            try:
                try:
                    for frame in itertools.chain([first], frames):
                        proc.stdin.write(np.ascontiguousarray(frame).tobytes())
                    complete = True
                finally:
                    with contextlib.suppress(BrokenPipeError):
                        proc.stdin.close()
            except BrokenPipeError:
                complete = False  # ffmpeg stopped reading: its exit status and stderr say why
            except BaseException:
                proc.kill()
                proc.wait()
                partial.unlink(missing_ok=True)
                raise
            rc = proc.wait()
        if rc != 0 or not complete:
            partial.unlink(missing_ok=True)
            why = _last_line(errors) or (f"exit status {rc}" if rc else "it stopped reading the frames")
            raise VideoError(f"{out}: ffmpeg could not write the video: {why}")
    os.replace(partial, out)
    if poster:
        _write_png(poster_path(out), first)
    return out


def poster_path(video: str | os.PathLike) -> Path:
    """The still `render_video(poster=True)` writes beside a video (its first frame): NAME.poster.png."""
    return Path(video).with_suffix(".poster.png")


# ----------------------------------------------------------------------------------------- heatmap


def _colormap(values01: np.ndarray, cmap: int = cv2.COLORMAP_VIRIDIS) -> np.ndarray:
    """(n,) values in [0, 1] to (n, 3) BGR uint8 colours."""
    v = np.clip(np.nan_to_num(values01, nan=0.0), 0, 1)
    return cv2.applyColorMap(np.round(v * 255).astype(np.uint8).reshape(-1, 1), cmap).reshape(-1, 3)


def heatmap_grid(
    out_png: str | os.PathLike,
    matrix: np.ndarray,
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    title: str = "",
    cell: int = 72,
    fmt: str = "{:.2f}",
    row_axis: str = "style",
    col_axis: str = "content (audio)",
    vmin: float | None = None,
    vmax: float | None = None,
) -> Path:
    """The style-content grid of Mix-StAGE Fig. 7 as a PNG: rows = style speaker, columns = audio speaker.

    Each cell is coloured by its value (viridis, `vmin`..`vmax`, default the finite range) with the
    value written in (`fmt`); NaN cells are grey. A colour bar on the right gives the scale.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape != (len(row_labels), len(col_labels)):
        raise ValueError(f"matrix {m.shape} does not match {len(row_labels)} row and {len(col_labels)} column labels")
    rows, cols = m.shape
    finite = np.isfinite(m)
    lo = vmin if vmin is not None else (float(m[finite].min()) if finite.any() else 0.0)
    hi = vmax if vmax is not None else (float(m[finite].max()) if finite.any() else 1.0)
    span = hi - lo if hi > lo else 1.0
    label_w = max([_text_size(s, 0.5)[0] for s in row_labels] + [0]) + 14
    col_label_h = max([_text_size(s, 0.45)[0] for s in col_labels] + [0])  # written vertically if long
    vertical = col_label_h > cell - 6
    top_labels = (col_label_h + 12) if vertical else 26
    title_h = 40 if title else 12
    left = 28 + label_w
    top = title_h + 22 + top_labels
    bar_w, bar_gap = 18, 20
    right = bar_gap + bar_w + 70
    width = max(left + cols * cell + right, (_text_size(title, 0.7, 2)[0] + 24) if title else 0)
    height = top + rows * cell + 16
    img = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    if title:
        _text(img, title, (width // 2, 28), scale=0.7, thickness=2, anchor="center")
    _text(img, col_axis, (left + cols * cell // 2, title_h + 14), scale=0.5, anchor="center")
    # the row axis label, vertical along the left edge
    ax: np.ndarray = np.full((20, max(1, _text_size(row_axis, 0.5)[0] + 4), 3), BACKGROUND, dtype=np.uint8)
    _text(ax, row_axis, (2, 15), scale=0.5)
    ax = cv2.rotate(ax, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y0 = max(0, top + rows * cell // 2 - ax.shape[0] // 2)
    hh = min(ax.shape[0], height - y0)
    img[y0 : y0 + hh, 4 : 4 + ax.shape[1]] = ax[:hh]
    colours = _colormap(((m - lo) / span).reshape(-1)).reshape(rows, cols, 3)
    for r in range(rows):
        _text(img, row_labels[r], (left - 8, top + r * cell + cell // 2 + 5), scale=0.5, anchor="right")
        for c in range(cols):
            x, y = left + c * cell, top + r * cell
            colour = tuple(int(v) for v in colours[r, c]) if finite[r, c] else (190, 190, 190)
            cv2.rectangle(img, (x, y), (x + cell - 1, y + cell - 1), colour, -1)
            b, g, rr = colour
            lum = 0.114 * b + 0.587 * g + 0.299 * rr
            ink = (0, 0, 0) if lum > 140 else (255, 255, 255)
            label = fmt.format(m[r, c]) if finite[r, c] else "-"
            _text(img, label, (x + cell // 2, y + cell // 2 + 5), scale=0.45, color=ink, anchor="center")
    cv2.rectangle(img, (left - 1, top - 1), (left + cols * cell, top + rows * cell), _AXIS, 1)
    for c in range(cols):
        cx = left + c * cell + cell // 2
        if vertical:
            lab: np.ndarray = np.full((20, _text_size(col_labels[c], 0.45)[0] + 4, 3), BACKGROUND, dtype=np.uint8)
            _text(lab, col_labels[c], (2, 15), scale=0.45)
            lab = cv2.rotate(lab, cv2.ROTATE_90_COUNTERCLOCKWISE)
            ys = top - 6 - lab.shape[0]
            xs = cx - lab.shape[1] // 2
            img[max(ys, 0) : top - 6, xs : xs + lab.shape[1]] = lab[max(0, -ys) :]
        else:
            _text(img, col_labels[c], (cx, top - 8), scale=0.45, anchor="center")
    # colour bar
    bx, by, bh = left + cols * cell + bar_gap, top, rows * cell
    ramp = _colormap(np.linspace(1, 0, bh)).reshape(bh, 1, 3)
    img[by : by + bh, bx : bx + bar_w] = np.repeat(ramp, bar_w, axis=1)
    cv2.rectangle(img, (bx - 1, by - 1), (bx + bar_w, by + bh), _AXIS, 1)
    for frac in (0.0, 0.5, 1.0):
        yy = int(by + (1 - frac) * (bh - 1))
        cv2.line(img, (bx + bar_w, yy), (bx + bar_w + 4, yy), _AXIS, 1)
        _text(img, fmt.format(lo + frac * span if hi > lo else lo), (bx + bar_w + 7, yy + 5), scale=0.4)
    return _write_png(out_png, img)


# --------------------------------------------------------------------------------------- scatter

#: Largest N embedded with the exact t-SNE gradient (O(N^2) memory and time per iteration).
EXACT_TSNE_MAX: int = 2000


def tsne_embed(features: np.ndarray, seed: int = 0, perplexity: float = 30.0, max_iter: int = 1000) -> np.ndarray:
    """2-D t-SNE (sklearn, PCA init) of `features` (N, D); the perplexity is clipped below N for small N.

    Up to `EXACT_TSNE_MAX` points the exact gradient is used (far faster than Barnes-Hut for small N,
    and free of its thread start-up cost); above, Barnes-Hut.
    """
    x = np.asarray(features, dtype=np.float64).reshape(len(features), -1)
    n = len(x)
    if n == 0:
        return np.zeros((0, 2))
    if n < 3:  # t-SNE needs a perplexity below N and at least a few points
        return np.stack([np.arange(n, dtype=np.float64), np.zeros(n)], axis=1)
    from sklearn.manifold import TSNE

    perp = float(min(perplexity, max(1.0, (n - 1) / 3.0)))
    tsne = TSNE(
        n_components=2,
        perplexity=perp,
        init="pca",
        random_state=seed,
        learning_rate="auto",
        max_iter=max(250, int(max_iter)),
        method="exact" if n <= EXACT_TSNE_MAX else "barnes_hut",
    )
    return tsne.fit_transform(x)


def _legend(
    img: np.ndarray, items: Sequence[tuple[str, tuple[int, int, int]]], x: int, y: int, line: bool = False
) -> None:
    """A boxed legend whose top-left is (x, y)."""
    if not items:
        return
    row = 20
    w = max(_text_size(name, 0.45)[0] for name, _ in items) + 40
    h = row * len(items) + 8
    cv2.rectangle(img, (x, y), (x + w, y + h), (255, 255, 255), -1)
    cv2.rectangle(img, (x, y), (x + w, y + h), (170, 170, 170), 1)
    for i, (name, colour) in enumerate(items):
        cy = y + 14 + i * row
        if line:
            cv2.line(img, (x + 6, cy), (x + 26, cy), colour, 2, cv2.LINE_AA)
        else:
            cv2.circle(img, (x + 16, cy), 5, colour, -1, cv2.LINE_AA)
        _text(img, name, (x + 32, cy + 5), scale=0.45)


def tsne_plot(
    out_png: str | os.PathLike,
    features: np.ndarray,
    labels: Sequence | np.ndarray,
    seed: int = 0,
    title: str = "t-SNE of the gesture space",
    size: tuple[int, int] = (600, 760),
    max_iter: int = 1000,
) -> Path:
    """Fig. 2-style PNG: the t-SNE of `features` (N, D), one colour per label, legend on the right."""
    labels = np.asarray(labels)
    if len(labels) != len(features):
        raise ValueError(f"{len(features)} feature rows but {len(labels)} labels")
    emb = tsne_embed(features, seed=seed, max_iter=max_iter)
    h, w = size
    classes = sorted(set(labels.tolist()), key=str)
    colours = dict(zip(classes, palette(len(classes))))
    legend_w = (max([_text_size(c, 0.45)[0] for c in classes] + [0]) + 52) if classes else 0
    img = np.full((h, w, 3), BACKGROUND, dtype=np.uint8)
    _text(img, title, ((w - legend_w) // 2, 28), scale=0.65, thickness=2, anchor="center")
    x0, y0, x1, y1 = 20, 44, w - legend_w - 20, h - 20
    cv2.rectangle(img, (x0, y0), (x1, y1), (170, 170, 170), 1)
    if len(emb):
        fitted = fit(emb[:, None, :], size=(y1 - y0, x1 - x0), margin=0.05)[:, 0] + [x0, y0]
        for i in range(len(emb)):
            p = (int(round(fitted[i, 0])), int(round(fitted[i, 1])))
            cv2.circle(img, p, 4, colours[labels[i].item()], -1, cv2.LINE_AA)
    _legend(img, [(str(c), colours[c]) for c in classes], x1 + 10, y0)
    return _write_png(out_png, img)


# ------------------------------------------------------------------------------------------- curves


def nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    """About `n` round tick values (1, 2, 5 x 10^k steps) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return np.array([0.0])
    if hi <= lo:
        hi = lo + (abs(lo) if lo else 1.0)
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(s * mag for s in (1, 2, 5, 10) if s * mag >= raw)
    start = math.floor(lo / step) * step
    stop = math.ceil(hi / step) * step
    return np.round(np.arange(start, stop + step / 2, step), 12)


def _tick_label(v: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        return f"{v:.1e}"
    return f"{v:.4g}"


def loss_curves(
    out_png: str | os.PathLike,
    curves: Mapping[str, Sequence[tuple[float, float]]],
    title: str = "loss",
    size: tuple[int, int] = (480, 720),
    xlabel: str = "step",
    ylabel: str = "loss",
) -> Path:
    """PNG of the training curves: one polyline per `curves` name (list of (step, value)), axes with
    ticks and grid, legend at the top right. Non-finite values are left out of a curve."""
    h, w = size
    img = np.full((h, w, 3), BACKGROUND, dtype=np.uint8)
    data = {}
    for name, pts in curves.items():
        a = np.asarray(list(pts), dtype=np.float64).reshape(-1, 2)
        data[name] = a[np.isfinite(a).all(axis=1)]
    allp = np.concatenate([a for a in data.values() if len(a)] or [np.zeros((0, 2))])
    if len(allp):
        xt = nice_ticks(allp[:, 0].min(), allp[:, 0].max(), 6)
        yt = nice_ticks(allp[:, 1].min(), allp[:, 1].max(), 5)
    else:
        xt, yt = np.array([0.0, 1.0]), np.array([0.0, 1.0])
    ylab_w = max(_text_size(_tick_label(v), 0.4)[0] for v in yt)
    x0, x1 = 40 + ylab_w, w - 20
    y0, y1 = 44, h - 50
    xlo, xhi = float(xt[0]), float(xt[-1]) if xt[-1] > xt[0] else float(xt[0]) + 1
    ylo, yhi = float(yt[0]), float(yt[-1]) if yt[-1] > yt[0] else float(yt[0]) + 1

    def px(x: float | np.ndarray, y: float | np.ndarray) -> tuple[Any, Any]:  # numpy floats for numbers
        return (
            x0 + (np.asarray(x) - xlo) / (xhi - xlo) * (x1 - x0),
            y1 - (np.asarray(y) - ylo) / (yhi - ylo) * (y1 - y0),
        )

    _text(img, title, ((x0 + x1) // 2, 28), scale=0.65, thickness=2, anchor="center")
    for v in xt:
        xx = int(round(px(v, ylo)[0]))
        cv2.line(img, (xx, y0), (xx, y1), _GRID, 1)
        cv2.line(img, (xx, y1), (xx, y1 + 5), _AXIS, 1)
        _text(img, _tick_label(v), (xx, y1 + 20), scale=0.4, anchor="center")
    for v in yt:
        yy = int(round(px(xlo, v)[1]))
        cv2.line(img, (x0, yy), (x1, yy), _GRID, 1)
        cv2.line(img, (x0 - 5, yy), (x0, yy), _AXIS, 1)
        _text(img, _tick_label(v), (x0 - 8, yy + 4), scale=0.4, anchor="right")
    cv2.line(img, (x0, y1), (x1, y1), _AXIS, 1)
    cv2.line(img, (x0, y0), (x0, y1), _AXIS, 1)
    _text(img, xlabel, ((x0 + x1) // 2, h - 12), scale=0.45, anchor="center")
    _text(img, ylabel, (8, y0 - 10), scale=0.45)
    colours = dict(zip(data, palette(len(data))))
    for name, a in data.items():
        if not len(a):
            continue
        a = a[np.argsort(a[:, 0], kind="stable")]
        xs, ys = px(a[:, 0], a[:, 1])
        pts = np.round(np.stack([xs, ys], axis=1) * 16).astype(np.int32).reshape(-1, 1, 2)
        if len(a) == 1:
            cv2.circle(img, tuple(int(v) for v in np.round([xs[0], ys[0]])), 3, colours[name], -1, cv2.LINE_AA)
        else:
            cv2.polylines(img, [pts], False, colours[name], 2, cv2.LINE_AA, shift=4)
    legend = [(str(n), colours[n]) for n in data]
    lw = max([_text_size(n, 0.45)[0] for n, _ in legend] + [0]) + 40
    _legend(img, legend, x1 - lw - 8, y0 + 8, line=True)
    return _write_png(out_png, img)


# ------------------------------------------------------------------------------------------ report

_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*")


def _inline(text: str) -> str:
    """Escaped text with the Markdown our tables write inline: `code` and **bold**."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(html.escape(text[pos : m.start()]))
        out.append(
            f"<code>{html.escape(m.group(1))}</code>"
            if m.group(1) is not None
            else f"<strong>{html.escape(m.group(2))}</strong>"
        )
        pos = m.end()
    out.append(html.escape(text[pos:]))
    return "".join(out)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_html(text: str) -> str:
    """HTML of the Markdown that `pats.tables` writes: paragraphs, `- ` lists, `#` headings and pipe tables."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        line = lines[i].rstrip()
        if not line.strip():
            i += 1
        elif line.lstrip().startswith("|"):
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            body = rows[2:] if len(rows) > 1 and all(set(c) <= set(":-") and c for c in rows[1]) else rows[1:]
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0])
            trs = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
            blocks.append(f"<table><thead><tr>{head}</tr></thead><tbody>{trs}</tbody></table>")
        elif line.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{_inline(lines[i][2:].strip())}</li>")
                i += 1
            blocks.append(f"<ul>{''.join(items)}</ul>")
        elif line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 1, 6)  # the page's own title is the h1
            blocks.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
            i += 1
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not lines[i].lstrip().startswith(("|", "- ", "#")):
                para.append(lines[i].strip())
                i += 1
            blocks.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(blocks)


_REPORT_CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:72em;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.25em .6em;
text-align:right}th:first-child,td:first-child{text-align:left}thead{background:#f3f3f3}
figure{display:inline-block;margin:.5em 1em .5em 0;vertical-align:top}figcaption{font-size:.85em;color:#555}
img,video{max-width:100%;border:1px solid #ddd}code{background:#f6f6f6;padding:0 .2em}"""


def write_report(
    out_html: str | os.PathLike,
    title: str,
    facts: Mapping[str, str],
    tables_md: str,
    media: Sequence[str | os.PathLike],
) -> Path:
    """Write one self-contained HTML page of a run: its facts, its tables (Markdown, see `markdown_html`),
    and its pictures and videos (files beside the page, linked by relative path, so the folder can move).
    Videos play in a browser (`render_video` writes H.264), under their poster where one lies beside them
    (`poster_path`). Returns the page's path."""
    out = Path(out_html)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in facts.items())
    figures = []
    for path in map(Path, media):
        rel = html.escape(os.path.relpath(path, out.parent).replace(os.sep, "/"), quote=True)
        if path.suffix == ".mp4":
            still = poster_path(path)
            cover = (
                f' poster="{html.escape(os.path.relpath(still, out.parent).replace(os.sep, "/"), quote=True)}"'
                if still.is_file()
                else ""
            )
            figures.append(
                f'<figure><video controls preload="metadata"{cover} src="{rel}"></video>'
                f"<figcaption>{html.escape(path.stem)}</figcaption></figure>"
            )
        elif path.suffix == ".png":
            figures.append(
                f'<figure><img src="{rel}" alt="{html.escape(path.stem)}">'
                f"<figcaption>{html.escape(path.stem)}</figcaption></figure>"
            )
    page = (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_REPORT_CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n"
        f'<table class="facts">{rows}</table>\n<h2>Results</h2>\n{markdown_html(tables_md)}\n'
        f"<h2>Pictures</h2>\n{''.join(figures)}\n</body></html>\n"
    )
    atomic.write_text(page, out)
    return out
