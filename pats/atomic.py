"""Files that appear under their names only when complete: written beside their final name as
`.NAME.partial` and renamed into place, so a reader or a re-run never meets half a file (and
`pats validate` reports a stray `.partial` left by a killed run)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def partial_path(path: str | os.PathLike, unique: bool = False, suffix: str = "") -> Path:
    """The temporary name of `path` while it is written: `.NAME.partial`; with `unique`, `.NAME.PID.partial`
    (writers in several processes at once); `suffix` for writers that insist on one (np.savez: ".npz")."""
    path = Path(path)
    pid = f".{os.getpid()}" if unique else ""
    return path.with_name(f".{path.name}{pid}.partial{suffix}")


@contextmanager
def replacing(path: str | os.PathLike, unique: bool = False, suffix: str = "") -> Iterator[Path]:
    """The `partial_path` of `path` to write to: renamed onto `path` when the block ends, removed when it raises."""
    tmp = partial_path(path, unique, suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(text: str, path: str | os.PathLike) -> None:
    """Write a UTF-8 text file, complete or not at all."""
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
