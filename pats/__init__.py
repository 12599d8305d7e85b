"""pats: a toolkit for co-speech gesture research on the PATS dataset."""

from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.1.0"

from .corpus import Corpus  # noqa: E402

if TYPE_CHECKING:
    from .dataset import PATSDataset

__all__ = ["Corpus", "PATSDataset", "__version__"]


def __getattr__(name: str) -> type[PATSDataset]:
    # The Dataset needs torch: import it on first use, so `import pats` stays light for ingest and the CLI.
    if name == "PATSDataset":
        from .dataset import PATSDataset

        return PATSDataset
    raise AttributeError(f"module 'pats' has no attribute {name!r}")
