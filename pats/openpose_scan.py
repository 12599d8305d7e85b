"""OpenPose parsing's fast path: the keypoint lists of many frame files in one compiled pass over their bytes.

It reads the layout OpenPose writes and nothing else: a top-level object with `people` (a list of person
objects) and optionally `version`; each person's values flat lists of numbers; ASCII keys without escapes;
no key twice. Each number is converted exactly: one with at most 18 digits and a decimal exponent within 22
of the point is the correctly rounded float64 (m x 10^e with m < 2^53 and 10^e exact, one rounding: the
"fast path" of Clinger, 1990), which is the float64 simdjson gives. A file outside this, or with any other
number, is declined, not guessed at: `openpose.parse_frame` reads it instead, with its checks and messages.
`numba` compiles the scanner once per installation (cached beside this file, or in the user's cache).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from . import skeleton as sk

_BODY_KEYS = (b"pose_keypoints_2d", b"pose_keypoints")
_LEFT_KEYS = (b"hand_left_keypoints_2d", b"hand_left_keypoints")
_RIGHT_KEYS = (b"hand_right_keypoints_2d", b"hand_right_keypoints")
_KEYS = _BODY_KEYS + _LEFT_KEYS + _RIGHT_KEYS  # key ids 1-6: 1, 2 body; 3, 4 left hand; 5, 6 right hand
_KEY_TABLE = np.zeros((len(_KEYS), max(map(len, _KEYS))), np.uint8)
for _k, _key in enumerate(_KEYS):
    _KEY_TABLE[_k, : len(_key)] = np.frombuffer(_key, np.uint8)
_KEY_LENGTH = np.array([len(k) for k in _KEYS], np.int64)
_VERSION = np.frombuffer(b"version", np.uint8).copy()
_PEOPLE = np.frombuffer(b"people", np.uint8).copy()
_POW10 = np.array([10.0**i for i in range(23)])  # every one exact in float64

HAND = 3 * sk.OPENPOSE_HAND_SIZE
#: Where a person's numbers lie in a row: the body from 0 (75 or 54), the left hand at LEFT, the right at RIGHT.
LEFT = 3 * max(sk.OPENPOSE_BODY_SIZE)
RIGHT = LEFT + HAND
ROW = RIGHT + HAND
_SCRATCH = 256  # numbers kept of a list: enough for a body or a hand; longer lists (other keys) are only checked
_NO_ROOM = -2  # _file's answer where the rows ran out


@dataclass(frozen=True)
class Scan:
    """People of many files: `rows` (P, ROW) float64 as laid out above, `body` (P,) the body list's length,
    `frame` (P,) the file each belongs to, in file order; `ok` (F,) whether each file was read (else declined)."""

    rows: np.ndarray
    body: np.ndarray
    frame: np.ndarray
    ok: np.ndarray


@numba.njit(cache=True, nogil=True)
def _skip_ws(b, i, end):
    while i < end and (b[i] == 32 or b[i] == 10 or b[i] == 13 or b[i] == 9):
        i += 1
    return i


@numba.njit(cache=True, nogil=True)
def _string_end(b, i, end):
    """Past the closing quote of the string opening at b[i]; -1 for an escape, a control or non-ASCII byte."""
    i += 1
    while i < end:
        c = b[i]
        if c == 34:
            return i + 1
        if c == 92 or c < 32 or c >= 128:
            return -1
        i += 1
    return -1


@numba.njit(cache=True, nogil=True)
def _exact(m, e10, neg):
    """(m x 10^e10, negated if neg, correctly rounded, True), or (0, False) where it cannot be made exact."""
    if m >= 9007199254740992 or e10 > 22 or e10 < -22:
        return 0.0, False
    v = float(m) * _POW10[e10] if e10 >= 0 else float(m) / _POW10[-e10]
    return (-v if neg else v), True


@numba.njit(cache=True, nogil=True)
def _exponent(b, j, end):
    """The exponent after the 'e' at b[j] (at most 4 digits), and the index past it; index -1 if there is none."""
    j += 1
    negative = j < end and b[j] == 45
    if j < end and (b[j] == 43 or b[j] == 45):
        j += 1
    k = j
    ex = 0
    while j < end and j - k < 5:
        d = np.int64(b[j]) - 48
        if d < 0 or d > 9:
            break
        ex = ex * 10 + d
        j += 1
    if j == k or j - k > 4:
        return 0, -1
    return (-ex if negative else ex), j


@numba.njit(cache=True, nogil=True)
def _numbers(b, i, end, out, single):
    """Parse the flat list of numbers opening at b[i] (or, if single, the one number at b[i]) into out, as many
    as fit: (count, index past it), index -1 where it is not that or a number cannot be made exact.

    The number is parsed here, not in a function of its own: the call per number would cost a third more.
    """
    if not single:
        i = _skip_ws(b, i + 1, end)
        if i < end and b[i] == 93:
            return 0, i + 1
    n = 0
    while i < end:
        neg = b[i] == 45
        if neg:
            i += 1
        s = i
        point = -1
        m = 0
        while i < end:  # the digits, and a decimal point among them: one loop is the fastest here
            d = np.int64(b[i]) - 48
            if 0 <= d <= 9:
                m = m * 10 + d
            elif d == -2 and point < 0:
                point = i
            else:
                break
            i += 1
        integer = point < 0
        n_int = (i if integer else point) - s
        e10 = 0 if integer else point + 1 - i
        if n_int == 0 or (n_int > 1 and b[s] == 48) or (not integer and e10 == 0):  # JSON: "1", "0.5", not "01", "1."
            return 0, -1
        if n_int - e10 > 18:  # m may have overflowed
            return 0, -1
        if i < end and (b[i] == 101 or b[i] == 69):
            integer = False
            ex, i = _exponent(b, i, end)
            if i < 0:
                return 0, -1
            e10 += ex
        if m == 0:  # simdjson reads "-0" as the integer 0, "-0.0" as the float -0.0
            v = -0.0 if neg and not integer else 0.0
        else:
            v, exact = _exact(m, e10, neg)
            if not exact:
                return 0, -1
        if n < out.shape[0]:
            out[n] = v
        n += 1
        if single:
            return n, i
        if i < end and b[i] == 44:  # the common case first: a comma right after the number
            i += 1
            if i < end and (b[i] == 32 or b[i] == 10 or b[i] == 13 or b[i] == 9):
                i = _skip_ws(b, i, end)
            continue
        i = _skip_ws(b, i, end)
        if i < end and b[i] == 93:
            return n, i + 1
        if i < end and b[i] == 44:
            i = _skip_ws(b, i + 1, end)
            continue
        return 0, -1
    return 0, -1


@numba.njit(cache=True, nogil=True)
def _separator(b, i, end, close):
    """After a value: (the index past a comma and the spaces after it, 1), (the index of `close`, 0), or (i, -1)."""
    i = _skip_ws(b, i, end)
    if i < end and b[i] == 44:
        return _skip_ws(b, i + 1, end), 1
    if i < end and b[i] == close:
        return i, 0
    return i, -1


@numba.njit(cache=True, nogil=True)
def _is(b, s, e, word):
    if e - s != word.shape[0]:
        return False
    for j in range(word.shape[0]):
        if b[s + j] != word[j]:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _key_id(b, s, e):
    """The id (1-6) of the key b[s:e] among _KEYS, or 0."""
    for k in range(_KEY_TABLE.shape[0]):
        if _is(b, s, e, _KEY_TABLE[k, : _KEY_LENGTH[k]]):
            return k + 1
    return 0


@numba.njit(cache=True, nogil=True)
def _person(b, i, end, row, scratch):
    """Parse the person object opening at b[i] into row; (body length, index past it), index -1 if declined."""
    row[:] = 0.0
    have = 0  # bit k set: key id k seen
    n_body = 0
    i = _skip_ws(b, i + 1, end)
    while True:
        if i >= end or b[i] != 34:
            return 0, -1
        s = i + 1
        i = _string_end(b, i, end)
        if i < 0:
            return 0, -1
        key = _key_id(b, s, i - 1)
        i = _skip_ws(b, i, end)
        if i >= end or b[i] != 58:
            return 0, -1
        i = _skip_ws(b, i + 1, end)
        if i >= end or b[i] != 91:
            return 0, -1
        n, i = _numbers(b, i, end, scratch, False)
        if i < 0:
            return 0, -1
        if key > 0:
            if have & (1 << key):
                return 0, -1
            have |= 1 << key
            if key <= 2:
                if n != 75 and n != 54:
                    return 0, -1
                n_body = n
                row[:n] = scratch[:n]
            elif n != 0:
                if n != HAND:
                    return 0, -1
                at = LEFT if key <= 4 else RIGHT
                row[at : at + HAND] = scratch[:HAND]
        i, more = _separator(b, i, end, 125)
        if more < 0:
            return 0, -1
        if more == 0:
            break
    # one body list, and one name per hand (parse_frame would take the first name where both appear)
    bodies, lefts, rights = (have >> 1) & 3, (have >> 3) & 3, (have >> 5) & 3
    if bodies == 0 or bodies == 3 or lefts == 3 or rights == 3:
        return 0, -1
    return n_body, i + 1


@numba.njit(cache=True, nogil=True)
def _file(b, i, end, rows, body, p, scratch):
    """Parse one file b[i:end] into rows from p: the row past its last person, -1 where declined, or _NO_ROOM."""
    i = _skip_ws(b, i, end)
    if i >= end or b[i] != 123:
        return -1
    seen_version = False
    seen_people = False
    i = _skip_ws(b, i + 1, end)
    while True:
        if i >= end or b[i] != 34:
            return -1
        s = i + 1
        i = _string_end(b, i, end)
        if i < 0:
            return -1
        e = i - 1
        i = _skip_ws(b, i, end)
        if i >= end or b[i] != 58:
            return -1
        i = _skip_ws(b, i + 1, end)
        if _is(b, s, e, _VERSION) and not seen_version:
            seen_version = True
            if i < end and b[i] == 34:
                i = _string_end(b, i, end)
            else:
                _, i = _numbers(b, i, end, scratch, True)
            if i < 0:
                return -1
        elif _is(b, s, e, _PEOPLE) and not seen_people:
            seen_people = True
            if i >= end or b[i] != 91:
                return -1
            i = _skip_ws(b, i + 1, end)
            if i < end and b[i] == 93:
                i += 1
            else:
                while True:
                    if p >= rows.shape[0]:
                        return _NO_ROOM
                    if i >= end or b[i] != 123:
                        return -1
                    n, i = _person(b, i, end, rows[p], scratch)
                    if i < 0:
                        return -1
                    body[p] = n
                    p += 1
                    i, more = _separator(b, i, end, 93)
                    if more < 0:
                        return -1
                    if more == 0:
                        i += 1
                        break
        else:
            return -1
        i, more = _separator(b, i, end, 125)
        if more < 0:
            return -1
        if more == 0:
            break
    if not seen_people or _skip_ws(b, i + 1, end) != end:
        return -1
    return p


@numba.njit(cache=True, nogil=True)
def _scan(b, starts, ends, rows, body, frame, ok):
    """Every file in turn; the number of people written, or _NO_ROOM where the rows ran out."""
    scratch = np.empty(_SCRATCH)
    p = 0
    for f in range(starts.shape[0]):
        q = _file(b, starts[f], ends[f], rows, body, p, scratch)
        if q == _NO_ROOM:
            return _NO_ROOM
        ok[f] = q >= 0
        if q >= 0:
            frame[p:q] = f
            p = q
    return p


def scan(blobs: list[bytes]) -> Scan:
    """Read the people of each file's bytes in one pass; files outside the fast path are marked, not read."""
    lengths = np.fromiter(map(len, blobs), np.int64, len(blobs))
    ends = np.cumsum(lengths)
    starts = ends - lengths
    data = np.frombuffer(b"".join(blobs), np.uint8)
    ok = np.zeros(len(blobs), np.bool_)
    capacity = 2 * len(blobs) + 16
    while True:
        rows = np.empty((capacity, ROW))
        body = np.empty(capacity, np.int64)
        frame = np.empty(capacity, np.int64)
        n = _scan(data, starts, ends, rows, body, frame, ok)
        if n >= 0:
            return Scan(rows[:n], body[:n], frame[:n], ok)
        capacity *= 4
