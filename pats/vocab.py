"""The word vocabulary of a corpus: normalised word forms and their `text/tokens` ids."""

from __future__ import annotations

import hashlib
import os
import unicodedata
from collections.abc import Iterable
from pathlib import Path

import numpy as np

PAD, UNK = "<pad>", "<unk>"
_STRIP = "\"'`.,;:!?()[]{}<>«»“”‘’…-–—/\\*"


def normalise(word: str) -> str:
    """The form a word is counted under: NFKC, lower case, surrounding punctuation removed."""
    return " ".join(unicodedata.normalize("NFKC", word).lower().split()).strip(_STRIP)


class Vocabulary:
    """Maps normalised words to ids: 0 is no word (padding), 1 an unknown word, then words in sorted order."""

    def __init__(self, words: Iterable[str]):
        forms = sorted({w for w in words if w and w not in (PAD, UNK)})
        self.words: list[str] = [PAD, UNK] + forms
        self._ids = {w: i for i, w in enumerate(self.words)}

    @classmethod
    def build(cls, words: Iterable[str]) -> Vocabulary:
        """A vocabulary of every normalised form in `words`."""
        return cls(normalise(w) for w in words)

    def __len__(self) -> int:
        return len(self.words)

    def ids(self, words: Iterable[str]) -> np.ndarray:
        """Ids of raw words (normalised here), int32; unknown forms get 1."""
        return np.array([self._ids.get(normalise(w), 1) for w in words], dtype=np.int32)

    def digest(self) -> str:
        """A short hash that changes whenever any id changes."""
        return hashlib.sha256("\n".join(self.words).encode()).hexdigest()[:16]

    def save(self, path: str | os.PathLike) -> None:
        """Write one word per line; the line number (from 0) is the id."""
        Path(path).write_text("".join(w + "\n" for w in self.words), encoding="utf-8")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Vocabulary:
        """Read a vocabulary written by `save`."""
        lines = Path(path).read_text(encoding="utf-8").split("\n")[:-1]
        if lines[:2] != [PAD, UNK]:
            raise ValueError(f"{path}: not a pats vocabulary (first lines must be {PAD} and {UNK})")
        return cls(lines[2:])
