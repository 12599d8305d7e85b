"""The 25 PATS speakers in the order of the original code, and their global ids.

The order is that of `Modality.speakers` in `chahuja/pats` `data/common.py:151-179`: it defines the style
ids of the original loader for `speaker=['all']` and the classes of the 25-way speaker classifier of the
inception score. A speaker name may carry a transform, `base|transform` (e.g. `lec_cosmic|mirror`): its
global id is the base speaker's.
"""

from __future__ import annotations

from collections.abc import Iterable

#: The 25 PATS speakers; position = global speaker id.
PATS_SPEAKERS: tuple[str, ...] = (
    "oliver",
    "jon",
    "conan",
    "rock",
    "chemistry",
    "ellen",
    "almaram",
    "angelica",
    "seth",
    "shelly",
    "colbert",
    "corden",
    "fallon",
    "huckabee",
    "maher",
    "lec_cosmic",
    "lec_evol",
    "lec_hist",
    "lec_law",
    "minhaj",
    "ytch_charisma",
    "ytch_dating",
    "ytch_prof",
    "bee",
    "noah",
)

_IDS = {name: i for i, name in enumerate(PATS_SPEAKERS)}


def split_name(name: str) -> tuple[str, str | None]:
    """`"base|transform"` -> ("base", "transform"); a plain name -> (name, None)."""
    base, sep, transform = str(name).partition("|")
    return base, (transform if sep else None)


def speaker_id(name: str) -> int:
    """Global PATS id of a speaker (0-24); `base|transform` maps to the base's id; -1 for names not in PATS."""
    return _IDS.get(split_name(name)[0], -1)


def pats_order(names: Iterable[str]) -> list[str]:
    """Names sorted as PATS orders its speakers: the 25 PATS names in their order first, the others by name."""
    return sorted(set(names), key=lambda n: (speaker_id(n) < 0, speaker_id(n), n))
