"""Tests for pats.transcripts: real aligner output, round trips through every format, and bad input."""

from __future__ import annotations

import difflib
import json
import random
import re
from pathlib import Path

import numpy as np
import pytest

from pats.transcripts import NON_WORDS, TranscriptError, Words, read_words
from wordfiles import tiers_with_silence, write_csv, write_gentle, write_long_textgrid, write_short_textgrid


def _norm(word: str) -> str:
    return re.sub(r"[^\w]", "", word.lower())


# A transcript with the awkward cases: quotes, commas, non-ASCII, a zero-length word, touching words.
SAMPLE = [
    ("Hello,", 0.5, 0.82),
    ('say "hi"', 0.82, 1.1),
    ("café", 1.25, 1.25),
    ("naïve", 1.25, 1.9),
    ("Jay-Z", 2.0, 2.5),
    ("I'm", 3.125, 3.5),
    ("2001", 3.5, 4.0),
]
SAMPLE_XMAX = 5.0


def _expected(words: list[tuple[str, float, float]]) -> Words:
    return Words(
        np.array([w for w, _, _ in words]), np.array([a for _, a, _ in words]), np.array([b for _, _, b in words])
    )


# ---------------------------------------------------------------- real files


@pytest.mark.parametrize("stem", ["acoustic_corpus", "cold_corpus"])
def test_real_mfa_textgrid_matches_lab_transcript(shared_data: Path, stem: str) -> None:
    tg = shared_data / "speech" / "mfa" / f"{stem}.TextGrid"
    words = read_words(tg)
    lab = [_norm(w) for w in (shared_data / "speech" / "mfa" / f"{stem}.lab").read_text().split()]
    got = [_norm(w) for w in words.word]
    # MFA does not reproduce its transcript exactly: in acoustic_corpus it aligned one "uh" as silence
    # and wrote "word" for one "words"; in cold_corpus it inserted an "uh". Allow two one-word edits.
    ops = [op for op in difflib.SequenceMatcher(a=lab, b=got, autojunk=False).get_opcodes() if op[0] != "equal"]
    edits = sum(max(i2 - i1, j2 - j1) for _, i1, i2, j1, j2 in ops)
    assert edits <= 2, f"read words differ from the .lab transcript in {edits} places: {ops}"
    assert abs(len(got) - len(lab)) <= 1
    xmax = float(tg.read_text().splitlines()[4])  # short format: line 5 is the TextGrid's xmax
    assert np.all(words.start >= 0) and np.all(words.end <= xmax)
    assert np.all(words.end >= words.start)
    assert np.all(words.start[1:] >= words.end[:-1]), "forced-aligned words should not overlap"
    assert words.word.dtype.kind == "U" and words.start.dtype == np.float64 and words.end.dtype == np.float64


def test_real_mfa_known_words(shared_data: Path) -> None:
    words = read_words(shared_data / "speech" / "mfa" / "acoustic_corpus.TextGrid")
    assert (words.word[0], words.start[0], words.end[0]) == ("this", 1.05, 1.2)
    assert (words.word[-1], words.start[-1], words.end[-1]) == ("thanks", 24.95, 25.25)
    assert len(words) == 58  # 71 intervals in the words tier, 13 of them silence
    cold = read_words(shared_data / "speech" / "mfa" / "cold_corpus.TextGrid")
    assert (cold.word[0], cold.start[0], cold.end[0]) == ("uh", 1.24, 1.67)
    assert (cold.word[-1], cold.start[-1], cold.end[-1]) == ("thanks", 24.29, 24.72)


def test_real_gentle_json(shared_data: Path) -> None:
    path = shared_data / "speech" / "gentle" / "forced-harvard-sentences-list30.json"
    words = read_words(path)
    assert len(words) == 86
    assert (words.word[0], words.start[0], words.end[0]) == ("The", 1.03, 1.29)
    assert (words.word[-1], words.start[-1], words.end[-1]) == ("shelves", 50.84, 51.42)
    raw = json.loads(path.read_text())["words"]
    assert words.word.tolist() == [w["word"] for w in raw]
    assert words.start.tolist() == [w["start"] for w in raw]
    assert words.end.tolist() == [w["end"] for w in raw]


def test_real_gentle_words_round_trip_through_every_format(shared_data: Path, tmp_path: Path) -> None:
    words = read_words(shared_data / "speech" / "gentle" / "forced-harvard-sentences-list30.json")
    triples = list(zip(words.word.tolist(), words.start.tolist(), words.end.tolist()))
    # Five pairs of neighbours overlap by a rounding error (Gentle's "the" ends at 2.6700000000000004,
    # "high" starts at 2.67); the TextGrids keep those intervals as they are, overlap and all.
    assert sum(b < a for (_, _, a), (_, b, _) in zip(triples, triples[1:])) == 5
    paths = _write_all(tmp_path, triples, xmax=54.0)
    assert len(paths) == 7
    for path in paths:
        assert read_words(path) == words, path.name


# ---------------------------------------------------------------- round trips


def _write_all(tmp_path: Path, words: list[tuple[str, float, float]], xmax: float = SAMPLE_XMAX) -> list[Path]:
    """The words as long and short TextGrids (UTF-8, UTF-16 with a BOM, UTF-16-BE without), CSV and Gentle JSON."""
    intervals = tiers_with_silence(words, xmax)
    tiers = [
        ("TextTier", "beats", [(0.7, "b"), (2.2, "")]),
        ("IntervalTier", "phones", [(0.0, xmax, "x")]),
        ("IntervalTier", "Words", intervals),
    ]
    paths = []
    for name, writer, enc in [
        ("long.TextGrid", write_long_textgrid, "utf-8"),
        ("short.TextGrid", write_short_textgrid, "utf-8"),
        ("long16.TextGrid", write_long_textgrid, "utf-16"),
        ("short16.textgrid", write_short_textgrid, "utf-16"),
        ("long16be.TEXTGRID", write_long_textgrid, "utf-16-be"),
    ]:
        writer(tmp_path / name, tiers, xmax, encoding=enc)
        paths.append(tmp_path / name)
    write_csv(tmp_path / "words.csv", words)
    write_gentle(tmp_path / "words.JSON", words)
    return paths + [tmp_path / "words.csv", tmp_path / "words.JSON"]


def test_every_format_reads_back_identically(tmp_path: Path) -> None:
    paths = _write_all(tmp_path, SAMPLE)
    assert (tmp_path / "long16.TextGrid").read_bytes()[:2] == b"\xff\xfe", "the UTF-16 file should start with a BOM"
    expected = _expected(SAMPLE)
    for path in paths:
        got = read_words(path)
        assert got == expected, path.name
        assert got.word.dtype.kind == "U", path.name
        assert got.start.dtype == np.float64 and got.end.dtype == np.float64


def test_doubled_quotes_and_multiline_labels_in_textgrid(tmp_path: Path) -> None:
    # single words around the two multi-word labels, so the tier is not one of utterances (test_word_tiers.py)
    words = [
        ("one", 0.0, 0.1),
        ('a ""quoted"" one', 0.1, 0.2),
        ("two\nlines", 0.3, 0.4),
        ("x", 0.5, 0.6),
        ("y", 0.6, 0.7),
    ]
    write_short_textgrid(tmp_path / "q.TextGrid", [("IntervalTier", "words", tiers_with_silence(words, 1.0))], 1.0)
    assert read_words(tmp_path / "q.TextGrid").word.tolist() == ["one", 'a ""quoted"" one', "two\nlines", "x", "y"]


def test_old_short_header_and_praat_comments(tmp_path: Path) -> None:
    text = (
        'File type = "ooTextFile short"\n"TextGrid"\n\n0\n2\n<exists>\n1\n"IntervalTier"\n"words"\n0\n2\n2\n'
        '0\n1\n"one"\n1\n2\n"two"\n'
    )
    (tmp_path / "old.TextGrid").write_text(text)
    assert read_words(tmp_path / "old.TextGrid") == _expected([("one", 0.0, 1.0), ("two", 1.0, 2.0)])
    long = (
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\nxmin = 0 ! start\nxmax = 2\ntiers? <exists>\n'
        'size = 1\nitem []:\n  item [1]:\n    class = "IntervalTier"\n    name = "words"\n    xmin = 0\n'
        "    xmax = 2\n    intervals: size = 1\n    intervals [1]:\n      xmin = 0.5\n      xmax = 2\n"
        '      text = "w"\n'
    )
    (tmp_path / "c.TextGrid").write_text(long)
    assert read_words(tmp_path / "c.TextGrid") == _expected([("w", 0.5, 2.0)])


def test_crlf_and_big_endian_bom(tmp_path: Path) -> None:
    text = _short_tg('0\n1\n"a"\n').replace("\n", "\r\n")
    (tmp_path / "w.TextGrid").write_bytes(b"\xfe\xff" + text.encode("utf-16-be"))
    assert read_words(tmp_path / "w.TextGrid") == _expected([("a", 0.0, 1.0)])


def test_tier_choice(tmp_path: Path) -> None:
    a = [(0.0, 1.0, "first")]
    b = [(0.0, 1.0, "second")]
    cases = {
        "named.TextGrid": ([("IntervalTier", "phones", a), ("IntervalTier", "WORDS", b)], ["second"]),
        "praatio.TextGrid": ([("IntervalTier", "phone", a), ("IntervalTier", "word", b)], ["second"]),
        "first.TextGrid": (
            [("TextTier", "points", [(0.5, "p")]), ("IntervalTier", "utt", a), ("IntervalTier", "other", b)],
            ["first"],
        ),
    }
    for name, (tiers, want) in cases.items():
        write_long_textgrid(tmp_path / name, tiers, 1.0)
        assert read_words(tmp_path / name).word.tolist() == want, name


def test_silence_markers_are_not_words(tmp_path: Path) -> None:
    labels = ["", " ", "sil", "SP", "spn", "<eps>", "<sil>", "word"]
    intervals = [(float(i), float(i + 1), lab) for i, lab in enumerate(labels)]
    write_short_textgrid(tmp_path / "s.TextGrid", [("IntervalTier", "words", intervals)], float(len(labels)))
    got = read_words(tmp_path / "s.TextGrid")
    assert got.word.tolist() == ["word"] and got.start.tolist() == [7.0]
    assert {"", "sil", "sp", "spn", "<eps>", "<sil>"} <= NON_WORDS


def test_csv_columns_case_insensitive_extra_ignored_and_sorted(tmp_path: Path) -> None:
    (tmp_path / "t.csv").write_text(
        "\ufeff,WORD, start ,End,confidence\n0,b,2.0,2.5,0.9\n1,a,1.0,1.5,0.8\n2,z,1.0,1.0,0.7\n\n3,c,1.0,1.2,0.5\r\n",
        encoding="utf-8",
    )
    got = read_words(tmp_path / "t.csv")
    # Sorted by (start, end), stably: z (1.0-1.0), c (1.0-1.2), a (1.0-1.5), b.
    assert got.word.tolist() == ["z", "c", "a", "b"]
    assert got.start.tolist() == [1.0, 1.0, 1.0, 2.0] and got.end.tolist() == [1.0, 1.2, 1.5, 2.5]


def test_sort_is_stable_for_equal_times(tmp_path: Path) -> None:
    write_csv(
        tmp_path / "t.csv", [("x", 1.0, 1.0), ("short", 0.7, 0.8), ("y", 0.5, 0.6), ("w", 1.0, 1.0), ("long", 0.5, 3.0)]
    )
    assert read_words(tmp_path / "t.csv").word.tolist() == ["y", "long", "short", "x", "w"]


def test_gentle_words_not_aligned_are_skipped(tmp_path: Path) -> None:
    doc = {
        "transcript": "a b c",
        "words": [
            {"case": "success", "word": "a", "alignedWord": "a", "start": 0.5, "end": 0.75},
            {"case": "not-found-in-audio", "word": "b", "alignedWord": "b"},
            {"case": "success", "word": "C", "alignedWord": "<unk>", "start": 1, "end": 2},
        ],
    }
    (tmp_path / "g.json").write_text(json.dumps(doc))
    assert read_words(tmp_path / "g.json") == _expected([("a", 0.5, 0.75), ("C", 1.0, 2.0)])
    (tmp_path / "e.json").write_text('{"transcript": "", "words": []}')
    assert len(read_words(tmp_path / "e.json")) == 0


def test_header_only_csv_is_empty(tmp_path: Path) -> None:
    (tmp_path / "h.csv").write_text("Word,Start,End\n")
    got = read_words(tmp_path / "h.csv")
    assert got == Words.empty() and got.word.dtype.kind == "U"


# ---------------------------------------------------------------- Words

WORDS = Words(np.array(["a", "b", "c", "d"]), np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 2.0, 2.0, 4.5]))


def test_select_by_end_boundaries() -> None:
    # Ends are 1.0, 2.0, 2.0, 4.5: a word ending exactly at lo is out, exactly at hi is in.
    assert WORDS.select_by_end(1.0, 2.0).word.tolist() == ["b", "c"]
    assert WORDS.select_by_end(0.0, 1.0).word.tolist() == ["a"]
    assert WORDS.select_by_end(2.0, 4.5).word.tolist() == ["d"]
    assert WORDS.select_by_end(2.0, 4.4999).word.tolist() == []
    assert WORDS.select_by_end(-1.0, 10.0) == WORDS
    sel = WORDS.select_by_end(0.5, 2.0)
    assert sel.start.tolist() == [0.0, 1.0, 2.0] and sel.end.tolist() == [1.0, 2.0, 2.0]
    assert len(WORDS.select_by_end(3.0, 1.0)) == 0


def test_shifted() -> None:
    moved = WORDS.shifted(-0.5)
    assert moved.start.tolist() == [-0.5, 0.5, 1.5, 2.5] and moved.end.tolist() == [0.5, 1.5, 1.5, 4.0]
    assert moved.word.tolist() == WORDS.word.tolist()
    assert WORDS.start.tolist() == [0.0, 1.0, 2.0, 3.0], "shifted must not change the original"
    assert moved.shifted(0.5) == WORDS


def test_words_structure() -> None:
    empty = Words.empty()
    assert len(empty) == 0 and empty.word.dtype.kind == "U" and empty.start.dtype == np.float64
    assert len(WORDS) == 4 and hash(WORDS) == hash(WORDS.shifted(0.0)) and WORDS != WORDS.shifted(1.0)
    with pytest.raises(ValueError):
        WORDS.start[0] = 5.0  # the arrays are read-only
    with pytest.raises(ValueError):
        Words(np.array(["a", "b"]), np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError):
        Words(np.array(["a", "b"]), np.array([1.0, 0.0]), np.array([1.0, 1.0]))
    assert Words(np.array(["a"], dtype=object), [0], [1]).word.dtype.kind == "U"


# ---------------------------------------------------------------- bad input


def _short_tg(intervals: str, n: int = 1) -> str:
    return (
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n5\n<exists>\n1\n"IntervalTier"\n"words"\n'
        f"0\n5\n{n}\n{intervals}"
    )


GARBAGE = random.Random(7).randbytes(3000)

BAD: dict[str, tuple[str, bytes | str, str]] = {
    # case: (file name, content, a word the reason must contain)
    "garbage TextGrid": ("g.TextGrid", GARBAGE, ""),
    "garbage json": ("g.json", GARBAGE, ""),
    "garbage csv": ("g.csv", GARBAGE, ""),
    "empty TextGrid": ("e.TextGrid", b"", "empty"),
    "empty json": ("e.json", b"  \n", "empty"),
    "empty csv": ("e.csv", b"", "empty"),
    "binary TextGrid": ("b.TextGrid", b"ooBinaryFile\x08TextGrid\x00\x01", "binary"),
    "truncated TextGrid": ("t.TextGrid", _short_tg('0\n1\n"a"\n1\n', 2), "truncated"),
    "truncated TextGrid string": ("t.TextGrid", _short_tg('0\n1\n"abc'), "unterminated"),
    "truncated UTF-16": (
        "t.TextGrid",
        "\ufeff".encode("utf-16-le") + _short_tg('0\n1\n"a"\n').encode("utf-16-le")[:-1],
        "UTF-16",
    ),
    "truncated json": ("t.json", '{"words": [{"case": "success", "word": "a", "start": 1', "JSON"),
    "truncated csv": ("t.csv", 'Word,Start,End\na,1,2\n"b,3', "CSV"),
    "csv missing column": ("m.csv", "Word,Start,Stop\na,1,2\n", "End"),
    "csv doubled column": ("m.csv", "Word,Start,End,word\na,1,2,b\n", "more than once"),
    "csv short row": ("m.csv", "Word,Start,End\na,1,2\nb,3\n", "fields"),
    "csv non-numeric": ("n.csv", "Word,Start,End\na,1.0,x2\n", "not a number"),
    "csv underscore number": ("n.csv", "Word,Start,End\na,1_0,12\n", "not a number"),
    "csv NaN": ("n.csv", "Word,Start,End\na,nan,2\n", "finite"),
    "csv negative": ("n.csv", "Word,Start,End\na,-1,2\n", "negative"),
    "csv end before start": ("n.csv", "Word,Start,End\na,1,2\nb,3,2.5\n", "before"),
    "json not gentle": ("j.json", '{"segments": [{"start": 0, "end": 1, "text": "a"}]}', "Gentle"),
    "json list": ("j.json", '[{"word": "a", "start": 0, "end": 1}]', "Gentle"),
    "json word without case": ("j.json", '{"words": [{"word": "a", "start": 0, "end": 1}]}', "case"),
    "json NaN": ("j.json", '{"words": [{"case": "success", "word": "a", "start": NaN, "end": 1}]}', "NaN"),
    "json infinite": ("j.json", '{"words": [{"case": "success", "word": "a", "start": 0, "end": 1e999}]}', "infinite"),
    "json string time": ("j.json", '{"words": [{"case": "success", "word": "a", "start": "0", "end": 1}]}', "number"),
    "json bool time": ("j.json", '{"words": [{"case": "success", "word": "a", "start": true, "end": 1}]}', "number"),
    "json negative": ("j.json", '{"words": [{"case": "success", "word": "a", "start": -0.5, "end": 1}]}', "negative"),
    "json end before start": (
        "j.json",
        '{"words": [{"case": "success", "word": "a", "start": 2, "end": 1}]}',
        "before",
    ),
    "json deep nesting": ("d.json", "[" * 200000 + "]" * 200000, "deep"),
    "json huge int": (
        "d.json",
        '{"words": [{"case": "success", "word": "a", "start": 0, "end": 1' + "0" * 400 + "}]}",
        "large",
    ),
    "TextGrid negative": ("n.TextGrid", _short_tg('-1\n1\n"a"\n'), "negative"),
    "TextGrid end before start": ("n.TextGrid", _short_tg('2\n1\n"a"\n'), "before"),
    "TextGrid undefined time": ("n.TextGrid", _short_tg('--undefined--\n1\n"a"\n'), "not a number"),
    "TextGrid shifted short": ("n.TextGrid", _short_tg('0\nnan\n1\n"a"\n'), "unexpected text"),
    "TextGrid bad long key": (
        "k.TextGrid",
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\nxmin = 0\n'
        "xmax = abc\nxmax = 1\ntiers? <exists>\nsize = 0\n",
        "expected 'xmax'",
    ),
    "TextGrid trailing content": ("x.TextGrid", _short_tg('0\n1\n"a"\n1\n2\n"b"\n'), "after the last"),
    "TextGrid fractional size": ("x.TextGrid", _short_tg('0\n1\n"a"\n', n=1.5), "count"),  # type: ignore[arg-type]
    "TextGrid only point tiers": (
        "p.TextGrid",
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n5\n'
        '<exists>\n1\n"TextTier"\n"beats"\n0\n5\n1\n2.5\n"b"\n',
        "no tier of intervals",
    ),
    "TextGrid no tiers": (
        "p.TextGrid",
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n5\n<absent>\n',
        "no tier of intervals",
    ),
    "TextGrid zero tiers": (
        "p.TextGrid",
        'File type = "ooTextFile"\nObject class = "TextGrid"\n\n0\n5\n<exists>\n0\n',
        "no tier of intervals",
    ),
    "TextGrid other object": ("o.TextGrid", 'File type = "ooTextFile"\nObject class = "Pitch 1"\n\n0\n', "Pitch"),
    "TextGrid unknown tier class": ("o.TextGrid", _short_tg("").replace('"IntervalTier"', '"FooTier"'), "FooTier"),
    "TextGrid without header": ("h.TextGrid", "0\n5\n<exists>\n", "ooTextFile"),
    "json extension, TextGrid content": ("x.json", _short_tg('0\n1\n"a"\n'), "TextGrid"),
    "csv extension, JSON content": ("x.csv", '{"words": []}', "JSON"),
    "unknown extension": ("x.txt", "Word,Start,End\n", "extension"),
    "no extension": ("words", "Word,Start,End\n", "extension"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_raises_transcript_error_naming_the_file(tmp_path: Path, case: str) -> None:
    name, content, reason = BAD[case]
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    with pytest.raises(TranscriptError) as info:
        read_words(path)
    assert name in str(info.value)
    assert reason.lower() in str(info.value).lower(), str(info.value)


def test_unreadable_paths(tmp_path: Path) -> None:
    with pytest.raises(TranscriptError, match="missing.csv"):
        read_words(tmp_path / "missing.csv")
    (tmp_path / "dir.TextGrid").mkdir()
    with pytest.raises(TranscriptError, match="dir.TextGrid.*regular file"):
        read_words(tmp_path / "dir.TextGrid")


def test_mutated_files_raise_only_transcript_error(tmp_path: Path) -> None:
    """A small, seeded fuzz: corrupted valid files either read or raise TranscriptError, never anything else."""
    rng = random.Random(1234)
    paths = _write_all(tmp_path, SAMPLE)
    sources, names = [p.read_bytes() for p in paths], [p.name for p in paths]
    for trial in range(300):
        k = rng.randrange(len(sources))
        data = bytearray(sources[k])
        for _ in range(rng.randint(1, 4)):
            op, at = rng.randrange(4), rng.randrange(len(data))
            if op == 0:
                data[at] = rng.randrange(256)
            elif op == 1:
                del data[at:]
            elif op == 2:
                del data[at : at + rng.randint(1, 40)]
            else:
                data[at:at] = bytes(rng.choice(b'"<>!.-0123456789e\n {}[],:') for _ in range(rng.randint(1, 8)))
            if not data:
                break
        path = tmp_path / f"fuzz{trial}_{names[k]}"
        path.write_bytes(bytes(data))
        try:
            got = read_words(path)
        except TranscriptError as exc:
            assert path.name in str(exc)
            continue
        assert got.word.dtype.kind == "U" and np.all(got.end >= got.start) and np.all(got.start >= 0)
        assert np.all(np.diff(got.start) >= 0)
