"""OpenPose JSON parsing: per-frame files of any OpenPose version into PATS-ordered keypoint arrays."""

from __future__ import annotations

import fnmatch
import os
import re
import threading
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import simdjson

from . import openpose_scan
from . import skeleton as sk

DEFAULT_PATTERN = "*_keypoints.json"

# Key names of OpenPose >= 1.2 first, then the older names without the `_2d` suffix (1.0, 1.1).
_BODY_KEYS = ("pose_keypoints_2d", "pose_keypoints")
_HAND_KEYS = (
    ("hand_left_keypoints_2d", "hand_left_keypoints"),
    ("hand_right_keypoints_2d", "hand_right_keypoints"),
)
_HAND_BYTES = 8 * 3 * sk.OPENPOSE_HAND_SIZE  # a hand's 63 float64s
_NO_HAND = bytes(_HAND_BYTES)  # zeros: no hand model run, or nothing detected


def _gather(hands_at: int, body: tuple[int, ...]) -> np.ndarray:
    """Positions of the PATS (52, 3) array, flattened, in a person's float64s: the body's triples from 0, then
    the left and the right hand's from `hands_at`."""
    joints = (3 * np.asarray(body)[:, None] + np.arange(3)).ravel()
    return np.concatenate([joints, hands_at + np.arange(2 * 3 * sk.OPENPOSE_HAND_SIZE)])


# parse_frame's persons hold the hands right after the body; openpose_scan's rows at a fixed place.
_GATHER = {model: _gather(3 * n, sk.OPENPOSE_BODY[model]) for n, model in sk.OPENPOSE_BODY_SIZE.items()}
_ROW_GATHER = {
    3 * n: _gather(openpose_scan.LEFT, sk.OPENPOSE_BODY[model]) for n, model in sk.OPENPOSE_BODY_SIZE.items()
}
#: A float64 below this in magnitude rounds to a finite float32 (2^128 - 2^103 is the midpoint above FLT_MAX).
_FLOAT32_BOUND = float(2**128 - 2**103)


def _fit_float32(values: np.ndarray) -> np.ndarray:
    """Whether each row (the last axis) of float64s rounds to finite float32s; NaN does not."""
    return np.abs(values).max(axis=-1, initial=0.0) < _FLOAT32_BOUND


_PARSER = simdjson.Parser()
_REUSE = "Tried to re-use a parser"  # the start of simdjson's RuntimeError while a document's elements live


class OpenPoseError(ValueError):
    """An OpenPose file that cannot be used; the message names the file and the problem."""


class FrameCollisionError(OpenPoseError):
    """Two frame files of a folder give one frame number: neither is dropped silently, the folder is refused.

    `files` names the first two colliding files (in sorted order), `frame` their number.
    """

    code = "frame_number_collision"

    def __init__(self, message: str, frame: int, files: tuple[str, str]):
        super().__init__(message)
        self.frame, self.files = frame, files

    def __reduce__(self) -> tuple[type, tuple[str, int, tuple[str, str]]]:
        return type(self), (str(self), self.frame, self.files)


def _buffer(person: Mapping[str, Any], keys: tuple[str, ...], path: str) -> Any:
    """The float64 bytes of the first of `keys` that the person has, or None."""
    for key in keys:
        value = person.get(key)
        if value is not None:
            try:
                return value.as_buffer(of_type="d")
            except (TypeError, AttributeError):
                raise OpenPoseError(f"{path}: '{key}' is not a flat list of numbers") from None
    return None


def _person(person: simdjson.Object, path: str) -> tuple[str, bytes]:
    """A person's body model and float64 bytes: body keypoints, then both hands (zeros where absent)."""
    body = _buffer(person, _BODY_KEYS, path)
    if body is None:
        raise OpenPoseError(f"{path}: a person has no 'pose_keypoints_2d'")
    n = body.size // 8
    model = sk.OPENPOSE_BODY_SIZE.get(n // 3) if n % 3 == 0 else None
    if model is None:
        raise OpenPoseError(f"{path}: body keypoints hold {n} numbers; expected 75 (BODY_25) or 54 (COCO-18)")
    parts = [body]
    for keys in _HAND_KEYS:
        hand = _buffer(person, keys, path)
        if hand is None or hand.size == 0:
            parts.append(_NO_HAND)
        elif hand.size != _HAND_BYTES:
            raise OpenPoseError(f"{path}: '{keys[0]}' holds {hand.size // 8} numbers; expected 63")
        else:
            parts.append(hand)
    return model, b"".join(parts)


def parse_frame(data: bytes, path: str = "<bytes>") -> np.ndarray:
    """Parse one OpenPose frame file into an array (people, 52, 3) of x, y, confidence in PATS joint order."""
    persons = _parse(data, path)
    if not persons:
        return np.zeros((0, sk.N_JOINTS, 3), dtype=np.float32)
    # One gather and one cast per frame: per-person numpy calls cost more than the parse itself.
    if len(persons) == 1:
        model, numbers = persons[0]
        values = np.frombuffer(numbers)[_GATHER[model]]
    else:
        values = np.concatenate([np.frombuffer(numbers)[_GATHER[model]] for model, numbers in persons])
    if not _fit_float32(values):
        raise OpenPoseError(f"{path}: keypoints hold NaN, infinite or out-of-range (beyond float32) values")
    return values.astype(np.float32).reshape(len(persons), sk.N_JOINTS, 3)


def _document(data: bytes) -> simdjson.SimValue:
    """The parsed document, from the module's parser, or from a fresh one where that parser is still held."""
    global _PARSER
    try:
        return _PARSER.parse(data)
    except RuntimeError as exc:
        if not str(exc).startswith(_REUSE):
            raise
    # An element of an earlier document is still alive (held by the traceback of a rejected frame, or a cycle
    # not yet collected): simdjson refuses to reuse its parser then, and that must cost no frame.
    _PARSER = simdjson.Parser()
    return _PARSER.parse(data)


def _parse(data: bytes, path: str) -> list[tuple[str, bytes]]:
    try:
        doc = _document(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise OpenPoseError(f"{path}: not valid JSON ({str(exc).split(':')[0]})") from None
    except RuntimeError as exc:  # simdjson: JSON it cannot hold (an integer beyond 64 bits, nesting too deep)
        raise OpenPoseError(f"{path}: cannot be parsed ({str(exc).partition(': ')[2] or exc})") from None
    if not isinstance(doc, simdjson.Object) or "people" not in doc:
        raise OpenPoseError(f"{path}: not an OpenPose file (no 'people' list)")
    people = doc["people"]
    if not isinstance(people, simdjson.Array):
        raise OpenPoseError(f"{path}: 'people' is not a list")
    persons = []
    for person in people:
        if not isinstance(person, simdjson.Object):
            raise OpenPoseError(f"{path}: an entry of 'people' is not an object")
        persons.append(_person(person, path))
    return persons  # bytes only: the document's elements die here, so the parser can be reused


def parse_frames(blobs: Sequence[bytes], paths: Sequence[str]) -> list[np.ndarray | OpenPoseError]:
    """parse_frame over many files' bytes at once: per file its keypoints, or the error parse_frame raises.

    The files OpenPose writes are read in one compiled pass (openpose_scan) and one gather, range check and
    cast for all of them; any other file goes through parse_frame itself. The arrays are the same either way.
    """
    found = openpose_scan.scan(list(blobs))
    values = np.empty((len(found.body), 3 * sk.N_JOINTS))
    for size, gather in _ROW_GATHER.items():
        of_size = found.body == size
        values[of_size] = found.rows[of_size][:, gather]
    ok = found.ok.copy()
    ok[found.frame[~_fit_float32(values)]] = False  # parse_frame says why
    people = values.astype(np.float32).reshape(-1, sk.N_JOINTS, 3)
    ends = np.cumsum(np.bincount(found.frame, minlength=len(blobs)))
    out: list[np.ndarray | OpenPoseError] = []
    for f, (data, path) in enumerate(zip(blobs, paths)):
        if ok[f]:
            out.append(people[ends[f - 1] if f else 0 : ends[f]])
            continue
        try:
            out.append(parse_frame(data, path))
        except OpenPoseError as exc:
            out.append(exc)
    return out


def read_frames(paths: Sequence[str]) -> tuple[list[np.ndarray | OpenPoseError], list[bytes]]:
    """read_frame over many files: per file its keypoints or the error read_frame raises, and its bytes."""
    blobs, unread = [], {}
    for f, path in enumerate(paths):
        try:
            blobs.append(read_bytes(path))
        except OSError as exc:
            unread[f] = _unreadable(path, exc)
            blobs.append(b"")
    parsed = parse_frames(blobs, paths)
    for f, error in unread.items():
        parsed[f] = error
    return parsed, blobs


def read_frame(path: str | os.PathLike) -> tuple[np.ndarray, bytes]:
    """Read and parse one frame file; returns the keypoints and the raw bytes (for checksums)."""
    try:
        data = read_bytes(path)
    except OSError as exc:
        raise _unreadable(path, exc) from None
    return parse_frame(data, str(path)), data


def _unreadable(path: str | os.PathLike, exc: OSError) -> OpenPoseError:
    return OpenPoseError(f"{path}: cannot be read ({exc.strerror})")


def read_bytes(path: str | os.PathLike) -> bytes:
    """A file's bytes, in one read of its size: half the cost of open().read() for a small file."""
    fd = os.open(path, os.O_RDONLY)
    try:
        size = os.fstat(fd).st_size
        data = os.read(fd, size + 1)  # one more byte than the size: a file that grew is still read to its end
        if len(data) != size:  # grew or shrank while being read
            parts = [data]
            while block := os.read(fd, 1 << 20):
                parts.append(block)
            data = b"".join(parts)
        return data
    finally:
        os.close(fd)


def _cached(path: str) -> bool:
    """Whether a file's first page is in the page cache; True where the system cannot tell."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return True  # its reader reports the problem
    try:
        os.preadv(fd, [bytearray(1)], 0, os.RWF_NOWAIT)
        return True
    except BlockingIOError:
        return False
    except (OSError, AttributeError):  # no RWF_NOWAIT here (not Linux, or a file system without it)
        return True
    finally:
        os.close(fd)


def _advise(paths: Sequence[str], stop: threading.Event) -> None:
    for path in paths:
        if stop.is_set():
            return
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_WILLNEED)
        finally:
            os.close(fd)


@contextmanager
def read_ahead(paths: Sequence[str]) -> Iterator[None]:
    """While the block reads `paths` in order, a thread asks the kernel to read them into the page cache ahead of
    it, where a sample (first, middle, last) is not cached: on a cold disk the reads overlap the parsing; on a
    warm one, or where the system cannot tell or advise, nothing starts."""
    sample = sorted({0, len(paths) // 2, len(paths) - 1}) if paths else []
    if not hasattr(os, "posix_fadvise") or all(_cached(paths[i]) for i in sample):
        yield
        return
    stop = threading.Event()
    thread = threading.Thread(target=_advise, args=(paths, stop), name="pats-read-ahead", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


_LAST_INT = re.compile(r"(\d+)(?!.*\d)")


def _glob_to_regex(pattern: str) -> re.Pattern:
    # The frame number is the last run of digits in the text matched by the pattern's wildcards.
    return re.compile(fnmatch.translate(pattern))


@dataclass(frozen=True)
class FrameIndex:
    """The frame files of one video folder, sorted by frame number."""

    folder: str
    numbers: np.ndarray  # int64, sorted, unique
    names: tuple[str, ...]

    def path(self, i: int) -> str:
        """Full path of the i-th frame file."""
        return os.path.join(self.folder, self.names[i])

    def paths(self, positions: range) -> list[str]:
        """Full paths of the frame files at `positions` (from `between`)."""
        return [os.path.join(self.folder, name) for name in self.names[positions.start : positions.stop]]

    def between(self, lo: int, hi: int) -> range:
        """Positions of the frames whose numbers lie in [lo, hi]."""
        a = int(np.searchsorted(self.numbers, lo, side="left"))
        b = int(np.searchsorted(self.numbers, hi, side="right"))
        return range(a, b)


@lru_cache(maxsize=16)
def _index(folder: str, pattern: str, mtime_ns: int) -> FrameIndex:
    regex = _glob_to_regex(pattern)
    suffix = pattern.rsplit("*", 1)[1] if "*" in pattern else ""
    found: dict[int, str] = {}
    doubled: dict[int, list[str]] = {}  # frame number -> every file giving it, where more than one does
    with os.scandir(folder) as it:
        for entry in it:
            name = entry.name
            if not regex.match(name):
                continue
            m = _LAST_INT.search(name[: len(name) - len(suffix)])
            if m is None:
                continue
            n = int(m.group(1))
            if n in found:
                doubled.setdefault(n, [found[n]]).append(name)
            else:
                found[n] = name
    if doubled:
        _collision(folder, pattern, doubled)
    numbers = np.array(sorted(found), dtype=np.int64)
    return FrameIndex(folder, numbers, tuple(found[int(n)] for n in numbers))


def _collision(folder: str, pattern: str, doubled: dict[int, list[str]]) -> None:
    n = min(doubled)
    a, b = sorted(doubled[n])[:2]
    files = sum(map(len, doubled.values()))
    raise FrameCollisionError(
        f"{folder}: frame files {a} and {b} both give frame {n} under --pattern {pattern!r} "
        f"({len(doubled)} frame number(s) are given by more than one file, {files} files in all; the frame number "
        "is the last run of digits before the pattern's literal suffix, so frames of several OpenPose runs "
        "(000000000000_keypoints_1.json ...) need a pattern such as '*_keypoints_1.json')",
        n,
        (a, b),
    )


def index_frames(folder: str | os.PathLike, pattern: str = DEFAULT_PATTERN) -> FrameIndex:
    """List the frame files of a video folder matching `pattern`, with frame numbers taken from the names.

    Raises FrameCollisionError where two files give one frame number (so no frame is dropped silently).
    """
    folder = str(folder)
    try:
        mtime = os.stat(folder).st_mtime_ns
    except OSError as exc:
        raise OpenPoseError(f"{folder}: keypoint folder cannot be read ({exc.strerror})") from None
    return _index(folder, pattern, mtime)


def track_speaker(people: list[np.ndarray]) -> np.ndarray:
    """Pick one person per frame: seeded by the most confident upper body, then the nearest neck frame to frame.

    `people[f]` is (P_f, 52, 3); the result is (F, 52, 3), all zeros where a frame has nobody.
    """
    n = len(people)
    out = np.zeros((n, sk.N_JOINTS, 3), dtype=np.float32)
    if all(len(p) <= 1 for p in people):  # the common case: nothing to choose
        seen = [f for f, p in enumerate(people) if len(p)]
        if seen:
            out[seen] = np.concatenate([people[f] for f in seen])
        return out
    upper = list(sk.UPPER_BODY)
    scores = [p[:, upper, 2].sum(axis=1) if len(p) else np.zeros(0) for p in people]
    best = [float(s.max()) if len(s) else -1.0 for s in scores]
    seed = int(np.argmax(best)) if n else 0
    if n == 0 or best[seed] < 0:
        return out
    out[seed] = people[seed][int(np.argmax(scores[seed]))]
    for order in (range(seed + 1, n), range(seed - 1, -1, -1)):
        last = seed  # the latest frame picked; its centre is only needed where there is a choice
        for f in order:
            cands = people[f]
            if len(cands) == 0:
                continue
            pick = 0
            if len(cands) > 1:
                ref = _centre(out[last])
                dist = [
                    np.inf if ref is None or (c := _centre(p)) is None else float(np.hypot(*(c - ref))) for p in cands
                ]
                pick = int(np.argmin(dist)) if np.isfinite(min(dist)) else int(np.argmax(scores[f]))
            out[f] = cands[pick]
            if out[f, sk.NECK, 2] > 0 or _centre(out[f]) is not None:
                last = f
    return out


def _centre(person: np.ndarray) -> np.ndarray | None:
    """The neck if detected, else the mean of the detected upper-body joints, else None."""
    if person[sk.NECK, 2] > 0:
        return person[sk.NECK, :2].astype(np.float64)
    seen = person[list(sk.UPPER_BODY)]
    seen = seen[seen[:, 2] > 0]
    return seen[:, :2].mean(axis=0).astype(np.float64) if len(seen) else None
