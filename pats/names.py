"""Names from input files (interval ids, speakers, videos) as file and folder names: the one safety rule."""

from __future__ import annotations

import re
from pathlib import PureWindowsPath

#: Longest name accepted, in UTF-8 bytes: with an extension and a temporary prefix it still fits the 255 of a file name.
MAX_NAME_BYTES = 200
_BAD_CHAR = re.compile(r"[/\\\x00-\x1f\x7f]")


class UnsafeNameError(ValueError):
    """A name from an input file that cannot be used as one file or folder name."""


def unsafe(name: str) -> str | None:
    """Why a name from an input file cannot be used as a file or folder name, or None if it can."""
    if not name:
        return "is empty"
    if name in (".", "..") or name.startswith(".."):
        return "starts with '..'"
    if _BAD_CHAR.search(name):
        return "contains a path separator or a control character"
    if PureWindowsPath(name).drive:
        return "starts with a drive name ('C:')"
    if len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        return f"is longer than {MAX_NAME_BYTES} bytes"
    return None


def safe_component(name: str, what: str = "name") -> str:
    """`name` itself when it is safe as one file or folder name, else UnsafeNameError saying why."""
    why = unsafe(name)
    if why:
        raise UnsafeNameError(f"{what} {name!r:.100} {why}")
    return name
