"""Word timings from Praat TextGrids, Gentle JSON and Word,Start,End CSVs, read into one structure.

`read_transcript` also returns warnings (the words came from a TextGrid tier not named for words);
`read_words` returns the words alone. Errors are `TranscriptError`, whose `code` is the rejection code.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NoReturn

import numpy as np

#: Files larger than this are refused rather than read: an hour of aligned speech is a few MB.
MAX_BYTES: int = 64 * 2**20
#: Labels that mark silence or noise in forced-aligner output; compared lower-cased and stripped.
NON_WORDS: frozenset[str] = frozenset({"", "sil", "sp", "spn", "<eps>", "<sil>"})
#: TextGrid tier names that mark the word tier, compared case-folded and stripped (MFA: "words", praatio: "word").
WORD_TIER_NAMES: tuple[str, ...] = ("words", "word")

# Rejection codes (pats.rejects.CODES) of the reader's errors and warnings.
UNREADABLE = "transcript_unreadable"
NO_WORD_TIMINGS = "no_word_timings"
WORDS_TIER_GUESSED = "words_tier_guessed"

# Written so that no two parts can match the same digits: a failed match costs linear time, not quadratic.
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
#: Longest number accepted, in characters; longer ones are garbage, not times.
_MAX_NUMBER_CHARS = 64
#: Bound on the memory of the word array (numpy stores every word at the length of the longest).
_MAX_WORD_ARRAY_BYTES = 512 * 2**20
# What may stand before a value in the long format: section headings ("item [2]:", "intervals:")
# and then the key ("xmin =", "tiers?").
_LONG_LABEL = re.compile(r"(?:(?:item|intervals|points)\s*(?:\[\s*\d*\s*\])?\s*:\s*)*([A-Za-z]+)\s*[=?]")
# Characters no text transcript contains; their presence means binary or garbage bytes.
_CONTROL = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")
# A lone UTF-16 surrogate, possible through a JSON escape ("\ud800"): not Unicode text, and not writable as UTF-8.
_SURROGATE = re.compile("[\ud800-\udfff]")
# A quoted string (Praat doubles a quote inside one), a lone quote (an unterminated string), a
# "!" comment, or any other run of non-space characters; the unrolled string loop keeps this linear.
_TG_TOKEN = re.compile(r'"[^"]*(?:""[^"]*)*"|"|![^\n]*|[^\s"]+')


class TranscriptError(ValueError):
    """A transcript that cannot be used; the message names the file and the problem.

    `code` is the rejection code ingest records it under: `transcript_unreadable`, or `no_word_timings`
    for a TextGrid tier of utterances.
    """

    def __init__(self, message: str, code: str = UNREADABLE):
        super().__init__(message)
        self.code = code

    def __reduce__(self) -> tuple[type, tuple[str, str]]:  # keep the code across processes
        return type(self), (str(self), self.code)


@dataclass(frozen=True)
class TranscriptWarning:
    """A transcript that was read, but on a guess a person should check; the message names the file."""

    code: str
    message: str


@dataclass(frozen=True)
class Words:
    """Word timings: parallel arrays, times in seconds, sorted by start."""

    word: np.ndarray
    start: np.ndarray
    end: np.ndarray

    def __post_init__(self) -> None:
        word = np.array(self.word, copy=True)
        if word.dtype.kind != "U":
            word = word.astype(str) if word.size else np.empty(0, dtype="<U1")
        start = np.array(self.start, dtype=np.float64, copy=True)
        end = np.array(self.end, dtype=np.float64, copy=True)
        if word.ndim != 1 or start.ndim != 1 or end.ndim != 1:
            raise ValueError("Words: word, start and end must be 1-D arrays")
        if not len(word) == len(start) == len(end):
            raise ValueError(f"Words: lengths differ (word {len(word)}, start {len(start)}, end {len(end)})")
        if np.any(start[1:] < start[:-1]):
            raise ValueError("Words: not sorted by start")
        for name, arr in (("word", word), ("start", start), ("end", end)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        """Number of words."""
        return len(self.word)

    def __eq__(self, other: object) -> bool:
        """Equal when words and times are all equal."""
        if not isinstance(other, Words):
            return NotImplemented
        return (
            np.array_equal(self.word, other.word)
            and np.array_equal(self.start, other.start)
            and np.array_equal(self.end, other.end)
        )

    def __hash__(self) -> int:
        """Hash of the contents, consistent with equality."""
        # Adding 0.0 turns -0.0 into 0.0, which compare equal and so must hash alike.
        return hash((tuple(self.word.tolist()), (self.start + 0.0).tobytes(), (self.end + 0.0).tobytes()))

    def shifted(self, offset: float) -> Words:
        """The same words with every time moved by offset seconds."""
        return Words(self.word, self.start + offset, self.end + offset)

    def select_by_end(self, lo: float, hi: float) -> Words:
        """The words whose end lies in (lo, hi], the PATS rule for assigning a word to an interval."""
        keep = (self.end > lo) & (self.end <= hi)
        return Words(self.word[keep], self.start[keep], self.end[keep])

    @staticmethod
    def empty() -> Words:
        """A transcript with no words."""
        return Words(np.empty(0, dtype="<U1"), np.empty(0), np.empty(0))


@dataclass(frozen=True)
class Transcript:
    """The words of a transcript file and the warnings of reading it."""

    words: Words
    warnings: tuple[TranscriptWarning, ...] = ()


# What a parser returns: labels, starts, ends, where each label is (for messages), warnings.
_Parsed = tuple[list[str], list[float], list[float], list[str], list[TranscriptWarning]]


def read_words(path: str | os.PathLike) -> Words:
    """Read word timings from a Praat TextGrid (short or long text format), Gentle JSON or a Word,Start,End CSV."""
    return read_transcript(path).words


def read_transcript(path: str | os.PathLike) -> Transcript:
    """Read word timings like `read_words`, with the warnings of the reading (a guessed TextGrid tier)."""
    name = os.fsdecode(path)
    ext = os.path.splitext(name)[1].lower()
    parsers: dict[str, Callable[[str, str], _Parsed]] = {
        ".textgrid": _parse_textgrid,
        ".json": _parse_gentle,
        ".csv": _parse_csv,
    }
    if ext not in parsers:
        _fail(name, f"unsupported extension {ext or '(none)'!r}; expected .TextGrid, .json or .csv")
    text = _decode(name, _read_bytes(name))
    kind = _sniff(text)
    wanted = {".textgrid": "TextGrid", ".json": "JSON", ".csv": "CSV"}[ext]
    if kind != wanted:
        if ext == ".textgrid":
            _fail(name, 'not a Praat text TextGrid: the first line should be File type = "ooTextFile"')
        _fail(name, f"has a {ext} extension but its content looks like {kind}")
    labels, starts, ends, where, warnings = parsers[ext](name, text)
    return Transcript(_build(name, labels, starts, ends, where), tuple(warnings))


def _fail(path: str, reason: str, code: str = UNREADABLE) -> NoReturn:
    raise TranscriptError(f"{path}: {reason}", code)


def _read_bytes(path: str) -> bytes:
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            _fail(path, "not a regular file")
        if info.st_size > MAX_BYTES:
            _fail(path, f"too large for a transcript ({info.st_size} bytes; the limit is {MAX_BYTES})")
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)  # bounded, in case the file grows while being read
    except OSError as exc:
        _fail(path, f"cannot read the file: {exc.strerror or exc}")
    if len(data) > MAX_BYTES:
        _fail(path, f"too large for a transcript (over {MAX_BYTES} bytes)")
    return data


def _decode(path: str, data: bytes) -> str:
    if data.startswith(b"ooBinaryFile"):
        _fail(path, "a binary Praat file; save it from Praat as a text TextGrid")
    if data.startswith(b"\xef\xbb\xbf"):
        encoding, data = "utf-8", data[3:]
    elif data.startswith((b"\xff\xfe", b"\xfe\xff")):
        encoding = "utf-16"  # the codec reads the byte order from the BOM and drops it
    elif _ascii_utf16(data[:8], 0):
        encoding = "utf-16-be"  # ASCII-looking text in UTF-16 without a BOM
    elif _ascii_utf16(data[:8], 1):
        encoding = "utf-16-le"
    else:
        encoding = "utf-8"
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as exc:
        _fail(path, f"not valid {encoding.upper()} text at byte {exc.start} (garbage bytes, or a truncated file)")
    bad = _CONTROL.search(text)
    if bad:
        _fail(path, f"not a text file: control character U+{ord(bad.group()):04X} at character {bad.start()}")
    if not text.strip():
        _fail(path, "the file is empty")
    return text


def _ascii_utf16(head: bytes, zero: int) -> bool:
    return len(head) == 8 and all((b == 0) == (i % 2 == zero) for i, b in enumerate(head))


def _sniff(text: str) -> str:
    head = text.lstrip()
    if head.startswith(("{", "[")):
        return "JSON"
    if "ooTextFile" in head[:200].split("\n", 1)[0]:
        return "TextGrid"
    return "CSV"


def _build(path: str, words: list[str], start: list[float], end: list[float], where: list[str]) -> Words:
    """Drop non-words, check the times, sort by (start, end)."""
    keep = [i for i, w in enumerate(words) if w.strip().lower() not in NON_WORDS]
    labels = [words[i].strip() for i in keep]
    s = np.array([start[i] for i in keep], dtype=np.float64)
    e = np.array([end[i] for i in keep], dtype=np.float64)

    def first(mask: np.ndarray, reason: str) -> None:
        if mask.any():
            k = int(np.argmax(mask))
            _fail(path, f"{where[keep[k]]} ({labels[k]!r}): {reason} (start {float(s[k])}, end {float(e[k])})")

    first(np.isnan(s) | np.isnan(e), "time is NaN")
    first(~np.isfinite(s) | ~np.isfinite(e), "time is infinite")
    first((s < 0) | (e < 0), "negative time")
    first(e < s, "ends before it starts")
    for k, w in enumerate(labels):
        if "\x00" in w:  # possible through a JSON escape; numpy would silently cut a trailing one
            _fail(path, f"{where[keep[k]]}: the word contains a NUL character")
        if bad := _SURROGATE.search(w):
            _fail(
                path,
                f"{where[keep[k]]}: the word contains a lone surrogate U+{ord(bad.group()):04X} (not valid Unicode)",
            )
    longest = max(map(len, labels), default=0)
    if 4 * longest * len(labels) > _MAX_WORD_ARRAY_BYTES:
        _fail(path, f"labels too long for a word list (the longest has {longest} characters)")
    order = np.lexsort((e, s))  # stable: ties keep file order
    word = np.array(labels, dtype=str) if labels else np.empty(0, dtype="<U1")
    return Words(word[order], s[order], e[order])


class _TextGridTokens:
    """Praat's text format as a stream of values (numbers, strings, <flags>) with the labels before them.

    The long format is the short one with "key =" labels between the values; Praat itself reads
    both with one reader.  Here the labels are checked against the expected keys in the long format
    and forbidden in the short one, so a missing or extra value is reported instead of shifting the
    reading silently.
    """

    def __init__(self, path: str, text: str) -> None:
        self.path, self.text = path, text
        self.tokens = _TG_TOKEN.findall(text)  # all at once: a match object per token costs more than the parse
        self.next = 0  # the index of the next token
        self.at = -1  # the index of the token read last, whose line a message names
        self.long: bool | None = None  # unknown until the first value after the header

    def line(self) -> int:
        pos = next(itertools.islice(_TG_TOKEN.finditer(self.text), self.at, None)).start() if self.at >= 0 else 0
        return self.text.count("\n", 0, pos) + 1

    def fail(self, reason: str) -> NoReturn:
        _fail(self.path, f"line {self.line()}: {reason}")

    def next_value(self, what: str) -> tuple[str, object, str]:
        """The next value as (kind, value, label); kind is 'number', 'string' or 'flag'."""
        label: list[str] = []
        tokens = self.tokens
        while self.next < len(tokens):
            self.at = self.next
            tok = tokens[self.at]
            self.next += 1
            if tok == '"':
                self.fail("unterminated string (a truncated file?)")
            if tok[0] == '"':
                return "string", tok[1:-1].replace('""', '"'), " ".join(label)
            if tok[0] == "!":
                continue
            if tok[0] == "<" and tok[-1] == ">":
                return "flag", tok, " ".join(label)
            if len(tok) <= _MAX_NUMBER_CHARS and _NUMBER.fullmatch(tok):
                return "number", float(tok), " ".join(label)
            if tok[0] in "0123456789+-.":
                self.fail(f"{tok[:40]!r} is not a number (reading {what})")
            if self.long is False:
                self.fail(f"unexpected text {tok[:40]!r} in a short-format TextGrid (reading {what})")
            label.append(tok)
        self.fail(f"the file ends early while reading {what} (a truncated file?)")

    def value(self, kind: str, keys: tuple[str, ...], what: str) -> Any:
        got, value, label = self.next_value(what)
        if self.long is None:
            self.long = bool(label)
        if self.long and _label_key(label) not in keys:
            self.fail(f"expected {keys[0]!r} (reading {what}) but found {label[-40:]!r}")
        if got != kind:
            self.fail(f"expected a {kind} for {what}, found a {got}")
        return value

    def number(self, keys: tuple[str, ...], what: str) -> float:
        return self.value("number", keys, what)

    def string(self, keys: tuple[str, ...], what: str) -> str:
        return self.value("string", keys, what)

    def count(self, what: str) -> int:
        n = self.number(("size",), what)
        if not (n >= 0 and float(n).is_integer()):
            self.fail(f"{what} is {n!r}, not a count")
        return int(n)

    def header(self) -> None:
        got, kind, _ = self.next_value("the file type")
        if got != "string" or kind not in ("ooTextFile", "ooTextFile short"):
            self.fail('not a Praat text file (expected File type = "ooTextFile")')
        got, cls, _ = self.next_value("the object class")
        if got != "string" or cls != "TextGrid":
            self.fail(f"the Praat object is a {cls!r}, not a TextGrid")

    def rest_is_empty(self) -> bool:
        for k in range(self.next, len(self.tokens)):
            self.at = k
            tok = self.tokens[k]
            if tok[0] != "!" and (self.long is False or tok[0] in '"<0123456789+-.'):
                return False
        return True


@lru_cache(maxsize=4096)
def _label_key(label: str) -> str | None:
    """The key a long-format label ends in ("xmin" of "intervals [3]: xmin ="), or None if it is not a label."""
    m = _LONG_LABEL.fullmatch(label)
    return None if m is None else m[1]


def _parse_textgrid(path: str, text: str) -> _Parsed:
    """The words of the first interval tier named for words (WORD_TIER_NAMES), else of the first interval
    tier, with a warning; a tier of utterances is refused (`_check_word_level`)."""
    r = _TextGridTokens(path, text)
    r.header()
    r.number(("xmin",), "the TextGrid xmin")
    r.number(("xmax",), "the TextGrid xmax")
    exists = r.value("flag", ("tiers",), "the tiers flag")
    if exists == "<absent>":
        _fail(path, "no tier of intervals (the TextGrid has no tiers)")
    if exists != "<exists>":
        r.fail(f"unknown tiers flag {exists!r}")
    n_tiers = r.count("the number of tiers")
    chosen: tuple[str, list[str], list[float], list[float]] | None = None
    named = False  # whether the chosen tier is named for words
    interval_tiers: list[str] = []
    for t in range(1, n_tiers + 1):
        cls = r.string(("class",), f"the class of tier {t}")
        name = r.string(("name",), f"the name of tier {t}")
        r.number(("xmin",), f"the xmin of tier {name!r}")
        r.number(("xmax",), f"the xmax of tier {name!r}")
        n = r.count(f"the size of tier {name!r}")
        if cls == "IntervalTier":
            labels: list[str] = []
            starts: list[float] = []
            ends: list[float] = []
            for i in range(1, n + 1):
                starts.append(r.number(("xmin",), f"interval {i} of tier {name!r}"))
                ends.append(r.number(("xmax",), f"interval {i} of tier {name!r}"))
                labels.append(r.string(("text",), f"interval {i} of tier {name!r}"))
            interval_tiers.append(name)
            is_words = name.strip().casefold() in WORD_TIER_NAMES
            if chosen is None or (is_words and not named):
                chosen, named = (name, labels, starts, ends), is_words
        elif cls == "TextTier":
            for i in range(1, n + 1):
                r.number(("number", "time"), f"point {i} of tier {name!r}")
                r.string(("mark", "text"), f"point {i} of tier {name!r}")
        else:
            r.fail(f"tier {t} has unknown class {cls!r}")
    if not r.rest_is_empty():
        r.fail(f"unexpected content after the last of the {n_tiers} tiers")
    if chosen is None:
        _fail(
            path,
            "no tier of intervals (the TextGrid has only point tiers)"
            if n_tiers
            else "no tier of intervals (the TextGrid has no tiers)",
        )
    name, labels, starts, ends = chosen
    _check_word_level(path, name, labels, starts, ends)
    warnings = []
    if not named:
        tiers = ", ".join(repr(t[:40]) for t in interval_tiers[:10]) + (", ..." if len(interval_tiers) > 10 else "")
        warnings.append(
            TranscriptWarning(
                WORDS_TIER_GUESSED,
                (
                    f"{path}: no tier is named 'words' or 'word', so the words are taken from the first interval tier, "
                    f"{name!r} (the interval tiers: {tiers})"
                ),
            )
        )
    return labels, starts, ends, [f"interval {i + 1} of tier {name!r}" for i in range(len(labels))], warnings


def _check_word_level(path: str, tier: str, labels: list[str], starts: list[float], ends: list[float]) -> None:
    """Refuse an utterance-level tier: one whose labelled intervals (silence markers aside) hold several
    whitespace-separated words in more than half of them. Such a tier has no word timings."""
    spoken = [i for i, w in enumerate(labels) if w.strip().lower() not in NON_WORDS]
    multi = [i for i in spoken if len(labels[i].split()) > 1]
    if 2 * len(multi) > len(spoken):
        i = max(multi, key=lambda k: len(labels[k].split()))
        label = " ".join(labels[i].split())
        _fail(
            path,
            f"no word timings in tier {tier!r}: it holds utterances, not words ({len(multi)} of its "
            f"{len(spoken)} labelled intervals hold several words, e.g. interval {i + 1}, "
            f"{len(labels[i].split())} words over {starts[i]:g}-{ends[i]:g} s: "
            f"{label[:60] + ('...' if len(label) > 60 else '')!r})",
            NO_WORD_TIMINGS,
        )


def _parse_gentle(path: str, text: str) -> _Parsed:
    try:
        doc = json.loads(text)
    except RecursionError:
        _fail(path, "JSON nested too deeply")
    except ValueError as exc:
        _fail(path, f"not valid JSON (a truncated file?): {exc}")
    if not isinstance(doc, dict) or not isinstance(doc.get("words"), list):
        _fail(path, "not Gentle alignment output: expected a JSON object with a 'words' list")
    labels: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    where: list[str] = []
    for i, w in enumerate(doc["words"]):
        if not isinstance(w, dict) or not isinstance(w.get("case"), str):
            _fail(path, f"words[{i}] is not a Gentle word (an object with a 'case')")
        if w["case"] != "success":
            continue  # not aligned: Gentle gives such words no times
        word = w.get("word")
        if not isinstance(word, str):
            _fail(path, f"words[{i}] has no 'word' string")
        for key, out in (("start", starts), ("end", ends)):
            value = w.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                _fail(path, f"words[{i}] ({word!r}): {key!r} is {value!r}, not a number of seconds")
            try:
                out.append(float(value))
            except OverflowError:
                _fail(path, f"words[{i}] ({word!r}): {key!r} is too large")
        labels.append(word)
        where.append(f"words[{i}]")
    return labels, starts, ends, where, []


def _parse_csv(path: str, text: str) -> _Parsed:
    rows = csv.reader(io.StringIO(text, newline=""), strict=True)
    labels: list[str] = []
    starts: list[float] = []
    ends: list[float] = []
    where: list[str] = []
    columns: dict[str, int] | None = None
    try:
        for row in rows:
            if not any(field.strip() for field in row):
                continue
            if columns is None:
                names = [field.strip().lower() for field in row]
                missing = [c for c in ("Word", "Start", "End") if names.count(c.lower()) == 0]
                doubled = [c for c in ("Word", "Start", "End") if names.count(c.lower()) > 1]
                if missing:
                    _fail(path, f"missing column(s) {', '.join(missing)}; the header is {row!r:.200}")
                if doubled:
                    _fail(path, f"column(s) {', '.join(doubled)} appear more than once in the header")
                columns = {c: names.index(c) for c in ("word", "start", "end")}
                continue
            line = rows.line_num
            if len(row) <= max(columns.values()):
                _fail(path, f"line {line}: only {len(row)} fields (a truncated file?)")
            labels.append(row[columns["word"]])
            starts.append(_csv_time(path, line, "Start", row[columns["start"]]))
            ends.append(_csv_time(path, line, "End", row[columns["end"]]))
            where.append(f"line {line}")
    except csv.Error as exc:
        _fail(path, f"malformed CSV near line {rows.line_num}: {exc}")
    if columns is None:
        _fail(path, "no header row (expected columns Word, Start, End)")
    return labels, starts, ends, where, []


def _csv_time(path: str, line: int, column: str, field: str) -> float:
    value = field.strip()
    if len(value) <= _MAX_NUMBER_CHARS and _NUMBER.fullmatch(value):
        return float(value)
    if value.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        _fail(path, f"line {line}: {column} is {value!r}; times must be finite numbers of seconds")
    _fail(path, f"line {line}: {column} {value[:40]!r} is not a number of seconds")
