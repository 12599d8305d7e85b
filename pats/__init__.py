"""pats: a toolkit for co-speech gesture research on the PATS dataset."""
__version__ = "0.1.0"

from .corpus import Corpus  # noqa: E402

__all__ = ["Corpus", "__version__"]
