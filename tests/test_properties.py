"""Property tests of the input readers: any bytes, any structure, only clean rejections (issue 7).

Each reader is called through the entry point ingest uses, and must either return a valid result or
raise its documented error with a message naming the file; any other exception, or a hang, fails.
"""

from __future__ import annotations

import csv
import io
import json
import math
import signal
import tempfile
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import rawcorpus as rc
from pats import extract
from pats import openpose as op
from pats import skeleton as sk
from pats.raw import COLUMNS, RawCorpus, RawCorpusError
from pats.rejects import CODES
from pats.transcripts import TranscriptError, Words, read_words

# Reproducible in CI (derandomize), modest in size: the whole file runs in well under a minute on 2 cores.
PROPS = settings(
    max_examples=150,
    deadline=2000,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
MORE = settings(PROPS, max_examples=400)  # for a test that draws from several kinds of input
#: A reader call taking longer than this is a hang, whatever hypothesis's deadline says.
HANG_SECONDS = 10


@contextmanager
def no_hang(seconds: int = HANG_SECONDS):
    """Fail, rather than wait for ever, when the body runs longer than `seconds`."""

    def alarm(*_):
        raise AssertionError(f"the reader hung (over {seconds} s)")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module", autouse=True)
def _compiled():
    """The compiled readers built (or loaded from numba's cache) before any deadline runs: a fresh clone
    compiles them in its first call, which takes seconds."""
    extract.prepare()


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


# ------------------------------------------------------------------------------------------- strategies

numbers = st.one_of(st.integers(-(2**70), 2**70), st.floats(allow_nan=True, allow_infinity=True))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=12))
json_values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=8), inner, max_size=6)),
    max_leaves=25,
)
# Keys an OpenPose or Gentle file has, so that arbitrary structures reach past the first checks.
known_keys = st.sampled_from(
    [
        "people",
        "pose_keypoints_2d",
        "pose_keypoints",
        "hand_left_keypoints_2d",
        "hand_right_keypoints_2d",
        "words",
        "case",
        "word",
        "start",
        "end",
        "x",
    ]
)
near_json = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(known_keys, inner, max_size=6)),
    max_leaves=25,
)
odd_values = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -0.0, 2**64, "1.5", None, True, [], {}, [1.0]]), json_values
)


def dumps(doc) -> bytes:
    """JSON as Python writes it: NaN and Infinity appear as the bare (invalid) tokens they are."""
    return json.dumps(doc).encode()


@st.composite
def mutated_frames(draw) -> bytes:
    """A valid OpenPose frame, then a few random changes: lengths, values, keys, types."""
    people = []
    for _ in range(draw(st.integers(0, 3))):
        n = draw(st.sampled_from([25, 18]))
        body = draw(st.lists(st.floats(0, 1000), min_size=3 * n, max_size=3 * n))
        p = {"pose_keypoints_2d": body, "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": [0.5] * 63}
        people.append(p)
    doc = {"version": 1.3, "people": people}
    for _ in range(draw(st.integers(1, 4))):
        if not people:
            doc["people"] = draw(odd_values)
            break
        p = draw(st.sampled_from(people))
        key = draw(st.sampled_from(sorted(p)))
        change = draw(st.sampled_from(["value", "length", "drop", "rename", "whole"]))
        if change == "value" and isinstance(p[key], list) and p[key]:
            p[key][draw(st.integers(0, len(p[key]) - 1))] = draw(odd_values)
        elif change == "length" and isinstance(p[key], list):
            p[key] = p[key][: draw(st.integers(0, len(p[key])))] + draw(st.lists(st.floats(0, 1), max_size=4))
        elif change == "drop":
            del p[key]
        elif change == "rename":
            p[key.removesuffix("_2d")] = p.pop(key)
        else:
            p[key] = draw(odd_values)
    return dumps(doc)


# Numbers as OpenPose and other writers print them, and near misses of the JSON grammar.
number_texts = st.one_of(
    st.builds(lambda x, k: f"{x:.{k}g}", st.floats(-1e6, 1e6), st.integers(1, 17)),
    st.builds(lambda x, k: f"{x:.{k}f}", st.floats(0, 2000), st.integers(0, 20)),
    st.builds(
        lambda m, e, form: form.format(m, e),
        st.integers(-(10**19), 10**19),
        st.integers(-350, 350),
        st.sampled_from(["{}e{}", "{}E{}", "{}e+{}", "{}.5e{}"]),
    ),
    st.integers(-(2**64), 2**64).map(str),
    st.sampled_from(
        [
            "0",
            "-0",
            "-0.0",
            "0.000",
            "1e0",
            "01",
            "1.",
            ".5",
            "+1",
            "1e",
            "--1",
            "-",
            "1e99999",
            "1.5.2",
            "NaN",
            "Infinity",
            "1_0",
            "0x10",
            "1e-400",
            "2e-308",
            "340282356779733661637539395458142568448",
            "3.4028235677973366e38",
            "3.4028234663852886e38",
            "1.4e-45",
            "16777217",
            "9007199254740993",
        ]
    ),
)
number_styles = st.sampled_from(
    [lambda x: f"{x:g}", lambda x: f"{x:.3f}", lambda x: f"{x:.12g}", lambda x: repr(x), lambda x: f"{x:.2e}"]
)
separators = st.sampled_from([",", ", ", ",\n  ", " ,", ",\t"])


@st.composite
def written_frames(draw) -> bytes:
    """An OpenPose frame written out by hand: numbers in many forms, spacing, key order and names varied,
    sometimes a grammar error; most are files the fast path reads, the rest it must decline."""

    def rarely(usual, *odd):
        """usual, nine times in ten; else one of odd."""
        return usual if draw(st.integers(0, 9)) else draw(st.sampled_from(odd))

    def numbers(n: int) -> str:
        style = draw(number_styles)
        texts = [style(x) for x in draw(st.lists(st.floats(-2000, 2000), min_size=n, max_size=n))]
        if n and draw(st.integers(0, 4)) == 0:  # an edge case or a near miss among them
            texts[draw(st.integers(0, n - 1))] = draw(number_texts)
        return "[" + draw(separators).join(texts) + "]"

    people = []
    for _ in range(draw(st.integers(0, 3))):
        fields = {
            rarely("pose_keypoints_2d", "pose_keypoints"): numbers(draw(st.sampled_from([75, 54])) + rarely(0, -3, 1)),
            "hand_left_keypoints_2d": numbers(draw(st.sampled_from([63, 0])) + rarely(0, 1, 2)),
            rarely("hand_right_keypoints_2d", "hand_right_keypoints"): numbers(draw(st.sampled_from([63, 0]))),
            "face_keypoints_2d": numbers(draw(st.sampled_from([0, 210]))),
            "person_id": rarely("[-1]", "[3]", "-1", "null", "[[1]]"),
        }
        keys = draw(st.permutations(sorted(fields)))[: rarely(5, 1, 2, 3, 4)]
        if draw(st.integers(0, 9)) == 0:
            keys.append(draw(st.sampled_from(keys)))  # a key twice
        colon = draw(st.sampled_from([":", ": ", " : "]))
        people.append("{" + draw(separators).join(f'"{k}"{colon}{fields[k]}' for k in keys) + "}")
    top = {"people": "[" + draw(separators).join(people) + "]", "version": draw(st.sampled_from(["1.3", '"1.3"', "1"]))}
    if draw(st.integers(0, 9)) == 0:
        top[draw(st.sampled_from(["part_candidates", "people", "Version", "p\u00e9ople"]))] = "[]"
    text = "{" + ",".join(f'"{k}":{v}' for k, v in top.items()) + "}" + rarely("", "\n", " ", "x")
    if draw(st.integers(0, 9)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return (rarely("", " \n", "\ufeff") + text).encode()


def _q(text: str) -> str:
    return '"' + text.replace('"', '""') + '"'


tg_numbers = st.one_of(st.floats(-5, 100), st.sampled_from(["nan", "inf", "-1", "1e999", "1.2.3", "x", "", "--5"]))
tg_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=10)


@st.composite
def textgrids(draw) -> bytes:
    """A TextGrid of random tiers in the long or short format, maybe truncated or with a line dropped."""
    tiers = draw(
        st.lists(
            st.tuples(
                st.sampled_from(["IntervalTier", "TextTier", "Other"]),
                st.sampled_from(["words", "phones", "", '"q"']),
                st.lists(st.tuples(tg_numbers, tg_numbers, tg_text), max_size=5),
            ),
            max_size=3,
        )
    )
    long = draw(st.booleans())

    def line(key: str, value: object) -> str:
        return f"{key} = {value}" if long else str(value)

    lines = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        line("xmin", 0),
        line("xmax", 10),
        "tiers? <exists>" if long else "<exists>",
        line("size", draw(st.sampled_from([len(tiers), 1, 7, -1]))),
        "item []:" if long else "",
    ]
    for k, (cls, name, items) in enumerate(tiers, 1):
        lines += [
            f"item [{k}]:" if long else "",
            line("class", _q(cls)),
            line("name", _q(name)),
            line("xmin", 0),
            line("xmax", 10),
            line("intervals: size" if long else "size", len(items)),
        ]
        for i, (a, b, text) in enumerate(items, 1):
            if cls == "TextTier":
                lines += [f"points [{i}]:" if long else "", line("number", a), line("mark", _q(text))]
            else:
                lines += [f"intervals [{i}]:" if long else "", line("xmin", a), line("xmax", b), line("text", _q(text))]
    if lines and draw(st.booleans()):
        del lines[draw(st.integers(0, len(lines) - 1))]
    text = "\n".join(lines) + "\n"
    if draw(st.booleans()):
        text = text[: draw(st.integers(0, len(text)))]
    return text.encode(draw(st.sampled_from(["utf-8", "utf-16", "utf-16-le"])), "surrogatepass")


@st.composite
def gentle_docs(draw) -> bytes:
    """Gentle output with words whose fields are random, near-valid or missing."""
    words = []
    for _ in range(draw(st.integers(0, 5))):
        w = {
            "case": draw(st.sampled_from(["success", "not-found-in-audio", 3, None])),
            "word": draw(st.one_of(st.text(st.characters(blacklist_categories=()), max_size=8), odd_values)),
            "start": draw(st.one_of(st.floats(0, 50), odd_values)),
            "end": draw(st.one_of(st.floats(0, 50), odd_values)),
        }
        for key in draw(st.sets(st.sampled_from(sorted(w)), max_size=2)):
            del w[key]
        words.append(w)
    return dumps(draw(st.sampled_from([{"transcript": "", "words": words}, {"words": words[:1] * 2}, words])))


csv_fields = st.one_of(
    st.text(max_size=10),
    st.sampled_from(
        ["", " ", "nan", "inf", "1e999", "0", "1.5", "-1", "..", "00:00:01.5", "2019-09-26 00:00:30.5", '"', "\n"]
    ),
)


@st.composite
def csv_texts(draw, columns: list[str]) -> str:
    """A CSV with a header drawn from `columns` plus odd names, and rows of random (often short or long) fields."""
    header = draw(st.lists(st.one_of(st.sampled_from(columns), st.text(max_size=6)), max_size=len(columns) + 2))
    rows = draw(st.lists(st.lists(csv_fields, max_size=len(header) + 2), max_size=6))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator=draw(st.sampled_from(["\n", "\r\n"])))
    for row in [header] + rows:
        writer.writerow(row)
    return buf.getvalue()


# ------------------------------------------------------------------------------------------- checks


def check_frame(data: bytes) -> None:
    """parse_frame returns (people, 52, 3) finite float32 or raises OpenPoseError naming the file, and
    parse_frames (the compiled fast path ingest uses) gives the same array, or the same error."""
    name = "vid/vid_000000000007_keypoints.json"
    with no_hang():
        batch = op.parse_frames([data], [name])[0]
    try:
        with no_hang():
            kp = op.parse_frame(data, name)
    except op.OpenPoseError as exc:
        assert str(exc).startswith(name + ": ") and len(str(exc)) > len(name) + 2
        assert isinstance(batch, op.OpenPoseError) and str(batch) == str(exc)
        return
    assert kp.dtype == np.float32 and kp.ndim == 3 and kp.shape[1:] == (sk.N_JOINTS, 3)
    assert np.isfinite(kp).all()
    assert isinstance(batch, np.ndarray) and batch.shape == kp.shape and batch.tobytes() == kp.tobytes()


def check_transcript(path: Path, data: bytes) -> None:
    """read_words returns sorted finite non-negative word timings or raises TranscriptError naming the file."""
    path.write_bytes(data)
    try:
        with no_hang():
            words = read_words(path)
    except TranscriptError as exc:
        assert str(exc).startswith(f"{path}: ")
        return
    assert isinstance(words, Words)
    assert np.isfinite(words.start).all() and np.isfinite(words.end).all()
    assert (words.start >= 0).all() and (words.end >= words.start).all()
    assert all(w and "\x00" not in w and w.encode("utf-8") for w in words.word.tolist())  # shards store UTF-8


def check_table(root: Path, table: bytes, videos: bytes | None = None) -> None:
    """RawCorpus reads the table or raises RawCorpusError naming it; plan() accounts for every row, never raises."""
    (root / "keypoints" / "v1").mkdir(parents=True, exist_ok=True)
    (root / "intervals.csv").write_bytes(table)
    (root / "videos.csv").unlink(missing_ok=True)
    if videos is not None:
        (root / "videos.csv").write_bytes(videos)
    try:
        with no_hang():
            corpus = RawCorpus(root, fps=30)
    except RawCorpusError as exc:
        assert str(exc).startswith(str(root))
        return
    with no_hang():
        tasks, rejects = corpus.plan()
    assert len(tasks) + len(rejects) == len(corpus.table)
    assert all(r.code in CODES and r.reason and r.message() for r in rejects)
    assert all(t.end - t.start > 0 and math.isfinite(t.fps) and t.fps > 0 for t in tasks)


# ------------------------------------------------------------------------------------------- OpenPose


@MORE
@given(st.one_of(st.binary(max_size=300), st.one_of(json_values, near_json).map(dumps), mutated_frames()))
@example(b"\xff\xfe\x00garbage")
@example(b"-9223372036854775809")  # simdjson raised RuntimeError (BIGINT_ERROR)
@example(b'{"people":' + b"[" * 5000 + b"]" * 5000 + b"}")  # and RuntimeError (DEPTH_ERROR)
def test_openpose_any_bytes_json_or_mutated_frame(data):
    check_frame(data)


@PROPS
@given(written_frames())
def test_openpose_written_frames_read_the_same_by_the_fast_path(data):
    check_frame(data)


@PROPS
@given(st.lists(st.one_of(written_frames(), mutated_frames(), st.binary(max_size=40)), min_size=2, max_size=6))
def test_openpose_a_batch_of_frames_reads_each_as_alone(blobs):
    names = [f"v/v_{k:012d}_keypoints.json" for k in range(len(blobs))]
    with no_hang():
        batch = op.parse_frames(blobs, names)
    for got, data, name in zip(batch, blobs, names):
        alone = op.parse_frames([data], [name])[0]
        if isinstance(alone, op.OpenPoseError):
            assert isinstance(got, op.OpenPoseError) and str(got) == str(alone)
        else:
            assert isinstance(got, np.ndarray) and got.tobytes() == alone.tobytes() and got.shape == alone.shape


def test_openpose_numbers_beyond_float32_are_refused_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the float32 cast warned "overflow encountered in cast"
        with pytest.raises(op.OpenPoseError, match="out-of-range"):
            op.parse_frame(dumps({"people": [{"pose_keypoints_2d": [1e300] * 75}]}), "f_1_keypoints.json")


def test_openpose_read_frame_of_a_folder_or_missing_file_is_clean(folder):
    for path in (folder, folder / "absent_keypoints.json"):
        with pytest.raises(op.OpenPoseError, match="cannot be read"):
            op.read_frame(path)


# ------------------------------------------------------------------------------------------- transcripts


@MORE
@given(
    st.one_of(
        st.binary(max_size=300),
        textgrids(),
        st.text(max_size=200).map(lambda t: ('File type = "ooTextFile"\nObject class = "TextGrid"\n' + t).encode()),
    )
)
def test_textgrid_any_bytes_or_random_tiers(folder, data):
    check_transcript(folder / "words.TextGrid", data)


@MORE
@given(st.one_of(st.binary(max_size=300), st.one_of(json_values, near_json).map(dumps), gentle_docs()))
@example(b'{"words": [{"case": "success", "word": "\\ud800x", "start": 0, "end": 1}]}')  # crashed the shard writer
def test_gentle_any_bytes_json_or_near_valid(folder, data):
    check_transcript(folder / "words.json", data)


@PROPS
@given(st.one_of(st.binary(max_size=300), csv_texts(["Word", "Start", "End", "word"]).map(str.encode)))
def test_word_csv_any_content(folder, data):
    check_transcript(folder / "words.csv", data)


# ------------------------------------------------------------------------------------------- interval table


@PROPS
@given(st.binary(max_size=300))
def test_interval_table_any_bytes(folder, data):
    check_table(folder / "raw_bytes", data)


@PROPS
@given(
    csv_texts(list(COLUMNS) + ["fps"]).map(str.encode),
    st.none() | csv_texts(["video_fn", "fps", "keypoints", "audio", "transcript"]).map(str.encode),
)
def test_interval_table_random_columns_and_values(folder, table, videos):
    check_table(folder / "raw_csv", table, videos)


@PROPS
@given(
    st.lists(
        st.tuples(
            csv_fields,
            csv_fields,
            csv_fields,
            csv_fields,
            st.sampled_from(["v1", "v1.mp4", "../v1", "", " v1 ", "v 1"]),
        ),
        max_size=6,
    )
)
def test_interval_table_all_columns_random_rows(folder, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(rc.HEADER.strip().split(",") + ["fps"])
    for iid, speaker, start, end, video in rows:
        w.writerow([iid, speaker, "train", start, end, "", video, "x", "30"])
    check_table(folder / "raw_rows", buf.getvalue().encode())


def test_ingest_drops_the_files_that_crashed_it_and_keeps_the_rest(tmp_path):
    """The inputs found above, in a real ingest: the frame is dropped, the transcript missing, the interval kept."""
    from pats.ingest import ingest

    raw = tmp_path / "raw"
    rc.video(raw, "v1", 2.0, words=False)
    frames = sorted((raw / "keypoints" / "v1").iterdir())
    frames[10].write_bytes(b'{"people":' + b"[" * 5000 + b"]" * 5000 + b"}")
    frames[11].write_bytes(b'{"people":[{"pose_keypoints_2d":[-9223372036854775809]}]}')
    (raw / "transcripts").mkdir()
    (raw / "transcripts" / "v1.json").write_bytes(b'{"words":[{"case":"success","word":"\\ud800","start":0,"end":1}]}')
    rc.table(raw, [("i1", "s", "train", "0", "1.5", "v1")], {"v1": 30})
    summary = ingest(raw, tmp_path / "out", jobs=1)
    assert (summary.ok, summary.partial, summary.rejected) == (0, 1, 0)
    assert sorted(r.code for r in summary.rejects) == ["json_invalid", "json_invalid", "transcript_unreadable"]
