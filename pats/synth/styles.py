"""Speaker styles of the synthetic corpus: the paper's four attributes plus body size, framing and voice.

A `Style` holds categorical labels (primary arm, gesture frequency, orientation, posture) and the numbers
that realise them. Numbers left at `None` are derived from the labels (see the `effective_*` properties), so
`dataclasses.replace(style, frequency="low")` changes the behaviour and not only the label.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, cast

PRIMARY_ARMS = ("left", "right", "both")
FREQUENCIES = ("low", "high")
ORIENTATIONS = ("left", "frontal", "right")
POSTURES = ("sitting", "standing")
RESTS = ("desk", "lap", "hanging", "clasped")
AUDIO_FORMATS = ("wav", "flac", "mp3")
TRANSCRIPT_FORMATS = ("textgrid_long", "textgrid_short", "gentle", "csv")
FACE_MODES = ("points", "zeros", "off")

#: Frame size of every synthetic video, in pixels (width, height).
FRAME_SIZE: tuple[int, int] = (1280, 720)

# Stroke selection per gesture-frequency label: minimum gap between strokes (s), the quantile of a video's
# loudness-peak heights above which a peak may carry a stroke, and the half-width of a stroke's time window.
_FREQUENCY_PARAMS = {
    "high": {"min_gap_s": 0.4, "quantile": 0.2, "half_width_s": 0.45, "stroke_gain": 1.0},
    "low": {"min_gap_s": 1.2, "quantile": 0.7, "half_width_s": 0.75, "stroke_gain": 1.3},
}
_YAW_DEG = {"left": -40.0, "frontal": 0.0, "right": 40.0}
_REST = {"sitting": "desk", "standing": "hanging"}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
#: Names of the gesture shapes a repertoire may use (their trajectories are `gestures.SHAPES`).
SHAPE_NAMES: tuple[str, ...] = ("beat", "sweep", "circle", "point", "open_palm", "chop", "raise")


@dataclass(frozen=True)
class Style:
    """One speaker's gesture style, body, framing and voice (all lengths in shoulder units unless `_px`)."""

    name: str
    #: Arm that gestures: "right" or "left" (the speaker's own side; PATS RWrist/LWrist) or "both".
    primary_arm: str = "right"
    #: Gesture frequency label: "high" strokes on most loudness peaks, "low" on the strongest only.
    frequency: str = "high"
    #: Where the body faces in the image: "left", "frontal" or "right" (turned bodies foreshorten in x).
    orientation: str = "frontal"
    #: "sitting" (lower in the frame, hands rest on a desk, legs undetected) or "standing".
    posture: str = "sitting"
    #: Neck-to-right-shoulder length in pixels when frontal (seen: times cos(yaw); real PATS: about 89 to 165).
    shoulder_px: float = 130.0
    #: Mean neck position in the 1280x720 frame, pixels.
    neck_xy: tuple[float, float] = (640.0, 360.0)
    #: Delay of a stroke's peak wrist speed after the loudness peak that triggered it, seconds.
    lag_s: float = 0.2
    #: The speaker's gesture shapes (3-5 names of `gestures.SHAPES`).
    repertoire: tuple[str, ...] = ("beat", "sweep", "open_palm")
    #: Scale of every stroke displacement.
    amplitude: float = 1.8
    #: Stroke gain of the non-primary arm; None: 1.0 for "both", 0.5 otherwise.
    secondary_gain: float | None = None
    #: Body yaw in degrees, positive facing image right; None: from `orientation` (-40, 0, +40).
    yaw_deg: float | None = None
    #: Minimum gap between strokes, s; None: from `frequency`.
    stroke_min_gap_s: float | None = None
    #: Quantile of loudness-peak height a peak must exceed to carry a stroke; None: from `frequency`.
    stroke_quantile: float | None = None
    #: Half-width of a stroke's time window, s; None: from `frequency`.
    stroke_half_width_s: float | None = None
    #: Probability that an eligible loudness peak carries no stroke.
    stroke_skip: float = 0.1
    #: Probability that a stroke's shape follows the audio (brightness of the stressed vowel), else random.
    shape_coupling: float = 0.7
    #: Duration of a stroke's fast phase, s (real wrists peak at about 30-60 shoulder-normalised px per frame).
    stroke_phase_s: float = 0.45
    #: Slow posture shifts of the gesture space while speaking (sd, shoulder lengths; about 0.08 Hz).
    posture_shift: float = 0.4
    #: Free gesticulation wander while speaking (sd, shoulder lengths; about 0.6 Hz), never audio-driven.
    wander: float = 0.15
    #: Relative size of the wander and posture shifts per arm-local axis (out, down, forward); real wrists move
    #: mostly up and down.
    wander_axes: tuple[float, float, float] = (0.7, 1.0, 0.4)
    #: The same for the non-primary arm; None: 0.6 x `wander_axes`.
    secondary_axes: tuple[float, float, float] | None = None
    #: Free wrist flexion (sd, degrees; about 0.8 Hz): the hand turns away from the line of the forearm.
    hand_flex_deg: float = 70.0
    #: How far the non-primary arm comes into the gesture space while speaking (0 rest, 1 the primary's hold).
    secondary_hold: float = 0.6
    #: Rest pose in pauses: "desk", "lap", "hanging", "clasped"; None: desk when sitting, hanging standing.
    rest: str | None = None
    #: Depth of the gesture space (wrist hold position) below the shoulder, shoulder units.
    gesture_height: float = 1.45
    #: Voice: mean fundamental frequency, Hz.
    f0_hz: float = 120.0
    #: Voice: scale of the formant frequencies (1.0 adult male, about 1.15 female).
    formant_scale: float = 1.0
    #: Syllables per second while speaking.
    syllable_rate_hz: float = 4.5
    #: Mean pause between phrases, s.
    pause_s: float = 0.65
    #: Words per phrase (min, max).
    phrase_words: tuple[int, int] = (4, 11)
    #: Audio file: sample rate (Hz) and format ("wav", "flac", "mp3").
    sample_rate: int = 16000
    audio_format: str = "wav"
    #: Transcript file format: "textgrid_long", "textgrid_short", "gentle", "csv".
    transcript_format: str = "textgrid_long"
    #: Face keypoints in the OpenPose JSON: "points" (70 points), "zeros" (face not found), "off" (empty).
    face: str = "points"

    def __post_init__(self) -> None:
        checks = [
            ("primary_arm", PRIMARY_ARMS),
            ("frequency", FREQUENCIES),
            ("orientation", ORIENTATIONS),
            ("posture", POSTURES),
            ("audio_format", AUDIO_FORMATS),
            ("transcript_format", TRANSCRIPT_FORMATS),
            ("face", FACE_MODES),
        ]
        for attr, allowed in checks:
            if getattr(self, attr) not in allowed:
                raise ValueError(f"Style {self.name!r}: {attr}={getattr(self, attr)!r} not in {allowed}")
        if not _NAME_RE.match(self.name):
            raise ValueError(f"Style name {self.name!r} must be file-name safe: letters, digits, '_' and '-'")
        if self.rest is not None and self.rest not in RESTS:
            raise ValueError(f"Style {self.name!r}: rest={self.rest!r} not in {RESTS}")
        if not 3 <= len(self.repertoire) <= 5:
            raise ValueError(f"Style {self.name!r}: the repertoire needs 3-5 shapes, got {len(self.repertoire)}")
        unknown = [r for r in self.repertoire if r not in SHAPE_NAMES]
        if unknown:
            raise ValueError(f"Style {self.name!r}: unknown shape(s) {unknown}; shapes: {', '.join(SHAPE_NAMES)}")
        if not 0.0 <= self.lag_s <= 0.6:
            raise ValueError(f"Style {self.name!r}: lag_s must lie in [0, 0.6] s")
        if self.shoulder_px <= 0:
            raise ValueError(f"Style {self.name!r}: shoulder_px must be positive")

    @property
    def effective_yaw_deg(self) -> float:
        """Body yaw in degrees actually used."""
        return _YAW_DEG[self.orientation] if self.yaw_deg is None else float(self.yaw_deg)

    @property
    def effective_secondary_gain(self) -> float:
        """Stroke gain of the non-primary arm actually used."""
        if self.secondary_gain is not None:
            return float(self.secondary_gain)
        return 1.0 if self.primary_arm == "both" else 0.5

    @property
    def effective_secondary_axes(self) -> tuple[float, float, float]:
        """Relative free motion per axis of the non-primary arm actually used."""
        if self.secondary_axes is not None:
            return cast("tuple[float, float, float]", tuple(float(a) for a in self.secondary_axes))
        return cast("tuple[float, float, float]", tuple(0.6 * float(a) for a in self.wander_axes))

    def _or_frequency_default(self, value: float | None, key: str) -> float:
        return _FREQUENCY_PARAMS[self.frequency][key] if value is None else float(value)

    @property
    def effective_min_gap_s(self) -> float:
        """Minimum gap between strokes actually used, s."""
        return self._or_frequency_default(self.stroke_min_gap_s, "min_gap_s")

    @property
    def effective_quantile(self) -> float:
        """Peak-height quantile threshold actually used."""
        return self._or_frequency_default(self.stroke_quantile, "quantile")

    @property
    def effective_half_width_s(self) -> float:
        """Stroke half-width actually used, s."""
        return self._or_frequency_default(self.stroke_half_width_s, "half_width_s")

    @property
    def effective_stroke_gain(self) -> float:
        """Extra stroke size of the frequency label: fewer strokes come bigger."""
        return _FREQUENCY_PARAMS[self.frequency]["stroke_gain"]

    @property
    def effective_rest(self) -> str:
        """Rest pose actually used."""
        return _REST[self.posture] if self.rest is None else self.rest

    def to_dict(self) -> dict:
        """All fields plus the effective derived values, JSON-ready."""
        d = asdict(self)
        d["neck_xy"] = list(self.neck_xy)
        d["repertoire"] = list(self.repertoire)
        d["phrase_words"] = list(self.phrase_words)
        d["wander_axes"] = list(self.wander_axes)
        d["secondary_axes"] = None if self.secondary_axes is None else list(self.secondary_axes)
        d["effective"] = {
            "yaw_deg": self.effective_yaw_deg,
            "secondary_gain": self.effective_secondary_gain,
            "secondary_axes": list(self.effective_secondary_axes),
            "stroke_min_gap_s": self.effective_min_gap_s,
            "stroke_quantile": self.effective_quantile,
            "stroke_half_width_s": self.effective_half_width_s,
            "rest": self.effective_rest,
            "stroke_gain": self.effective_stroke_gain,
        }
        return d


#: What each Style field means, written into truth/styles.json next to the values.
STYLE_FIELD_DOCS: dict[str, str] = {
    "name": "speaker key (a real PATS speaker name for the presets)",
    "primary_arm": "arm that gestures: right/left (the speaker's own side, PATS RWrist/LWrist) or both",
    "frequency": "gesture frequency label: high = strokes on most loudness peaks, low = strongest peaks only",
    "orientation": "direction the body faces in the image: left, frontal, right (turned: shoulders foreshortened)",
    "posture": "sitting (lower in the frame, hands rest on a desk, legs undetected) or standing",
    "shoulder_px": "neck-to-right-shoulder length in pixels of the frontal body (a turned body shows it times cos(yaw)); before the per-video scale jitter",
    "neck_xy": "mean neck position in the 1280x720 frame, pixels (before the per-video offset)",
    "lag_s": "delay of a stroke's peak wrist speed after the loudness peak that triggered it, seconds",
    "repertoire": "the speaker's gesture shapes; truth stroke shape ids index this list",
    "amplitude": "scale of every stroke displacement",
    "secondary_gain": "stroke gain of the non-primary arm (null: 1.0 for both, 0.5 otherwise)",
    "yaw_deg": "body yaw in degrees, positive = facing image right (null: -40/0/+40 from orientation)",
    "stroke_min_gap_s": "minimum gap between strokes, s (null: 0.45 high, 1.25 low)",
    "stroke_quantile": "a loudness peak carries a stroke only above this quantile of the video's peak heights",
    "stroke_half_width_s": "half-width of a stroke's time window, s (null: 0.30 high, 0.60 low)",
    "stroke_skip": "probability that an eligible peak carries no stroke",
    "shape_coupling": "probability that a stroke's shape follows the brightness of the audio at its peak",
    "stroke_phase_s": "duration of a stroke's fast phase, s",
    "posture_shift": "sd of the slow posture shifts of the gesture space while speaking, shoulder lengths",
    "wander": "sd of the free gesticulation wander while speaking (never audio-driven), shoulder lengths",
    "wander_axes": "relative wander per arm-local axis (out, down, forward)",
    "secondary_axes": "the same for the non-primary arm (null: 0.6 x wander_axes)",
    "hand_flex_deg": "sd of the free wrist flexion (the hand turning away from the forearm's line), degrees",
    "secondary_hold": "how far the non-primary arm comes into the gesture space while speaking (0 rest, 1 hold)",
    "rest": "rest pose in pauses: desk, lap, hanging, clasped (null: desk sitting, hanging standing)",
    "gesture_height": "depth of the gesture space (wrist hold position) below the shoulder, shoulder lengths",
    "f0_hz": "mean fundamental frequency of the voice, Hz",
    "formant_scale": "scale of the formant frequencies of the voice",
    "syllable_rate_hz": "syllables per second while speaking",
    "pause_s": "mean pause between phrases, s",
    "phrase_words": "words per phrase, [min, max]",
    "sample_rate": "sample rate of the audio file, Hz",
    "audio_format": "audio file format: wav, flac, mp3",
    "transcript_format": "transcript format: textgrid_long, textgrid_short, gentle, csv",
    "face": "face keypoints in the JSON: points (70), zeros (not found), off (empty list)",
    "effective": "the values actually used once the null fields are derived from the labels",
}


def _preset(name: str, **kw: Any) -> Style:
    return Style(name=name, **kw)


#: Named presets, keyed by real PATS speaker names (attributes loosely follow the PATS code comments).
STYLE_PRESETS: dict[str, Style] = {
    s.name: s
    for s in [
        _preset(
            "corden",
            primary_arm="both",
            frequency="high",
            orientation="frontal",
            posture="standing",
            shoulder_px=140.0,
            neck_xy=(640.0, 235.0),
            lag_s=0.03,
            repertoire=("beat", "sweep", "open_palm", "circle"),
            f0_hz=118.0,
            sample_rate=16000,
            audio_format="wav",
            transcript_format="textgrid_long",
            rest="clasped",
        ),
        _preset(
            "lec_cosmic",
            primary_arm="right",
            frequency="low",
            orientation="left",
            posture="sitting",
            shoulder_px=116.0,
            neck_xy=(605.8, 450.5),
            lag_s=0.07,
            repertoire=("beat", "point", "chop"),
            f0_hz=105.0,
            syllable_rate_hz=4.1,
            pause_s=0.8,
            sample_rate=44100,
            audio_format="flac",
            transcript_format="textgrid_short",
            face="zeros",
        ),
        _preset(
            "ytch_prof",
            primary_arm="left",
            frequency="low",
            orientation="right",
            posture="sitting",
            shoulder_px=135.0,
            neck_xy=(700.0, 405.0),
            lag_s=0.05,
            repertoire=("sweep", "circle", "open_palm"),
            f0_hz=135.0,
            syllable_rate_hz=4.4,
            sample_rate=48000,
            audio_format="wav",
            transcript_format="gentle",
        ),
        _preset(
            "oliver",
            primary_arm="right",
            frequency="high",
            orientation="frontal",
            posture="sitting",
            shoulder_px=163.5,
            neck_xy=(819.6, 355.9),
            lag_s=0.0,
            secondary_gain=0.6,
            secondary_hold=0.9,
            wander_axes=(0.6, 0.5, 0.4),
            secondary_axes=(1.2, 0.85, 0.15),
            amplitude=1.4,
            repertoire=("beat", "chop", "point", "raise"),
            f0_hz=128.0,
            syllable_rate_hz=5.0,
            pause_s=0.5,
            sample_rate=22050,
            audio_format="mp3",
            transcript_format="csv",
            face="off",
        ),
        _preset(
            "seth",
            primary_arm="right",
            frequency="low",
            orientation="frontal",
            posture="sitting",
            shoulder_px=150.0,
            neck_xy=(660.0, 345.0),
            lag_s=0.1,
            repertoire=("beat", "open_palm", "circle"),
            f0_hz=112.0,
            syllable_rate_hz=4.6,
            sample_rate=16000,
            audio_format="flac",
            transcript_format="textgrid_long",
        ),
        _preset(
            "conan",
            primary_arm="right",
            frequency="high",
            orientation="frontal",
            posture="standing",
            shoulder_px=140.0,
            neck_xy=(620.0, 245.0),
            lag_s=0.05,
            repertoire=("point", "sweep", "raise", "beat"),
            f0_hz=122.0,
            sample_rate=44100,
            audio_format="wav",
            transcript_format="textgrid_short",
        ),
        _preset(
            "fallon",
            primary_arm="left",
            frequency="high",
            orientation="frontal",
            posture="standing",
            shoulder_px=132.0,
            neck_xy=(600.0, 255.0),
            lag_s=0.03,
            repertoire=("open_palm", "beat", "circle", "raise"),
            f0_hz=125.0,
            syllable_rate_hz=4.8,
            sample_rate=44100,
            audio_format="mp3",
            transcript_format="gentle",
            face="off",
        ),
        _preset(
            "maher",
            primary_arm="right",
            frequency="low",
            orientation="frontal",
            posture="standing",
            shoulder_px=125.0,
            neck_xy=(680.0, 260.0),
            lag_s=0.07,
            repertoire=("chop", "point", "beat"),
            f0_hz=110.0,
            sample_rate=48000,
            audio_format="flac",
            transcript_format="csv",
            rest="clasped",
        ),
        # Not in the default order; reachable with styles=[...].
        _preset(
            "noah",
            primary_arm="right",
            frequency="low",
            orientation="frontal",
            posture="sitting",
            shoulder_px=157.4,
            neck_xy=(872.4, 340.7),
            lag_s=0.05,
            repertoire=("beat", "sweep", "open_palm"),
            f0_hz=115.0,
            sample_rate=16000,
            audio_format="wav",
            transcript_format="textgrid_long",
        ),
        _preset(
            "bee",
            primary_arm="both",
            frequency="high",
            orientation="frontal",
            posture="standing",
            shoulder_px=96.9,
            neck_xy=(797.9, 276.0),
            lag_s=0.03,
            repertoire=("point", "chop", "beat", "open_palm"),
            f0_hz=205.0,
            formant_scale=1.15,
            syllable_rate_hz=4.9,
            sample_rate=44100,
            audio_format="flac",
            transcript_format="gentle",
        ),
        _preset(
            "jon",
            primary_arm="right",
            frequency="high",
            orientation="frontal",
            posture="sitting",
            shoulder_px=152.7,
            neck_xy=(925.8, 361.3),
            lag_s=0.05,
            repertoire=("beat", "circle", "raise"),
            f0_hz=120.0,
            sample_rate=48000,
            audio_format="wav",
            transcript_format="csv",
        ),
        _preset(
            "chemistry",
            primary_arm="right",
            frequency="low",
            orientation="left",
            posture="sitting",
            shoulder_px=105.0,
            neck_xy=(660.0, 420.0),
            lag_s=0.05,
            repertoire=("point", "beat", "sweep"),
            f0_hz=130.0,
            sample_rate=16000,
            audio_format="flac",
            transcript_format="textgrid_short",
        ),
        _preset(
            "lec_evol",
            primary_arm="right",
            frequency="low",
            orientation="right",
            posture="sitting",
            shoulder_px=100.0,
            neck_xy=(600.0, 430.0),
            lag_s=0.05,
            repertoire=("point", "beat", "sweep"),
            f0_hz=190.0,
            formant_scale=1.12,
            sample_rate=44100,
            audio_format="wav",
            transcript_format="gentle",
        ),
        _preset(
            "ellen",
            primary_arm="both",
            frequency="low",
            orientation="frontal",
            posture="standing",
            shoulder_px=120.0,
            neck_xy=(640.0, 265.0),
            lag_s=0.07,
            repertoire=("open_palm", "sweep", "circle"),
            f0_hz=195.0,
            formant_scale=1.15,
            sample_rate=48000,
            audio_format="mp3",
            transcript_format="textgrid_long",
        ),
    ]
}

#: Default speaker order. The first 2 and 4 are the paper's 2- and 4-speaker sets (corden, lec_cosmic,
#: ytch_prof, oliver); with all 8 every attribute has a pair differing in that attribute only:
#: frequency oliver/seth, posture seth/maher and oliver/conan, primary arm conan/fallon,
#: orientation lec_cosmic/seth (turned/frontal) and lec_cosmic/ytch_prof (left/right, arm differs too).
DEFAULT_SPEAKERS: tuple[str, ...] = (
    "corden",
    "lec_cosmic",
    "ytch_prof",
    "oliver",
    "seth",
    "conan",
    "fallon",
    "maher",
)


def _generated_style(i: int) -> Style:
    """A deterministic extra style for speaker slots past the presets."""
    arms, freqs, ories, posts = PRIMARY_ARMS, FREQUENCIES, ORIENTATIONS, POSTURES
    posture = posts[i % 2]
    return Style(
        name=f"spk{i:02d}",
        primary_arm=arms[i % 3],
        frequency=freqs[(i // 2) % 2],
        orientation=ories[(i // 3) % 3],
        posture=posture,
        shoulder_px=90.0 + (i * 37) % 75,
        neck_xy=(560.0 + (i * 53) % 160, (400.0 if posture == "sitting" else 255.0)),
        lag_s=0.025 * (i % 5),
        repertoire=tuple(SHAPE_NAMES[(i + k) % len(SHAPE_NAMES)] for k in range(3 + i % 3)),
        f0_hz=100.0 + (i * 17) % 110,
        sample_rate=(16000, 44100, 48000)[i % 3],
        audio_format=AUDIO_FORMATS[i % 3],
        transcript_format=TRANSCRIPT_FORMATS[i % 4],
    )


def resolve_styles(speakers: int, styles: Sequence[str | Style] | str | Style | None = None) -> list[Style]:
    """The speakers' styles: `styles` (preset names or Style objects) if given, else the first N defaults."""
    if styles is None:
        if speakers < 1:
            raise ValueError("speakers must be at least 1")
        names = list(DEFAULT_SPEAKERS) + [n for n in STYLE_PRESETS if n not in DEFAULT_SPEAKERS]
        out = [STYLE_PRESETS[n] for n in names[:speakers]]
        out += [_generated_style(i) for i in range(len(out), speakers)]
    else:
        if isinstance(styles, (str, Style)):
            styles = [styles]
        out = []
        for s in styles:
            if isinstance(s, Style):
                out.append(s)
            elif s in STYLE_PRESETS:
                out.append(STYLE_PRESETS[s])
            else:
                raise ValueError(f"unknown style preset {s!r}; presets: {', '.join(STYLE_PRESETS)}")
        if not out:
            raise ValueError("styles is empty")
    names = [s.name for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"speaker names must be unique, repeated: {dup}")
    return out


def style_field_names() -> list[str]:
    """Names of the Style dataclass fields, in order."""
    return [f.name for f in fields(Style)]
