"""Speech of the synthetic corpus: phrase/word/syllable plans, the audio they sound like, and its loudness.

Two sources. "synthetic": a source-filter voice (harmonic-rich glottal source at a speaker-specific f0
with a declining contour per phrase, three formant resonances per vowel, noise bursts for onsets,
syllable-rate loudness modulation, near-silent pauses). "espeak-ng": each word spoken by espeak-ng
(when installed), placed on the same phrase/pause plan, so the word times come from the synthesised audio.
"""

from __future__ import annotations

import io
import shutil
import subprocess
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from .styles import Style

#: Rate of the loudness envelope that drives the gestures, Hz.
ENVELOPE_RATE: float = 100.0
#: Word and syllable boundaries lie on this grid (s), like forced-aligner output.
TIME_GRID: float = 0.01

# A small English word list with syllables marked by "-"; words of 1-3 syllables. The first field of each
# entry is the syllable index carrying the primary stress; content words are the ones with weight < 3.
_FUNCTION_WORDS = (
    "the a and to of in it is that we you this but so they what be on for was not are with as at "
    "have just like or all can if there do our he she"
).split()
_CONTENT_WORDS = (
    "know think go make time way good new first thing world life day man star light "
    "sun moon earth space look right big small hand work year part fact point mind "
    "peo-ple a-bout real-ly ve-ry oth-er may-be lit-tle some-thing o-ver in-to on-ly al-ways "
    "nev-er prob-lem sci-ence wa-ter ques-tion mon-ey coun-try sto-ry mo-ment e-ven ev-ery "
    "plan-et gal-ax-y to-geth-er fam-i-ly an-oth-er his-to-ry beau-ti-ful an-i-mal com-pa-ny "
    "u-ni-verse en-er-gy pres-i-dent al-read-y re-mem-ber ex-am-ple dif-fer-ent mo-le-cule "
    "ac-tu-al-ly thou-sand gold-en o-cean sil-ver num-ber sim-ple no-bod-y"
).split()
# Stress on the second syllable for these (everything else: first syllable).
_SECOND_STRESS = {"a-bout", "in-to", "to-geth-er", "an-oth-er", "al-read-y", "re-mem-ber", "ex-am-ple", "u-ni-verse"}

VOWELS = ("a", "e", "i", "o", "u")
# Formant frequencies (Hz) and bandwidths of each vowel class, adult male (Peterson & Barney-like).
_FORMANTS = {
    "a": ((730, 90), (1090, 110), (2440, 170)),
    "e": ((530, 70), (1840, 100), (2480, 160)),
    "i": ((290, 60), (2250, 110), (3000, 170)),
    "o": ((570, 80), (840, 90), (2410, 170)),
    "u": ((320, 60), (900, 90), (2240, 160)),
}


def _vowel_class(syllable: str) -> str:
    for ch in syllable:
        if ch in "aeiou":
            return ch
        if ch == "y":
            return "i"
    return "e"


@dataclass(frozen=True)
class Word:
    """One entry of the built-in word list."""

    text: str
    syllables: tuple[str, ...]
    stress: int
    content: bool


def _build_vocabulary() -> tuple[Word, ...]:
    words = []
    for w in _FUNCTION_WORDS:
        words.append(Word(w, (w,), 0, False))
    for w in _CONTENT_WORDS:
        syl = tuple(w.split("-"))
        words.append(Word("".join(syl), syl, 1 if w in _SECOND_STRESS else 0, True))
    return tuple(words)


VOCABULARY: tuple[Word, ...] = _build_vocabulary()
_WORD_WEIGHTS = np.array([3.0 if not w.content else 1.0 for w in VOCABULARY])
_WORD_WEIGHTS /= _WORD_WEIGHTS.sum()


@dataclass
class SpeechPlan:
    """Phrases, words and syllables of one video's speech, in video time (s)."""

    duration: float
    #: (P, 2) start/end of each phrase.
    phrases: np.ndarray
    #: Words: text, start, end, index of its phrase, syllable slice.
    words: list[tuple[str, float, float]]
    word_phrase: np.ndarray
    word_syllables: list[tuple[int, int]]
    #: (S, 3) onset, nucleus, end of each syllable (empty for espeak-ng speech).
    syllables: np.ndarray
    #: Per syllable: vowel class index into VOWELS, stress flag, loudness weight.
    syllable_vowel: np.ndarray
    syllable_stress: np.ndarray
    syllable_gain: np.ndarray
    source: str = "synthetic"
    phones: list[list[tuple[str, float]]] = field(default_factory=list)

    @property
    def pauses(self) -> np.ndarray:
        """(Q, 2) start/end of the silences before, between and after the phrases."""
        edges = [0.0]
        for a, b in self.phrases:
            edges += [float(a), float(b)]
        edges.append(self.duration)
        p = np.array(edges, dtype=np.float64).reshape(-1, 2)
        return p[p[:, 1] - p[:, 0] > 1e-9]


def _q(t: float) -> float:
    return round(round(t / TIME_GRID) * TIME_GRID, 6)


def _phones_of(word: Word, syl_times: list[tuple[float, float]]) -> list[tuple[str, float]]:
    """Made-up phones: per syllable an onset consonant cluster and the vowel, with durations on the grid."""
    out: list[tuple[str, float]] = []
    for syl, (a, b) in zip(word.syllables, syl_times):
        v = next((i for i, ch in enumerate(syl) if ch in "aeiouy"), 0)
        onset, nucleus = syl[:v], syl[v:]
        dur = round(b - a, 6)
        if onset:
            c = _q(min(0.06 + 0.02 * len(onset), dur * 0.4))
            out.append((onset.lower(), c))
            out.append((_vowel_class(nucleus) + "h", round(dur - c, 6)))
        else:
            out.append((_vowel_class(nucleus) + "h", dur))
    n = len(out)
    labelled = []
    for i, (p, d) in enumerate(out):
        suffix = "S" if n == 1 else ("B" if i == 0 else ("E" if i == n - 1 else "I"))
        labelled.append((f"{p}_{suffix}", d))
    return labelled


def plan_speech(duration: float, style: Style, rng: np.random.Generator) -> SpeechPlan:
    """Phrases of words of syllables filling `duration` seconds, separated by pauses, on a 10 ms grid."""
    t = _q(rng.uniform(0.25, 0.8))
    phrases: list[tuple[float, float]]
    phrases, words, word_phrase, word_syl, phones = [], [], [], [], []
    syl_rows, syl_vowel, syl_stress, syl_gain = [], [], [], []
    base = 1.0 / style.syllable_rate_hz
    end_limit = duration - 0.35
    while t < end_limit - 0.6:
        n_words = int(rng.integers(style.phrase_words[0], style.phrase_words[1] + 1))
        p_start = t
        p_words = []
        choices = rng.choice(len(VOCABULARY), size=n_words, p=_WORD_WEIGHTS)
        for wi, vi in enumerate(choices):
            w = VOCABULARY[int(vi)]
            durs = [max(0.1, _q(base * float(np.exp(rng.normal(0.0, 0.18))))) for _ in w.syllables]
            if wi == n_words - 1:
                durs[-1] = _q(durs[-1] * 1.3)  # phrase-final lengthening
            if t + sum(durs) > end_limit:
                break
            syl_times = []
            for k, d in enumerate(durs):
                a, b = t, _q(t + d)
                syl_rows.append((a, a + 0.5 * (b - a), b))
                syl_vowel.append(VOWELS.index(_vowel_class(w.syllables[k])))
                stressed = k == w.stress
                syl_stress.append(stressed)
                g = 0.5 + (0.35 if stressed else 0.0) + (0.2 if (stressed and w.content) else 0.0)
                syl_gain.append(g * float(rng.uniform(0.85, 1.1)))
                syl_times.append((a, b))
                t = b
            start, stop = syl_times[0][0], syl_times[-1][1]
            p_words.append((w, start, stop, len(syl_rows) - len(durs), len(syl_rows), syl_times))
            if rng.random() < 0.06:
                t = _q(t + 0.05)  # a short hesitation between words
        if not p_words:
            break
        p_end = p_words[-1][2]
        for w, a, b, s0, s1, st in p_words:
            words.append((w.text, a, b))
            word_phrase.append(len(phrases))
            word_syl.append((s0, s1))
            phones.append(_phones_of(w, st))
        # declination of loudness over the phrase
        s0 = p_words[0][3]
        n = len(syl_rows) - s0
        for k in range(n):
            syl_gain[s0 + k] *= 1.0 - 0.12 * k / max(n - 1, 1)
        phrases.append((p_start, p_end))
        pause = max(0.25, float(rng.gamma(4.0, style.pause_s / 4.0)))
        t = _q(p_end + pause)
    syl = np.array(syl_rows, dtype=np.float64).reshape(-1, 3)
    return SpeechPlan(
        duration=duration,
        phrases=np.array(phrases, dtype=np.float64).reshape(-1, 2),
        words=words,
        word_phrase=np.array(word_phrase, dtype=np.int64),
        word_syllables=word_syl,
        syllables=syl,
        syllable_vowel=np.array(syl_vowel, dtype=np.int64),
        syllable_stress=np.array(syl_stress, dtype=bool),
        syllable_gain=np.array(syl_gain, dtype=np.float64),
        phones=phones,
    )


def _resonator_sos(freq: float, bw: float, sr: int) -> np.ndarray:
    """Second-order resonance (unit gain at DC-normalised peak) as one SOS row."""
    r = np.exp(-np.pi * bw / sr)
    theta = 2 * np.pi * freq / sr
    a1, a2 = -2 * r * np.cos(theta), r * r
    g = 1 + a1 + a2
    return np.array([g, 0.0, 0.0, 1.0, a1, a2])


#: Internal rate of the synthetic voice; the result is resampled to the speaker's rate.
_VOICE_RATE = 16000


def synthesize_audio(plan: SpeechPlan, style: Style, sr: int, rng: np.random.Generator) -> np.ndarray:
    """The synthetic voice of `plan` at `sr` Hz, float32 in [-1, 1], peak about 0.5."""
    r = _VOICE_RATE
    n_int = int(round(plan.duration * r))
    ctrl_rate = 1000.0
    nc = int(np.ceil(plan.duration * ctrl_rate)) + 2
    tc = np.arange(nc) / ctrl_rate
    amp = np.zeros(nc)
    burst = np.zeros(nc)
    f0 = np.full(nc, float(style.f0_hz))
    syl = plan.syllables
    for k in range(len(syl)):
        a, _, b = syl[k]
        i0, i1 = int(a * ctrl_rate), min(int(b * ctrl_rate) + 1, nc)
        u = (tc[i0:i1] - a) / max(b - a, 1e-3)
        # symmetric raised-cosine syllable bump: the loudness peak sits mid-syllable
        amp[i0:i1] = np.maximum(amp[i0:i1], plan.syllable_gain[k] * (0.12 + 0.88 * np.sin(np.pi * u) ** 2))
        j1 = min(i0 + 40, i1)
        burst[i0:j1] = np.maximum(burst[i0:j1], np.linspace(1.0, 0.0, j1 - i0))
        if plan.syllable_stress[k]:
            f0[i0:i1] *= 1.0 + 0.08 * np.sin(np.pi * u)
    for a, b in plan.phrases:
        i0, i1 = int(a * ctrl_rate), min(int(b * ctrl_rate) + 1, nc)
        f0[i0:i1] *= np.linspace(1.12, 0.86, i1 - i0)  # declination per phrase
    win = np.hanning(13)
    win /= win.sum()
    amp = np.convolve(amp, win, mode="same")  # no clicks at syllable edges
    f0 *= 1.0 + 0.01 * np.convolve(rng.standard_normal(nc), np.hanning(51) / np.hanning(51).sum(), mode="same")

    pos = np.arange(n_int) * (ctrl_rate / r)
    i_lo = np.minimum(pos.astype(np.int64), nc - 2)
    frac = pos - i_lo

    def up(x: np.ndarray) -> np.ndarray:
        lo = x[i_lo]
        return lo + frac * (x[i_lo + 1] - lo)

    phase = np.cumsum(up(f0) / r)
    source = 2.0 * (phase - np.floor(phase)) - 1.0  # sawtooth: all harmonics
    source = signal.lfilter([0.3], [1.0, -0.7], source)  # glottal spectral tilt
    # formant filtering syllable by syllable, the filter state carried on within a phrase
    sos_by_vowel = [
        np.stack([_resonator_sos(min(f * style.formant_scale, 0.45 * r), bw, r) for f, bw in _FORMANTS[v]])
        for v in VOWELS
    ]
    voiced = np.zeros(n_int)
    zi = np.zeros((3, 2))
    prev_end = -1
    for k in range(len(syl)):
        s0 = int(round(syl[k, 0] * r))
        s1 = min(int(round(syl[k, 2] * r)) + int(0.02 * r), n_int)
        if s0 > prev_end + 1:
            zi = np.zeros((3, 2))
        s0 = max(s0, prev_end)
        if s1 <= s0:
            continue
        voiced[s0:s1], zi = signal.sosfilt(sos_by_vowel[plan.syllable_vowel[k]], source[s0:s1], zi=zi)
        prev_end = s1
    out = voiced * up(amp)
    hp = signal.butter(2, 2500.0 / (r / 2), btype="high", output="sos")
    out += 0.35 * signal.sosfilt(hp, rng.standard_normal(n_int)) * up(burst) * np.sqrt(np.maximum(up(amp), 0))
    if sr != r:
        from math import gcd

        g = gcd(int(sr), r)
        out = signal.resample_poly(out, int(sr) // g, r // g)
    n = int(round(plan.duration * sr))
    out = np.pad(out[:n], (0, max(0, n - len(out))))
    peak = np.max(np.abs(out)) if n else 0.0
    if peak > 0:
        out *= 0.5 / peak
    out += 2e-4 * rng.standard_normal(n)  # room noise: pauses are near silent, not digital zero
    return np.clip(out, -1.0, 1.0).astype(np.float32)


def loudness_envelope(audio: np.ndarray, sr: int, rate: float = ENVELOPE_RATE) -> np.ndarray:
    """Loudness in [0, 1] at `rate` Hz: RMS in 25 ms Hann windows, (dBFS + 60) / 60, clipped."""
    n_out = int(np.floor(len(audio) / sr * rate)) + 1
    win = max(int(round(0.025 * sr)), 8)
    x = np.asarray(audio, dtype=np.float64)
    half = win // 2
    sq = np.pad(x * x, (half, win - half))
    w = np.hanning(win)
    w /= w.sum()
    centres = np.minimum((np.arange(n_out) / rate * sr).round().astype(np.int64), len(x) - 1)
    frames = np.lib.stride_tricks.sliding_window_view(sq, win)[centres]
    power = frames @ w
    p = np.maximum(power, 1e-12)
    db = 10 * np.log10(p)
    return np.clip((db + 60.0) / 60.0, 0.0, 1.0).astype(np.float32)


def spectral_brightness(audio: np.ndarray, sr: int, times: np.ndarray, win_s: float = 0.04) -> np.ndarray:
    """Spectral centroid (Hz, below 4 kHz) of the audio in a short window around each time."""
    half = int(win_s * sr / 2)
    nfft = 1 << int(np.ceil(np.log2(2 * half + 1)))
    freqs = np.fft.rfftfreq(nfft, 1.0 / sr)
    band = freqs < 4000.0
    out = np.zeros(len(times))
    w = np.hanning(2 * half)
    for k, t in enumerate(times):
        c = int(round(t * sr))
        seg = audio[max(c - half, 0) : c + half]
        if len(seg) < 2 * half:
            seg = np.pad(seg, (0, 2 * half - len(seg)))
        spec = np.abs(np.fft.rfft(seg * w, nfft))[band]
        out[k] = float((spec * freqs[band]).sum() / max(spec.sum(), 1e-12))
    return out


# ---------------------------------------------------------------- espeak-ng
def espeak_available() -> bool:
    """True when the espeak-ng program is on the PATH."""
    return shutil.which("espeak-ng") is not None


class EspeakVoice:
    """Words spoken by espeak-ng for one speaker, cached, trimmed of silence, at the speaker's rate."""

    def __init__(self, style: Style, sr: int) -> None:
        self.sr = sr
        self.pitch = int(np.clip((style.f0_hz - 80.0) / 1.6, 0, 99))
        self.speed = int(np.clip(style.syllable_rate_hz * 38.0, 120, 220))
        self.voice = "en-us+f3" if style.formant_scale > 1.05 else "en-us"
        self._cache: dict[str, np.ndarray] = {}
        self._exe = shutil.which("espeak-ng")
        if self._exe is None:
            raise RuntimeError("speech='espeak-ng' needs the espeak-ng program (apt-get install espeak-ng)")

    def word(self, text: str) -> np.ndarray:
        """The trimmed waveform of one word at the speaker's sample rate."""
        if text not in self._cache:
            import soundfile as sf

            assert self._exe is not None  # __init__ raised otherwise
            wav = subprocess.run(
                [self._exe, "-v", self.voice, "-s", str(self.speed), "-p", str(self.pitch), "--stdout", text],
                check=True,
                capture_output=True,
            ).stdout
            x, sr0 = sf.read(io.BytesIO(wav), dtype="float64")
            if x.ndim > 1:
                x = x[:, 0]
            env = np.abs(x)
            thr = 0.02 * env.max() if env.size else 0.0
            idx = np.nonzero(env > thr)[0]
            x = x[idx[0] : idx[-1] + 1] if idx.size else x[:0]
            from math import gcd

            g = gcd(int(sr0), int(self.sr))
            x = signal.resample_poly(x, self.sr // g, int(sr0) // g) if x.size else x
            self._cache[text] = x
        return self._cache[text]


def espeak_speech(plan: SpeechPlan, voice: EspeakVoice, rng: np.random.Generator) -> tuple[SpeechPlan, np.ndarray]:
    """Re-time `plan`'s phrases with each word spoken by espeak-ng; returns the new plan and its audio."""
    sr = voice.sr
    n = int(round(plan.duration * sr))
    out = np.zeros(n)
    phrases: list[tuple[float, float]]
    words, word_phrase, phones, phrases = [], [], [], []
    t = float(plan.phrases[0, 0]) if len(plan.phrases) else 0.0
    for pi in range(len(plan.phrases)):
        idx = np.nonzero(plan.word_phrase == pi)[0]
        p_start = None
        for wi in idx:
            text = plan.words[wi][0]
            x = voice.word(text)
            a = _q(t)
            b = _q(a + len(x) / sr)
            i0 = int(round(a * sr))
            if b > plan.duration - 0.3 or i0 + len(x) > n:
                break
            out[i0 : i0 + len(x)] += x
            words.append((text, a, b))
            word_phrase.append(len(phrases))
            phones.append([(f"{text}_S", round(b - a, 6))])
            p_start = a if p_start is None else p_start
            t = b + float(rng.uniform(0.0, 0.04))
        if p_start is None:
            break
        phrases.append((p_start, words[-1][2]))
        gap = (plan.phrases[pi + 1, 0] - plan.phrases[pi, 1]) if pi + 1 < len(plan.phrases) else 0.5
        t = _q(words[-1][2] + max(gap, 0.25))
    peak = np.max(np.abs(out)) if n else 0.0
    if peak > 0:
        out *= 0.5 / peak
    out += 2e-4 * rng.standard_normal(n)
    new = SpeechPlan(
        duration=plan.duration,
        phrases=np.array(phrases, dtype=np.float64).reshape(-1, 2),
        words=words,
        word_phrase=np.array(word_phrase, dtype=np.int64),
        word_syllables=[(0, 0)] * len(words),
        syllables=np.zeros((0, 3)),
        syllable_vowel=np.zeros(0, dtype=np.int64),
        syllable_stress=np.zeros(0, dtype=bool),
        syllable_gain=np.zeros(0),
        source="espeak-ng",
        phones=phones,
    )
    return new, np.clip(out, -1.0, 1.0).astype(np.float32)
