"""The paper's benchmark grids as data: speaker sets, attribute pairs, models and published numbers.

Speaker sets and attribute pairs follow the official job scripts (chahuja/mix-stage, src/jobs/);
the numbers are the paper's Tables 1 and 2 as re-typed from the paper (PCK and F1 for style
preservation, the inception score for style transfer). ``None`` marks a number that is illegible in the
source. The paper's "Mean" rows are our ``pooled`` rows (all test frames).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Entry:
    """One column group of a suite: a label, a folder-safe key and the speaker set it trains on."""

    label: str
    key: str
    speakers: tuple[str, ...]


SPEAKERS_2 = ("corden", "lec_cosmic")
SPEAKERS_4 = SPEAKERS_2 + ("ytch_prof", "oliver")
SPEAKERS_8 = SPEAKERS_4 + ("ellen", "noah", "lec_evol", "maher")

SPEAKER_SETS = (
    Entry("2 speakers", "spk2", SPEAKERS_2),
    Entry("4 speakers", "spk4", SPEAKERS_4),
    Entry("8 speakers", "spk8", SPEAKERS_8),
)
ATTRIBUTE_PAIRS = (
    Entry("sitting vs standing", "sitting_standing", ("noah", "maher")),
    Entry("gesture frequency", "frequency", ("seth", "oliver")),
    Entry("body orientation", "orientation", ("chemistry", "lec_evol")),
    Entry("primary arm", "primary_arm", ("lec_cosmic|leftarm", "lec_cosmic|rightarm")),
)

SUITES: dict[str, tuple[Entry, ...]] = {"table1": SPEAKER_SETS, "table2": SPEAKER_SETS + ATTRIBUTE_PAIRS}
#: The models of each table, in the paper's column order.
SUITE_MODELS: dict[str, tuple[str, ...]] = {
    "table1": ("s2g", "cmixgan", "munit", "stage", "mixstage"),
    "table2": ("munit", "stage", "mixstage"),
}

#: Table 1: PAPER_TABLE1[set key][speaker or "pooled"][model] = (PCK, F1).
PAPER_TABLE1: dict[str, dict[str, dict[str, tuple]]] = {
    "spk2": {
        "pooled": {
            "s2g": (0.25, 0.08),
            "cmixgan": (0.26, 0.27),
            "munit": (0.24, 0.06),
            "stage": (0.36, 0.21),
            "mixstage": (0.34, 0.22),
        },
        "corden": {
            "s2g": (0.30, 0.05),
            "cmixgan": (0.32, 0.21),
            "munit": (0.25, 0.06),
            "stage": (0.36, 0.21),
            "mixstage": (0.34, 0.24),
        },
        "lec_cosmic": {
            "s2g": (0.19, 0.12),
            "cmixgan": (0.19, 0.33),
            "munit": (0.15, 0.19),
            "stage": (0.20, 0.48),
            "mixstage": (None, 0.49),
        },
    },
    "spk4": {
        "pooled": {
            "s2g": (0.37, 0.18),
            "cmixgan": (0.37, 0.27),
            "munit": (0.22, 0.05),
            "stage": (0.38, 0.34),
            "mixstage": (0.39, 0.35),
        },
        "corden": {
            "s2g": (0.30, 0.05),
            "cmixgan": (0.32, 0.21),
            "munit": (0.24, 0.07),
            "stage": (0.35, 0.27),
            "mixstage": (0.35, 0.30),
        },
        "lec_cosmic": {
            "s2g": (0.19, 0.12),
            "cmixgan": (0.19, 0.33),
            "munit": (0.19, 0.16),
            "stage": (0.18, 0.23),
            "mixstage": (0.20, 0.19),
        },
    },
    "spk8": {
        "pooled": {
            "s2g": (0.36, 0.14),
            "cmixgan": (0.37, 0.26),
            "munit": (0.31, 0.21),
            "stage": (0.38, 0.32),
            "mixstage": (0.40, 0.33),
        },
        "corden": {
            "s2g": (0.30, 0.05),
            "cmixgan": (0.32, 0.21),
            "munit": (0.23, 0.03),
            "stage": (0.32, 0.28),
            "mixstage": (0.36, 0.27),
        },
        "lec_cosmic": {
            "s2g": (0.19, 0.12),
            "cmixgan": (0.19, 0.33),
            "munit": (0.13, 0.09),
            "stage": (0.23, 0.34),
            "mixstage": (0.24, 0.32),
        },
    },
}

#: Table 2: PAPER_TABLE2[model][entry key] = inception score of style transfer.
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "munit": {
        "spk2": 1.11,
        "spk4": 1.90,
        "spk8": 2.06,
        "sitting_standing": 1.10,
        "frequency": 2.49,
        "orientation": 1.05,
        "primary_arm": 3.32,
    },
    "stage": {
        "spk2": 2.17,
        "spk4": 2.85,
        "spk8": 3.89,
        "sitting_standing": 1.68,
        "frequency": 4.38,
        "orientation": 6.81,
        "primary_arm": 3.14,
    },
    "mixstage": {
        "spk2": 2.61,
        "spk4": 2.85,
        "spk8": 4.48,
        "sitting_standing": 3.08,
        "frequency": 4.50,
        "orientation": 6.69,
        "primary_arm": 3.32,
    },
}


def _available(name: str, speakers: set[str]) -> bool:
    # a derived "base|transform" speaker (pats.transforms) needs only its base speaker
    return name in speakers or ("|" in name and name.split("|", 1)[0] in speakers)


def plan(suite: str, speakers: Iterable[str]) -> tuple[list[Entry], list[str]]:
    """The entries of ``suite`` whose speakers the corpus has, and one message per entry it cannot run."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; suites: {', '.join(SUITES)}")
    have = set(speakers)
    runnable, skipped = [], []
    for entry in SUITES[suite]:
        missing = [s for s in entry.speakers if not _available(s, have)]
        if missing:
            skipped.append(
                f"{suite} '{entry.label}' skipped: the corpus has no {', '.join(missing)} "
                f"(it needs {', '.join(entry.speakers)})"
            )
        else:
            runnable.append(entry)
    return runnable, skipped
