"""The names the library accepts, in one light module (it imports nothing): the modules that act on them
import them from here, and the command line offers them without importing torch or pandas."""

from __future__ import annotations

#: Gesture generators that `pats.models.build` makes and `pats bench` trains, in the paper's column order
#: of Table 1 reversed as the command line lists them (the speaker classifier is built by name too).
GENERATORS: tuple[str, ...] = ("mixstage", "stage", "cmixgan", "s2g", "munit")
#: Model presets and their width scale: the published widths, and every width / 8 (C = 32, audio 8/16/32,
#: ndf 8) with the structure unchanged (docs/models.md).
PRESET_SCALES: dict[str, float] = {"paper": 1.0, "cpu": 0.125}
#: Evaluation protocols of `pats bench` (docs/bench.md, "Protocols"): ours, and the official code's.
PROTOCOLS: tuple[str, ...] = ("paper", "official")
#: Model-selection keys on dev: lower is better for l1 and spatialNorm, higher for pck.
SELECT_KEYS: tuple[str, ...] = ("l1", "pck", "spatialNorm")
#: How `pats split` makes the splits.
SPLIT_METHODS: tuple[str, ...] = ("predefined", "ratio", "file")
#: The layouts `pats export` writes (DATASET.md sections 5 and 6).
EXPORT_LAYOUTS: tuple[str, ...] = ("pats", "parquet")
#: Where `pats synth` takes its speech from ("auto": espeak-ng where installed).
SPEECH_SOURCES: tuple[str, ...] = ("synthetic", "espeak-ng")
