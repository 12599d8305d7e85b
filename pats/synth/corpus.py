"""The raw corpus on disk: videos and intervals, the tables, audio, transcripts, keypoints and ground truth."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np
import soundfile as sf

from .. import __version__
from .. import skeleton as sk
from ..raw import COLUMNS, format_time
from ..registry import SPEECH_SOURCES
from ..shards import SPLITS
from . import openpose_writer as opw
from . import speech as sp
from . import transcript_writer as tw
from .gestures import SHAPES, GestureTrack, render_gestures
from .openpose_writer import Noise
from .styles import DEFAULT_SPEAKERS, FRAME_SIZE, STYLE_FIELD_DOCS, Style, resolve_styles

#: Version of the synthetic raw layout (bump when a file's meaning changes).
FORMAT_VERSION = 2
#: Share of the gesture motion the audio determines by default, chosen so that the loudness-to-wrist-speed
#: correlation matches the real PATS interval's (docs/synth.md, "Calibration").
DEFAULT_COUPLING = 1.0
INTERVAL_COLUMNS = COLUMNS
FAULT_COLUMNS = ("row", "interval_id", "fault", "file", "code", "expect")
#: Date part of every timestamp; the time part is the offset into the video.
TIMESTAMP_DATE = "2019-09-26"
SPLIT_SHARE = {"train": 0.70, "dev": 0.15, "test": 0.15}
FPS_CHOICES = (25.0, 29.97, 30.0)
_AUDIO_SUBTYPE = {"wav": "PCM_16", "flac": "PCM_16", "mp3": "MPEG_LAYER_III"}
_AUDIO_FORMAT = {"wav": "WAV", "flac": "FLAC", "mp3": "MP3"}
# RNG stream ids, so that each part of each video has its own reproducible stream
_PLAN, _SPEECH, _AUDIO, _GESTURE, _NOISE, _FAULT = range(6)


@dataclass
class SynthReport:
    """What `synthesize` wrote."""

    out: Path
    intervals_csv: Path
    videos_csv: Path
    truth_h5: Path
    styles_json: Path
    synth_json: Path
    faults_csv: Path | None
    speakers: list[str]
    n_videos: int
    n_intervals: int
    n_frames: int
    audio_seconds: float
    n_faults: int
    speech: str
    faults: list[dict] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def n_speakers(self) -> int:
        """Number of speakers."""
        return len(self.speakers)


@dataclass
class VideoSpec:
    """One video to render: who, where its intervals lie (source frames, inclusive), which split."""

    speaker_index: int
    style: Style
    video: str
    video_fn: str
    split: str
    fps: float
    n_frames: int
    intervals: list[tuple[int, int]]
    stream: tuple[int, ...]
    fault: str = ""


def timestamp(seconds_ns: int) -> str:
    """PATS timestamp of an offset into the video: '2019-09-26 HH:MM:SS.fffffffff'."""
    return format_time(seconds_ns, TIMESTAMP_DATE)


def frame_ns(frame: int, fps: float) -> int:
    """Time of a source frame in integer nanoseconds."""
    return int(round(frame * 1e9 / fps))


def video_link(seed: int, video: str) -> str:
    """A made-up but deterministic YouTube link for a video."""
    alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_"
    h = hashlib.sha256(f"pats-synth:{seed}:{video}".encode()).digest()
    return "https://www.youtube.com/watch?v=" + "".join(alphabet[b % 64] for b in h[:11])


def video_key(video_fn: str) -> str:
    """Keypoint folder name of a video file name (PATS: up to the first '.', spaces to '_')."""
    return video_fn.split(".")[0].replace(" ", "_")


def _interval_durations(budget: float, rng: np.random.Generator) -> list[float]:
    """Interval lengths summing to `budget` s: mean about 10 s with a PATS-like right skew."""
    if budget < 5.0:
        return [max(budget, 2.0)]
    out: list[float] = []
    while sum(out) < budget:
        out.append(float(np.clip(rng.lognormal(np.log(8.5), 0.55), 3.0, 35.0)))
    excess = sum(out) - budget
    out[-1] -= excess
    if out[-1] < 3.0 and len(out) > 1:
        last = out.pop()
        out[-1] += last
    return out


def plan_videos(styles: Sequence[Style], minutes: float, seed: int) -> list[VideoSpec]:
    """Videos and intervals for every speaker: `minutes` of intervals in all, split evenly between speakers."""
    per_speaker = max(minutes * 60.0 / len(styles), 6.0)
    target_video = float(np.clip(per_speaker / 5.0, 20.0, 120.0))
    specs: list[VideoSpec] = []
    for si, style in enumerate(styles):
        rng = np.random.default_rng([seed, _PLAN, si])
        budgets: list[tuple[str, float]] = []
        for split in SPLITS:
            b = per_speaker * SPLIT_SHARE[split]
            k = max(1, int(round(b / target_video)))
            shares = rng.dirichlet(np.full(k, 4.0))
            budgets += [(split, b * float(s)) for s in shares]
        order = rng.permutation(len(budgets))
        for vi, bi in enumerate(order):
            split, budget = budgets[int(bi)]
            fps = float(FPS_CHOICES[int(rng.integers(0, len(FPS_CHOICES)))])
            durs = _interval_durations(budget, rng)
            t = float(rng.uniform(0.4, 1.5))
            frames = []
            for d in durs:
                a = int(round(t * fps))
                b = a + max(int(round(d * fps)), 2)
                frames.append((a, b))
                t = b / fps + float(rng.uniform(0.6, 3.0))
            n_frames = int(round((frames[-1][1] / fps + float(rng.uniform(0.5, 1.2))) * fps))
            video = f"{style.name}_video{vi:03d}"
            video_fn = f"{style.name} video{vi:03d}.mp4" if vi % 3 == 2 else f"{video}.mp4"
            specs.append(VideoSpec(si, style, video, video_fn, split, fps, n_frames, frames, (seed, si, vi)))
    return specs


class CorpusWriter:
    """Renders videos into OUT and collects the rows of the tables."""

    def __init__(
        self, out: Path, seed: int, noise: Noise, speech: str, truth: h5py.File, coupling: float = 1.0
    ) -> None:
        self.out = out
        self.coupling = coupling
        self.seed = seed
        self.noise = noise
        self.speech = speech
        self.truth = truth
        self.interval_rows: list[dict] = []
        self.video_rows: list[tuple[str, float]] = []
        self.n_frames = 0
        self.audio_seconds = 0.0
        self._voices: dict[str, sp.EspeakVoice] = {}
        self._next_id = 0

    def new_id(self) -> str:
        """The next unique interval id."""
        self._next_id += 1
        return f"syn{self._next_id:06d}"

    def audio_path(self, spec: VideoSpec) -> Path:
        """Audio file of a video."""
        return self.out / "audio" / f"{spec.video}.{spec.style.audio_format}"

    def transcript_path(self, spec: VideoSpec) -> Path:
        """Transcript file of a video."""
        return self.out / "transcripts" / f"{spec.video}.{tw.EXTENSIONS[spec.style.transcript_format]}"

    def keypoint_dir(self, spec: VideoSpec) -> Path:
        """Keypoint folder of a video."""
        return self.out / "keypoints" / spec.video

    def add_row(
        self, spec: VideoSpec, a: int, b: int, interval_id: str | None = None, speaker: str | None = None
    ) -> int:
        """Append an intervals.csv row for source frames a..b of the video; returns its 0-based row."""
        s_ns, e_ns = frame_ns(a, spec.fps), frame_ns(b, spec.fps)
        self.interval_rows.append(
            {
                "interval_id": interval_id or self.new_id(),
                "speaker": speaker or spec.style.name,
                "dataset": spec.split,
                "start_time": timestamp(s_ns),
                "end_time": timestamp(e_ns),
                "delta_time": f"{(e_ns - s_ns) / 1e9:.9f}",
                "video_fn": spec.video_fn,
                "video_link": video_link(self.seed, spec.video),
            }
        )
        return len(self.interval_rows) - 1

    def render(self, spec: VideoSpec, nobody: bool = False) -> dict:
        """Write keypoints, audio, transcript and truth of one video; returns its words and plan."""
        style = spec.style
        sr = style.sample_rate
        duration = spec.n_frames / spec.fps
        rng = {k: np.random.default_rng([*spec.stream, k]) for k in (_SPEECH, _AUDIO, _GESTURE, _NOISE)}
        plan = sp.plan_speech(duration, style, rng[_SPEECH])
        if self.speech == "espeak-ng":
            voice = self._voices.get(style.name)
            if voice is None:
                voice = self._voices[style.name] = sp.EspeakVoice(style, sr)
            plan, audio = sp.espeak_speech(plan, voice, rng[_AUDIO])
        else:
            audio = sp.synthesize_audio(plan, style, sr, rng[_AUDIO])
        envelope = sp.loudness_envelope(audio, sr)
        track = render_gestures(
            style, plan, envelope, audio, sr, spec.fps, spec.n_frames, rng[_GESTURE], FRAME_SIZE, self.coupling
        )
        obs = opw.observe(track, self.noise, rng[_NOISE], style.face, FRAME_SIZE)
        texts = opw.empty_frames(spec.n_frames) if nobody else opw.format_frames(obs, style.face)
        opw.write_frames(str(self.keypoint_dir(spec)), spec.video, texts)

        apath = self.audio_path(spec)
        apath.parent.mkdir(parents=True, exist_ok=True)
        sf.write(
            str(apath), audio, sr, format=_AUDIO_FORMAT[style.audio_format], subtype=_AUDIO_SUBTYPE[style.audio_format]
        )
        tpath = self.transcript_path(spec)
        tpath.parent.mkdir(parents=True, exist_ok=True)
        text = tw.render(style.transcript_format, plan.words, plan.phones, round(duration, 6), list(plan.word_phrase))
        tpath.write_text(text, encoding="utf-8", newline="\n")

        self.video_rows.append((spec.video_fn, spec.fps))
        self.n_frames += spec.n_frames
        self.audio_seconds += len(audio) / sr
        self._write_truth(spec, plan, envelope, track, obs, nobody)
        return {"plan": plan, "track": track}

    def _write_truth(
        self,
        spec: VideoSpec,
        plan: sp.SpeechPlan,
        envelope: np.ndarray,
        track: GestureTrack,
        obs: opw.Observation,
        nobody: bool,
    ) -> None:
        g = self.truth.require_group("videos").create_group(spec.video)
        g.attrs.update(
            {
                "speaker": spec.style.name,
                "video_fn": spec.video_fn,
                "split": spec.split,
                "fps": spec.fps,
                "n_frames": spec.n_frames,
                "duration": spec.n_frames / spec.fps,
                "sample_rate": spec.style.sample_rate,
                "audio": os.path.relpath(self.audio_path(spec), self.out),
                "transcript": os.path.relpath(self.transcript_path(spec), self.out),
                "keypoints": os.path.relpath(self.keypoint_dir(spec), self.out),
                "shoulder_px": track.shoulder_px,
                "neck_offset_px": np.array(track.neck_offset),
                "speech": plan.source,
                "fault": spec.fault,
                "lag_s": spec.style.lag_s,
            }
        )
        d = g.create_dataset("loudness", data=envelope)
        d.attrs["rate"] = sp.ENVELOPE_RATE
        d.attrs["definition"] = "RMS in 25 ms Hann windows of the audio, (dBFS + 60) / 60 clipped to [0, 1]"
        s = g.create_group("strokes")
        st = track.strokes
        s.create_dataset("time", data=st.time)
        s.create_dataset("peak_time", data=st.peak_time)
        s.create_dataset("shape", data=st.shape.astype(np.int64))
        s.create_dataset("amplitude", data=st.amplitude)
        s.create_dataset("half_width", data=st.half_width)
        s.create_dataset("audio", data=st.audio.astype(bool))
        s.attrs["shape_names"] = json.dumps(list(spec.style.repertoire))
        g.create_dataset("phrases", data=plan.phrases)
        g.create_dataset("pauses", data=plan.pauses)
        g.create_dataset("syllables", data=plan.syllables)
        g.create_dataset("syllable_stress", data=plan.syllable_stress)
        w = g.create_group("words")
        w.create_dataset("text", data=np.array([x[0] for x in plan.words], dtype=object), dtype=h5py.string_dtype())
        w.create_dataset("times", data=np.array([(x[1], x[2]) for x in plan.words], dtype=np.float64).reshape(-1, 2))
        p = g.create_dataset("pose", data=track.pose)
        p.attrs["layout"] = "(frame, PATS joint, xy): absolute image pixels, y down, frame n at n/fps s, noise-free"
        o = g.create_dataset("oracle", data=track.oracle)
        o.attrs["layout"] = p.attrs["layout"]
        o.attrs["definition"] = (
            "the pose the audio determines: the audio-driven strokes and engagement only "
            "(the independent engagement at its mean), without the free wander and posture shifts"
        )
        g.create_dataset("activity", data=track.activity.astype(np.float32))
        nz = g.create_group("noise")
        nz.create_dataset("no_person", data=np.ones(spec.n_frames, bool) if nobody else obs.no_person)
        nz.create_dataset("second_person", data=obs.second & (not nobody))
        nz.create_dataset("second_first", data=obs.second_first & (not nobody))


def _write_csv(path: Path, columns: Sequence[str], rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    path.write_text(buf.getvalue(), encoding="utf-8", newline="")


def _resolve_speech(speech: str) -> str:
    if speech == "auto":
        return "espeak-ng" if sp.espeak_available() else "synthetic"
    if speech not in SPEECH_SOURCES:
        raise ValueError("speech must be 'synthetic', 'espeak-ng' or 'auto'")
    if speech == "espeak-ng" and not sp.espeak_available():
        raise RuntimeError("speech='espeak-ng' but espeak-ng is not installed (apt-get install espeak-ng)")
    return speech


def synthesize(
    out: str | os.PathLike,
    speakers: int = 4,
    minutes: float = 10.0,
    seed: int = 0,
    faults: bool = False,
    styles: Sequence[str | Style] | None = None,
    noise: Noise | None = None,
    speech: str = "synthetic",
    progress: Callable[[int, int], None] | None = None,
    coupling: float = DEFAULT_COUPLING,
) -> SynthReport:
    """Write a synthetic raw PATS-like corpus into `out` (minutes = total interval time of all speakers)."""
    t0 = time.perf_counter()
    out = Path(out)
    style_list = resolve_styles(speakers, styles)
    noise = Noise() if noise is None else noise
    source = _resolve_speech(speech)
    if minutes <= 0:
        raise ValueError("minutes must be positive")
    if not 0.0 <= coupling <= 1.0:
        raise ValueError(f"coupling must lie in [0, 1], got {coupling}")
    for sub in ("keypoints", "audio", "transcripts", "truth"):
        if (out / sub).exists():
            shutil.rmtree(out / sub)
    for f in ("intervals.csv", "videos.csv", "faults.csv", "synth.json"):
        if (out / f).exists():
            (out / f).unlink()
    (out / "truth").mkdir(parents=True, exist_ok=True)

    specs = plan_videos(style_list, minutes, seed)
    from . import faults as fault_mod

    fault_plans = fault_mod.plan_faults(style_list[0], seed) if faults else []
    total = len(specs) + len(fault_plans)
    truth_path = out / "truth" / "truth.h5"
    fault_rows: list[dict] = []
    with h5py.File(truth_path, "w", track_order=True) as h5:
        _truth_header(h5, style_list, seed, coupling)
        writer = CorpusWriter(out, seed, noise, source, h5, coupling)
        done = 0
        for spec in specs:
            writer.render(spec)
            for a, b in spec.intervals:
                writer.add_row(spec, a, b)
            done += 1
            if progress is not None:
                progress(done, total)
        for fp in fault_plans:
            fault_rows += fault_mod.apply_fault(writer, fp)
            done += 1
            if progress is not None:
                progress(done, total)

    _write_csv(out / "intervals.csv", INTERVAL_COLUMNS, writer.interval_rows)
    (out / "videos.csv").write_text(
        "video_fn,fps\n" + "".join(f"{fn},{fps:g}\n" for fn, fps in writer.video_rows), encoding="utf-8"
    )
    faults_csv = None
    if faults:
        faults_csv = out / "faults.csv"
        _write_csv(faults_csv, FAULT_COLUMNS, fault_rows)
    styles_json = out / "truth" / "styles.json"
    styles_json.write_text(json.dumps(_styles_doc(style_list), indent=2) + "\n", encoding="utf-8")
    settings = {
        "generator": "pats.synth",
        "version": __version__,
        "format_version": FORMAT_VERSION,
        "seed": seed,
        "speakers": [s.name for s in style_list],
        "minutes": minutes,
        "faults": faults,
        "coupling": coupling,
        "speech": source,
        "noise": asdict(noise),
        "frame_size": list(FRAME_SIZE),
        "envelope_rate": sp.ENVELOPE_RATE,
        "fps_choices": list(FPS_CHOICES),
        "counts": {
            "videos": len(writer.video_rows),
            "intervals": len(writer.interval_rows),
            "frames": writer.n_frames,
            "audio_seconds": round(writer.audio_seconds, 6),
            "faults": len(fault_rows),
        },
    }
    synth_json = out / "synth.json"
    synth_json.write_text(json.dumps(settings, indent=2) + "\n", encoding="utf-8")
    return SynthReport(
        out=out,
        intervals_csv=out / "intervals.csv",
        videos_csv=out / "videos.csv",
        truth_h5=truth_path,
        styles_json=styles_json,
        synth_json=synth_json,
        faults_csv=faults_csv,
        speakers=[s.name for s in style_list],
        n_videos=len(writer.video_rows),
        n_intervals=len(writer.interval_rows),
        n_frames=writer.n_frames,
        audio_seconds=writer.audio_seconds,
        n_faults=len(fault_rows),
        speech=source,
        faults=fault_rows,
        elapsed_s=time.perf_counter() - t0,
    )


def _truth_header(h5: h5py.File, styles: Sequence[Style], seed: int, coupling: float) -> None:
    h5.attrs.update(
        {
            "coupling": coupling,
            "generator": "pats.synth",
            "version": __version__,
            "format_version": FORMAT_VERSION,
            "seed": seed,
            "frame_size": np.array(FRAME_SIZE),
            "envelope_rate": sp.ENVELOPE_RATE,
            "joint_names": json.dumps(list(sk.JOINTS)),
            "lag_s": json.dumps({s.name: s.lag_s for s in styles}),
        }
    )
    g = h5.create_group("speakers")
    for s in styles:
        sg = g.create_group(s.name)
        sg.attrs.update(
            {
                "lag_s": s.lag_s,
                "primary_arm": s.primary_arm,
                "frequency": s.frequency,
                "orientation": s.orientation,
                "posture": s.posture,
                "shoulder_px": s.shoulder_px,
                "repertoire": json.dumps(list(s.repertoire)),
                "style": json.dumps(s.to_dict()),
            }
        )


def _styles_doc(styles: Sequence[Style]) -> dict:
    return {
        "_doc": STYLE_FIELD_DOCS,
        "default_speaker_order": list(DEFAULT_SPEAKERS),
        "speakers": {s.name: s.to_dict() for s in styles},
        "shapes": {name: asdict(shape) for name, shape in SHAPES.items()},
        "shape_doc": "wrist displacement of a stroke, arm-local (out, down, forward) shoulder lengths: "
        "wind-up point, stroke end (apex), path bulge; hand curl per finger, roll (rad), spread",
    }
