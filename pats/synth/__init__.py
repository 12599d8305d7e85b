"""Synthetic PATS-like raw corpora with known ground truth: `synthesize(out, ...)` (the `pats synth` command).

The corpus is laid out exactly as `pats ingest` reads raw data (intervals.csv, videos.csv, OpenPose JSON
keypoints, audio, transcripts) plus truth/ (styles and the noise-free signals that generated everything).
See docs/synth.md.
"""

from __future__ import annotations

from .compare import compare_with_real
from .corpus import SynthReport, synthesize
from .faults import FAULT_CODES, FAULT_EXPECT
from .openpose_writer import Noise
from .styles import DEFAULT_SPEAKERS, STYLE_PRESETS, Style

__all__ = [
    "synthesize",
    "Style",
    "STYLE_PRESETS",
    "DEFAULT_SPEAKERS",
    "Noise",
    "SynthReport",
    "compare_with_real",
    "FAULT_CODES",
    "FAULT_EXPECT",
]
